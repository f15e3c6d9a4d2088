//! Where a feature seen once may be seen now: its epipolar segment. A pixel seen from one
//! camera pose is a ray of points at unknown depth; from another pose those points project
//! onto a segment of a line, from the image of the point at the largest depth (infinite
//! depth: the rotation-only prediction) to the image of the point at the smallest depth.
//! A tracker that searches along that segment follows a feature through the camera's
//! translation as well as its rotation, without knowing its depth (a car driving forward,
//! a robot crossing a room), where a rotation-only prediction loses every near feature.
//!
//! [`ViewTrail`] keeps the camera poses of the last frames so that a feature last seen a
//! few frames ago (it left the image and the camera brings it back) is predicted from the
//! pose it was seen at.

use std::collections::VecDeque;

use nalgebra::{Vector2, Vector3};
use vslam_geometry::{PanTilt, Pose2, Transform3};

use crate::SensorError;
use crate::ptz::PtzCamera;

/// The depths a feature's point may have along its viewing ray, measured along the
/// optical axis of the camera that saw it \[m\]: `near` > 0, `far` > `near` (may be
/// infinite).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthRange {
    /// The smallest depth.
    pub near: f64,
    /// The largest depth (`f64::INFINITY` for no limit).
    pub far: f64,
}

impl DepthRange {
    /// Checks the range; the error names the bound.
    ///
    /// # Errors
    /// [`SensorError::InvalidParameter`] for `near` not finite and > 0, or `far` not
    /// above `near`.
    pub fn validate(&self) -> Result<(), SensorError> {
        if !(self.near > 0.0 && self.near.is_finite()) {
            return Err(SensorError::InvalidParameter {
                name: "depth_range.near",
                value: self.near,
                reason: "must be a finite depth > 0",
            });
        }
        if !(self.far > self.near) {
            return Err(SensorError::InvalidParameter {
                name: "depth_range.far",
                value: self.far,
                reason: "must be larger than depth_range.near",
            });
        }
        Ok(())
    }
}

/// A segment in the image: where a feature's point projects at the largest depth of its
/// range (`far`) and at the smallest (`near`), within the depths that are in front of
/// the camera. Equal ends for a camera that only rotated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageSegment {
    /// The image of the point at the largest depth.
    pub far: Vector2<f64>,
    /// The image of the point at the smallest depth.
    pub near: Vector2<f64>,
}

impl PtzCamera {
    /// The epipolar segment, in the view of the camera `world_from_now`, of the pixel
    /// seen by the camera `world_from_then`: the images of the points of its viewing ray
    /// at the depths of `depths` (along the earlier camera's optical axis) that lie
    /// farther than [`PtzCamera::min_depth`] in front of the camera now. `None` when no
    /// such point exists (the ray lies behind the camera) or a value is not finite.
    ///
    /// ```
    /// use vslam_sensors::{DepthRange, PtzCamera};
    /// use vslam_geometry::{PanTilt, Pose2};
    /// use nalgebra::{Vector2, Vector3};
    /// let cam = PtzCamera::default();
    /// let then = cam.mount.world_from_camera(&Pose2::identity(), PanTilt::default());
    /// let now = cam.mount.world_from_camera(&Pose2::new(1.0, 0.0, 0.0), PanTilt::default());
    /// let z = Vector2::new(100.0, 200.0);
    /// let depths = DepthRange { near: 2.0, far: f64::INFINITY };
    /// let seg = cam.epipolar_segment(&then, &now, &z, &depths).unwrap();
    /// // Driving forward by 1 m: the point at infinity stays where it was, a point 2 m
    /// // away moves outwards from the image centre.
    /// assert!((seg.far - z).norm() < 1e-9);
    /// assert!(seg.near.x < z.x && seg.near.y < z.y);
    /// ```
    pub fn epipolar_segment(
        &self,
        world_from_then: &Transform3,
        world_from_now: &Transform3,
        pixel: &Vector2<f64>,
        depths: &DepthRange,
    ) -> Option<ImageSegment> {
        let k = &self.intrinsics;
        let ray = self.pixel_ray(pixel);
        // The ray's points in the camera now: a + ρ b for depths ρ.
        let now_from_then = world_from_now.inverse() * *world_from_then;
        let a = now_from_then.translation();
        let b = now_from_then.rotation() * ray;
        let z_min = self.min_depth.max(1e-9);
        let (mut lo, mut hi) = (depths.near, depths.far);
        // In front now: a.z + ρ b.z ≥ z_min.
        if b.z > 0.0 {
            lo = lo.max((z_min - a.z) / b.z);
        } else if b.z < 0.0 {
            hi = hi.min((z_min - a.z) / b.z);
        } else if a.z < z_min {
            return None;
        }
        if !(lo <= hi) {
            return None;
        }
        let project = |c: Vector3<f64>| {
            Vector2::new(k.alpha_u * c.x / c.z + k.u0, k.alpha_v * c.y / c.z + k.v0)
        };
        let far = if hi.is_infinite() {
            // b.z > 0 here: the image of the point at infinity.
            project(b)
        } else {
            project(a + b * hi)
        };
        let near = project(a + b * lo);
        (far.iter().chain(near.iter()).all(|v| v.is_finite())).then_some(ImageSegment { far, near })
    }
}

