//! `vslam kitti` and `vslam images`: image runs on real data.

use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;
use vslam::eval::{Summary, write_run_outputs};

use super::progress::bar;
use super::table::{num, per_step, reasons};

/// What `summary.json` says about a KITTI run besides its summary.
#[derive(Debug, Serialize)]
struct KittiInfo<'a> {
    sequence: String,
    seed: u64,
    /// Said in every output: there is no wheel odometry in the excerpt.
    odometry: &'static str,
    /// How landmarks were represented.
    landmarks: vslam::images::KittiLandmarks,
    front_end: &'a vslam::datasets::KittiReport,
    matches_within_2px_fraction: Option<f64>,
}

/// `vslam kitti DIR`: one excerpt sequence, every output, the tracks picture, a table.
pub fn run_kitti(dir: &Path, seed: u64, lk: bool, euclidean: bool, out: &Path) -> Result<()> {
    let pb = bar(51, "kitti");
    let front = if lk {
        vslam::images::kitti_lk_front_end()
    } else {
        vslam::images::kitti_front_end()
    };
    let landmarks = if euclidean {
        vslam::images::KittiLandmarks::Euclidean
    } else {
        vslam::images::KittiLandmarks::InverseDepth
    };
    let run =
        vslam::images::run_kitti_with(dir, seed, front, landmarks, |done| pb.set_position(done))
            .with_context(|| format!("KITTI sequence {}", dir.display()))?;
    pb.finish_and_clear();
    let odometry =
        "made from the ground truth plus seeded noise (the excerpt has no wheel odometry)";
    write_run_outputs(
        out,
        &run.result,
        &KittiInfo {
            sequence: dir.display().to_string(),
            seed,
            odometry,
            landmarks,
            front_end: &run.report,
            matches_within_2px_fraction: run.report.matches_within_2px_fraction,
        },
    )
    .with_context(|| format!("writing the outputs to {}", out.display()))?;
    let tracks = out.join("tracks.png");
    run.tracks
        .save(&tracks)
        .with_context(|| format!("writing {}", tracks.display()))?;
    let r = &run.report;
    let m = &run.result.summary;
    let opt = |x: Option<f64>, none: &str| x.map_or(none.to_owned(), |v| format!("{v:.1}"));
    let mut table = format!(
        "vslam kitti: {} (seed {seed}), outputs in {}\n  odometry: {odometry}\n",
        dir.display(),
        out.display()
    );
    table += &table_rows(m);
    table += &format!(
        "  corners per frame {} (min {}, max {}); matches per frame {}; track length mean {} max {} frames\n",
        opt(r.corners_mean, "none (no frame)"),
        r.corners_min.map_or("-".into(), |v| v.to_string()),
        r.corners_max.map_or("-".into(), |v| v.to_string()),
        opt(r.matches_mean, "none (no frame)"),
        opt(r.track_length_mean, "none (no track)"),
        r.track_length_max.map_or("-".into(), |v| v.to_string()),
    );
    table += &match r.matches_within_2px_fraction {
        Some(f) => format!(
            "  matches within 2 px of the truth's re-projection: {:.1} % of {} evaluated ({} not triangulable)\n",
            100.0 * f,
            r.matches_evaluated,
            r.matches_not_triangulated
        ),
        None => format!(
            "  matches within 2 px of the truth's re-projection: no match to evaluate ({} not triangulable)\n",
            r.matches_not_triangulated
        ),
    };
    print!("{table}");
    Ok(())
}

/// `vslam images DIR`: a user's image folder, every output, a table.
pub fn run_images(dir: &Path, skip_bad_frames: bool, out: &Path) -> Result<()> {
    let pb = bar(0, "images");
    let run = vslam::images::run_folder(dir, skip_bad_frames, |done| pb.set_position(done))
        .with_context(|| format!("image folder {}", dir.display()))?;
    pb.finish_and_clear();
    #[derive(Serialize)]
    struct FolderInfo<'a> {
        folder: String,
        frames_skipped: usize,
        skipped: Vec<(usize, &'a str)>,
        corners: u64,
        front_end_matches: u64,
    }
    write_run_outputs(
        out,
        &run.result,
        &FolderInfo {
            folder: dir.display().to_string(),
            frames_skipped: run.skipped.len(),
            skipped: run
                .skipped
                .iter()
                .map(|s| (s.index, s.reason.as_str()))
                .collect(),
            corners: run.corners,
            front_end_matches: run.matches,
        },
    )
    .with_context(|| format!("writing the outputs to {}", out.display()))?;
    let mut table = format!(
        "vslam images: {}, outputs in {}\n",
        dir.display(),
        out.display()
    );
    table += &table_rows(&run.result.summary);
    if !run.skipped.is_empty() {
        table += &format!(
            "  {} frames skipped (see summary.json)\n",
            run.skipped.len()
        );
    }
    print!("{table}");
    Ok(())
}

/// The rows every image run prints.
fn table_rows(m: &Summary) -> String {
    let mut t = String::from("                      odometry   estimate\n");
    t += &format!(
        "  ATE [m]             {:>8}   {:>8}\n",
        num(m.ate_odometry_m, 3),
        num(m.ate_estimate_m, 3)
    );
    t += &format!(
        "  final error [m]     {:>8}   {:>8}\n",
        num(m.final_error_odometry_m, 3),
        num(m.final_error_estimate_m, 3)
    );
    t += &format!(
        "  landmarks {} mapped; {} matches accepted by the filter; {}\n",
        m.landmarks_mapped,
        m.matches_accepted,
        per_step(m.ms_per_step, m.cpu_ms_per_step)
    );
    t += &reasons("", &m.undefined);
    t
}
