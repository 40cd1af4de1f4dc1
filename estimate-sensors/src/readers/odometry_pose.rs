//! [`OdometryPose`]: a raw odometry pose as logs record it (a typed measurement payload).

use estimate_manifold::SE2;

/// The robot's integrated wheel-odometry pose in the odometry frame, with the logged
/// velocities when the format has them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryPose {
    /// The pose `(x, y, θ)` [m, m, rad].
    pub pose: SE2,
    /// Translational velocity [m/s], if logged.
    pub tv: Option<f64>,
    /// Rotational velocity [rad/s], if logged.
    pub rv: Option<f64>,
}
