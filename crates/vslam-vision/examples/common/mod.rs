//! What the timing examples share: the tests' deterministic generator for their textures
//! (`tests/common`), and a timer.

use std::time::Instant;

#[path = "../../tests/common/mod.rs"]
mod support;

pub use support::Rng;

/// Milliseconds of one call of `f`.
pub fn time<T>(f: impl FnOnce() -> T) -> f64 {
    let t = Instant::now();
    std::hint::black_box(f());
    t.elapsed().as_secs_f64() * 1e3
}
