//! Differential-drive odometry from wheel displacements: midpoint kinematics (Bakirci et al.,
//! eqs. 11-13), its Jacobians (eqs. 14-15), and the covariance of the increment and of the new
//! pose, either exact (Mirats Tur & Albores Borja 2007, Appendix B) or linearised.

use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector3};
use serde::{Deserialize, Serialize};

use super::exact_moments::{self, IncrementMoments, WheelStep};
use super::{
    CovarianceMode, OdometryError, Pose2, PoseWithCovariance, WheelNoise, check_finite,
    check_positive, relative_pose,
};

/// One odometry reading: the distance rolled by each wheel over the step (m).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WheelReading {
    /// Right wheel displacement Δd_r (m, positive forward).
    pub right: f64,
    /// Left wheel displacement Δd_l (m, positive forward).
    pub left: f64,
}

impl WheelReading {
    /// A reading from wheel displacements.
    pub fn new(right: f64, left: f64) -> Self {
        Self { right, left }
    }

    /// A reading from wheel speeds (m/s) held over `dt` seconds: Δd = v · dt.
    pub fn from_speeds(v_right: f64, v_left: f64, dt: f64) -> Self {
        Self {
            right: v_right * dt,
            left: v_left * dt,
        }
    }

    /// Checks both displacements are finite.
    pub fn validate(&self) -> Result<(), OdometryError> {
        check_finite("right", self.right)?;
        check_finite("left", self.left)?;
        Ok(())
    }
}

/// Which heading the translation of a step is taken along.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integration {
    /// `θ + Δθ/2` (Bakirci et al., eqs. 11-13). The default.
    #[default]
    Midpoint,
    /// `θ` at the start of the step (Mirats Tur & Albores Borja 2007, eq. 15).
    Euler,
}

impl Integration {
    /// The fraction `c` of the step's rotation added to the translation heading.
    pub fn heading_fraction(self) -> f64 {
        match self {
            Integration::Midpoint => 0.5,
            Integration::Euler => 0.0,
        }
    }
}

/// A differential-drive odometry model.
///
/// Kinematics (Bakirci et al., eqs. 11-13, written with the wheel displacements instead of
/// `dt · v`): with `s = (Δd_r + Δd_l)/2`, `Δθ = (Δd_r − Δd_l)/b` and `φ = θ + c Δθ`
/// (`c = ½` midpoint, `c = 0` Euler),
/// `x_k = x + s cos φ`, `y_k = y + s sin φ`, `θ_k = θ + Δθ`. Left turns are positive θ
/// (x forward, y left).
///
/// # Example
///
/// ```
/// use estimate_sensors::odometry::diff_drive::{DiffDrive, WheelReading};
/// use estimate_sensors::odometry::{CovarianceMode, PoseWithCovariance};
/// use nalgebra::{Matrix3, Vector3};
///
/// let model = DiffDrive::new(0.5)?.with_covariance(CovarianceMode::ExactMoments);
/// let reading = WheelReading::new(0.105, 0.095);
/// let prev = PoseWithCovariance {
///     mean: Vector3::new(0.0, 0.0, 0.3),
///     covariance: Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 0.25)),
/// };
/// let next = model.propagate_with_covariance(&prev, &reading)?;
/// assert!((next.mean.z - 0.32).abs() < 1e-12);
/// assert!(next.covariance[(0, 0)] > prev.covariance[(0, 0)]);
/// # Ok::<(), estimate_sensors::odometry::OdometryError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DiffDrive {
    /// Wheel separation b (m).
    pub wheel_base: f64,
    /// Noise of the right wheel displacement.
    pub noise_right: WheelNoise,
    /// Noise of the left wheel displacement.
    pub noise_left: WheelNoise,
    /// Integration scheme.
    pub integration: Integration,
    /// Covariance propagation.
    pub covariance: CovarianceMode,
    /// Standard deviation added to each tangent component of the between factor's noise
    /// (see [`super::between_factor`]).
    #[serde(default = "super::default_factor_floor")]
    pub factor_floor: f64,
}

impl DiffDrive {
    /// A model with wheel base `b` (m), default noise, midpoint integration and exact moments.
    pub fn new(wheel_base: f64) -> Result<Self, OdometryError> {
        Ok(Self {
            wheel_base: check_positive("wheel_base", wheel_base)?,
            noise_right: WheelNoise::default(),
            noise_left: WheelNoise::default(),
            integration: Integration::Midpoint,
            covariance: CovarianceMode::ExactMoments,
            factor_floor: super::DEFAULT_FACTOR_FLOOR,
        })
    }

