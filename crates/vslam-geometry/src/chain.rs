//! The named frame chain of a robot-mounted pan–tilt camera (paper eq. 6–8):
//! world ← robot ← pan ← tilt ← camera.
//!
//! Frames: world and robot have x forward, y left, z up. The pan joint turns about the
//! robot's z axis, the tilt joint about the pan frame's y axis; both matrices are the
//! paper's as printed, so a **positive pan turns the camera to the robot's right**
//! (clockwise seen from above) and a **positive tilt raises it**. The camera frame has
//! x right, y down, z forward (optical axis); the paper's printed tilt→camera matrix is a
//! reflection (det −1) and is replaced here by the proper rotation with columns
//! x_c = (0, −1, 0), y_c = (0, 0, −1), z_c = (1, 0, 0) in the tilt frame.

use nalgebra::{Matrix3, Vector3};

use crate::error::{GeometryError, finite};
use crate::transform3::{rot_y, rot_z};
use crate::{Pose2, Transform3};

/// Pan and tilt angles of the pan–tilt unit \[rad\].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PanTilt {
    /// Pan angle; positive turns the camera to the robot's right.
    pub pan: f64,
    /// Tilt angle; positive raises the optical axis.
    pub tilt: f64,
}

impl PanTilt {
    /// Pan and tilt from their values.
    pub const fn new(pan: f64, tilt: f64) -> Self {
        Self { pan, tilt }
    }

    /// Checks both angles are finite.
    pub fn validate(&self) -> Result<(), GeometryError> {
        finite("pan", self.pan)?;
        finite("tilt", self.tilt)?;
        Ok(())
    }
}

/// Mount offsets of the pan–tilt unit and camera \[m\] (paper eq. 7–8). With the `serde`
/// feature it reads from a config table whose missing keys take the defaults and whose
/// unknown keys are errors.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct MountOffsets {
    /// Pan axis ahead of the robot centre.
    pub x_pr: f64,
    /// Pan frame origin above the robot frame origin.
    pub z_pr: f64,
    /// Tilt axis ahead of the pan frame origin.
    pub x_tp: f64,
    /// Tilt frame origin above the pan frame origin.
    pub z_tp: f64,
    /// Camera centre ahead of the tilt frame origin.
    pub x_ct: f64,
    /// Camera centre to the left of the tilt frame origin.
    pub y_ct: f64,
    /// Camera centre above the tilt frame origin.
    pub z_ct: f64,
}

impl Default for MountOffsets {
    /// The offsets of the project's reference rig (also used by `ptz_golden.json`).
    fn default() -> Self {
        Self {
            x_pr: 0.1,
            z_pr: 0.3,
            x_tp: 0.02,
            z_tp: 0.05,
            x_ct: 0.03,
            y_ct: 0.0,
            z_ct: 0.02,
        }
    }
}

/// The rotation `tilt_from_camera`: camera x right, y down, z forward, expressed in the
/// tilt frame (x forward, y left, z up). Determinant +1.
pub fn tilt_from_camera_rotation() -> Matrix3<f64> {
    Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0)
}

impl MountOffsets {
    /// Checks every offset is finite.
    pub fn validate(&self) -> Result<(), GeometryError> {
        for (what, v) in [
            ("x_pr", self.x_pr),
            ("z_pr", self.z_pr),
            ("x_tp", self.x_tp),
            ("z_tp", self.z_tp),
            ("x_ct", self.x_ct),
            ("y_ct", self.y_ct),
            ("z_ct", self.z_ct),
        ] {
            finite(what, v)?;
        }
        Ok(())
    }

    /// `robot_from_pan`: rotation R_z(−pan), origin at (x_pr, 0, z_pr).
    pub fn robot_from_pan(&self, pan: f64) -> Transform3 {
        Transform3::from_parts(rot_z(-pan), Vector3::new(self.x_pr, 0.0, self.z_pr))
    }

    /// `pan_from_tilt`: rotation R_y(−tilt), origin at (x_tp, 0, z_tp).
    pub fn pan_from_tilt(&self, tilt: f64) -> Transform3 {
        Transform3::from_parts(rot_y(-tilt), Vector3::new(self.x_tp, 0.0, self.z_tp))
    }

    /// `tilt_from_camera`: the fixed camera mount (see [`tilt_from_camera_rotation`]).
    pub fn tilt_from_camera(&self) -> Transform3 {
        Transform3::from_parts(
            tilt_from_camera_rotation(),
            Vector3::new(self.x_ct, self.y_ct, self.z_ct),
        )
    }

    /// `robot_from_camera = robot_from_pan * pan_from_tilt * tilt_from_camera`.
    pub fn robot_from_camera(&self, pan_tilt: PanTilt) -> Transform3 {
        self.robot_from_pan(pan_tilt.pan)
            * self.pan_from_tilt(pan_tilt.tilt)
            * self.tilt_from_camera()
    }

    /// `world_from_camera = world_from_robot * robot_from_camera`.
    pub fn world_from_camera(&self, robot: &Pose2, pan_tilt: PanTilt) -> Transform3 {
        robot.to_transform3() * self.robot_from_camera(pan_tilt)
    }

    /// `camera_from_world`, the paper's M_cg (eq. 9): the closed-form inverse of
    /// [`MountOffsets::world_from_camera`].
    pub fn camera_from_world(&self, robot: &Pose2, pan_tilt: PanTilt) -> Transform3 {
        self.world_from_camera(robot, pan_tilt).inverse()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_rotation_in_the_chain_is_proper() {
        let m = MountOffsets::default();
        for &(pan, tilt) in &[(0.0, 0.0), (0.7, -0.3), (-2.0, 1.0)] {
            for t in [
                Pose2::new(1.0, -2.0, 0.4).to_transform3(),
                m.robot_from_pan(pan),
                m.pan_from_tilt(tilt),
                m.tilt_from_camera(),
                m.world_from_camera(&Pose2::new(1.0, -2.0, 0.4), PanTilt::new(pan, tilt)),
            ] {
                assert!((t.rotation().determinant() - 1.0).abs() < 1e-12);
                assert!(Transform3::try_from_matrix(*t.matrix()).is_ok());
            }
        }
    }

    #[test]
    fn optical_axis_points_forward_at_zero() {
        let m = MountOffsets::default();
        let wc = m.world_from_camera(&Pose2::identity(), PanTilt::default());
        // Camera z (optical axis) is the robot's x; camera x is the robot's −y (right).
        assert!((wc.transform_vector(&Vector3::z()) - Vector3::x()).norm() < 1e-15);
        assert!((wc.transform_vector(&Vector3::x()) + Vector3::y()).norm() < 1e-15);
        assert!((wc.transform_vector(&Vector3::y()) + Vector3::z()).norm() < 1e-15);
    }

    #[test]
    fn positive_pan_turns_right_positive_tilt_raises() {
        let m = MountOffsets::default();
        let axis = |pt| {
            m.world_from_camera(&Pose2::identity(), pt)
                .transform_vector(&Vector3::z())
        };
        assert!(axis(PanTilt::new(0.3, 0.0)).y < 0.0);
        assert!(axis(PanTilt::new(0.0, 0.3)).z > 0.0);
    }
}