/// The camera poses of the last frames, newest first, to predict features last seen a
/// few frames ago ([`ViewTrail::segment`]).
#[derive(Debug, Clone)]
pub struct ViewTrail {
    camera: PtzCamera,
    depths: DepthRange,
    capacity: usize,
    /// world_from_camera per frame, newest first.
    poses: VecDeque<Transform3>,
}

impl ViewTrail {
    /// A trail of at most `frames` poses of `camera`, predicting features at `depths`.
    ///
    /// # Errors
    /// [`SensorError::InvalidParameter`] for an invalid depth range or `frames` = 0.
    pub fn new(camera: PtzCamera, depths: DepthRange, frames: usize) -> Result<Self, SensorError> {
        depths.validate()?;
        if frames == 0 {
            return Err(SensorError::InvalidParameter {
                name: "frames",
                value: 0.0,
                reason: "a trail keeps at least one frame",
            });
        }
        Ok(Self {
            camera,
            depths,
            capacity: frames,
            poses: VecDeque::with_capacity(frames),
        })
    }

    /// Adds the camera's pose at a new frame (the robot's pose and the pan–tilt then).
    pub fn push(&mut self, robot: &Pose2, pan_tilt: PanTilt) {
        if self.poses.len() == self.capacity {
            self.poses.pop_back();
        }
        self.poses
            .push_front(self.camera.mount.world_from_camera(robot, pan_tilt));
    }

