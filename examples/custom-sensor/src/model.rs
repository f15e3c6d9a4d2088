//! The sensor: range, bearing and elevation of 3-D point landmarks from a sensor at a
//! fixed height on a planar robot — an ObservationModel and its InverseModel, written
//! against the public traits of `vslam-sensors` only.

use nalgebra::{Matrix3, SMatrix, Vector3};
use vslam_geometry::{Pose2, angle_diff};
use vslam_sensors::{
    Initialization, InverseModel, ObservationLinearization, ObservationModel, SensorError, View,
};

/// z = (range, bearing, elevation) of a landmark (x, y, z) seen from a sensor `height`
/// metres above the robot's origin; bearing counter-clockwise from the heading, elevation
/// up from the horizontal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeBearingElevation {
    /// Height of the sensor above the floor \[m\].
    pub height: f64,
    /// σ of the range \[m\], bearing and elevation \[rad\].
    pub sigma: Vector3<f64>,
    /// Landmarks farther than this are not seen \[m\].
    pub max_range: f64,
}

#[rustfmt::skip]
fn bad(name: &'static str, value: f64, reason: &'static str) -> SensorError {
    SensorError::InvalidParameter { name, value, reason }
}

impl ObservationModel<3, 3> for RangeBearingElevation {
    type Setting = ();

    fn linearize(
        &self,
        _: &(),
        p: &Pose2,
        l: &Vector3<f64>,
    ) -> Result<ObservationLinearization<3, 3>, SensorError> {
        let (s, c) = p.theta.sin_cos();
        let (dx, dy, dz) = (l.x - p.x, l.y - p.y, l.z - self.height);
        // The landmark in the robot frame, and its horizontal and full ranges.
        let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
        let (q, r2) = (u * u + v * v, u * u + v * v + dz * dz);
        let (rh, r) = (q.sqrt(), r2.sqrt());
        match (r.is_finite(), rh > 1e-9) {
            (false, _) => {
                return Err(SensorError::NonFinite {
                    what: "pose or landmark",
                    value: r,
                });
            }
            (true, false) => return Err(SensorError::ZeroRange { range: rh }),
            _ => {}
        }
        // ∂(u, v, dz)/∂landmark and /∂pose.
        let dl = Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0);
        let dp = Matrix3::new(-c, -s, v, s, -c, -u, 0.0, 0.0, 0.0);
        // ∂(range, bearing, elevation)/∂(u, v, dz).
        #[rustfmt::skip]
        let dz_duvw = Matrix3::new(
            u / r, v / r, dz / r,
            -v / q, u / q, 0.0,
            -u * dz / (r2 * rh), -v * dz / (r2 * rh), rh / r2,
        );
        Ok(ObservationLinearization {
            z: Vector3::new(r, v.atan2(u), dz.atan2(rh)),
            d_robot: dz_duvw * dp,
            d_landmark: dz_duvw * dl,
        })
    }

    fn observe(&self, s: &(), p: &Pose2, l: &Vector3<f64>) -> Result<Vector3<f64>, SensorError> {
        let z = self.linearize(s, p, l)?.z;
        if z[0] > self.max_range {
            return Err(bad("range", z[0], "beyond the sensor's range"));
        }
        Ok(z)
    }

    fn noise(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&self.sigma.component_mul(&self.sigma))
    }

    fn residual(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(a[0] - b[0], angle_diff(a[1], b[1]), a[2] - b[2])
    }

    fn landmark_point(&self, l: &Vector3<f64>) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        Some((*l, Matrix3::identity()))
    }

    /// σ's and range finite and > 0, the height finite.
    fn validate(&self) -> Result<(), SensorError> {
        let positive = [
            ("sigma.range", self.sigma[0]),
            ("sigma.bearing", self.sigma[1]),
        ];
        let positive = positive
            .into_iter()
            .chain([("sigma.elevation", self.sigma[2])]);
        for (name, v) in positive.chain([("max_range", self.max_range)]) {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(name, v, "must be finite and > 0"));
            }
        }
        match self.height.is_finite() {
            true => Ok(()),
            false => Err(bad("height", self.height, "must be finite")),
        }
    }

    /// Finite, a range > 0 and |elevation| < π/2.
    fn validate_measurement(&self, z: &Vector3<f64>) -> Result<(), SensorError> {
        if let Some(&value) = z.iter().find(|x| !x.is_finite()) {
            let what = "measurement";
            return Err(SensorError::NonFinite { what, value });
        }
        match (z[0] > 0.0, z[2].abs() < std::f64::consts::FRAC_PI_2) {
            (false, _) => Err(bad("range", z[0], "must be > 0")),
            (true, false) => Err(bad("elevation", z[2], "must be in (−π/2, π/2)")),
            _ => Ok(()),
        }
    }
}

impl InverseModel<3, 3> for RangeBearingElevation {
    const MIN_VIEWS: usize = 1;

    fn parallax(&self, _: &[View<(), 3>]) -> Option<f64> {
        None
    }

    /// L = (x + r cos e cos(θ + b), y + r cos e sin(θ + b), height + r sin e).
    fn initialize(&self, views: &[View<(), 3>]) -> Result<Initialization<3, 3>, SensorError> {
        let Some(w) = views.last() else {
            return Err(SensorError::NotEnoughViews { needed: 1, got: 0 });
        };
        self.validate_measurement(&w.z)?;
        let (r, b, e) = (w.z[0], w.z[1], w.z[2]);
        let (sa, ca) = (w.pose.theta + b).sin_cos();
        let (se, ce) = e.sin_cos();
        let h = r * ce;
        let landmark = Vector3::new(w.pose.x + h * ca, w.pose.y + h * sa, self.height + r * se);
        let d_pose = Matrix3::new(1.0, 0.0, -h * sa, 0.0, 1.0, h * ca, 0.0, 0.0, 0.0);
        #[rustfmt::skip]
        let d_z: SMatrix<f64, 3, 3> = Matrix3::new(
            ce * ca, -h * sa, -r * se * ca,
            ce * sa, h * ca, -r * se * sa,
            se, 0.0, r * ce,
        );
        let (d_poses, d_measurements) = (vec![d_pose], vec![d_z]);
        #[rustfmt::skip]
        return Ok(Initialization { landmark, d_poses, d_measurements });
    }
}
