//! Scenario families: the kinds of world the consistency results are measured on (a long
//! corridor, a large sparse loop, a dense world bounded and unbounded, the three pan–tilt
//! schedules), each a small overlay of the embedded default scenario.
//!
//! An overlay holds only the keys that differ from the default. It is merged into the
//! default table by table: a key of the overlay replaces the default's, a table merges
//! key by key, except a table whose `kind` differs from the default's (another world, or
//! another pan–tilt schedule), which replaces it whole; arrays (`faults`, `waypoints`)
//! replace the default's.
//!
//! ```
//! use vslam_sim::scenario::{Scenario, FAMILIES};
//!
//! let corridor = Scenario::family("corridor")?;
//! assert_eq!(corridor.trajectory.waypoints.len(), 2);
//! assert!(FAMILIES.iter().any(|f| f.name == "dense_bounded"));
//! assert!(Scenario::family("cave").is_err());
//! # Ok::<(), vslam_sim::SimError>(())
//! ```

use super::{DEFAULT_TOML, Scenario};
use crate::SimError;

/// One named family of scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Family {
    /// Its name (`vslam montecarlo --family NAME`).
    pub name: &'static str,
    /// What world it is, in a line.
    pub about: &'static str,
    /// The overlay of the default scenario (TOML); empty for the default itself.
    pub overlay: &'static str,
}

/// Every family, the default room (sweep schedule) first.
pub const FAMILIES: [Family; 7] = [
    Family {
        name: "default",
        about: "the default room, 10 m × 8 m, sweep schedule, a slip and a 0.4 m lift",
        overlay: "",
    },
    Family {
        name: "fixed",
        about: "the default room with the camera fixed after the still phase",
        overlay: include_str!("../../scenarios/families/fixed.toml"),
    },
    Family {
        name: "active",
        about: "the default room with active gaze (most uncertain reachable landmark)",
        overlay: include_str!("../../scenarios/families/active.toml"),
    },
    Family {
        name: "corridor",
        about: "a 40 m × 2.5 m corridor, down and back, a slip and a 1.2 m lift",
        overlay: include_str!("../../scenarios/families/corridor.toml"),
    },
    Family {
        name: "sparse_loop",
        about: "a sparse 30 m × 20 m room, 4 laps (≈ 300 m), a slip and a 1.4 m + 20° lift",
        overlay: include_str!("../../scenarios/families/sparse_loop.toml"),
    },
    Family {
        name: "dense",
        about: "1 000 landmarks at random in a box, unbounded map",
        overlay: include_str!("../../scenarios/families/dense.toml"),
    },
    Family {
        name: "dense_bounded",
        about: "the dense world with the map bounded to 200 landmarks",
        overlay: include_str!("../../scenarios/families/dense_bounded.toml"),
    },
];

impl Family {
    /// The family named `name`.
    ///
    /// # Errors
    /// [`SimError::InvalidInput`] naming the families when there is none of that name.
    pub fn named(name: &str) -> Result<&'static Family, SimError> {
        FAMILIES
            .iter()
            .find(|f| f.name == name)
            .ok_or_else(|| SimError::InvalidInput {
                reason: format!(
                    "no scenario family `{name}`: expected one of {}",
                    FAMILIES.map(|f| f.name).join(", ")
                ),
            })
    }
}

/// Merges `overlay` into `base` (the rules of the module's documentation).
fn merge(base: &mut toml::Table, overlay: toml::Table) {
    for (key, value) in overlay {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o))
                if o.get("kind").is_none_or(|k| b.get("kind") == Some(k)) =>
            {
                merge(b, o);
            }
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

impl Scenario {
    /// The family named `name`, as a complete scenario text (TOML without comments).
    ///
    /// # Errors
    /// [`SimError::InvalidInput`] naming the families when there is none of that name,
    /// [`SimError::Syntax`] if an overlay cannot be read (a defect of the crate).
    pub fn family_toml(name: &str) -> Result<String, SimError> {
        let family = Family::named(name)?;
        let syntax = |what: &str, e: toml::de::Error| SimError::Syntax {
            key: None,
            line: None,
            message: format!("{what}: {}", e.message()),
        };
        let mut base: toml::Table =
            toml::from_str(DEFAULT_TOML).map_err(|e| syntax("default scenario", e))?;
        let overlay: toml::Table =
            toml::from_str(family.overlay).map_err(|e| syntax(&format!("family `{name}`"), e))?;
        merge(&mut base, overlay);
        Ok(toml::to_string(&base)?)
    }

    /// The family named `name`, parsed and validated.
    ///
    /// # Errors
    /// As [`Scenario::family_toml`] and [`Scenario::from_toml_str`].
    pub fn family(name: &str) -> Result<Self, SimError> {
        Self::from_toml_str(&Self::family_toml(name)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{PanTiltConfig, WorldConfig};

    #[test]
    fn every_family_is_a_valid_scenario_that_differs_from_the_default() {
        let default = Scenario::default_scenario();
        for f in FAMILIES {
            let s = Scenario::family(f.name).unwrap_or_else(|e| panic!("{}: {e}", f.name));
            assert_eq!(s == default, f.overlay.is_empty(), "{}", f.name);
        }
    }

    #[test]
    fn a_table_of_another_kind_replaces_the_default_and_others_merge() {
        let dense = Scenario::family("dense_bounded").unwrap();
        let default = Scenario::default_scenario();
        assert!(matches!(dense.world, WorldConfig::Random(ref r) if r.count == 1000));
        // [slam.retire] merged: the default's other [slam] keys are kept.
        assert_eq!(dense.slam.recovery, default.slam.recovery);
        assert_ne!(dense.slam.retire, default.slam.retire);
        let fixed = Scenario::family("fixed").unwrap();
        assert!(matches!(fixed.pan_tilt, PanTiltConfig::Fixed(_)));
        let corridor = Scenario::family("corridor").unwrap();
        assert_eq!(corridor.camera, default.camera);
        assert_eq!(corridor.faults.len(), 2);
    }

    #[test]
    fn an_unknown_family_names_the_known_ones() {
        let e = Scenario::family("cave").unwrap_err().to_string();
        assert!(e.contains("cave") && e.contains("sparse_loop"), "{e}");
    }
}
