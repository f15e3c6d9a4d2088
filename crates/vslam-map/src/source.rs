//! Where steps come from: the [`StepSource`] trait that a simulator, a data-set reader or
//! a live robot implements, and the plain data it hands over — a timed control, the
//! measurements with their sensor settings, and the truth where it is known (for
//! evaluation only; the pipeline never sees it).
//!
//! One generic loop (`vslam_eval::run`) drives any [`Slam`](crate::Slam) from any source
//! and produces every output; a new data source is an implementation of this trait.

use nalgebra::{SVector, Vector3};
use vslam_geometry::Pose2;

use crate::Measurement;

/// One step of a source: predict with `control` over `dt`, then update with
/// `measurements`, taken at time `t`.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceStep<S, const U: usize, const Z: usize> {
    /// Time at the end of the step, when the measurements were taken \[s\].
    pub t: f64,
    /// Length of the step \[s\] (0 for a first step that only observes).
    pub dt: f64,
    /// The control in effect over the step (odometry u = (v, ω) for a wheeled robot).
    pub control: SVector<f64, U>,
    /// The measurements, with the sensor's setting at capture.
    pub measurements: Vec<Measurement<S, Z>>,
    /// For evaluation: the true pose at `t`, where known.
    pub truth: Option<Pose2>,
    /// For evaluation: the pose of the source's own baseline at `t` (dead reckoning of
    /// the reported odometry), where it has one.
    pub baseline: Option<Pose2>,
    /// For evaluation: the true landmark behind each measurement (same order), where
    /// known; empty when nothing is known.
    pub measurement_truth: Vec<Option<u64>>,
    /// For evaluation: the true 3-D point behind each measurement (same order; for a
    /// camera, the point of the world under the measured pixel), where known; empty when
    /// nothing is known. It judges a landmark made from a measurement that is of no
    /// world landmark (a corner of the scenery).
    pub measurement_points: Vec<Option<Vector3<f64>>>,
}

/// What the pipeline estimates after a step, for a source that steers its sensor with it
/// (an active pan–tilt schedule pointing at the most uncertain landmark).
#[derive(Debug, Clone, PartialEq)]
pub struct Feedback {
    /// The robot pose estimate.
    pub pose: Pose2,
    /// Every mapped landmark that has a Euclidean point: the point and an uncertainty
    /// (the trace of its marginal covariance in the landmark's own parametrization).
    pub landmarks: Vec<(Vector3<f64>, f64)>,
}

/// A true landmark of a world, for evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldLandmark {
    /// Its identity (a simulated feature id, a barcode's subject).
    pub id: u64,
    /// Its position \[m\].
    pub position: Vector3<f64>,
}

/// The true world of a run, as far as it is known: its landmarks, and for figures an
/// axis-aligned outline (a room's walls) `[x_min, y_min, x_max, y_max]`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct World {
    /// The landmarks (ids 0, 1, 2, … in order for a generated world).
    pub landmarks: Vec<WorldLandmark>,
    /// The room's outline, if the world has one.
    pub room: Option<[f64; 4]>,
}

impl World {
    /// A world of these points, with ids 0, 1, … and no outline.
    pub fn from_positions(positions: impl IntoIterator<Item = Vector3<f64>>) -> Self {
        Self {
            landmarks: positions
                .into_iter()
                .enumerate()
                .map(|(i, position)| WorldLandmark {
                    id: i as u64,
                    position,
                })
                .collect(),
            room: None,
        }
    }

    /// The landmark with this id, if any.
    pub fn get(&self, id: u64) -> Option<&WorldLandmark> {
        // Ids are indices unless the world was assembled by hand.
        match usize::try_from(id).ok().and_then(|i| self.landmarks.get(i)) {
            Some(l) if l.id == id => Some(l),
            _ => self.landmarks.iter().find(|l| l.id == id),
        }
    }

    /// Number of landmarks.
    pub fn len(&self) -> usize {
        self.landmarks.len()
    }

    /// Whether the world has no landmarks.
    pub fn is_empty(&self) -> bool {
        self.landmarks.is_empty()
    }
}

/// A labelled interval of a run (a fault, an outage), for evaluation and figures.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Start \[s\].
    pub start: f64,
    /// End \[s\].
    pub end: f64,
    /// What happened (`slip`, `lift`, …).
    pub label: String,
}

