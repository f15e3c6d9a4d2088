//! Fixed-length arrays read strictly: serde's `[f64; N]` takes the first N numbers of a
//! longer TOML array and silently drops the rest (a waypoint `[1.0, 2.0, 3.0]` became
//! `(1, 2)`); these readers refuse any other length, naming the length found.

use serde::Deserialize;
use serde::de::{Deserializer, Error};

/// An `(a, b)` pair: exactly two numbers.
pub(super) fn pair<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    to_pair(&v).ok_or_else(|| D::Error::custom(format!("expected 2 numbers, found {}", v.len())))
}

/// A list of `(x, y)` pairs, each exactly two numbers.
pub(super) fn pairs<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<[f64; 2]>, D::Error> {
    let v = Vec::<Vec<f64>>::deserialize(d)?;
    v.iter()
        .enumerate()
        .map(|(i, p)| {
            to_pair(p).ok_or_else(|| {
                D::Error::custom(format!(
                    "entry [{i}] has {} numbers, expected 2 (x, y)",
                    p.len()
                ))
            })
        })
        .collect()
}

fn to_pair(v: &[f64]) -> Option<[f64; 2]> {
    <[f64; 2]>::try_from(v).ok()
}
