//! The unobservable directions of the state (the gauge, see
//! [`Jacobians::ObservabilityConstrained`](crate::Jacobians::ObservabilityConstrained)):
//! for every block, how it moves under a world translation along x, along y, and a world
//! rotation about the origin. They start at the robot's first pose, follow the motion
//! model's Jacobian through every prediction and each new block's initialization
//! Jacobians, and are never re-evaluated at later estimates — that is what keeps them the
//! filter's own unobservable directions.
//!
//! Only [`MapState`](crate::state::MapState)'s operations change a gauge, so it is in step
//! with the filter's blocks by construction.

use std::collections::HashMap;

use faer::Mat;
use nalgebra::{DMatrix, Matrix3, SMatrix};
use vslam_ekf::{Block, BlockId};
use vslam_geometry::Pose2;

/// The directions of the robot block (R×3) and of every added block (dim×3).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Gauge<const R: usize> {
    /// Robot block: the pose rows move with the world, the other components do not.
    pub(crate) robot: SMatrix<f64, R, 3>,
    /// Landmark and clone blocks.
    pub(crate) blocks: HashMap<BlockId, DMatrix<f64>>,
}

impl<const R: usize> Gauge<R> {
    /// The directions at a robot whose pose is `pose`.
    pub(crate) fn new(pose: &Pose2) -> Self {
        let pose_part = Matrix3::new(1.0, 0.0, -pose.y, 0.0, 1.0, pose.x, 0.0, 0.0, 1.0);
        let mut robot = SMatrix::<f64, R, 3>::zeros();
        robot.fixed_view_mut::<3, 3>(0, 0).copy_from(&pose_part);
        Self {
            robot,
            blocks: HashMap::new(),
        }
    }

    /// A new block that is `Σ J_s · source_s` to first order.
    pub(crate) fn insert(&mut self, id: BlockId, sources: &[(Block, Mat<f64>)]) {
        let Some(rows) = sources.first().map(|(_, j)| j.nrows()) else {
            return;
        };
        let mut n = DMatrix::zeros(rows, 3);
        for (block, j) in sources {
            let j = DMatrix::from_fn(j.nrows(), j.ncols(), |r, c| j[(r, c)]);
            match block {
                Block::Robot => n += &j * self.robot,
                Block::Id(src) => {
                    if let Some(s) = self.blocks.get(src) {
                        n += &j * s;
                    }
                }
            }
        }
        self.blocks.insert(id, n);
    }

    /// Forgets a block that left the state.
    pub(crate) fn remove(&mut self, id: BlockId) {
        self.blocks.remove(&id);
    }

    /// The directions of a block of dimension `A` (the robot block, or an added one).
    fn of<const A: usize>(&self, block: Block) -> Option<SMatrix<f64, A, 3>> {
        match block {
            Block::Robot => {
                (A == R).then(|| SMatrix::<f64, A, 3>::from_fn(|r, c| self.robot[(r, c)]))
            }
            Block::Id(id) => self
                .blocks
                .get(&id)
                .filter(|n| n.nrows() == A)
                .map(|n| n.fixed_view::<A, 3>(0, 0).into_owned()),
        }
    }

