//! The viewing geometry of MRCLAM Dataset 6 that limits bearing-only initialization
//! (the diagnosis in docs/mrclam-notes.md), measured from the motion-capture truth rather
//! than from any estimate: each robot sees a landmark in short bursts, and within a burst
//! the true parallax almost never reaches the 10° that a two-view initialization asks for,
//! so nearly every bearing-only landmark is triangulated across a stretch of dead reckoning.

use vslam_datasets::{Mrclam, MrclamRobot};
use vslam_geometry::angle_diff;

/// The full MRCLAM Dataset 6 directory, or `None` (after one skip line) when it is absent.
fn dataset6(what: &str) -> Option<std::path::PathBuf> {
    vslam_testdata::shared_data("mrclam/MRCLAM_Dataset6", what)
}

/// Sightings of one landmark more than this apart start a new burst \[s\].
const BURST_GAP_S: f64 = 5.0;

/// The largest true parallax \[rad\] between any two sightings of each burst, over every
/// landmark of the robot (sightings without ground truth are skipped).
fn burst_parallaxes(robot: &MrclamRobot) -> Vec<f64> {
    let mut out = Vec::new();
    for l in &robot.landmarks {
        // Bearings (world frame) from the true pose to the landmark, with their times.
        let rays: Vec<(f64, f64)> = robot
            .measurements
            .iter()
            .filter(|m| m.subject == l.subject)
            .filter_map(|m| {
                let p = robot.groundtruth.interpolate(m.t)?;
                Some((m.t, (l.y - p.y).atan2(l.x - p.x)))
            })
            .collect();
        let mut start = 0;
        for end in 1..=rays.len() {
            if end == rays.len() || rays[end].0 - rays[end - 1].0 > BURST_GAP_S {
                let burst = &rays[start..end];
                let widest = burst
                    .iter()
                    .flat_map(|a| burst.iter().map(move |b| angle_diff(a.1, b.1).abs()))
                    .fold(0.0, f64::max);
                out.push(widest);
                start = end;
            }
        }
    }
    out
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn within_a_burst_the_true_parallax_rarely_reaches_ten_degrees() {
    let Some(data) =
        dataset6("mrclam_geometry::within_a_burst_the_true_parallax_rarely_reaches_ten_degrees")
    else {
        return;
    };
    let ten = 10f64.to_radians();
    let mut share = Vec::new();
    for k in 1..=5 {
        let robot = Mrclam::load(&data, k).unwrap();
        let p = burst_parallaxes(&robot);
        assert!(p.len() >= 100, "robot {k}: only {} bursts", p.len());
        let wide = p.iter().filter(|&&a| a >= ten).count() as f64 / p.len() as f64;
        let m = median(p.clone()).to_degrees();
        // Measured: median 0.5–1.7°, and 2–8 % of the 109–205 bursts reach 10°.
        assert!(m < 2.0, "robot {k}: median burst parallax {m:.2}°");
        assert!(
            wide < 0.1,
            "robot {k}: {:.1} % of bursts reach 10°",
            100.0 * wide
        );
        share.push(wide);
    }
    // Robot 3, where bearing-only does best, has the most bursts that reach 10°.
    let best = (0..5).max_by(|&a, &b| share[a].total_cmp(&share[b]));
    assert_eq!(best, Some(2), "shares of wide bursts per robot: {share:?}");
}
