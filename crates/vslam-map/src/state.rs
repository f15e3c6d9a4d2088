//! The map's state: the filter, the unobservable directions, and what the map knows about
//! each landmark. Its operations are the only way the pipeline's stages change the
//! filter's layout or its robot block, and each one keeps the gauge and the bookkeeping in
//! step with the filter (as OpenVINS's `StateHelper` owns every covariance operation).

use std::collections::{BTreeMap, HashMap};

use faer::{Mat, MatRef};
use nalgebra::{Matrix3, SMatrix, SVector};
use vslam_ekf::{Block, BlockId, Ekf, UpdateOptions};
use vslam_geometry::Pose2;
use vslam_sensors::MotionLinearization;

use crate::gauge::Gauge;
use crate::report::LandmarkInfo;
use crate::{FeatureId, LandmarkId, MapError};

/// A faer view of a nalgebra matrix (both column-major): no copy.
pub(crate) fn view<const A: usize, const B: usize>(m: &SMatrix<f64, A, B>) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice(m.as_slice(), A, B)
}

/// A faer copy of a nalgebra matrix.
pub(crate) fn mat_from<const A: usize, const B: usize>(m: &SMatrix<f64, A, B>) -> Mat<f64> {
    Mat::from_fn(A, B, |i, j| m[(i, j)])
}

/// The state of the map, for a robot state of dimension `R` whose first three
/// components are the pose.
#[derive(Debug, Clone)]
pub(crate) struct MapState<const R: usize> {
    pub(crate) ekf: Ekf,
    /// Present with observability-constrained Jacobians.
    pub(crate) gauge: Option<Gauge<R>>,
    pub(crate) landmarks: BTreeMap<LandmarkId, LandmarkInfo>,
    pub(crate) by_feature: HashMap<FeatureId, LandmarkId>,
    /// Consecutive steps in which each landmark's observations failed the gate.
    pub(crate) strikes: HashMap<LandmarkId, u32>,
    /// The landmark parametrization's angle components.
    landmark_angles: Vec<usize>,
    pub(crate) step: u64,
    pub(crate) time: f64,
    /// The time of the last step that inflated the pose for a suspected odometry fault,
    /// while the fault is open (see `stages::recover`).
    pub(crate) fault_inflated_at: Option<f64>,
    /// Observations of established landmarks gated in the consecutive steps up to this
    /// one in which none matched (see `stages::recover`).
    pub(crate) gated_streak: usize,
    /// The joint NIS at the prior and its degrees of freedom of the last steps that
    /// matched observations, kept only with `FaultRecovery::nis_alarm` (see
    /// `stages::recover`).
    pub(crate) innovations: std::collections::VecDeque<(f64, usize)>,
    /// The motion model's odometry parameters (indices in the robot block).
    parameters: Vec<usize>,
    /// Until when (exclusive) they are held after a suspected fault (see
    /// `FaultRecovery::calibration_hold_s`).
    pub(crate) parameters_held_until: Option<f64>,
    /// The full filter while a local area is open (`ekf` is then the area's filter; see
    /// `area.rs`).
    pub(crate) parked: Option<Box<crate::area::Parked>>,
    /// The step (numbered as `step` after it) that began by closing an area.
    pub(crate) area_closed_at: Option<u64>,
}

impl<const R: usize> MapState<R> {
    pub(crate) fn new(
        start: &SVector<f64, R>,
        start_cov: &SMatrix<f64, R, R>,
        robot_angles: &[usize],
        landmark_angles: &[usize],
        parameters: &[usize],
        constrained: bool,
        options: UpdateOptions,
    ) -> Result<Self, MapError> {
        if let Some(&i) = parameters.iter().find(|&&i| !(3..R).contains(&i)) {
            return Err(MapError::InvalidConfig {
                name: "odometry_parameters",
                value: i as f64,
                reason: "must index the robot state after the pose (3..R)",
            });
        }
        let mut ekf = Ekf::new(start.as_slice(), view(start_cov), robot_angles)?;
        ekf.set_options(options);
        let pose = Pose2::new(start[0], start[1], start[2]);
        Ok(Self {
            ekf,
            gauge: constrained.then(|| Gauge::new(&pose)),
            landmarks: BTreeMap::new(),
            by_feature: HashMap::new(),
            strikes: HashMap::new(),
            landmark_angles: landmark_angles.to_vec(),
            step: 0,
            time: 0.0,
            fault_inflated_at: None,
            gated_streak: 0,
            innovations: std::collections::VecDeque::new(),
            parameters: parameters.to_vec(),
            parameters_held_until: None,
            parked: None,
            area_closed_at: None,
        })
    }

    /// The odometry parameters held at this time (none outside a hold).
    pub(crate) fn held_parameters(&self) -> &[usize] {
        match self.parameters_held_until {
            Some(until) if self.time < until => &self.parameters,
            _ => &[],
        }
    }

    /// The robot state estimate.
    pub(crate) fn robot(&self) -> SVector<f64, R> {
        SVector::from_column_slice(self.ekf.robot_mean())
    }

    /// The robot pose estimate.
    pub(crate) fn pose(&self) -> Pose2 {
        let r = self.ekf.robot_mean();
        Pose2::new(r[0], r[1], r[2])
    }

