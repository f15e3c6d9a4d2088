//! The printed tables' cells: a figure is a number or the word `undefined`, and the
//! reasons of the undefined ones (the summary's `undefined`) follow the table — never
//! `NaN`, `inf` or `-`.

use std::collections::BTreeMap;

/// The word in a table for a figure that is not a number.
pub const UNDEFINED: &str = "undefined";

/// `v` with `precision` decimals, or [`UNDEFINED`] when it is not finite.
pub fn num(v: f64, precision: usize) -> String {
    if v.is_finite() {
        format!("{v:.precision$}")
    } else {
        UNDEFINED.to_owned()
    }
}

/// `v` as [`num`], or [`UNDEFINED`] when it is `None`.
pub fn opt(v: Option<f64>, precision: usize) -> String {
    v.map_or_else(|| UNDEFINED.to_owned(), |v| num(v, precision))
}

/// `v` as [`opt`] followed by its unit, or [`UNDEFINED`] alone.
pub fn opt_unit(v: Option<f64>, precision: usize, unit: &str) -> String {
    match v.filter(|v| v.is_finite()) {
        Some(v) => format!("{v:.precision$} {unit}"),
        None => UNDEFINED.to_owned(),
    }
}

/// The time per step: wall clock, and the process CPU time where it was measured.
pub fn per_step(ms: f64, cpu_ms: Option<f64>) -> String {
    match cpu_ms {
        Some(cpu) => format!("{} ms/step ({} ms CPU)", num(ms, 3), num(cpu, 3)),
        None => format!("{} ms/step (CPU time {UNDEFINED})", num(ms, 3)),
    }
}

/// One line per undefined figure, `  <prefix><key> undefined: <reason>`.
pub fn reasons(prefix: &str, undefined: &BTreeMap<String, String>) -> String {
    undefined
        .iter()
        .map(|(key, why)| format!("  {prefix}{key} {UNDEFINED}: {why}\n"))
        .collect()
}
