//! Stage 6: the unmatched observations (paper §IV.A step 4). A single-view model
//! initializes a landmark from each; a two-view model buffers a feature's first view (with
//! a clone of the pose, or the pose estimate in the seed form) until a later view has
//! enough parallax, then initializes the landmark from the pair and replays the later
//! views it kept. A full map first makes room under its limit.

use faer::Mat;
use nalgebra::{DMatrix, SMatrix, SVector};
use vslam_ekf::{Block, BlockId, Observations};
use vslam_geometry::Pose2;
use vslam_sensors::{Initialization, InverseModel, SensorError, View};

use crate::buffer::{BufferedObservation, FeatureBuffer, LaterView};
use crate::config::{PastPose, RemovalRule, SlamConfig};
use crate::gauge::Gauge;
use crate::linearize::{Viewpoint, push_observation};
use crate::report::{Measurement, Rejection};
use crate::stages::Context;
use crate::state::{MapState, mat_from};
use crate::{FeatureId, LandmarkId, MapError};

/// What the initialization did.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Initialized {
    pub(crate) buffered: Vec<usize>,
    pub(crate) buffer_full: Vec<usize>,
    pub(crate) initialized: Vec<(usize, LandmarkId)>,
    pub(crate) removed: Vec<LandmarkId>,
    pub(crate) rejected: Vec<Rejection>,
    pub(crate) init_failures: Vec<(usize, SensorError)>,
    pub(crate) replayed: usize,
    pub(crate) replay_gated: usize,
}

/// Buffers or initializes each of `unmatched` (indices into `observations`).
pub(crate) fn run<O, const R: usize, const Z: usize, const L: usize>(
    ctx: Context<'_, O>,
    state: &mut MapState<R>,
    buffer: &mut FeatureBuffer<O::Setting, Z>,
    observations: &[Measurement<O::Setting, Z>],
    unmatched: &[usize],
) -> Initialized
where
    O: InverseModel<Z, L>,
{
    // No new landmark, nor a view waiting for one, from a pose an open fault makes
    // suspect (see `Recovery`).
    if state.fault_inflated_at.is_some() {
        return Initialized::default();
    }
    let mut stage = Initializer {
        sensor: ctx.sensor,
        config: ctx.config,
        gate: ctx.gate,
        state,
        buffer,
        out: Initialized::default(),
    };
    for &i in unmatched {
        if let Err(error) = stage.manage(i, &observations[i]) {
            stage.out.rejected.push(Rejection { index: i, error });
        }
    }
    stage.out
}

/// The parts of the pipeline the stage works on.
struct Initializer<'a, O, const R: usize, const Z: usize, const L: usize>
where
    O: InverseModel<Z, L>,
{
    sensor: &'a O,
    config: &'a SlamConfig,
    gate: f64,
    state: &'a mut MapState<R>,
    buffer: &'a mut FeatureBuffer<O::Setting, Z>,
    out: Initialized,
}

/// Marginalizes the clones of entries that left the buffer, once no entry uses them.
pub(crate) fn release_clones<S: Clone, const R: usize, const Z: usize>(
    state: &mut MapState<R>,
    buffer: &FeatureBuffer<S, Z>,
    gone: &[BufferedObservation<S, Z>],
) {
    for e in gone {
        for c in e.clones() {
            release_clone(state, buffer, c);
        }
    }
}

/// Marginalizes one clone unless a buffer entry still uses it.
fn release_clone<S: Clone, const R: usize, const Z: usize>(
    state: &mut MapState<R>,
    buffer: &FeatureBuffer<S, Z>,
    c: BlockId,
) {
    if !buffer.uses_clone(c) {
        state.marginalize_clone(c);
    }
}

/// Checks an inverse model gave one pose and one measurement Jacobian per view.
fn check_init_shape<const Z: usize, const L: usize>(
    init: &Initialization<Z, L>,
    views: usize,
) -> Result<(), MapError> {
    for (what, got) in [
        ("d_poses", init.d_poses.len()),
        ("d_measurements", init.d_measurements.len()),
    ] {
        if got != views {
            return Err(MapError::ModelOutput {
                what,
                expected: views,
                got,
            });
        }
    }
    Ok(())
}