    /// The epipolar segment in the newest frame of a pixel seen `frames_ago` frames
    /// before it (1: the frame before); `None` beyond the trail or when no point of the
    /// ray is in front of the camera.
    pub fn segment(&self, frames_ago: u32, pixel: &Vector2<f64>) -> Option<ImageSegment> {
        let now = self.poses.front()?;
        let then = self.poses.get(usize::try_from(frames_ago).ok()?)?;
        self.camera.epipolar_segment(then, now, pixel, &self.depths)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn camera() -> PtzCamera {
        PtzCamera::default()
    }

    proptest! {
        /// Every point of the ray within the depths projects onto the segment, and the
        /// segment's ends are the images of the range's ends.
        #[test]
        fn points_of_the_ray_lie_on_the_segment(
            x in -1.0..1.0f64, y in -1.0..1.0f64, th in -0.5..0.5f64,
            pan in -1.0..1.0f64, tilt in -0.3..0.3f64,
            u in 50.0..590.0f64, v in 50.0..430.0f64,
            t in 0.0..1.0f64,
        ) {
            let cam = camera();
            let then = cam.mount.world_from_camera(&Pose2::identity(), PanTilt::default());
            let now = cam.mount.world_from_camera(&Pose2::new(x, y, th), PanTilt { pan, tilt });
            let depths = DepthRange { near: 2.0, far: 30.0 };
            let z = Vector2::new(u, v);
            let k = cam.intrinsics;
            let ray = Vector3::new((u - k.u0) / k.alpha_u, (v - k.v0) / k.alpha_v, 1.0);
            let rho = depths.near + t * (depths.far - depths.near);
            let point = then.transform_point(&(ray * rho));
            let in_now = now.inverse().transform_point(&point);
            let seg = cam.epipolar_segment(&then, &now, &z, &depths);
            if in_now.z > cam.min_depth + 1e-6 {
                let seg = seg.expect("a point in front gives a segment");
                let pixel = Vector2::new(
                    k.alpha_u * in_now.x / in_now.z + k.u0,
                    k.alpha_v * in_now.y / in_now.z + k.v0,
                );
                // On the segment: between its ends and on its line.
                let d = seg.near - seg.far;
                let tol = 1e-6 * (1.0 + pixel.norm());
                if d.norm() < tol {
                    prop_assert!((pixel - seg.far).norm() < tol);
                } else {
                    let e = pixel - seg.far;
                    let along = e.dot(&d) / d.norm_squared();
                    let across = (e.x * d.y - e.y * d.x).abs() / d.norm();
                    prop_assert!((-1e-9..=1.0 + 1e-9).contains(&along), "{along}");
                    prop_assert!(across < tol, "{across} px off the line");
                }
            }
        }

        /// A camera that only rotates sees the whole ray at one pixel: the rotation-only
        /// prediction.
        #[test]
        fn rotation_alone_gives_the_rotated_pixel(
            pan0 in -1.0..1.0f64, pan1 in -1.0..1.0f64, turn in -0.3..0.3f64,
            u in 100.0..540.0f64, v in 100.0..380.0f64,
        ) {
            let mut cam = camera();
            // No mount offsets: the camera centre stays on the turning axis.
            cam.mount = vslam_geometry::MountOffsets {
                x_pr: 0.0, z_pr: 0.0, x_tp: 0.0, z_tp: 0.0, x_ct: 0.0, y_ct: 0.0, z_ct: 0.0,
            };
            let before = PanTilt { pan: pan0, tilt: 0.0 };
            let after = PanTilt { pan: pan1, tilt: 0.0 };
            let then = cam.mount.world_from_camera(&Pose2::identity(), before);
            let now = cam.mount.world_from_camera(&Pose2::new(0.0, 0.0, turn), after);
            let z = Vector2::new(u, v);
            let depths = DepthRange { near: 0.5, far: f64::INFINITY };
            let rotated = cam.rotated_pixel(before, after, turn, &z);
            let seg = cam.epipolar_segment(&then, &now, &z, &depths);
            prop_assert_eq!(rotated.is_some(), seg.is_some());
            if let (Some(r), Some(s)) = (rotated, seg) {
                // Relative: a ray turned to almost 90° projects ~10⁷ px away (the saved
                // case: 1.8e7 px, the two computations 3.5e-5 px or 2e-12 apart).
                let tol = 1e-9 * (1.0 + r.norm());
                prop_assert!((s.far - r).norm() < tol && (s.near - r).norm() < tol);
            }
        }
    }

    #[test]
    fn a_ray_behind_the_camera_has_no_segment() {
        let cam = camera();
        let then = cam
            .mount
            .world_from_camera(&Pose2::identity(), PanTilt::default());
        // 5 m behind, looking away: every point of the ray is behind the camera.
        let now = cam.mount.world_from_camera(
            &Pose2::new(-5.0, 0.0, std::f64::consts::PI),
            PanTilt::default(),
        );
        let depths = DepthRange {
            near: 1.0,
            far: 10.0,
        };
        let z = Vector2::new(320.0, 240.0);
        assert!(cam.epipolar_segment(&then, &now, &z, &depths).is_none());
    }

    #[test]
    fn the_trail_predicts_from_the_pose_then() {
        let cam = camera();
        let depths = DepthRange {
            near: 1.0,
            far: f64::INFINITY,
        };
        assert!(ViewTrail::new(cam, depths, 0).is_err());
        assert!(
            ViewTrail::new(
                cam,
                DepthRange {
                    near: 0.0,
                    far: 1.0
                },
                3
            )
            .is_err()
        );
        let mut trail = ViewTrail::new(cam, depths, 3).unwrap();
        let z = Vector2::new(300.0, 200.0);
        assert!(trail.segment(1, &z).is_none());
        for x in [0.0, 1.0, 2.0, 3.0] {
            trail.push(&Pose2::new(x, 0.0, 0.0), PanTilt::default());
        }
        // Kept: x = 3 (now), 2, 1; the pose at x = 0 fell off.
        assert!(trail.segment(3, &z).is_none());
        let then = cam
            .mount
            .world_from_camera(&Pose2::new(1.0, 0.0, 0.0), PanTilt::default());
        let now = cam
            .mount
            .world_from_camera(&Pose2::new(3.0, 0.0, 0.0), PanTilt::default());
        assert_eq!(
            trail.segment(2, &z),
            cam.epipolar_segment(&then, &now, &z, &depths)
        );
        assert_eq!(trail.segment(0, &z).map(|s| s.far), Some(z));
    }
}
