//! Output files of a run, from plain data (step records, landmark estimates, the world) so
//! that simulated and real-data runs write the same: `summary.json`, `steps.csv`,
//! `map.csv`, TUM trajectories (`truth.tum`, `odometry.tum`, `estimate.tum`), and the SVG
//! figures of [`crate::figures`].

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use vslam_geometry::Pose2;

use crate::EvalError;
use crate::figures;
use crate::metrics::{EstimatedLandmark, StepErrors, StepRecord, landmark_errors, step_errors};
use crate::runner::RunResult;
use crate::summary::Summary;
use vslam_map::World;

fn write(path: &Path, text: &str) -> Result<(), EvalError> {
    std::fs::write(path, text).map_err(|e| EvalError::io(path, e))
}

/// A CSV cell: the number, or empty when it is undefined (`None`, NaN or ±∞).
fn opt(v: Option<f64>) -> String {
    v.filter(|v| v.is_finite())
        .map(|v| v.to_string())
        .unwrap_or_default()
}

/// A CSV cell of a figure that is a number where it is defined: empty when not finite.
fn num(v: f64) -> String {
    opt(Some(v))
}

/// The header of `steps.csv`.
pub const STEPS_CSV_HEADER: &str = "t,truth_x,truth_y,truth_theta,odometry_x,odometry_y,odometry_theta,\
estimate_x,estimate_y,estimate_theta,sigma_x,sigma_y,sigma_theta,error_odometry_m,error_estimate_m,\
sq_error_odometry_m2,sq_error_estimate_m2,heading_error_odometry_rad,heading_error_estimate_rad,\
nees,nis,nis_dof,landmarks_mapped,ms";

/// `steps.csv`: the header [`STEPS_CSV_HEADER`] and one row per record (angles in
/// radians; σ from the covariance diagonal).
///
/// Every cell is a finite number or empty, and an empty cell means undefined: `nees`
/// where the pose covariance is not positive definite (as at the start), `nis` where the
/// step had no update (then `nis_dof` is 0); any other column only where its value is not
/// finite (a non-finite pose, or a squared error past the largest `f64`), never `NaN` or
/// `inf`. Why a run's figures are undefined is in `summary.json`'s `undefined`.
pub fn steps_csv(records: &[StepRecord]) -> String {
    let mut s = String::with_capacity(200 * (records.len() + 1));
    s.push_str(STEPS_CSV_HEADER);
    s.push('\n');
    for (r, e) in records.iter().zip(step_errors(records)) {
        let StepErrors {
            odometry_error,
            odometry_sq_error,
            estimate_error,
            estimate_sq_error,
            odometry_heading_error,
            estimate_heading_error,
            nees,
            ..
        } = e;
        let sd = |i: usize| r.estimate_cov[(i, i)].max(0.0).sqrt();
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            num(r.t),
            num(r.truth.x),
            num(r.truth.y),
            num(r.truth.theta),
            num(r.odometry.x),
            num(r.odometry.y),
            num(r.odometry.theta),
            num(r.estimate.x),
            num(r.estimate.y),
            num(r.estimate.theta),
            num(sd(0)),
            num(sd(1)),
            num(sd(2)),
            num(odometry_error),
            num(estimate_error),
            num(odometry_sq_error),
            num(estimate_sq_error),
            num(odometry_heading_error),
            num(estimate_heading_error),
            opt(nees),
            opt(r.nis),
            r.nis_dof,
            r.landmarks_mapped,
            num(r.step_seconds * 1e3),
        );
    }
    s
}

/// The header of `map.csv`.
pub const MAP_CSV_HEADER: &str =
    "feature_id,x,y,z,sigma_x,sigma_y,sigma_z,true_x,true_y,true_z,error_m";

/// `map.csv`: one row per estimated landmark with its σ, its true position and error
/// (empty when the world has no such id). As in [`steps_csv`], every cell is a finite
/// number or empty (undefined: no truth, or a value that is not finite).
pub fn map_csv(landmarks: &[EstimatedLandmark], world: &World) -> String {
    let mut s = String::from(MAP_CSV_HEADER);
    s.push('\n');
    for e in landmark_errors(landmarks, world) {
        let t = e.truth;
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{}",
            e.feature_id,
            num(e.estimate.x),
            num(e.estimate.y),
            num(e.estimate.z),
            num(e.sigma.x),
            num(e.sigma.y),
            num(e.sigma.z),
            opt(t.map(|t| t.x)),
            opt(t.map(|t| t.y)),
            opt(t.map(|t| t.z)),
            opt(e.error),
        );
    }
    s
}