    /// Sets the same noise on both wheels.
    pub fn with_noise(mut self, noise: WheelNoise) -> Self {
        self.noise_right = noise;
        self.noise_left = noise;
        self
    }

    /// Sets the covariance mode.
    pub fn with_covariance(mut self, mode: CovarianceMode) -> Self {
        self.covariance = mode;
        self
    }

    /// Sets the integration scheme.
    pub fn with_integration(mut self, integration: Integration) -> Self {
        self.integration = integration;
        self
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), OdometryError> {
        check_positive("wheel_base", self.wheel_base)?;
        super::check_noise("factor_floor", self.factor_floor)?;
        self.noise_right.validate()?;
        self.noise_left.validate()
    }

    /// The step statistics used by [`exact_moments`].
    pub fn wheel_step(&self, reading: &WheelReading) -> WheelStep {
        WheelStep {
            right: reading.right,
            left: reading.left,
            var_right: self.noise_right.variance(reading.right),
            var_left: self.noise_left.variance(reading.left),
            wheel_base: self.wheel_base,
            heading_fraction: self.integration.heading_fraction(),
        }
    }

    /// Covariance of the reading, `diag(σ_r², σ_l²)`.
    pub fn input_covariance(&self, reading: &WheelReading) -> Matrix2<f64> {
        Matrix2::new(
            self.noise_right.variance(reading.right),
            0.0,
            0.0,
            self.noise_left.variance(reading.left),
        )
    }

    /// The increment `(Δx, Δy, Δθ)` in the previous pose's frame.
    pub fn increment(&self, reading: &WheelReading) -> Pose2 {
        self.propagate(&Vector3::zeros(), reading)
    }

    /// The new pose from the previous pose and a reading (eqs. 11-13).
    pub fn propagate(&self, prev: &Pose2, reading: &WheelReading) -> Pose2 {
        let s = 0.5 * (reading.right + reading.left);
        let dth = (reading.right - reading.left) / self.wheel_base;
        let phi = prev.z + self.integration.heading_fraction() * dth;
        Vector3::new(prev.x + s * phi.cos(), prev.y + s * phi.sin(), prev.z + dth)
    }

    /// ∂P_k/∂P_{k-1} (Bakirci et al., eq. 14; the paper's `dt` in that matrix is the distance
    /// of the step, `s` here).
    pub fn jacobian_pose(&self, prev: &Pose2, reading: &WheelReading) -> Matrix3<f64> {
        let s = 0.5 * (reading.right + reading.left);
        let dth = (reading.right - reading.left) / self.wheel_base;
        let phi = prev.z + self.integration.heading_fraction() * dth;
        let (sp, cp) = phi.sin_cos();
        Matrix3::new(1.0, 0.0, -s * sp, 0.0, 1.0, s * cp, 0.0, 0.0, 1.0)
    }

    /// ∂P_k/∂(Δd_r, Δd_l) (Bakirci et al., eq. 15, with respect to the wheel displacements;
    /// the printed `dt/(2d)` is `s/(2b)` and the garbled `1/a` of the last row is `1/b`; for
    /// wheel speeds see [`Self::jacobian_speeds`]).
    pub fn jacobian_input(&self, prev: &Pose2, reading: &WheelReading) -> Matrix3x2<f64> {
        let b = self.wheel_base;
        let c = self.integration.heading_fraction();
        let s = 0.5 * (reading.right + reading.left);
        let dth = (reading.right - reading.left) / b;
        let (sp, cp) = (prev.z + c * dth).sin_cos();
        let k = c / b;
        Matrix3x2::new(
            0.5 * cp - s * sp * k,
            0.5 * cp + s * sp * k,
            0.5 * sp + s * cp * k,
            0.5 * sp - s * cp * k,
            1.0 / b,
            -1.0 / b,
        )
    }

    /// ∂P_k/∂(v_r, v_l) for a reading made of wheel speeds held over `dt`
    /// ([`WheelReading::from_speeds`]): `dt ·` [`Self::jacobian_input`].
    pub fn jacobian_speeds(&self, prev: &Pose2, reading: &WheelReading, dt: f64) -> Matrix3x2<f64> {
        self.jacobian_input(prev, reading) * dt
    }

    /// Exact moments of the increment in the world frame when the previous heading is
    /// `N(theta, var_theta)` (Appendix B eqs. 22-28, generalised to midpoint integration).
    pub fn increment_moments(
        &self,
        reading: &WheelReading,
        theta: f64,
        var_theta: f64,
    ) -> IncrementMoments {
        exact_moments::increment_moments(&self.wheel_step(reading), theta, var_theta)
    }

