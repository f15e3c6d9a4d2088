//! One MRCLAM robot as a [`StepSource`]: its merged odometry–measurement timeline, with
//! the odometry corrected as the caller asks ([`OdometryCorrection`]), every sighting
//! labelled with its landmark's subject, and the truth for evaluation — the ground truth
//! interpolated at each step, and dead reckoning of the *raw* odometry as the baseline.

use nalgebra::SVector;
use vslam_geometry::Pose2;
use vslam_map::{FeatureId, Feedback, Measurement, SourceStep, StepSource, World, WorldLandmark};
use vslam_sensors::{Odometry, Unicycle};

use crate::{DatasetError, MeasurementRow, MrclamRobot, Step};

/// What the pipeline's odometry is made of: each row stamped t is taken to describe the
/// motion from t + `delay_s`, with its forward velocity scaled by `scale_v` and its turn
/// rate by `scale_omega` (true / reported). [`OdometryCorrection::NONE`] leaves the data
/// as recorded.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdometryCorrection {
    /// Delay added to every odometry time stamp \[s\] (finite).
    pub delay_s: f64,
    /// Scale of the reported forward velocity (finite, > 0).
    pub scale_v: f64,
    /// Scale of the reported turn rate (finite, > 0).
    pub scale_omega: f64,
}

impl OdometryCorrection {
    /// No correction.
    pub const NONE: Self = Self {
        delay_s: 0.0,
        scale_v: 1.0,
        scale_omega: 1.0,
    };

    /// The corrections measured on MRCLAM Dataset 6 (the data README's properties of the
    /// odometry, pooled over its five robots): the turn rates lead the ground truth by
    /// 0.20–0.25 s, so a delay of 0.2 s; true / reported is 0.92–0.96 for rotation and
    /// 0.89–0.96 for distance over 5 s windows, so scales of 0.93 (v) and 0.94 (ω), the
    /// middle of those ratios. Settings of that data set, not of MRCLAM-format data in
    /// general: another data set without those errors needs [`OdometryCorrection::NONE`].
    pub const MRCLAM_DATASET6: Self = Self {
        delay_s: 0.2,
        scale_v: 0.93,
        scale_omega: 0.94,
    };

    /// Checks the values; the error names the field.
    ///
    /// # Errors
    /// [`DatasetError::InvalidOption`].
    pub fn validate(&self) -> Result<(), DatasetError> {
        if !self.delay_s.is_finite() {
            return Err(DatasetError::InvalidOption {
                name: "odometry.delay_s",
                value: self.delay_s,
                reason: "must be finite",
            });
        }
        for (name, v) in [
            ("odometry.scale_v", self.scale_v),
            ("odometry.scale_omega", self.scale_omega),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(DatasetError::InvalidOption {
                    name,
                    value: v,
                    reason: "must be finite and > 0",
                });
            }
        }
        Ok(())
    }
}

/// A robot's run as a source of steps with `Z`-dimensional measurements (range and
/// bearing, or the bearing alone, as `measure` makes them from a row).
#[derive(Debug, Clone)]
pub struct MrclamSource<const Z: usize> {
    robot: MrclamRobot,
    steps: Vec<Step>,
    next: usize,
    start: Pose2,
    /// Dead reckoning of the raw odometry from the truth at its own first stamp.
    raw: Vec<(f64, Pose2)>,
    raw_start: Pose2,
    measure: fn(&MeasurementRow) -> SVector<f64, Z>,
}