    /// The Jacobian closest (Frobenius) to `[h_p h_l]` — an observation taken from the
    /// pose block `pose` (the robot, or a clone of its pose) of landmark `landmark` —
    /// that is blind to the unobservable directions of both: H − H N (NᵀN)⁻¹ Nᵀ.
    /// Unchanged when a block's directions are unknown.
    pub(crate) fn constrain<const Z: usize, const A: usize, const L: usize>(
        &self,
        pose: Block,
        landmark: BlockId,
        h_p: &SMatrix<f64, Z, A>,
        h_l: &SMatrix<f64, Z, L>,
    ) -> (SMatrix<f64, Z, A>, SMatrix<f64, Z, L>) {
        let (Some(n_pose), Some(nl)) = (self.of::<A>(pose), self.of::<L>(Block::Id(landmark)))
        else {
            return (*h_p, *h_l);
        };
        // With N = [N_p; N_l] and H = [H_p H_l], fixed-size throughout (no allocation on
        // this per-observation path): H N = H_p N_p + H_l N_l, NᵀN = N_pᵀN_p + N_lᵀN_l.
        let hn = h_p * n_pose + h_l * nl;
        let Some(ntn_inv) = (n_pose.transpose() * n_pose + nl.transpose() * nl).try_inverse()
        else {
            return (*h_p, *h_l);
        };
        let m = hn * ntn_inv;
        (h_p - m * n_pose.transpose(), h_l - m * nl.transpose())
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;

    use nalgebra::{Vector1, Vector2, Vector3, Vector4};
    use vslam_ekf::UpdateOptions;
    use vslam_sensors::{
        InverseDepthBearing, InverseModel, MotionModel, ObservationModel, RangeBearing, Unicycle,
        View,
    };

    use super::*;
    use crate::state::{MapState, mat_from};

    /// The projected Jacobian is blind to the three unobservable directions, leaves a
    /// Jacobian that already is blind unchanged, and is a projection (applying it twice
    /// changes nothing).
    #[test]
    fn constrained_jacobian_annihilates_the_gauge() {
        let start = Pose2::new(0.7, -1.2, 0.4);
        let mut g = Gauge::<3>::new(&start);
        // The robot's directions after a drive with a turn, propagated like the filter does.
        let motion = Unicycle::default();
        let mut state = start.to_vector();
        for _ in 0..30 {
            let lin = motion
                .linearize(&state, &Vector2::new(0.4, 0.3), 0.1)
                .unwrap();
            g.robot = lin.d_state * g.robot;
            state = lin.state;
        }
        let pose = Pose2::from_vector(&state);
        // A landmark initialized from a clone of the robot, through the sources.
        let rb = RangeBearing::new(0.1, 0.01);
        let z = Vector2::new(2.5, 0.3);
        let init = rb
            .initialize(&[View {
                pose,
                setting: (),
                z,
            }])
            .unwrap();
        let (lm, clone) = (BlockId(1), BlockId(0));
        g.insert(clone, &[(Block::Robot, Mat::<f64>::identity(3, 3))]);
        g.insert(lm, &[(Block::Id(clone), mat_from(&init.d_poses[0]))]);
        // Drift the estimate away from where the directions were evaluated, as updates do.
        let est = Pose2::new(pose.x + 0.3, pose.y - 0.2, pose.theta + 0.25);
        let lin = rb
            .linearize(&(), &est, &(init.landmark + Vector2::new(0.2, 0.1)))
            .unwrap();
        let (hr, hl) = g.constrain(Block::Robot, lm, &lin.d_robot, &lin.d_landmark);
        let n = DMatrix::from_fn(5, 3, |r, c| {
            if r < 3 {
                g.robot[(r, c)]
            } else {
                g.blocks[&lm][(r - 3, c)]
            }
        });
        let hs = DMatrix::from_fn(2, 5, |r, c| if c < 3 { hr[(r, c)] } else { hl[(r, c - 3)] });
        let h0 = DMatrix::from_fn(2, 5, |r, c| {
            if c < 3 {
                lin.d_robot[(r, c)]
            } else {
                lin.d_landmark[(r, c - 3)]
            }
        });
        assert!((&hs * &n).amax() < 1e-12, "H* N = {}", &hs * &n);
        assert!(
            (&h0 * &n).amax() > 1e-3,
            "the drifted Jacobian should see the gauge"
        );
        assert!(
            (&hs - &h0).amax() < 0.5,
            "the projection is a small correction"
        );
        let (hr2, hl2) = g.constrain(Block::Robot, lm, &hr, &hl);
        assert!((hr2 - hr).amax() < 1e-12 && (hl2 - hl).amax() < 1e-12);
        // Unknown landmark: unchanged.
        let (hr3, hl3) = g.constrain(Block::Robot, BlockId(9), &lin.d_robot, &lin.d_landmark);
        assert_eq!((hr3, hl3), (lin.d_robot, lin.d_landmark));
        // Taken from the clone instead (a replayed view): blind to [N_clone; N_l].
        let (hr4, hl4) = g.constrain(Block::Id(clone), lm, &lin.d_robot, &lin.d_landmark);
        let nc = &g.blocks[&clone];
        let hn = hr4 * nc.fixed_view::<3, 3>(0, 0) + hl4 * g.blocks[&lm].fixed_view::<2, 3>(0, 0);
        assert!(hn.amax() < 1e-12, "H* N from the clone = {hn}");
        // Unknown clone: unchanged.
        let (hr5, hl5) = g.constrain(Block::Id(BlockId(9)), lm, &lin.d_robot, &lin.d_landmark);
        assert_eq!((hr5, hl5), (lin.d_robot, lin.d_landmark));
    }

    /// A one-view inverse-depth landmark's gauge block is J·N_robot; the model is blind to
    /// it exactly (H_r N_r + H_l N_l = 0 at the insertion point, from anywhere), so the
    /// OC-EKF needs nothing model-specific for it.
    #[test]
    fn inverse_depth_landmarks_get_their_true_unobservable_directions() {
        let s = InverseDepthBearing::new(0.01, 0.4, 0.4);
        for (pose, b, rho, from) in [
            (
                Pose2::new(1.0, -2.0, 0.3),
                0.4,
                0.4,
                Pose2::new(3.0, 1.0, -1.0),
            ),
            (
                Pose2::new(-4.0, 5.0, 2.9),
                -1.2,
                0.05,
                Pose2::new(-4.5, 4.0, 0.5),
            ),
            (
                Pose2::new(0.0, 0.0, 0.0),
                2.0,
                1.5,
                Pose2::new(0.2, -0.1, 3.0),
            ),
        ] {
            let mut gauge = Gauge::<3>::new(&pose);
            let view = View {
                pose,
                setting: (),
                z: Vector1::new(b),
            };
            let init = s.initialize(&[view]).unwrap();
            let id = BlockId(7);
            gauge.insert(id, &[(Block::Robot, mat_from(&init.d_poses[0]))]);
            let mut m = init.landmark;
            m[3] = rho;
            // A second pose, moved with the world like the first one.
            let mut g2 = Gauge::<3>::new(&from);
            g2.blocks = gauge.blocks.clone();
            let lin = s.linearize(&(), &from, &m).unwrap();
            let nl = gauge.blocks[&id].fixed_view::<4, 3>(0, 0).into_owned();
            let hn = lin.d_robot * g2.robot + lin.d_landmark * nl;
            assert!(hn.norm() < 1e-12, "H N = {hn}");
            // And the projection leaves such a Jacobian unchanged.
            let (hr, hl) = g2.constrain(Block::Robot, id, &lin.d_robot, &lin.d_landmark);
            assert!((hr - lin.d_robot).norm() < 1e-12 && (hl - lin.d_landmark).norm() < 1e-12);
        }
    }

    /// `insert` and `remove` keep one entry per block, built from the sources; a robot
    /// state beyond the pose has zero directions in its extra components, which the
    /// projection does not touch; blocks of the wrong size are left alone.
    #[test]
    fn insert_and_remove_keep_one_entry_per_block() {
        let pose = Pose2::new(1.5, -0.5, 0.7);
        let mut g = Gauge::<4>::new(&pose);
        let pose_part = Matrix3::new(1.0, 0.0, 0.5, 0.0, 1.0, 1.5, 0.0, 0.0, 1.0);
        assert_eq!(g.robot.fixed_view::<3, 3>(0, 0), pose_part);
        assert_eq!(
            g.robot.row(3).amax(),
            0.0,
            "s_ω does not move with the world"
        );
        assert!(g.blocks.is_empty());
        // No source: nothing to build an entry from.
        g.insert(BlockId(0), &[]);
        assert!(g.blocks.is_empty());
        // A clone of the pose (the first three components of the robot block).
        let select = Mat::<f64>::from_fn(3, 4, |i, j| if i == j { 1.0 } else { 0.0 });
        g.insert(BlockId(1), &[(Block::Robot, select)]);
        assert_eq!(
            g.blocks[&BlockId(1)],
            DMatrix::from_fn(3, 3, |r, c| pose_part[(r, c)])
        );
        // A landmark from the robot and the clone: Σ J_s N_s.
        let j_r = Mat::<f64>::from_fn(2, 4, |i, j| (1 + i + 2 * j) as f64 * 0.1);
        let j_c = Mat::<f64>::from_fn(2, 3, |i, j| (i as f64) - 0.3 * j as f64);
        g.insert(
            BlockId(2),
            &[
                (Block::Robot, j_r.clone()),
                (Block::Id(BlockId(1)), j_c.clone()),
            ],
        );
        let want = DMatrix::from_fn(2, 4, |r, c| j_r[(r, c)]) * g.robot
            + DMatrix::from_fn(2, 3, |r, c| j_c[(r, c)]) * &g.blocks[&BlockId(1)];
        assert!((&g.blocks[&BlockId(2)] - want).amax() < 1e-15);
        assert_eq!(g.blocks.len(), 2);
        // An observation of the landmark from the 4-dim robot block: blind to the gauge,
        // and the column of s_ω unchanged (its directions are zero).
        let h_r = SMatrix::<f64, 2, 4>::new(0.3, -0.2, 0.9, 0.7, 0.1, 0.4, -0.5, -0.6);
        let h_l = SMatrix::<f64, 2, 2>::new(0.5, 0.2, -0.1, 0.8);
        let (hr, hl) = g.constrain(Block::Robot, BlockId(2), &h_r, &h_l);
        let nl = g.blocks[&BlockId(2)].fixed_view::<2, 3>(0, 0).into_owned();
        assert!((hr * g.robot + hl * nl).amax() < 1e-12);
        assert!((hr.column(3) - h_r.column(3)).amax() < 1e-15);
        assert!((hr - h_r).amax() > 1e-3, "this Jacobian saw the gauge");
        // A Jacobian whose width is not the robot block's, or a landmark of the wrong
        // dimension: unchanged.
        let h3 = SMatrix::<f64, 2, 3>::new(0.3, -0.2, 0.9, 0.1, 0.4, -0.5);
        assert_eq!(g.constrain(Block::Robot, BlockId(2), &h3, &h_l), (h3, h_l));
        let h_l3 = SMatrix::<f64, 2, 3>::new(0.5, 0.2, 0.1, -0.1, 0.8, 0.3);
        assert_eq!(
            g.constrain(Block::Robot, BlockId(2), &h_r, &h_l3),
            (h_r, h_l3)
        );
        // Removal forgets exactly that block; the landmark's directions stay (they were
        // built at its initialization and do not refer to the clone any more).
        g.remove(BlockId(1));
        assert_eq!(g.blocks.len(), 1);
        assert!(!g.blocks.contains_key(&BlockId(1)));
        assert_eq!(g.constrain(Block::Robot, BlockId(2), &h_r, &h_l), (hr, hl));
        g.remove(BlockId(1)); // twice: nothing happens
        g.remove(BlockId(2));
        assert!(g.blocks.is_empty());
        assert_eq!(
            g.constrain(Block::Robot, BlockId(2), &h_r, &h_l),
            (h_r, h_l)
        );
    }

    /// The ids of the filter's added blocks and of the gauge's entries.
    fn ids<const R: usize>(state: &MapState<R>) -> (BTreeSet<BlockId>, BTreeSet<BlockId>) {
        let gauge = state.gauge.as_ref().expect("constrained");
        (
            state.ekf.blocks().map(|b| b.0).collect(),
            gauge.blocks.keys().copied().collect(),
        )
    }

    /// What `gauge_tracks_every_block_through_a_bearing_only_run` checked through the
    /// pipeline, at the level of the state's operations: every one of them keeps exactly
    /// one gauge entry per block of the filter (landmarks and clones), for a robot state
    /// larger than the pose too; without constrained Jacobians there is no gauge.
    #[test]
    fn every_state_operation_keeps_the_gauge_in_step_with_the_filter() {
        let start = Vector4::new(0.5, -0.3, 0.2, 1.0);
        let cov = SMatrix::<f64, 4, 4>::from_diagonal(&Vector4::new(1e-4, 1e-4, 1e-5, 1e-2));
        let options = UpdateOptions::default();
        assert!(
            MapState::<4>::new(&start, &cov, &[2], &[], &[3], false, options)
                .unwrap()
                .gauge
                .is_none()
        );
        let mut state = MapState::<4>::new(&start, &cov, &[2], &[], &[3], true, options).unwrap();
        let check = |state: &MapState<4>, n: usize| {
            let (filter, gauge) = ids(state);
            assert_eq!(filter, gauge);
            assert_eq!(filter.len(), n);
        };
        check(&state, 0);
        // A prediction moves the robot's directions by the motion Jacobian.
        let mut d_state = SMatrix::<f64, 4, 4>::identity();
        d_state[(0, 2)] = -0.05;
        d_state[(1, 2)] = 0.1;
        d_state[(2, 3)] = 0.02;
        let lin = vslam_sensors::MotionLinearization {
            state: Vector4::new(0.6, -0.25, 0.22, 1.0),
            d_state,
            d_control: SMatrix::<f64, 4, 2>::zeros(),
        };
        let before = state.gauge.as_ref().unwrap().robot;
        let q = SMatrix::<f64, 4, 4>::identity() * 1e-4;
        state.predict(&lin, &q, 0.1).unwrap();
        assert_eq!(state.gauge.as_ref().unwrap().robot, d_state * before);
        check(&state, 0);
        let c1 = state.clone_pose().unwrap();
        let c2 = state.clone_pose().unwrap();
        check(&state, 2);
        // A clone's directions are the pose rows of the robot's.
        let n_robot = state.gauge.as_ref().unwrap().robot;
        let n_c1 = &state.gauge.as_ref().unwrap().blocks[&c1];
        assert_eq!(
            *n_c1,
            DMatrix::from_fn(3, 3, |r, c| n_robot[(r, c)]),
            "clone of the pose"
        );
        let j_r = Mat::<f64>::from_fn(
            2,
            4,
            |i, j| if j < 3 { 0.1 * (i + j + 1) as f64 } else { 0.0 },
        );
        let j_c = Mat::<f64>::from_fn(2, 3, |i, j| if i == j { 0.5 } else { 0.1 });
        let added = SMatrix::<f64, 2, 2>::identity() * 0.01;
        let l1 = state
            .insert_landmark(
                None,
                &Vector2::new(3.0, 1.0),
                &[(Block::Robot, j_r.clone()), (Block::Id(c1), j_c)],
                &added,
                None,
            )
            .unwrap();
        // The seed form's extra directions (a past pose outside the state) are added.
        let extra = DMatrix::from_fn(2, 3, |r, c| (r + c) as f64 * 0.01);
        let l2 = state
            .insert_landmark(
                None,
                &Vector2::new(-1.0, 2.0),
                &[(Block::Robot, j_r.clone())],
                &added,
                Some(extra.clone()),
            )
            .unwrap();
        let n_robot = DMatrix::from_fn(4, 3, |r, c| n_robot[(r, c)]);
        let j_r = DMatrix::from_fn(2, 4, |r, c| j_r[(r, c)]);
        let n_l2 = &state.gauge.as_ref().unwrap().blocks[&l2];
        assert!((n_l2 - (&j_r * &n_robot + &extra)).amax() < 1e-15);
        check(&state, 4);
        state.marginalize_clone(c1);
        check(&state, 3);
        // A landmark is not a clone: marginalize_clone leaves it (and its gauge) alone.
        state.marginalize_clone(l1);
        check(&state, 3);
        state.remove_landmark(l1).unwrap();
        check(&state, 2);
        assert!(state.remove_landmark(l1).is_err());
        check(&state, 2);
        state.marginalize_clone(c2);
        state.remove_landmark(l2).unwrap();
        check(&state, 0);
        // Inflating the pose leaves the directions as they were.
        let robot = state.gauge.as_ref().unwrap().robot;
        state
            .inflate_pose(&Matrix3::from_diagonal(&Vector3::new(0.1, 0.1, 0.01)))
            .unwrap();
        assert_eq!(state.gauge.as_ref().unwrap().robot, robot);
    }
}