    /// The robot pose's covariance.
    pub(crate) fn pose_covariance(&self) -> Matrix3<f64> {
        let c = self.ekf.covariance();
        Matrix3::from_fn(|i, j| c[(i, j)])
    }

    /// Predicts the robot block through a motion linearization with noise `q`; the
    /// robot's unobservable directions follow the motion Jacobian.
    pub(crate) fn predict<const U: usize>(
        &mut self,
        lin: &MotionLinearization<R, U>,
        q: &SMatrix<f64, R, R>,
        dt: f64,
    ) -> Result<(), MapError> {
        self.ekf
            .predict(lin.state.as_slice(), view(&lin.d_state), view(q))?;
        if let Some(g) = &mut self.gauge {
            g.robot = lin.d_state * g.robot;
        }
        self.step += 1;
        self.time += dt;
        Ok(())
    }

    /// Inflates the pose part of the robot block's covariance by `added` (3×3); the
    /// unobservable directions do not change.
    pub(crate) fn inflate_pose(&mut self, added: &Matrix3<f64>) -> Result<(), MapError> {
        let mut full = SMatrix::<f64, R, R>::zeros();
        full.fixed_view_mut::<3, 3>(0, 0).copy_from(added);
        self.ekf.inflate(Block::Robot, view(&full))?;
        Ok(())
    }

    /// A clone of the current robot pose (components 0..3 of the robot block); its
    /// unobservable directions are the pose's.
    pub(crate) fn clone_pose(&mut self) -> Result<BlockId, MapError> {
        let id = self.ekf.clone_block(Block::Robot, 0..3)?;
        if let Some(g) = &mut self.gauge {
            let mut select = Mat::<f64>::zeros(3, R);
            for i in 0..3 {
                select[(i, i)] = 1.0;
            }
            g.insert(id, &[(Block::Robot, select)]);
        }
        Ok(id)
    }

    /// Marginalizes a clone (or any block that is not a mapped landmark).
    pub(crate) fn marginalize_clone(&mut self, id: BlockId) {
        if self.ekf.contains(id) && !self.landmarks.contains_key(&id) {
            // A known id that no bookkeeping refers to: removal cannot fail.
            let _ = self.ekf.marginalize(id);
            if let Some(g) = &mut self.gauge {
                g.remove(id);
            }
        }
    }

    /// Inserts a landmark initialized from `sources` (Jacobians of the initialization with
    /// respect to blocks in the state) plus `added` covariance, with its bookkeeping; its
    /// directions are Σ J_s N_s over the sources, plus `extra_gauge` (the seed form's past
    /// pose, which is not in the state).
    pub(crate) fn insert_landmark<const L: usize>(
        &mut self,
        feature: Option<FeatureId>,
        mean: &SVector<f64, L>,
        sources: &[(Block, Mat<f64>)],
        added: &SMatrix<f64, L, L>,
        extra_gauge: Option<nalgebra::DMatrix<f64>>,
    ) -> Result<LandmarkId, MapError> {
        let src: Vec<(Block, MatRef<'_, f64>)> =
            sources.iter().map(|(b, m)| (*b, m.as_ref())).collect();
        let id =
            self.ekf
                .insert_landmark(mean.as_slice(), &self.landmark_angles, &src, view(added))?;
        if let Some(g) = &mut self.gauge {
            g.insert(id, sources);
            if let (Some(extra), Some(n)) = (extra_gauge, g.blocks.get_mut(&id)) {
                *n += extra;
            }
        }
        self.landmarks.insert(
            id,
            LandmarkInfo {
                id,
                feature,
                created_step: self.step,
                last_seen_step: self.step,
                times_seen: 0,
            },
        );
        if let Some(f) = feature {
            self.by_feature.insert(f, id);
        }
        Ok(id)
    }

    /// Removes a landmark (exact marginalization) with its bookkeeping.
    pub(crate) fn remove_landmark(&mut self, id: LandmarkId) -> Result<(), MapError> {
        let info = *self
            .landmarks
            .get(&id)
            .ok_or(MapError::UnknownLandmark(id))?;
        if !self.ekf.contains(id) {
            // Outside the open area: in the full filter, brought up to date first.
            self.close_area()?;
        }
        self.ekf.marginalize(id)?;
        self.landmarks.remove(&id);
        if let Some(g) = &mut self.gauge {
            g.remove(id);
        }
        self.strikes.remove(&id);
        if let Some(f) = info.feature {
            self.by_feature.remove(&f);
        }
        Ok(())
    }

    /// Records that observations updated these landmarks in this step.
    pub(crate) fn mark_seen(&mut self, ids: impl IntoIterator<Item = LandmarkId>) {
        for id in ids {
            if let Some(info) = self.landmarks.get_mut(&id) {
                info.last_seen_step = self.step;
                info.times_seen += 1;
            }
        }
    }

    /// The landmark of a feature, if mapped.
    pub(crate) fn landmark_of(&self, feature: Option<FeatureId>) -> Option<LandmarkId> {
        feature.and_then(|f| self.by_feature.get(&f).copied())
    }
}
