//! GNSS position measurements in the local ENU frame: the fix type, its conversion to ENU with a
//! covariance, and the antenna lever-arm measurement function with its Jacobian.
//!
//! A receiver reports a WGS-84 fix ([`GnssFix`]); a [`Datum`] fixed once turns it into a
//! [`PositionEnu`] with a 3×3 covariance (the fix's own, or config sigmas). The predicted
//! measurement of an antenna mounted at body offset `l` on a pose `X = (R, t)` is
//! `h(X) = t + R l` ([`lever_arm_se2`], [`lever_arm_se3`]), differentiated under the project's
//! right perturbation `X ⊕ ξ = X · Exp(ξ)`. Coloured (time-correlated) DGPS errors are modelled
//! as a first-order Gauss-Markov process in [`gauss_markov`].

pub mod datum;
pub mod factor;
pub mod gauss_markov;
pub mod plugin;

pub use datum::{Datum, DatumError, DatumSource};
pub use factor::{AntennaPose, GnssGaussMarkovResidual, GnssPositionResidual};
pub use gauss_markov::{
    CorrelationTimeError, GaussMarkov, GaussMarkovSampler, estimate_correlation_time,
    estimate_correlation_time_ar1,
};
pub use plugin::{GnssConfig, GnssSensor};

use estimate_manifold::{SE2, SE3};
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Matrix3x6, Vector2, Vector3};

use crate::geodesy::Geodetic;

/// One GNSS fix as a receiver or a log reports it (a typed measurement payload).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GnssFix {
    /// Latitude [deg], WGS-84.
    pub lat: f64,
    /// Longitude [deg], WGS-84.
    pub lon: f64,
    /// Ellipsoidal height [m] (NaN when the source gives none, e.g. NMEA RMC).
    pub alt: f64,
    /// Reported position covariance in ENU [m²], row-major 3×3, when the source gives one.
    pub covariance: Option<[f64; 9]>,
}

impl GnssFix {
    /// The fix as a [`Geodetic`] (radians); a missing altitude becomes 0 m.
    pub fn geodetic(&self) -> Geodetic {
        let alt = if self.alt.is_finite() { self.alt } else { 0.0 };
        Geodetic::from_degrees(self.lat, self.lon, alt)
    }

    /// Whether latitude/longitude are finite and in range (a valid fix can fix the datum).
    pub fn is_valid(&self) -> bool {
        self.lat.is_finite()
            && self.lon.is_finite()
            && self.lat.abs() <= 90.0
            && self.lon.abs() <= 180.0
    }

    /// Whether the source reported an altitude.
    pub fn has_alt(&self) -> bool {
        self.alt.is_finite()
    }

    /// The reported covariance as a matrix, if any.
    pub fn covariance_matrix(&self) -> Option<Matrix3<f64>> {
        self.covariance.map(|c| Matrix3::from_row_slice(&c))
    }
}

/// A position already in the local ENU frame [m] with its covariance [m²] (a typed measurement
/// payload; also what datasets with pre-projected GPS, e.g. Victoria Park, provide).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionEnu {
    /// East, north, up [m].
    pub enu: Vector3<f64>,
    /// Covariance [m²]; `None` when the source gives none (the sensor's sigmas apply).
    pub covariance: Option<Matrix3<f64>>,
}

/// Per-axis standard deviations used when a fix carries no covariance.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EnuSigmas {
    /// Horizontal (east and north) standard deviation [m].
    pub horizontal: f64,
    /// Vertical standard deviation [m].
    pub vertical: f64,
}

impl EnuSigmas {
    /// The diagonal covariance `diag(σh², σh², σv²)`.
    pub fn covariance(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::new(
            self.horizontal * self.horizontal,
            self.horizontal * self.horizontal,
            self.vertical * self.vertical,
        ))
    }
}

/// A fix converted to the datum's ENU frame, with the covariance it reports or, if none, the
/// config's `fallback` sigmas.
pub fn fix_to_enu(fix: &GnssFix, datum: &Datum, fallback: &EnuSigmas) -> Option<PositionEnu> {
    let frame = datum.frame()?;
    let enu = frame.to_enu(&fix.geodetic());
    let covariance = fix
        .covariance_matrix()
        .unwrap_or_else(|| fallback.covariance());
    Some(PositionEnu {
        enu,
        covariance: Some(covariance),
    })
}

/// The 2-D skew matrix `S = [[0, −1], [1, 0]]` (`d/dθ R(θ) = R(θ) S`).
fn skew2() -> Matrix2<f64> {
    Matrix2::new(0.0, -1.0, 1.0, 0.0)
}

/// Antenna position on an SE(2) pose: `h(X) = t + R l`, and `∂h/∂ξ` (2×3) under the right
/// perturbation `X · Exp(ξ)`, `ξ = (x, y, θ)`: `[R | R S l]`, `S = [[0, −1], [1, 0]]`.
pub fn lever_arm_se2(pose: &SE2, lever: &Vector2<f64>) -> (Vector2<f64>, Matrix2x3<f64>) {
    let r = pose.rotation().matrix();
    let h = pose.translation() + r * lever;
    let d_theta = r * skew2() * lever;
    let mut j = Matrix2x3::zeros();
    j.fixed_view_mut::<2, 2>(0, 0).copy_from(&r);
    j.fixed_view_mut::<2, 1>(0, 2).copy_from(&d_theta);
    (h, j)
}

/// Antenna position on an SE(3) pose: `h(X) = t + R l`, and `∂h/∂ξ` (3×6) under the right
/// perturbation `X · Exp(ξ)`, `ξ = (ρ, φ)`: `[R | −R [l]×]`.
pub fn lever_arm_se3(pose: &SE3, lever: &Vector3<f64>) -> (Vector3<f64>, Matrix3x6<f64>) {
    let r = pose.rotation().matrix();
    let h = pose.translation() + r * lever;
    let d_phi = -r * lever.cross_matrix();
    let mut j = Matrix3x6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&d_phi);
    (h, j)
}
