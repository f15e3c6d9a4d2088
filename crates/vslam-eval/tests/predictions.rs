//! A source that measures where the pipeline predicts (an active-search front end): the
//! runner asks it for its measurements after `next_step` with a predictor of the step, and
//! the matches it makes are counted as right, wrong or unverified by its truth.

use nalgebra::{Matrix3, Vector2};
use vslam_eval::{RunOptions, run};
use vslam_geometry::Pose2;
use vslam_map::{
    FeatureId, Feedback, Measurement, Predictor, Slam, SlamConfig, SourceStep, StepSource, World,
};
use vslam_sensors::{ObservationModel, RangeBearing, Unicycle};

const LANDMARKS: [(f64, f64); 3] = [(3.0, 1.0), (2.0, -2.0), (-1.0, 2.5)];

/// Sees every landmark on the first step (with its id), then measures each mapped
/// landmark at its predicted measurement, labelled by the truth `label(k, feature)`.
struct Predicting {
    k: u64,
    sensor: RangeBearing,
    label: fn(u64, u64) -> Option<u64>,
    predicted: Vec<usize>,
}

impl StepSource<(), 2, 2> for Predicting {
    type Error = std::convert::Infallible;

    fn start(&self) -> Pose2 {
        Pose2::identity()
    }

    fn world(&self) -> World {
        World::from_positions(
            LANDMARKS
                .iter()
                .map(|&(x, y)| nalgebra::Vector3::new(x, y, 0.0)),
        )
    }

    fn wants_predictions(&self) -> bool {
        true
    }

    fn next_step(
        &mut self,
        _: Option<&Feedback>,
    ) -> Result<Option<SourceStep<(), 2, 2>>, Self::Error> {
        if self.k == 6 {
            return Ok(None);
        }
        self.k += 1;
        let first = self.k == 1;
        let measurements: Vec<_> = if first {
            LANDMARKS
                .iter()
                .enumerate()
                .map(|(i, &(x, y))| Measurement {
                    feature: Some(FeatureId(i as u64)),
                    setting: (),
                    z: self
                        .sensor
                        .observe(&(), &Pose2::identity(), &Vector2::new(x, y))
                        .unwrap(),
                })
                .collect()
        } else {
            Vec::new()
        };
        let truth = (0..measurements.len() as u64).map(Some).collect();
        Ok(Some(SourceStep {
            t: 0.1 * self.k as f64,
            dt: if first { 0.0 } else { 0.1 },
            control: Vector2::zeros(),
            measurements,
            truth: Some(Pose2::identity()),
            baseline: None,
            measurement_points: Vec::new(),
            measurement_truth: truth,
        }))
    }

    fn measure(
        &mut self,
        step: &mut SourceStep<(), 2, 2>,
        predictor: &dyn Predictor<(), 2>,
    ) -> Result<(), Self::Error> {
        let predicted = predictor.predict(&()).unwrap();
        self.predicted.push(predicted.len());
        if !step.measurements.is_empty() {
            return Ok(());
        }
        for p in predicted {
            let f = p.feature.unwrap().0;
            step.measurements.push(Measurement {
                feature: Some(FeatureId(f)),
                setting: (),
                z: p.z,
            });
            step.measurement_truth.push((self.label)(self.k, f));
        }
        Ok(())
    }
}

fn run_with(label: fn(u64, u64) -> Option<u64>) -> (vslam_eval::RunResult, Vec<usize>) {
    let sensor = RangeBearing::new(0.05, 0.02);
    let mut slam = Slam::new(
        Unicycle::default(),
        sensor,
        SlamConfig::default(),
        Pose2::identity(),
        Matrix3::zeros(),
    )
    .unwrap();
    let mut source = Predicting {
        k: 0,
        sensor,
        label,
        predicted: Vec::new(),
    };
    let r = run(&mut slam, &mut source, &RunOptions::default(), |_| {}).unwrap();
    (r, source.predicted)
}

#[test]
fn measure_is_asked_once_per_step_with_the_mapped_landmarks() {
    let (r, predicted) = run_with(|_, f| Some(f));
    // Nothing is mapped before the first step; all three after it.
    assert_eq!(predicted, [0, 3, 3, 3, 3, 3]);
    let o = r.summary.observations;
    assert_eq!(
        (o.matched, o.wrong_matches, o.unverified_matches),
        (15, 0, 0)
    );
    assert_eq!(r.summary.matches_accepted, 15);
}

#[test]
fn matches_are_wrong_or_unverified_by_the_measurements_truth() {
    // Step 3: landmark 0's measurement labelled 1 (wrong); step 4: landmark 2's unknown.
    let (r, _) = run_with(|k, f| match (k, f) {
        (3, 0) => Some(1),
        (4, 2) => None,
        _ => Some(f),
    });
    let o = r.summary.observations;
    assert_eq!((o.wrong_matches, o.unverified_matches), (1, 1));
    assert_eq!(r.summary.matches_wrong, 1);
}
