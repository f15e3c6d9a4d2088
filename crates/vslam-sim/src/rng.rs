//! The simulation's random streams: one portable ChaCha8 generator per purpose, all from the
//! scenario seed, so that changing how one is used (e.g. the number of visible landmarks)
//! does not shift the others.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Stream of the world layout.
pub(crate) const WORLD_STREAM: u64 = 1;
/// Stream of the odometry noise.
pub(crate) const ODOMETRY_STREAM: u64 = 2;
/// Stream of the pixel noise.
pub(crate) const PIXEL_STREAM: u64 = 3;
/// Stream of the rendered images' noise.
pub(crate) const IMAGE_STREAM: u64 = 4;
/// Stream of the marks' appearance.
pub(crate) const MARK_STREAM: u64 = 5;

/// The generator of stream `id` for `seed`.
pub(crate) fn stream(seed: u64, id: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(id);
    rng
}