impl<const Z: usize> MrclamSource<Z> {
    /// The source of `robot`'s run, its odometry corrected by `correction`, for its first
    /// `duration_s` seconds counted from the estimate's start (all of it for `None`).
    ///
    /// The estimate starts from the true pose at the first time of the corrected
    /// odometry: a row stamped t describes the motion from t + delay, so the true pose at
    /// the raw stamp would leave out the motion of the first `delay` seconds, which no row
    /// covers. The raw dead-reckoning baseline starts at its own first stamp.
    ///
    /// # Errors
    /// [`DatasetError::InvalidOption`] (a correction, or a duration that is not finite
    /// and positive), [`DatasetError::NoStartPose`] without ground truth at the first odometry time
    /// (raw, or corrected), [`DatasetError::Odometry`] when the raw odometry cannot be
    /// integrated.
    pub fn new(
        robot: &MrclamRobot,
        correction: &OdometryCorrection,
        duration_s: Option<f64>,
        measure: fn(&MeasurementRow) -> SVector<f64, Z>,
    ) -> Result<Self, DatasetError> {
        correction.validate()?;
        if let Some(d) = duration_s
            && !(d.is_finite() && d > 0.0)
        {
            return Err(DatasetError::InvalidOption {
                name: "duration_s",
                value: d,
                reason: "must be finite and > 0",
            });
        }
        let mut shifted = robot.clone();
        for r in &mut shifted.odometry {
            r.t += correction.delay_s;
            r.v *= correction.scale_v;
            r.omega *= correction.scale_omega;
        }
        let start = shifted.start_pose().ok_or(DatasetError::NoStartPose)?;
        let t0 = shifted
            .first_odometry_time()
            .ok_or(DatasetError::NoStartPose)?;
        let steps = match duration_s {
            Some(d) => shifted.steps_until(t0 + d),
            None => shifted.steps(),
        };
        let raw_start = robot.start_pose().ok_or(DatasetError::NoStartPose)?;
        let unicycle = Unicycle::default();
        let mut pose = raw_start;
        let t_end = steps.last().map_or(f64::NEG_INFINITY, |s| s.t);
        let mut raw = Vec::new();
        for s in robot.steps().iter().take_while(|s| s.t <= t_end + 1.0) {
            let odometry = Odometry::new(s.control.v, s.control.omega);
            pose = unicycle.propagate_pose(&pose, &odometry, s.dt)?;
            raw.push((s.t, pose));
        }
        Ok(Self {
            robot: shifted,
            steps,
            next: 0,
            start,
            raw,
            raw_start,
            measure,
        })
    }

    /// The steps the source gives, in order.
    pub fn steps(&self) -> &[Step] {
        &self.steps
    }

    /// The robot's data (with the corrected odometry).
    pub fn robot(&self) -> &MrclamRobot {
        &self.robot
    }

    /// The raw dead-reckoning pose at `t` (the last one at or before it; the start before
    /// the first step).
    pub fn raw_at(&self, t: f64) -> Pose2 {
        let i = self.raw.partition_point(|(rt, _)| *rt <= t);
        self.raw
            .get(i.saturating_sub(1))
            .map_or(self.raw_start, |r| r.1)
    }
}

impl<const Z: usize> StepSource<(), 2, Z> for MrclamSource<Z> {
    type Error = DatasetError;

    fn start(&self) -> Pose2 {
        self.start
    }

    fn world(&self) -> World {
        World {
            landmarks: self
                .robot
                .landmarks
                .iter()
                .map(|l| WorldLandmark {
                    id: u64::from(l.subject),
                    position: nalgebra::Vector3::new(l.x, l.y, 0.0),
                })
                .collect(),
            room: None,
        }
    }

    fn steps_hint(&self) -> Option<u64> {
        Some(self.steps.len() as u64)
    }

    fn next_step(
        &mut self,
        _: Option<&Feedback>,
    ) -> Result<Option<SourceStep<(), 2, Z>>, DatasetError> {
        let Some(step) = self.steps.get(self.next) else {
            return Ok(None);
        };
        self.next += 1;
        let measurements = step
            .measurements
            .iter()
            .map(|m| Measurement {
                feature: Some(FeatureId(u64::from(m.subject))),
                setting: (),
                z: (self.measure)(m),
            })
            .collect();
        Ok(Some(SourceStep {
            t: step.t,
            dt: step.dt,
            control: nalgebra::Vector2::new(step.control.v, step.control.omega),
            measurements,
            truth: self.robot.groundtruth.interpolate(step.t),
            baseline: Some(self.raw_at(step.t)),
            measurement_points: Vec::new(),
            measurement_truth: step
                .measurements
                .iter()
                .map(|m| Some(u64::from(m.subject)))
                .collect(),
        }))
    }
}