    /// Covariance of the increment `(Δx, Δy, Δθ)` in the previous pose's frame, in this model's
    /// covariance mode (exact: eqs. 22-27 at θ = 0, σ_θ = 0; linearised: `G Q Gᵀ`).
    pub fn increment_covariance(&self, reading: &WheelReading) -> Matrix3<f64> {
        match self.covariance {
            CovarianceMode::ExactMoments => self.increment_moments(reading, 0.0, 0.0).covariance,
            CovarianceMode::Linearised => {
                let g = self.jacobian_input(&Vector3::zeros(), reading);
                g * self.input_covariance(reading) * g.transpose()
            }
        }
    }

    /// The cross-covariance cov[P_{k-1}, ΔP_k]: exact (Stein form) in exact mode; to first order
    /// `Σ (F − I)ᵀ` in linearised mode (ΔP = f(P) − P), so that in both modes
    /// `cov[P_k] = Σ + cov[ΔP] + C + Cᵀ` (Mirats Tur eqs. 1-3) reproduces
    /// [`Self::propagate_with_covariance`].
    pub fn cross_covariance(
        &self,
        prev: &PoseWithCovariance,
        reading: &WheelReading,
    ) -> Matrix3<f64> {
        match self.covariance {
            CovarianceMode::ExactMoments => exact_moments::cross_covariance_stein(
                &self.wheel_step(reading),
                prev.mean.z,
                &prev.covariance,
            ),
            CovarianceMode::Linearised => {
                let f = self.jacobian_pose(&prev.mean, reading);
                prev.covariance * (f - Matrix3::identity()).transpose()
            }
        }
    }

    /// The new pose and its covariance. Exact mode: Mirats Tur & Albores Borja eqs. 1-3 with
    /// `E[ΔP]` of eq. 28 (so the mean is `P_{k-1} + E[ΔP]`, slightly shorter than the nominal step
    /// when the heading is uncertain). Linearised mode: `f(P_{k-1})` and `F Σ Fᵀ + G Q Gᵀ`.
    pub fn propagate_with_covariance(
        &self,
        prev: &PoseWithCovariance,
        reading: &WheelReading,
    ) -> Result<PoseWithCovariance, OdometryError> {
        reading.validate()?;
        self.validate()?;
        Ok(match self.covariance {
            CovarianceMode::ExactMoments => {
                let (mean, covariance) = exact_moments::propagate(
                    &self.wheel_step(reading),
                    &prev.mean,
                    &prev.covariance,
                );
                PoseWithCovariance { mean, covariance }
            }
            CovarianceMode::Linearised => {
                let f = self.jacobian_pose(&prev.mean, reading);
                let g = self.jacobian_input(&prev.mean, reading);
                let cov = f * prev.covariance * f.transpose()
                    + g * self.input_covariance(reading) * g.transpose();
                PoseWithCovariance {
                    mean: self.propagate(&prev.mean, reading),
                    covariance: 0.5 * (cov + cov.transpose()),
                }
            }
        })
    }

    /// The noise-free reading that best explains the motion from `prev` to `next` (inverse of
    /// the kinematics: Δθ from the heading change, `s` the projection of the displacement on
    /// the translation heading). Exact when the motion follows the model.
    pub fn reading_between(&self, prev: &Pose2, next: &Pose2) -> WheelReading {
        let d = relative_pose(prev, next);
        let phi = self.integration.heading_fraction() * d.z;
        let s = d.x * phi.cos() + d.y * phi.sin();
        let half = 0.5 * self.wheel_base * d.z;
        WheelReading::new(s + half, s - half)
    }
}

impl super::TwoTrackModel for DiffDrive {
    const FACTOR_NAME: &'static str = "diff_drive_odometry";

    fn wheel_noise(&self) -> (&WheelNoise, &WheelNoise) {
        (&self.noise_right, &self.noise_left)
    }

    fn factor_floor(&self) -> f64 {
        self.factor_floor
    }

    fn validate(&self) -> Result<(), OdometryError> {
        Self::validate(self)
    }

    fn increment(&self, reading: &WheelReading) -> Pose2 {
        Self::increment(self, reading)
    }

    fn increment_covariance(&self, reading: &WheelReading) -> Matrix3<f64> {
        Self::increment_covariance(self, reading)
    }

    fn reading_between(&self, prev: &Pose2, next: &Pose2) -> WheelReading {
        Self::reading_between(self, prev, next)
    }
}