/// ∂g/∂pose (L×3) as the Jacobian with respect to the whole robot block (L×R): the pose
/// is its first three components.
fn robot_jacobian<const L: usize, const R: usize>(d_pose: &SMatrix<f64, L, 3>) -> Mat<f64> {
    Mat::from_fn(L, R, |i, j| if j < 3 { d_pose[(i, j)] } else { 0.0 })
}

impl<O, const R: usize, const Z: usize, const L: usize> Initializer<'_, O, R, Z, L>
where
    O: InverseModel<Z, L>,
{
    /// Buffer or initialize one unmatched, usable observation.
    fn manage(&mut self, i: usize, m: &Measurement<O::Setting, Z>) -> Result<(), MapError> {
        let current = View {
            pose: self.state.pose(),
            setting: m.setting,
            z: m.z,
        };
        if O::MIN_VIEWS <= 1 {
            let init = match self.sensor.initialize(&[current]) {
                Ok(init) => init,
                Err(e) => {
                    self.out.init_failures.push((i, e));
                    return Ok(());
                }
            };
            check_init_shape(&init, 1)?;
            let added = init.d_measurements[0]
                * self.sensor.noise_for(&m.z)
                * init.d_measurements[0].transpose()
                + self.sensor.prior_covariance();
            let sources = [(Block::Robot, robot_jacobian::<L, R>(&init.d_poses[0]))];
            self.insert(i, m.feature, &init.landmark, &sources, &added, None)?;
            return Ok(());
        }
        // Without an identity there is nothing to pair a second view with.
        let feature = m.feature.ok_or(MapError::NoFeatureId { index: i })?;
        let Some(entry) = self.buffer.get(feature).cloned() else {
            return self.push_to_buffer(feature, current, i);
        };
        // The past view: from the clone's current estimate (cloned form) or as stored.
        let mut past = entry.view;
        if let Some(c) = entry.clone {
            let p = self.state.ekf.block_mean(c)?;
            past.pose = Pose2::new(p[0], p[1], p[2]);
        }
        let views = [past, current];
        let parallax = self.sensor.parallax(&views).unwrap_or(0.0);
        if parallax < self.config.init.min_parallax_rad() {
            self.keep_later(feature, current)?;
            self.out.buffered.push(i);
            return Ok(());
        }
        let init = match self.sensor.initialize(&views) {
            Ok(init) => init,
            Err(SensorError::InsufficientParallax { .. }) => {
                self.keep_later(feature, current)?;
                self.out.buffered.push(i);
                return Ok(());
            }
            Err(e) => {
                // The buffered view does not pair with this one (an outlier, or a bad
                // geometry): start over from the new view.
                self.out.init_failures.push((i, e));
                let old = self.buffer.take(feature);
                release_clones(self.state, self.buffer, old.as_slice());
                return self.push_to_buffer(feature, current, i);
            }
        };
        check_init_shape(&init, 2)?;
        let (r0, r1) = (self.sensor.noise_for(&past.z), self.sensor.noise_for(&m.z));
        let mut added = init.d_measurements[0] * r0 * init.d_measurements[0].transpose()
            + init.d_measurements[1] * r1 * init.d_measurements[1].transpose()
            + self.sensor.prior_covariance();
        let mut sources = vec![(Block::Robot, robot_jacobian::<L, R>(&init.d_poses[1]))];
        let mut past_gauge = None;
        match entry.clone {
            Some(c) => sources.push((Block::Id(c), mat_from(&init.d_poses[0]))),
            None => {
                added += init.d_poses[0] * entry.pose_cov * init.d_poses[0].transpose();
                // Seed form: the past pose is not in the state; its unobservable directions
                // are taken at its stored estimate.
                let n_past = Gauge::<3>::new(&past.pose).robot;
                let extra = init.d_poses[0] * n_past;
                past_gauge = Some(DMatrix::from_fn(L, 3, |r, c| extra[(r, c)]));
            }
        }
        let id = self.insert(
            i,
            Some(feature),
            &init.landmark,
            &sources,
            &added,
            past_gauge,
        )?;
        if let Some(id) = id {
            self.replay(id, &entry.later);
        }
        let used = self.buffer.take(feature);
        release_clones(self.state, self.buffer, used.as_slice());
        Ok(())
    }

    fn push_to_buffer(
        &mut self,
        feature: FeatureId,
        view: View<O::Setting, Z>,
        i: usize,
    ) -> Result<(), MapError> {
        if self.buffer.is_full() && !self.buffer.contains(feature) {
            self.out.buffer_full.push(i);
            return Ok(());
        }
        let clone = match self.config.init.past_pose {
            PastPose::Seed => None,
            PastPose::Cloned { .. } => Some(self.clone_for_this_step()?),
        };
        let entry = BufferedObservation {
            feature,
            step: self.state.step,
            time: self.state.time,
            view,
            pose_cov: self.state.pose_covariance(),
            clone,
            later: Vec::new(),
        };
        let gone = self.buffer.push(entry);
        release_clones(self.state, self.buffer, &gone);
        self.out.buffered.push(i);
        Ok(())
    }

    /// The pose clone of the current step (one per step, shared by the features first
    /// buffered in it).
    fn clone_for_this_step(&mut self) -> Result<BlockId, MapError> {
        // The clone is shared only within one step: the robot changes between steps.
        let step = self.state.step;
        if let Some(c) = self.buffer.iter().rev().find_map(|e| {
            (e.step == step)
                .then_some(e.clone)
                .flatten()
                .or_else(|| e.later.iter().find(|v| v.step == step).map(|v| v.clone))
        }) {
            return Ok(c);
        }
        self.state.clone_pose()
    }

    /// Keeps a later view of a buffered feature for replay (with its own pose clone),
    /// dropping the oldest kept one beyond the configured number.
    fn keep_later(
        &mut self,
        feature: FeatureId,
        view: View<O::Setting, Z>,
    ) -> Result<(), MapError> {
        let max = self.config.init.replay_views();
        if max == 0 {
            return Ok(());
        }
        let clone = self.clone_for_this_step()?;
        let later = LaterView {
            step: self.state.step,
            view,
            clone,
        };
        if let Some(gone) = self.buffer.add_later(feature, later, max) {
            release_clone(self.state, self.buffer, gone.clone);
        }
        Ok(())
    }

    /// Applies the later views of a feature to its new landmark, each against the clone
    /// of the pose it was taken from, one at a time (each linearized at the current
    /// estimate and gated).
    fn replay(&mut self, id: LandmarkId, later: &[LaterView<O::Setting, Z>]) {
        let mut one = Observations::new();
        for v in later {
            one.clear();
            if push_observation::<O, R, Z, L>(
                self.sensor,
                self.state.gauge.as_ref(),
                &self.state.ekf,
                &v.view.setting,
                &v.view.z,
                id,
                Viewpoint::Clone(v.clone),
                &mut one,
            )
            .is_err()
            {
                continue;
            }
            match self.state.ekf.nis(&one, 0) {
                Ok(nis) if nis <= self.gate => {
                    if self.state.ekf.update(&one).is_ok() {
                        self.out.replayed += 1;
                        if let Some(info) = self.state.landmarks.get_mut(&id) {
                            info.times_seen += 1;
                        }
                    }
                }
                Ok(_) => self.out.replay_gated += 1,
                Err(_) => {}
            }
        }
    }

    /// Inserts a landmark, first making room under the map limit; its id, or `None` when
    /// the feature is already mapped.
    fn insert(
        &mut self,
        i: usize,
        feature: Option<FeatureId>,
        landmark: &nalgebra::SVector<f64, L>,
        sources: &[(Block, Mat<f64>)],
        added: &SMatrix<f64, L, L>,
        extra_gauge: Option<DMatrix<f64>>,
    ) -> Result<Option<LandmarkId>, MapError> {
        if self.state.landmark_of(feature).is_some() {
            return Ok(None); // never two landmarks for one feature
        }
        if let Some(limit) = self.config.retire.map_limit
            && self.state.landmarks.len() >= limit.max_landmarks.get()
            && let Some(victim) = self.removal_candidate(limit.rule)
        {
            self.state.remove_landmark(victim)?;
            self.out.removed.push(victim);
        }
        let id = self
            .state
            .insert_landmark(feature, landmark, sources, added, extra_gauge)?;
        self.out.initialized.push((i, id));
        Ok(Some(id))
    }

    fn removal_candidate(&self, rule: RemovalRule) -> Option<LandmarkId> {
        match rule {
            RemovalRule::LeastRecentlySeen => self
                .state
                .landmarks
                .values()
                .min_by_key(|l| (l.last_seen_step, l.id))
                .map(|l| l.id),
            RemovalRule::LeastInformative => least_informative(self.sensor, self.state),
        }
    }
}