/// A trajectory in the TUM format: `timestamp tx ty tz qx qy qz qw` per line (planar:
/// tz = qx = qy = 0, q = (0, 0, sin θ/2, cos θ/2)), after one `#` comment line.
///
/// ```
/// use vslam_eval::tum;
/// use vslam_geometry::Pose2;
/// let text = tum(&[(0.5, Pose2::new(1.0, 2.0, std::f64::consts::PI))]);
/// let row: Vec<f64> = text.lines().nth(1).unwrap().split(' ').map(|v| v.parse().unwrap()).collect();
/// assert_eq!(row.len(), 8);
/// assert!((row[6] - 1.0).abs() < 1e-12 && row[7].abs() < 1e-12);
/// ```
pub fn tum(poses: &[(f64, Pose2)]) -> String {
    let mut s = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for (t, p) in poses {
        let (qz, qw) = (p.theta / 2.0).sin_cos();
        let _ = writeln!(s, "{t:.6} {} {} 0 0 0 {qz} {qw}", p.x, p.y);
    }
    s
}

/// Which pose of a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Track {
    /// The true pose.
    Truth,
    /// The dead-reckoning pose.
    Odometry,
    /// The estimate.
    Estimate,
}

impl Track {
    /// The pose this track takes from a record.
    pub fn of(self, r: &StepRecord) -> Pose2 {
        match self {
            Self::Truth => r.truth,
            Self::Odometry => r.odometry,
            Self::Estimate => r.estimate,
        }
    }

    /// `truth`, `odometry` or `estimate`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Truth => "truth",
            Self::Odometry => "odometry",
            Self::Estimate => "estimate",
        }
    }
}

/// One track of the records as (t, pose) pairs.
pub fn track(records: &[StepRecord], which: Track) -> Vec<(f64, Pose2)> {
    records.iter().map(|r| (r.t, which.of(r))).collect()
}

/// `summary.json` of a run: the [`Summary`] and, flattened into the same object, what the
/// source says about itself (`info`, e.g. the seed of a simulation or the robot and
/// options of a data-set run).
#[derive(Debug, Clone, serde::Serialize)]
pub struct SummaryFile<'a, I: serde::Serialize> {
    /// The source's description.
    #[serde(flatten)]
    pub info: &'a I,
    /// The run's summary.
    #[serde(flatten)]
    pub summary: &'a Summary,
}

/// Writes a value as pretty-printed JSON.
///
/// # Errors
/// [`EvalError::Json`], [`EvalError::Io`].
pub fn write_json(path: impl AsRef<Path>, value: &impl serde::Serialize) -> Result<(), EvalError> {
    let path = path.as_ref();
    let text = serde_json::to_string_pretty(value).map_err(|source| EvalError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    write(path, &(text + "\n"))
}

/// Writes `steps.csv` (see [`steps_csv`]).
pub fn write_steps_csv(path: impl AsRef<Path>, records: &[StepRecord]) -> Result<(), EvalError> {
    write(path.as_ref(), &steps_csv(records))
}

/// Writes `map.csv` (see [`map_csv`]).
pub fn write_map_csv(
    path: impl AsRef<Path>,
    landmarks: &[EstimatedLandmark],
    world: &World,
) -> Result<(), EvalError> {
    write(path.as_ref(), &map_csv(landmarks, world))
}

/// Writes one track of the records as a TUM trajectory file (see [`tum`]).
pub fn write_tum(
    path: impl AsRef<Path>,
    records: &[StepRecord],
    which: Track,
) -> Result<(), EvalError> {
    write(path.as_ref(), &tum(&track(records, which)))
}

/// Writes every output of one run into `dir` (created if needed): `summary.json` (the
/// summary with `info` flattened into it), `steps.csv`, `map.csv`, `truth.tum`,
/// `odometry.tum`, `estimate.tum`, `map.svg`, `paths.svg`, `error_odometry.svg`,
/// `error_estimate.svg`. The run's events (faults) are marked on the error figures.
/// Returns the files written, in order.
///
/// # Errors
/// [`EvalError::Io`], [`EvalError::Json`], [`EvalError::Plot`].
pub fn write_run_outputs(
    dir: impl AsRef<Path>,
    run: &RunResult,
    info: &impl serde::Serialize,
) -> Result<Vec<PathBuf>, EvalError> {
    let dir = dir.as_ref();
    std::fs::create_dir_all(dir).map_err(|e| EvalError::io(dir, e))?;
    let mut files = Vec::new();
    let mut file = |name: &str| {
        let p = dir.join(name);
        files.push(p.clone());
        p
    };
    let (records, landmarks, world) = (&run.records, &run.landmarks, &run.world);
    write_json(
        file("summary.json"),
        &SummaryFile {
            info,
            summary: &run.summary,
        },
    )?;
    write_steps_csv(file("steps.csv"), records)?;
    write_map_csv(file("map.csv"), landmarks, world)?;
    for t in [Track::Truth, Track::Odometry, Track::Estimate] {
        write_tum(file(&format!("{}.tum", t.name())), records, t)?;
    }
    figures::map_svg(file("map.svg"), records, landmarks, world)?;
    figures::paths_svg(file("paths.svg"), records, world)?;
    figures::error_svg(
        file("error_odometry.svg"),
        records,
        Track::Odometry,
        &run.events,
    )?;
    figures::error_svg(
        file("error_estimate.svg"),
        records,
        Track::Estimate,
        &run.events,
    )?;
    Ok(files)
}
