//! The UWB measurement type [`UwbRange`] (this crate's own payload: the framework's
//! [`Payload`](estimate::core::Payload) is open, so nothing upstream knows it) and the range
//! residual [`UwbRangeResidual`] on an SE(2) state.

use estimate::core::Residual1;
use estimate::manifold::SE2;
use nalgebra::{Matrix1x3, SVector, Vector1, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// One UWB range measurement: the measured distance from the robot's tag to an anchor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UwbRange {
    /// The anchor's id as the log names it (the Labyrinth log: `"105"`, `"107"`, ...); the
    /// `uwb_range` sensor looks its position up in its `anchors` table.
    pub anchor: String,
    /// The measured range d (m).
    pub range: f64,
    /// The range variance the log reports (m²), if any (used when the sensor has no `sigma`).
    pub variance: Option<f64>,
    /// The anchor position the log reports (m) (x, y, z; z = 0 for a planar log), if any. Only
    /// informative: the sensor uses the positions in its config.
    pub anchor_position: Option<[f64; 3]>,
}

/// The range residual `r = ‖p(X) − a‖ − d` on an SE(2) state `X = (R, t)`, where the tag sits
/// at the body-frame lever arm `l = (l_x, l_y, l_z)`: `p(X) = (t + R·(l_x, l_y), l_z)` (the
/// planar robot carries the tag at height `l_z`), `a` is the anchor position (x, y, z) and `d`
/// the measured range.
///
/// Right Jacobian (`X · Exp(ξ)`, `ξ = (x, y, θ)`): with `u = (p − a)_{xy} / ‖p − a‖`,
/// `∂r/∂ξ = uᵀ · [R | R·S·l_{xy}]`, `S = [[0, −1], [1, 0]]` (the first-order motion of the tag
/// under a body-frame translation and rotation). At `p = a` the gradient is undefined and taken
/// as zero.
///
/// # Example
/// ```
/// use estimate::core::Residual1;
/// use estimate::manifold::SE2;
/// use estimate_plugin_uwb::UwbRangeResidual;
/// use nalgebra::Vector3;
/// let r = UwbRangeResidual::new(Vector3::new(3.0, 4.0, 0.0), Vector3::zeros(), 4.5);
/// assert!((r.residual(&SE2::new(0.0, 0.0, 0.3))[0] - 0.5).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UwbRangeResidual {
    /// The anchor position a (m).
    pub anchor: Vector3<f64>,
    /// The tag's body-frame lever arm l (m) (`l_z` = tag height).
    pub lever: Vector3<f64>,
    /// The measured range d (m).
    pub range: f64,
}

impl UwbRangeResidual {
    /// The residual of a range `range` to the anchor at `anchor`, tag at `lever`.
    #[must_use]
    pub fn new(anchor: Vector3<f64>, lever: Vector3<f64>, range: f64) -> Self {
        Self {
            anchor,
            lever,
            range,
        }
    }

    /// The tag position `p(X)` in the navigation frame.
    #[must_use]
    pub fn tag_position(&self, x: &SE2) -> Vector3<f64> {
        let l = Vector2::new(self.lever.x, self.lever.y);
        let xy = x.translation() + x.rotation().matrix() * l;
        Vector3::new(xy.x, xy.y, self.lever.z)
    }

    /// The predicted range `‖p(X) − a‖`.
    #[must_use]
    pub fn predicted(&self, x: &SE2) -> f64 {
        (self.tag_position(x) - self.anchor).norm()
    }
}

impl Residual1<3, 1> for UwbRangeResidual {
    type A = SE2;

    fn name(&self) -> &str {
        "uwb_range"
    }

    fn residual(&self, a: &SE2) -> SVector<f64, 1> {
        Vector1::new(self.predicted(a) - self.range)
    }

    fn jacobian(&self, a: &SE2) -> Option<Matrix1x3<f64>> {
        let diff = self.tag_position(a) - self.anchor;
        let n = diff.norm();
        if n <= f64::EPSILON {
            return Some(Matrix1x3::zeros());
        }
        let u = Vector2::new(diff.x, diff.y) / n;
        let r = a.rotation().matrix();
        let l = Vector2::new(self.lever.x, self.lever.y);
        let dp_dtheta = r * Vector2::new(-l.y, l.x);
        let dp_drho = u.transpose() * r;
        Some(Matrix1x3::new(dp_drho[0], dp_drho[1], u.dot(&dp_dtheta)))
    }
}
