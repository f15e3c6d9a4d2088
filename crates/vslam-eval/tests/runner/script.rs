//! A scripted source of steps, a small range–bearing pipeline and the helpers the runner's
//! tests drive it with.

use nalgebra::{Matrix3, Vector2, Vector3};
use vslam_eval::{RunOptions, RunResult};
use vslam_geometry::Pose2;
use vslam_map::{
    Event, FeatureId, Feedback, Measurement, Slam, SlamConfig, SourceStep, StepReport, StepSource,
    World, WorldLandmark,
};
use vslam_sensors::{ObservationModel, Odometry, RangeBearing, Unicycle};

pub(crate) type Step = SourceStep<(), 2, 2>;
pub(crate) type RbSlam = Slam<Unicycle, RangeBearing, 3, 2, 2, 2>;

/// What a scripted source fails with.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ScriptError(pub(crate) String);

impl std::fmt::Display for ScriptError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "script: {}", self.0)
    }
}

impl std::error::Error for ScriptError {}

/// A source that gives its scripted steps (or errors) in order and keeps the feedback
/// each call of `next_step` received.
pub(crate) struct Script {
    pub(crate) start: Pose2,
    pub(crate) world: World,
    pub(crate) steps: Vec<Result<Step, ScriptError>>,
    pub(crate) next: usize,
    pub(crate) events: Vec<Event>,
    pub(crate) wants: bool,
    pub(crate) got: Vec<Option<Feedback>>,
    /// Work done in every `next_step` (what an active sensor's choice costs).
    pub(crate) chore: fn(),
}

impl Script {
    pub(crate) fn new(start: Pose2, steps: Vec<Step>) -> Self {
        Self {
            start,
            world: World::default(),
            steps: steps.into_iter().map(Ok).collect(),
            next: 0,
            events: Vec::new(),
            wants: false,
            got: Vec::new(),
            chore: || {},
        }
    }
}

impl StepSource<(), 2, 2> for Script {
    type Error = ScriptError;

    fn start(&self) -> Pose2 {
        self.start
    }

    fn world(&self) -> World {
        self.world.clone()
    }

    fn next_step(&mut self, feedback: Option<&Feedback>) -> Result<Option<Step>, ScriptError> {
        self.got.push(feedback.cloned());
        (self.chore)();
        let Some(step) = self.steps.get(self.next).cloned() else {
            return Ok(None);
        };
        self.next += 1;
        step.map(Some)
    }

    fn wants_feedback(&self) -> bool {
        self.wants
    }

    fn steps_hint(&self) -> Option<u64> {
        Some(self.steps.len() as u64)
    }

    fn events(&self) -> Vec<Event> {
        self.events.clone()
    }
}

pub(crate) fn sensor() -> RangeBearing {
    RangeBearing::new(0.05, 0.01)
}

pub(crate) fn slam(config: SlamConfig, start: Pose2) -> RbSlam {
    Slam::new(
        Unicycle::default(),
        sensor(),
        config,
        start,
        Matrix3::zeros(),
    )
    .unwrap()
}

/// Time step of the scripts: a binary fraction, so sums of it are exact.
pub(crate) const DT: f64 = 0.125;

/// `n` steps (the first with dt = 0 and no motion) of a robot that moves exactly as its
/// controls say from `start`, seeing `landmarks` (id, position) without noise, each
/// measurement labelled with its landmark; truth everywhere, no baseline.
pub(crate) fn drive(
    n: usize,
    start: Pose2,
    control: impl Fn(usize) -> Vector2<f64>,
    landmarks: &[(u64, Vector2<f64>)],
) -> Vec<Step> {
    let model = Unicycle::default();
    let mut pose = start;
    (0..n)
        .map(|k| {
            let (dt, u) = if k == 0 {
                (0.0, Vector2::zeros())
            } else {
                (DT, control(k))
            };
            pose = model
                .propagate_pose(&pose, &Odometry::new(u[0], u[1]), dt)
                .unwrap();
            let measurements = landmarks
                .iter()
                .map(|(id, l)| Measurement {
                    feature: Some(FeatureId(*id)),
                    setting: (),
                    z: sensor().observe(&(), &pose, l).unwrap(),
                })
                .collect();
            Step {
                t: k as f64 * DT,
                dt,
                control: u,
                measurements,
                truth: Some(pose),
                baseline: None,
                measurement_points: Vec::new(),
                measurement_truth: landmarks.iter().map(|(id, _)| Some(*id)).collect(),
            }
        })
        .collect()
}

pub(crate) fn four_landmarks() -> Vec<(u64, Vector2<f64>)> {
    vec![
        (0, Vector2::new(3.0, 1.0)),
        (1, Vector2::new(2.0, -2.0)),
        (2, Vector2::new(5.0, 0.5)),
        (3, Vector2::new(-1.0, 2.0)),
    ]
}

pub(crate) fn world_of(landmarks: &[(u64, Vector2<f64>)]) -> World {
    World {
        landmarks: landmarks
            .iter()
            .map(|(id, l)| WorldLandmark {
                id: *id,
                position: Vector3::new(l.x, l.y, 0.0),
            })
            .collect(),
        room: None,
    }
}

pub(crate) fn run(slam: &mut RbSlam, source: &mut Script, options: &RunOptions) -> RunResult {
    vslam_eval::run(slam, source, options, |_| {}).unwrap()
}

/// The same steps through an identical pipeline by hand: its reports, in order.
pub(crate) fn hand_loop(slam: &mut RbSlam, steps: &[Step]) -> Vec<StepReport> {
    steps
        .iter()
        .map(|s| slam.step(&s.control, s.dt, &s.measurements).unwrap())
        .collect()
}