/// The landmark whose point is least certain: the largest trace of the point's covariance
/// ([`landmark_point_covariance`](vslam_sensors::ObservationModel::landmark_point_covariance);
/// the landmark's own parameters may mix units — inverse depth: metres, radians, inverse
/// metres). One without a point (an inverse depth ≤ 0) ranks first.
fn least_informative<O, const R: usize, const Z: usize, const L: usize>(
    sensor: &O,
    state: &MapState<R>,
) -> Option<LandmarkId>
where
    O: InverseModel<Z, L>,
{
    let c = state.ekf.covariance();
    (state.landmarks.keys())
        .filter_map(|&id| {
            let r = state.ekf.block_range(id).ok()?;
            let mean = state.ekf.block_mean(id).ok()?;
            if mean.len() != L {
                return None;
            }
            let p = SMatrix::<f64, L, L>::from_fn(|a, b| c[(r.start + a, r.start + b)]);
            let point = sensor.landmark_point_covariance(&SVector::from_column_slice(mean), &p);
            Some((point.map_or(f64::INFINITY, |(_, pc)| pc.trace()), id))
        })
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|x| x.1)
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};
    use vslam_ekf::UpdateOptions;
    use vslam_sensors::InverseDepthBearing;

    use super::*;

    /// Two inverse-depth landmarks (x₀, y₀, θ, ρ): A is 0.1 m from its anchor (ρ = 10)
    /// with a loose inverse depth (0.1 m⁻²: the largest own variance, but ∂p/∂ρ = 1/ρ² =
    /// 0.01 leaves 1e-5 m² of point variance), B 1 m away with a loose anchor (0.02 m² on
    /// each axis). B's point is the less certain; the sum of the own variances would pick
    /// A.
    #[test]
    fn the_least_informative_landmark_is_judged_by_its_point() {
        let sensor = InverseDepthBearing::new(0.01, 0.1, 0.5);
        let mut state = MapState::<3>::new(
            &Vector3::zeros(),
            &Matrix3::zeros(),
            &[2],
            &[2],
            &[],
            false,
            UpdateOptions::default(),
        )
        .unwrap();
        let a = Vector4::new(0.0, 0.0, 0.0, 10.0);
        let b = Vector4::new(3.0, 0.0, 0.0, 1.0);
        let cov_a = Matrix4::from_diagonal(&Vector4::new(1e-6, 1e-6, 1e-6, 0.1));
        let cov_b = Matrix4::from_diagonal(&Vector4::new(0.02, 0.02, 1e-6, 1e-8));
        let id_a = state.insert_landmark(None, &a, &[], &cov_a, None).unwrap();
        let id_b = state.insert_landmark(None, &b, &[], &cov_b, None).unwrap();
        assert_eq!(least_informative(&sensor, &state), Some(id_b));
        // A landmark behind its anchor (ρ ≤ 0) has no point and goes first.
        let behind = Vector4::new(0.0, 0.0, 0.0, -0.1);
        let id_c = state
            .insert_landmark(None, &behind, &[], &(Matrix4::identity() * 1e-6), None)
            .unwrap();
        assert_eq!(least_informative(&sensor, &state), Some(id_c));
        assert_ne!(id_a, id_c);
    }
}
