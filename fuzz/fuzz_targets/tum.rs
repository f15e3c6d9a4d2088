//! Fuzzes the TUM trajectory reader `read_tum` on arbitrary bytes.
//!
//! It may refuse the input with an error, never panic. What it accepts must be what the
//! format documents (8 finite numbers a line, a non-zero quaternion), must write back
//! with `write_tum` and read back bit for bit (every value, the sign of zero included),
//! and its planar part (`TumPose::to_pose2`) must be finite with a heading in (−π, π]
//! for every quaternion whose largest component is within 10⁻¹⁰⁰..10¹⁰⁰ (outside that
//! range the squared norm under- or overflows: see docs/fuzzing.md, "Findings").

#![no_main]

use std::f64::consts::PI;

use libfuzzer_sys::fuzz_target;
use vslam_datasets::{read_tum, write_tum};

fuzz_target!(|data: &[u8]| {
    let Ok(poses) = read_tum(data) else {
        return;
    };
    for p in &poses {
        assert!(p.t.is_finite());
        assert!(
            p.translation
                .iter()
                .chain(&p.quaternion)
                .all(|v| v.is_finite())
        );
        assert!(p.quaternion.iter().any(|q| *q != 0.0), "a zero quaternion");
        let largest = p.quaternion.iter().fold(0.0f64, |m, q| m.max(q.abs()));
        if (1e-100..=1e100).contains(&largest) {
            let planar = p.to_pose2();
            assert_eq!((planar.x, planar.y), (p.translation[0], p.translation[1]));
            assert!(
                planar.theta > -PI && planar.theta <= PI,
                "heading {} of {:?}",
                planar.theta,
                p.quaternion
            );
        }
    }
    let mut written = Vec::new();
    write_tum(&mut written, &poses).expect("finite poses are written");
    let back = read_tum(written.as_slice()).expect("a written trajectory reads back");
    assert_eq!(back.len(), poses.len());
    for (a, b) in poses.iter().zip(&back) {
        assert_eq!(a.t.to_bits(), b.t.to_bits());
        assert_eq!(
            a.translation.map(f64::to_bits),
            b.translation.map(f64::to_bits)
        );
        assert_eq!(
            a.quaternion.map(f64::to_bits),
            b.quaternion.map(f64::to_bits)
        );
    }
});
