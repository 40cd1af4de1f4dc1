//! Skid-steer (tracked) odometry from the track displacements (Balakirsky et al., eq. 5).
//!
//! Eq. 5 as printed: `x += ½(U_l + U_r) cos φ`, `y += ½(U_l + U_r) sin φ`,
//! `φ += atan((U_l − U_r)/ℓ)`. USARSim's frame is Unreal's left-handed one (x forward, y right,
//! yaw positive clockwise seen from above), where a faster *left* track turns the vehicle to the
//! right, i.e. positive φ. In this crate's frame (x forward, y left, z up, θ positive
//! counter-clockwise: a left turn increases θ) the same physics reads
//! `θ += atan((U_r − U_l)/ℓ)`: a faster right track turns left. That is what is implemented
//! (tested: `U_r > U_l` gives a left turn with positive θ and positive y).
//!
//! The translation is taken along the heading at the start of the step, as printed. `ℓ` is the
//! *effective* track separation (larger than the geometric one on high-friction ground, which
//! is how skid is usually absorbed); calibrate it with [`super::calibration`]. The covariance is
//! first-order (`F P Fᵀ + G Q Gᵀ`): the `atan` rules out the closed-form moments of the
//! differential drive.

use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector3};
use serde::{Deserialize, Serialize};

use super::diff_drive::WheelReading;
use super::{OdometryError, Pose2, PoseWithCovariance, WheelNoise, check_positive, relative_pose};

/// A skid-steer odometry model; readings are [`WheelReading`]s of the track displacements
/// (`right` = U_r, `left` = U_l).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SkidSteer {
    /// Effective track separation ℓ (m).
    pub track: f64,
    /// Noise of the right track displacement.
    pub noise_right: WheelNoise,
    /// Noise of the left track displacement.
    pub noise_left: WheelNoise,
    /// Standard deviation added to each tangent component of the between factor's noise
    /// (see [`super::between_factor`]).
    #[serde(default = "super::default_factor_floor")]
    pub factor_floor: f64,
}

impl SkidSteer {
    /// A model with effective track separation `track` (m) and default noise.
    pub fn new(track: f64) -> Result<Self, OdometryError> {
        Ok(Self {
            track: check_positive("track", track)?,
            noise_right: WheelNoise::default(),
            noise_left: WheelNoise::default(),
            factor_floor: super::DEFAULT_FACTOR_FLOOR,
        })
    }

    /// Sets the same noise on both tracks.
    pub fn with_noise(mut self, noise: WheelNoise) -> Self {
        self.noise_right = noise;
        self.noise_left = noise;
        self
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), OdometryError> {
        check_positive("track", self.track)?;
        super::check_noise("factor_floor", self.factor_floor)?;
        self.noise_right.validate()?;
        self.noise_left.validate()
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

    /// The new pose (eq. 5 in a left-turn-positive frame).
    pub fn propagate(&self, prev: &Pose2, reading: &WheelReading) -> Pose2 {
        let s = 0.5 * (reading.right + reading.left);
        let dth = ((reading.right - reading.left) / self.track).atan();
        Vector3::new(
            prev.x + s * prev.z.cos(),
            prev.y + s * prev.z.sin(),
            prev.z + dth,
        )
    }

    /// The increment in the previous pose's frame.
    pub fn increment(&self, reading: &WheelReading) -> Pose2 {
        self.propagate(&Vector3::zeros(), reading)
    }

    /// ∂P_k/∂P_{k-1}.
    pub fn jacobian_pose(&self, prev: &Pose2, reading: &WheelReading) -> Matrix3<f64> {
        let s = 0.5 * (reading.right + reading.left);
        let (sn, cs) = prev.z.sin_cos();
        Matrix3::new(1.0, 0.0, -s * sn, 0.0, 1.0, s * cs, 0.0, 0.0, 1.0)
    }

    /// ∂P_k/∂(U_r, U_l).
    pub fn jacobian_input(&self, prev: &Pose2, reading: &WheelReading) -> Matrix3x2<f64> {
        let l = self.track;
        let u = (reading.right - reading.left) / l;
        let datan = 1.0 / (l * (1.0 + u * u));
        let (sn, cs) = prev.z.sin_cos();
        Matrix3x2::new(0.5 * cs, 0.5 * cs, 0.5 * sn, 0.5 * sn, datan, -datan)
    }

    /// First-order covariance of the increment in the previous pose's frame, `G Q Gᵀ`.
    pub fn increment_covariance(&self, reading: &WheelReading) -> Matrix3<f64> {
        let g = self.jacobian_input(&Vector3::zeros(), reading);
        g * self.input_covariance(reading) * g.transpose()
    }

    /// The new pose and its first-order covariance `F Σ Fᵀ + G Q Gᵀ`.
    pub fn propagate_with_covariance(
        &self,
        prev: &PoseWithCovariance,
        reading: &WheelReading,
    ) -> Result<PoseWithCovariance, OdometryError> {
        reading.validate()?;
        self.validate()?;
        let f = self.jacobian_pose(&prev.mean, reading);
        let g = self.jacobian_input(&prev.mean, reading);
        let cov = f * prev.covariance * f.transpose()
            + g * self.input_covariance(reading) * g.transpose();
        Ok(PoseWithCovariance {
            mean: self.propagate(&prev.mean, reading),
            covariance: 0.5 * (cov + cov.transpose()),
        })
    }

    /// The noise-free track displacements for the motion `prev → next`:
    /// `U_r − U_l = ℓ tan Δθ`, `½(U_r + U_l)` the forward displacement. Exact for motions that
    /// follow the model (|Δθ| < π/2).
    pub fn reading_between(&self, prev: &Pose2, next: &Pose2) -> WheelReading {
        let d = relative_pose(prev, next);
        let diff = self.track * d.z.tan();
        WheelReading::new(d.x + 0.5 * diff, d.x - 0.5 * diff)
    }
}

impl super::TwoTrackModel for SkidSteer {
    const FACTOR_NAME: &'static str = "skid_steer_odometry";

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
