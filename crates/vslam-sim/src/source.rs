//! The simulator as a [`StepSource`]: each simulated step becomes a pipeline step (the
//! reported odometry as the control, the sensor's measurements labelled with their
//! landmark's id), with the truth for evaluation. An active sensor (the pan–tilt camera's
//! active schedule) is steered by the estimate the runner feeds back.

use vslam_geometry::Pose2;
use vslam_map::{Event, FeatureId, Feedback, Measurement, SourceStep, StepSource, World};

use crate::SimError;
use crate::sensing::Sensing;
use crate::simulator::{SimStep, Simulator};

/// A [`Simulator`] as a source of steps for any pipeline whose sensor measures what the
/// simulator's sensor does.
#[derive(Debug, Clone)]
pub struct SimSource<S, const Z: usize> {
    sim: Simulator<S, Z>,
}

impl<S: Sensing<Z>, const Z: usize> SimSource<S, Z> {
    /// The source of a simulator.
    pub fn new(sim: Simulator<S, Z>) -> Self {
        Self { sim }
    }

    /// The simulator.
    pub fn simulator(&self) -> &Simulator<S, Z> {
        &self.sim
    }

    /// The simulator's next step with the setting chosen from `feedback` when the sensor
    /// is active (what [`StepSource::next_step`] turns into a pipeline step).
    ///
    /// # Errors
    /// [`SimError::Sensor`] when the chosen setting is refused.
    pub fn next_sim_step(
        &mut self,
        feedback: Option<&Feedback>,
    ) -> Result<Option<SimStep<S::Setting, Z>>, SimError> {
        let choice = feedback.map(|f| self.sim.sensing().choose(self.sim.next_time(), f));
        self.sim.step_with(choice)
    }
}

impl<S: Sensing<Z>, const Z: usize> StepSource<S::Setting, 2, Z> for SimSource<S, Z> {
    type Error = SimError;

    fn start(&self) -> Pose2 {
        self.sim.start_pose()
    }

    fn world(&self) -> World {
        self.sim.world().clone()
    }

    fn wants_feedback(&self) -> bool {
        self.sim.sensing().is_active()
    }

    fn steps_hint(&self) -> Option<u64> {
        Some(self.sim.total_steps())
    }

    /// The faults (the scenario reader keeps every one within the run).
    fn events(&self) -> Vec<Event> {
        let dt = self.sim.dt();
        self.sim
            .faults()
            .iter()
            .map(|f| Event {
                // Motion step m runs from m·dt to (m + 1)·dt, so steps [first, end) span
                // [first·dt, end·dt]: the records they move are those at (first + 1)·dt to
                // end·dt.
                start: f.first_step as f64 * dt,
                end: f.end_step as f64 * dt,
                label: f.kind.as_str().into(),
            })
            .collect()
    }

    fn next_step(
        &mut self,
        feedback: Option<&Feedback>,
    ) -> Result<Option<SourceStep<S::Setting, 2, Z>>, SimError> {
        let Some(step) = self.next_sim_step(feedback)? else {
            return Ok(None);
        };
        let measurements = step
            .observations
            .iter()
            .map(|o| Measurement {
                feature: Some(FeatureId(o.feature_id)),
                setting: step.setting,
                z: o.z,
            })
            .collect();
        Ok(Some(SourceStep {
            t: step.t,
            dt: step.dt,
            control: step.odometry.to_vector(),
            measurements,
            truth: Some(step.true_pose),
            baseline: None,
            measurement_points: Vec::new(),
            measurement_truth: step
                .observations
                .iter()
                .map(|o| Some(o.feature_id))
                .collect(),
        }))
    }
}
