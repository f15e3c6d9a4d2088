//! The simulated world: 3-D point landmarks with identities, built deterministically from
//! a scenario's world table and seed (a room with landmarks on its walls, or a random field).

use nalgebra::Vector3;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::SimError;
use crate::rng::stream;
use crate::scenario::{RandomFieldConfig, RoomConfig, WorldConfig, validate_world_config};

pub use vslam_map::{World, WorldLandmark};

/// Builds the world a scenario's `world` table describes; the same seed gives the same
/// world.
///
/// # Errors
/// [`SimError::OutOfRange`] (or [`SimError::MissingKey`]) naming the key if the table is
/// invalid as [`crate::Scenario::validate`] checks it (e.g. a non-finite or too large
/// extent: at most 10⁶ m along any axis), [`SimError::InvalidWorld`] if it has no
/// landmarks.
pub fn from_config(config: &WorldConfig, seed: u64) -> Result<World, SimError> {
    validate_world_config(config)?;
    let mut rng = stream(seed, crate::rng::WORLD_STREAM);
    let world = match config {
        WorldConfig::Room(r) => room(r, &mut rng),
        WorldConfig::Random(f) => random(f, &mut rng),
    };
    if world.landmarks.is_empty() {
        return Err(SimError::InvalidWorld {
            reason: "the world has no landmarks".into(),
        });
    }
    Ok(world)
}

fn room(r: &RoomConfig, rng: &mut ChaCha8Rng) -> World {
    let (cx, cy) = (r.center[0], r.center[1]);
    let (hx, hy) = (r.width / 2.0, r.depth / 2.0);
    let corners = [
        (cx - hx, cy - hy),
        (cx + hx, cy - hy),
        (cx + hx, cy + hy),
        (cx - hx, cy + hy),
    ];
    let mut positions = Vec::new();
    // Walls counter-clockwise from the south-west corner.
    for w in 0..4 {
        let (a, b) = (corners[w], corners[(w + 1) % 4]);
        let length = (b.0 - a.0).hypot(b.1 - a.1);
        let n = match (r.per_wall, r.spacing) {
            (Some(n), _) => n as usize,
            (None, Some(s)) => ((length / s).floor() as usize).max(1),
            (None, None) => 1,
        };
        let step = 1.0 / n as f64;
        for i in 0..n {
            let jitter = if r.jitter > 0.0 {
                rng.random_range(-0.5..0.5) * r.jitter
            } else {
                0.0
            };
            let s = (i as f64 + 0.5 + jitter) * step;
            let z = if r.max_height > r.min_height {
                rng.random_range(r.min_height..r.max_height)
            } else {
                r.min_height
            };
            positions.push(Vector3::new(
                a.0 + s * (b.0 - a.0),
                a.1 + s * (b.1 - a.1),
                z,
            ));
        }
    }
    World {
        room: Some([cx - hx, cy - hy, cx + hx, cy + hy]),
        ..World::from_positions(positions)
    }
}

fn random(f: &RandomFieldConfig, rng: &mut ChaCha8Rng) -> World {
    let positions: Vec<_> = (0..f.count)
        .map(|_| {
            Vector3::new(
                rng.random_range(f.x[0]..f.x[1]),
                rng.random_range(f.y[0]..f.y[1]),
                rng.random_range(f.z[0]..f.z[1]),
            )
        })
        .collect();
    World::from_positions(positions)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn room(spacing: f64) -> RoomConfig {
        RoomConfig {
            width: 10.0,
            depth: 8.0,
            height: 3.0,
            center: [3.0, 2.0],
            spacing: Some(spacing),
            per_wall: None,
            min_height: 0.3,
            max_height: 2.5,
            jitter: 0.3,
        }
    }

    #[test]
    fn room_landmarks_lie_on_the_walls() {
        let w = from_config(&WorldConfig::Room(room(1.0)), 7).unwrap();
        assert_eq!(w.len(), 10 + 8 + 10 + 8);
        for l in &w.landmarks {
            let p = l.position;
            let on_x = (p.x + 2.0).abs() < 1e-12 || (p.x - 8.0).abs() < 1e-12;
            let on_y = (p.y + 2.0).abs() < 1e-12 || (p.y - 6.0).abs() < 1e-12;
            assert!(on_x || on_y, "{p:?} is not on a wall");
            assert!((-2.0..=8.0).contains(&p.x) && (-2.0..=6.0).contains(&p.y));
            assert!((0.3..=2.5).contains(&p.z));
        }
        for (i, l) in w.landmarks.iter().enumerate() {
            assert_eq!(l.id, i as u64);
            assert_eq!(w.get(l.id), Some(l));
        }
        assert_eq!(w.room, Some([-2.0, -2.0, 8.0, 6.0]));
    }

    #[test]
    fn same_seed_same_world_other_seed_other_heights() {
        let c = WorldConfig::Room(room(0.8));
        let a = from_config(&c, 1).unwrap();
        assert_eq!(a, from_config(&c, 1).unwrap());
        assert_ne!(a, from_config(&c, 2).unwrap());
    }

    #[test]
    fn random_field_in_its_box() {
        let c = WorldConfig::Random(RandomFieldConfig {
            count: 200,
            x: [-1.0, 1.0],
            y: [2.0, 3.0],
            z: [0.0, 0.5],
        });
        let w = from_config(&c, 3).unwrap();
        assert_eq!(w.len(), 200);
        assert!(w.landmarks.iter().all(|l| {
            (-1.0..1.0).contains(&l.position.x)
                && (2.0..3.0).contains(&l.position.y)
                && (0.0..0.5).contains(&l.position.z)
        }));
    }

    /// A box of span 2·10³⁰⁸ passed validation and made uniform sampling panic
    /// (hi − lo = ∞); a box wider than 10⁶ m is refused too.
    #[test]
    fn random_field_with_an_infinite_or_huge_span_is_an_error() {
        for (x, span) in [([-1e308, 1e308], f64::INFINITY), ([0.0, 2e6], 2e6)] {
            let c = WorldConfig::Random(RandomFieldConfig {
                count: 10,
                x,
                y: [0.0, 1.0],
                z: [0.0, 1.0],
            });
            let err = from_config(&c, 3).unwrap_err();
            assert_eq!(err.key(), Some("world.x"), "{err}");
            assert!(
                matches!(err, SimError::OutOfRange { value, .. } if value == span),
                "{err:?}"
            );
        }
    }

    /// A huge room made the wall length sqrt(dx²) overflow to ∞ and the landmark count
    /// `usize::MAX` (an endless loop); its extents are bounded now.
    #[test]
    fn huge_room_is_an_error() {
        let mut r = room(1e303);
        r.width = 1e308;
        let err = from_config(&WorldConfig::Room(r), 7).unwrap_err();
        assert_eq!(err.key(), Some("world.width"), "{err}");
        let mut r = room(1.0);
        r.height = f64::NAN;
        let err = from_config(&WorldConfig::Room(r), 7).unwrap_err();
        assert_eq!(err.key(), Some("world.height"), "{err}");
        // The largest room allowed builds, within the world's landmark limit, and one
        // landmark more is refused.
        let mut r = room(20.0);
        r.width = 999_980.0;
        let w = from_config(&WorldConfig::Room(r.clone()), 7).unwrap();
        assert_eq!(w.len(), 2 * 49_999 + 2);
        r.width += 20.0;
        let err = from_config(&WorldConfig::Room(r), 7).unwrap_err();
        assert_eq!(err.key(), Some("world.spacing"), "{err}");
    }
}
