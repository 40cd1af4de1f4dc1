//! Systematic calibration of a differential drive: the two wheel radii and the wheel base from a
//! driven path against ground truth, by linear least squares on the per-step increments.
//!
//! With encoder rotations `φ_r, φ_l` (rad) over a step, the wheel displacements are `r_R φ_r`
//! and `r_L φ_l`, so (midpoint model, [`super::diff_drive`]) the forward distance
//! `s = ½ r_R φ_r + ½ r_L φ_l` is *linear* in `(r_R, r_L)` and the rotation
//! `Δθ = (r_R φ_r − r_L φ_l)/b` is linear in `1/b` once the radii are known. The ground-truth
//! increments give `Δθ_k` and `s_k = Δx_k cos(Δθ_k/2) + Δy_k sin(Δθ_k/2)` (the inverse of the
//! midpoint kinematics). Two linear least-squares problems follow: first `(r_R, r_L)` from the
//! `s_k`, then `1/b` from the `Δθ_k`.

use nalgebra::{Matrix2, Vector2};

use super::{OdometryError, Pose2, relative_pose};

/// Encoder rotations of one step (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncoderStep {
    /// Right wheel rotation φ_r (rad).
    pub right: f64,
    /// Left wheel rotation φ_l (rad).
    pub left: f64,
}

/// Calibrated differential-drive geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiffDriveCalibration {
    /// Right wheel radius r_R (m).
    pub radius_right: f64,
    /// Left wheel radius r_L (m).
    pub radius_left: f64,
    /// Wheel base b (m).
    pub wheel_base: f64,
}

/// Fits `(r_R, r_L, b)` from the ground-truth poses `truth` (`n + 1` of them) and the encoder
/// rotations of the `n` steps between them.
pub fn calibrate_diff_drive(
    truth: &[Pose2],
    encoders: &[EncoderStep],
) -> Result<DiffDriveCalibration, OdometryError> {
    if truth.len() != encoders.len() + 1 {
        return Err(OdometryError::Degenerate(format!(
            "{} poses for {} encoder steps (need one more pose than steps)",
            truth.len(),
            encoders.len()
        )));
    }
    let mut ata = Matrix2::zeros();
    let mut atb = Vector2::zeros();
    let mut incs = Vec::with_capacity(encoders.len());
    for (w, e) in truth.windows(2).zip(encoders) {
        let d = relative_pose(&w[0], &w[1]);
        let half = 0.5 * d.z;
        let s = d.x * half.cos() + d.y * half.sin();
        let row = Vector2::new(0.5 * e.right, 0.5 * e.left);
        ata += row * row.transpose();
        atb += row * s;
        incs.push(d.z);
    }
    let scale = ata.norm();
    if !scale.is_finite() || scale <= 0.0 || ata.determinant().abs() <= 1e-12 * scale * scale {
        return Err(OdometryError::Degenerate(
            "the path does not separate the two wheel radii (drive with different wheel rotations)"
                .into(),
        ));
    }
    let radii = ata.try_inverse().ok_or_else(|| {
        OdometryError::Degenerate("singular normal equations for the radii".into())
    })? * atb;
    let (rr, rl) = (radii.x, radii.y);
    let (mut uu, mut ut) = (0.0, 0.0);
    for (e, dth) in encoders.iter().zip(&incs) {
        let u = rr * e.right - rl * e.left;
        uu += u * u;
        ut += u * dth;
    }
    if !ut.is_finite() || ut == 0.0 || uu.is_nan() || uu <= 0.0 {
        return Err(OdometryError::Degenerate(
            "the path has no rotation: the wheel base is unobservable".into(),
        ));
    }
    let wheel_base = uu / ut;
    if rr.is_nan()
        || rl.is_nan()
        || rr <= 0.0
        || rl <= 0.0
        || wheel_base.is_nan()
        || wheel_base <= 0.0
    {
        return Err(OdometryError::Degenerate(format!(
            "non-physical fit r_R = {rr}, r_L = {rl}, b = {wheel_base}"
        )));
    }
    Ok(DiffDriveCalibration {
        radius_right: rr,
        radius_left: rl,
        wheel_base,
    })
}