/// A source of steps for the pipeline, with control dimension `U`, measurement dimension
/// `Z` and sensor setting `S`.
///
/// ```
/// use nalgebra::{SVector, Vector1, Vector2};
/// use vslam_geometry::Pose2;
/// use vslam_map::{Feedback, FeatureId, Measurement, SourceStep, StepSource, World};
///
/// /// A robot that stands still and sees one bearing of 0.1 rad, ten times.
/// struct Still(u32);
///
/// impl StepSource<(), 2, 1> for Still {
///     type Error = std::convert::Infallible;
///     fn start(&self) -> Pose2 { Pose2::identity() }
///     fn world(&self) -> World { World::default() }
///     fn next_step(&mut self, _: Option<&Feedback>) -> Result<Option<SourceStep<(), 2, 1>>, Self::Error> {
///         if self.0 == 10 { return Ok(None); }
///         self.0 += 1;
///         Ok(Some(SourceStep {
///             t: f64::from(self.0) * 0.1, dt: 0.1, control: Vector2::zeros(),
///             measurements: vec![Measurement { feature: Some(FeatureId(7)), setting: (), z: Vector1::new(0.1) }],
///             truth: Some(Pose2::identity()), baseline: None, measurement_truth: vec![Some(7)],
///             measurement_points: Vec::new(),
///         }))
///     }
/// }
/// let mut source = Still(0);
/// let mut n = 0;
/// while let Some(step) = source.next_step(None).unwrap() { n += step.measurements.len(); }
/// assert_eq!(n, 10);
/// ```
pub trait StepSource<S, const U: usize, const Z: usize> {
    /// Why a step could not be produced (a file that ends mid-record, a bad value).
    type Error: std::error::Error + Send + Sync + 'static;

    /// Where the estimate starts: the true start pose where it is known.
    fn start(&self) -> Pose2;

    /// The true world, as far as it is known (empty when nothing is known).
    fn world(&self) -> World;

    /// The next step, or `None` after the last. `feedback` is the estimate after the
    /// previous step when [`StepSource::wants_feedback`] says so.
    ///
    /// # Errors
    /// The source's own errors; the run stops there.
    fn next_step(
        &mut self,
        feedback: Option<&Feedback>,
    ) -> Result<Option<SourceStep<S, U, Z>>, Self::Error>;

    /// Whether [`StepSource::next_step`] uses the pipeline's estimate (default: no, and
    /// the runner does not compute it).
    fn wants_feedback(&self) -> bool {
        false
    }

    /// Whether the source's measurements depend on what the pipeline predicts for the
    /// step (an image front end that looks for each landmark only inside its predicted
    /// χ² ellipse). Default: no, and [`StepSource::measure`] is not called.
    fn wants_predictions(&self) -> bool {
        false
    }

    /// Completes `step`, just returned by [`StepSource::next_step`], with its
    /// measurements, given the pipeline's prediction for it (`predictor` predicts with
    /// the step's control and time step). Called only when
    /// [`StepSource::wants_predictions`] says so. Default: nothing to add.
    ///
    /// # Errors
    /// The source's own errors (an image that cannot be read); the run stops there.
    fn measure(
        &mut self,
        _step: &mut SourceStep<S, U, Z>,
        _predictor: &dyn crate::Predictor<S, Z>,
    ) -> Result<(), Self::Error> {
        Ok(())
    }

    /// Features that will not be measured again (a tracker's tracks that ended in the
    /// step just measured), so that the pipeline forgets their buffered views; asked after
    /// every step. Default: none.
    fn ended_features(&mut self) -> Vec<crate::FeatureId> {
        Vec::new()
    }

    /// Whether a measurement's feature id is the id of the true landmark it is of, so
    /// that the evaluation may name a landmark by its feature where no measurement truth
    /// says otherwise (default: yes; an image front end's track ids are not).
    fn feature_ids_name_landmarks(&self) -> bool {
        true
    }

    /// How many steps the source will give, if it knows (for progress bars).
    fn steps_hint(&self) -> Option<u64> {
        None
    }

    /// Labelled intervals of the run (faults), for evaluation and figures.
    fn events(&self) -> Vec<Event> {
        Vec::new()
    }
}
