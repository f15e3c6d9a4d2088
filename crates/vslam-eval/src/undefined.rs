//! The convention for figures that are not numbers: a figure is a finite number or
//! undefined, an undefined one is left out of the files (never `null`, `NaN` or `inf`)
//! and named, with the reason in words, in the `undefined` object beside it.

use std::collections::BTreeMap;

/// Whether a figure is left out of the files (NaN or ±∞).
pub(crate) fn is_not_finite(v: &f64) -> bool {
    !v.is_finite()
}

/// An `f64` figure absent from a file.
pub(crate) fn nan() -> f64 {
    f64::NAN
}

/// The undefined figures of a summary, keyed, with their reasons.
#[derive(Debug, Default)]
pub(crate) struct Undefined(pub(crate) BTreeMap<String, String>);

impl Undefined {
    /// `v`, noting `why(v)` under `key` when it is not finite (returned as NaN).
    pub(crate) fn figure(&mut self, key: &str, v: f64, why: impl FnOnce(f64) -> String) -> f64 {
        if v.is_finite() {
            return v;
        }
        self.0.insert(key.to_owned(), why(v));
        f64::NAN
    }

    /// `v` when it is a finite number; else `None`, noting `none` (when `v` is `None`) or
    /// `why(v)` (when it is not finite) under `key`.
    pub(crate) fn option(
        &mut self,
        key: &str,
        v: Option<f64>,
        none: &str,
        why: impl FnOnce(f64) -> String,
    ) -> Option<f64> {
        match v {
            Some(v) if v.is_finite() => Some(v),
            Some(v) => {
                self.0.insert(key.to_owned(), why(v));
                None
            }
            None => {
                self.0.insert(key.to_owned(), none.to_owned());
                None
            }
        }
    }
}

/// Why a figure computed from finite-or-not values is not finite.
pub(crate) fn not_finite(v: f64, inputs: &str, unit: &str) -> String {
    if v.is_nan() {
        format!("{inputs} is not a finite number, so neither is the figure")
    } else {
        format!("not representable: the figure exceeds the largest f64 (1.8e308 {unit})")
            .replace(" )", ")")
    }
}

/// The largest value, NaN when any is NaN (`f64::max` would pass it over).
pub(crate) fn max_of(values: impl Iterator<Item = f64>) -> f64 {
    values.fold(0.0, |m: f64, v| {
        if m.is_nan() || v.is_nan() {
            f64::NAN
        } else {
            m.max(v)
        }
    })
}

/// Why there is no CPU time.
pub(crate) const NO_CPU_CLOCK: &str = "not measured: the run gave no process CPU time (the runner measures it where the platform has a process CPU clock)";
