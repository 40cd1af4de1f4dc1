//! Factors over augmented states — sensor calibration estimated by the filter: an odometry
//! factor over `(pose_k, pose_k+1, scale)`, GNSS factors over `(pose, lever_arm)` and
//! `(pose, bias)`.
//!
//! The calibration variables are vectors (`Rn<1>` for a scale, `Rn<2>` for a planar lever arm)
//! under the key [`state_key`]`(name)`, the same key `estimate_fusion`'s `augment` config gives
//! the state of that name (`[estimator] augment = [{ name = "odom_scale", dim = 1, prior = [1.0],
//! sigma = [0.05] }]`), so a sensor and the estimator refer to it by name alone.
//!
//! - [`ScaledOdometryFactor`]: the odometry increment `Z = (dx, dy, dθ)` measured with a
//!   translation scale error: the true increment is `Z(s) = (s dx, s dy, dθ)`, and
//!   `r = Log(Z(s)⁻¹ X_k⁻¹ X_k+1)` (the between residual of `estimate_core::BetweenResidual`
//!   with the scaled measurement). With `E = Z(s)⁻¹ X_k⁻¹ X_k+1`: `∂r/∂δ_k+1 = J_r⁻¹(r)`,
//!   `∂r/∂δ_k = −J_r⁻¹(r) Ad(X_k+1⁻¹ X_k)` (as the between residual), and, since
//!   `Z(s + ε) = Z(s) Exp(ε w)` with `w = (R(dθ)ᵀ (dx, dy), 0)`,
//!   `∂r/∂s = −J_r⁻¹(r) Ad(E⁻¹) w` (derived here; checked against central differences).
//! - [`LeverArmGnssResidual`]: `r = t + R l − z` over `(X, l)`, `∂r/∂δ = [R | R S l]`
//!   (`S = [[0, −1], [1, 0]]`, as [`crate::gnss::lever_arm_se2`]), `∂r/∂l = R`.
//! - [`GnssBiasResidual`]: `r = h(X) + b − z` over `(X, b)` on SE(2), SE(3) or IMU states,
//!   `b` the coloured part of the GNSS error as a Gauss-Markov augmented state (`[estimator]
//!   augment = [{ name = "gnss_bias", ..., gauss_markov = { tau = 30.0 } }]`), `∂r/∂δ = ∂h/∂δ`,
//!   `∂r/∂b = I`.
//! - [`HeadingOffsetResidual`]: a yaw measured with a constant unknown offset `b`,
//!   `r = wrap(θ + b − z)` over `(X, b)`.
//!
//! The sensor plugins refer to these states by name: `diff_drive_odometry` (and the other
//! odometry plugins) `scale_state`, `gnss` `lever_arm_state` and `bias_state`, `heading`
//! `offset_state`; a name
//! the estimator does not declare is an [`AugmentedStateError`] ([`StateRef`]).
//!
//! # Example
//! ```
//! use estimate_core::{Diagonal, Factor, Key, Values};
//! use estimate_manifold::{LieGroup, Rn, SE2};
//! use estimate_sensors::augmented::{ScaledOdometryFactor, state_key};
//! use nalgebra::Vector1;
//!
//! let (x0, x1, s) = (Key::new('x', 0), Key::new('x', 1), state_key("odom_scale"));
//! // The wheels report 1 m; the true scale is 1.03.
//! let f = ScaledOdometryFactor::new(SE2::new(1.0, 0.0, 0.0), x0, x1, s,
//!     Box::new(Diagonal::from_sigmas(&[0.01, 0.01, 0.01])?))?;
//! let mut values = Values::new();
//! values.insert(x0, SE2::identity());
//! values.insert(x1, SE2::new(1.03, 0.0, 0.0));
//! values.insert(s, Rn::<1>::new(Vector1::new(1.03)));
//! assert!(f.evaluate(&values, false)?.residual.norm() < 1e-12);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use estimate_core::{
    Evaluation, Factor, FactorBuildError, FactorError, Key, NoiseModel, Residual2, RobustKernel,
    Values,
};
use estimate_manifold::{LieGroup, Rn, SE2};
use nalgebra::{DMatrix, DVector, Matrix2, SMatrix, SVector, Vector2, Vector3};

use core::marker::PhantomData;

use crate::gnss::{AntennaPose, lever_arm_se2};

/// The key of the augmented state `name`: symbol `a`, index the 64-bit FNV-1a hash of the name's
/// UTF-8 bytes (truncated to the key's 56 index bits) — the key `estimate_fusion`'s
/// `augmented_key` gives the same name.
#[must_use]
pub fn state_key(name: &str) -> Key {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0100_0000_01b3;
    let hash = name
        .bytes()
        .fold(OFFSET, |h, b| (h ^ u64::from(b)).wrapping_mul(PRIME));
    Key::new('a', hash)
}

/// A sensor's reference to an augmented state that the estimator does not hold as declared.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AugmentedStateError {
    /// No state of that name: the estimator has no `augment` entry for it (or is not a filter
    /// with augmented states).
    #[error(
        "sensor `{sensor}`: `{field} = \"{name}\"` names no state the estimator declares; add \
         `augment = [{{ name = \"{name}\", dim = {dim}, prior = [...], sigma = [...] }}]` to \
         [estimator] (type \"ekf\" or \"ukf\")"
    )]
    Undeclared {
        /// The sensor's id.
        sensor: String,
        /// Its config field (`scale_state`, `lever_arm_state`).
        field: String,
        /// The state's name.
        name: String,
        /// The dimension the sensor needs.
        dim: usize,
    },
    /// The state is declared with another dimension.
    #[error(
        "sensor `{sensor}`: `{field} = \"{name}\"` needs a state of dim = {expected}, but the \
         estimator declares `{name}` with dim = {found}"
    )]
    Dimension {
        /// The sensor's id.
        sensor: String,
        /// Its config field.
        field: String,
        /// The state's name.
        name: String,
        /// The dimension the sensor needs.
        expected: usize,
        /// The declared dimension.
        found: usize,
    },
}

/// A sensor's reference by name to an augmented `Rⁿ` state (`scale_state = "odom_scale"`),
/// resolved against the estimator's current values: the filter holds every declared state
/// from its construction (at its prior until a factor mentions it), so a name nobody declared
/// is reported at the sensor's first measurement.
///
/// ```
/// use estimate_core::Values;
/// use estimate_manifold::Rn;
/// use estimate_sensors::augmented::{AugmentedStateError, StateRef};
/// use nalgebra::Vector1;
///
/// let scale = StateRef::new("wheels", "scale_state", "odom_scale", 1);
/// let mut values = Values::new();
/// assert!(matches!(scale.current::<1>(&values), Err(AugmentedStateError::Undeclared { .. })));
/// values.insert(scale.key, Rn::<1>::new(Vector1::new(1.02)));
/// assert_eq!(scale.current::<1>(&values)?.0[0], 1.02);
/// # Ok::<(), AugmentedStateError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StateRef {
    /// The referring sensor's id.
    pub sensor: String,
    /// The config field naming the state.
    pub field: &'static str,
    /// The state's name.
    pub name: String,
    /// Its key, [`state_key`]`(name)`.
    pub key: Key,
    /// The dimension the sensor needs.
    pub dim: usize,
}

impl StateRef {
    /// The reference of sensor `sensor`'s field `field` to the `dim`-dimensional state `name`.
    #[must_use]
    pub fn new(sensor: &str, field: &'static str, name: &str, dim: usize) -> Self {
        Self {
            sensor: sensor.to_owned(),
            field,
            name: name.to_owned(),
            key: state_key(name),
            dim,
        }
    }

    /// The state's current value in `values` (the estimator's current estimate).
    ///
    /// # Errors
    /// [`AugmentedStateError::Undeclared`] when `values` has no such state,
    /// [`AugmentedStateError::Dimension`] when it has another dimension than `N`.
    pub fn current<'a, const N: usize>(
        &self,
        values: &'a Values,
    ) -> Result<&'a Rn<N>, AugmentedStateError> {
        let found = values
            .get_dyn(self.key)
            .map_err(|_| AugmentedStateError::Undeclared {
                sensor: self.sensor.clone(),
                field: self.field.to_owned(),
                name: self.name.clone(),
                dim: self.dim,
            })?
            .dim();
        values
            .get::<Rn<N>, N>(self.key)
            .map_err(|_| AugmentedStateError::Dimension {
                sensor: self.sensor.clone(),
                field: self.field.to_owned(),
                name: self.name.clone(),
                expected: N,
                found,
            })
    }
}

/// Wheel odometry with an estimated translation scale: `r = Log(Z(s)⁻¹ X_k⁻¹ X_k+1)`,
/// `Z(s) = (s dx, s dy, dθ)`, over the keys `[pose_k, pose_k+1, scale]`.
#[derive(Debug)]
pub struct ScaledOdometryFactor {
    measured: SE2,
    keys: [Key; 3],
    noise: Box<dyn NoiseModel>,
    robust: Option<Box<dyn RobustKernel>>,
}

impl ScaledOdometryFactor {
    /// The factor of the measured increment `measured` between poses `from` and `to`, with the
    /// scale state `scale` (an `Rn<1>`) and the increment's noise (3-dimensional).
    ///
    /// # Errors
    /// [`FactorBuildError::NoiseDimension`] when the noise is not 3-dimensional,
    /// [`FactorBuildError::DuplicateKey`] when two keys coincide.
    pub fn new(
        measured: SE2,
        from: Key,
        to: Key,
        scale: Key,
        noise: Box<dyn NoiseModel>,
    ) -> Result<Self, FactorBuildError> {
        let name = "odometry_scaled";
        if noise.dim() != 3 {
            return Err(FactorBuildError::NoiseDimension {
                factor: name.into(),
                residual: 3,
                noise: noise.dim(),
            });
        }
        for (a, b) in [(from, to), (from, scale), (to, scale)] {
            if a == b {
                return Err(FactorBuildError::DuplicateKey {
                    factor: name.into(),
                    key: a,
                });
            }
        }
        Ok(Self {
            measured,
            keys: [from, to, scale],
            noise,
            robust: None,
        })
    }

    /// The same factor with a robust kernel.
    #[must_use]
    pub fn with_robust(mut self, kernel: Box<dyn RobustKernel>) -> Self {
        self.robust = Some(kernel);
        self
    }

    /// The measured increment at scale `s`, `Z(s) = (s dx, s dy, dθ)`.
    #[must_use]
    pub fn scaled(&self, s: f64) -> SE2 {
        let t = self.measured.translation() * s;
        SE2::new(t.x, t.y, self.measured.theta())
    }

    /// The residual and the three Jacobians at `(a, b, s)`.
    #[must_use]
    pub fn residual_and_jacobians(
        &self,
        a: &SE2,
        b: &SE2,
        s: f64,
    ) -> (Vector3<f64>, [SMatrix<f64, 3, 3>; 2], Vector3<f64>) {
        let e = self.scaled(s).between(&a.between(b));
        let r = e.log();
        let jr_inv = SE2::right_jacobian_inv(&r);
        let j_a = -jr_inv * b.between(a).adjoint();
        let rt = self.measured.rotation().matrix().transpose() * self.measured.translation();
        let w = Vector3::new(rt.x, rt.y, 0.0);
        let j_s = -jr_inv * e.inverse().adjoint() * w;
        (r, [j_a, jr_inv], j_s)
    }
}

impl Factor for ScaledOdometryFactor {
    fn name(&self) -> &str {
        "odometry_scaled"
    }

    fn keys(&self) -> &[Key] {
        &self.keys
    }

    fn dim(&self) -> usize {
        3
    }

    fn noise(&self) -> &dyn NoiseModel {
        self.noise.as_ref()
    }

    fn robust(&self) -> Option<&dyn RobustKernel> {
        self.robust.as_deref()
    }

    fn evaluate(&self, values: &Values, jacobians: bool) -> Result<Evaluation, FactorError> {
        let a: &SE2 = values.get(self.keys[0])?;
        let b: &SE2 = values.get(self.keys[1])?;
        let s: &Rn<1> = values.get(self.keys[2])?;
        let (r, [j_a, j_b], j_s) = self.residual_and_jacobians(a, b, s.0[0]);
        let dyn3 = |m: &SMatrix<f64, 3, 3>| DMatrix::from_fn(3, 3, |i, j| m[(i, j)]);
        Ok(Evaluation {
            residual: DVector::from_column_slice(r.as_slice()),
            jacobians: if jacobians {
                vec![
                    dyn3(&j_a),
                    dyn3(&j_b),
                    DMatrix::from_column_slice(3, 1, j_s.as_slice()),
                ]
            } else {
                Vec::new()
            },
        })
    }
}

/// A GNSS fix on an SE(2) pose with the antenna's lever arm an estimated `Rn<2>` state:
/// `r = t + R l − z`; wrap it in a [`BinaryFactor`](estimate_core::BinaryFactor) over
/// `(pose, lever_arm)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeverArmGnssResidual {
    /// The measured antenna position in ENU [m].
    pub z: Vector2<f64>,
}

impl Residual2<3, 2, 2> for LeverArmGnssResidual {
    type A = SE2;
    type B = Rn<2>;

    fn name(&self) -> &str {
        "gnss_lever_arm"
    }

    fn residual(&self, pose: &SE2, lever: &Rn<2>) -> SVector<f64, 2> {
        lever_arm_se2(pose, &lever.0).0 - self.z
    }

    fn jacobians(
        &self,
        pose: &SE2,
        lever: &Rn<2>,
    ) -> Option<(SMatrix<f64, 2, 3>, SMatrix<f64, 2, 2>)> {
        let r: Matrix2<f64> = pose.rotation().matrix();
        Some((lever_arm_se2(pose, &lever.0).1, r))
    }
}

/// A GNSS fix whose coloured error is an estimated `Rn<M>` state `b` (a Gauss-Markov
/// augmented state, the shaping filter of the error): `z = h(X) + b + v` with white `v`,
/// `r = h(X) + b − z` over `(X, b)`, `h` the antenna position of [`AntennaPose`]
/// ([`antenna_after`](AntennaPose::antenna_after) the fix's offset `dt` from the state's
/// stamp), `∂r/∂δ = ∂h/∂δ`, `∂r/∂b = I`; wrap it in a
/// [`BinaryFactor`](estimate_core::BinaryFactor) over `(pose, bias)` (the `gnss` sensor's
/// `bias_state`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssBiasResidual<X, const D: usize, const M: usize> {
    /// The measured antenna position in ENU [m].
    pub z: SVector<f64, M>,
    /// The antenna's offset in the body frame [m].
    pub lever: SVector<f64, M>,
    /// The fix's stamp minus the state's [s] (0 unless the state has a velocity).
    pub dt: f64,
    _pose: PhantomData<fn() -> X>,
}

impl<X, const D: usize, const M: usize> GnssBiasResidual<X, D, M> {
    /// The residual of fix `z` of an antenna at body offset `lever`, taken `dt` seconds after
    /// the state's stamp.
    #[must_use]
    pub fn new(z: SVector<f64, M>, lever: SVector<f64, M>, dt: f64) -> Self {
        Self {
            z,
            lever,
            dt,
            _pose: PhantomData,
        }
    }
}

impl<X, const D: usize, const M: usize> Residual2<D, M, M> for GnssBiasResidual<X, D, M>
where
    X: AntennaPose<D, M> + core::fmt::Debug,
{
    type A = X;
    type B = Rn<M>;

    fn name(&self) -> &str {
        "gnss_bias"
    }

    fn residual(&self, pose: &X, bias: &Rn<M>) -> SVector<f64, M> {
        pose.antenna_after(&self.lever, self.dt).0 + bias.0 - self.z
    }

    fn jacobians(
        &self,
        pose: &X,
        _bias: &Rn<M>,
    ) -> Option<(SMatrix<f64, M, D>, SMatrix<f64, M, M>)> {
        Some((
            pose.antenna_after(&self.lever, self.dt).1,
            SMatrix::<f64, M, M>::identity(),
        ))
    }
}

/// A heading measured with an unknown constant offset (an IMU whose yaw reference is not ENU
/// north-east, a compass with an unknown declination), the offset an estimated `Rn<1>` state:
/// `r = wrap(θ + b − z)`, `∂r/∂δ = [0, 0, 1]`, `∂r/∂b = 1`; wrap it in a
/// [`BinaryFactor`](estimate_core::BinaryFactor) over `(pose, offset)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingOffsetResidual {
    /// The measured yaw [rad] in the sensor's (offset) reference.
    pub z: f64,
}

impl Residual2<3, 1, 1> for HeadingOffsetResidual {
    type A = SE2;
    type B = Rn<1>;

    fn name(&self) -> &str {
        "heading_offset"
    }

    fn residual(&self, pose: &SE2, offset: &Rn<1>) -> SVector<f64, 1> {
        SVector::<f64, 1>::new(crate::heading::wrap_angle(
            pose.theta() + offset.0[0] - self.z,
        ))
    }

    fn jacobians(
        &self,
        _pose: &SE2,
        _offset: &Rn<1>,
    ) -> Option<(SMatrix<f64, 1, 3>, SMatrix<f64, 1, 1>)> {
        Some((
            SMatrix::<f64, 1, 3>::new(0.0, 0.0, 1.0),
            SMatrix::<f64, 1, 1>::new(1.0),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use estimate_core::{BinaryFactor, Diagonal};
    use estimate_manifold::DynManifold;
    use nalgebra::Vector1;

    /// Central differences of `f.evaluate` over the right perturbation of each key.
    fn numerical(f: &dyn Factor, values: &Values) -> Vec<DMatrix<f64>> {
        let h = 1e-6;
        f.keys()
            .iter()
            .map(|k| {
                let base = values.get_dyn(*k).map(DynManifold::clone_box);
                let base = base.unwrap_or_else(|e| panic!("{e}"));
                let d = base.dim();
                let mut j = DMatrix::zeros(f.dim(), d);
                for c in 0..d {
                    let mut col = DVector::zeros(f.dim());
                    for (sign, scale) in [(1.0, 0.5 / h), (-1.0, -0.5 / h)] {
                        let mut v = values.clone();
                        let mut x = base.clone();
                        let mut step = vec![0.0; d];
                        step[c] = sign * h;
                        x.plus_assign(&step).unwrap_or_else(|e| panic!("{e}"));
                        v.insert_dyn(*k, x);
                        let r = f.evaluate(&v, false).unwrap_or_else(|e| panic!("{e}"));
                        col += r.residual * scale;
                    }
                    j.set_column(c, &col);
                }
                j
            })
            .collect()
    }

    #[test]
    fn analytic_jacobians_match_central_differences() {
        let noise =
            || Box::new(Diagonal::from_sigmas(&[0.1, 0.1, 0.05]).unwrap_or_else(|e| panic!("{e}")));
        let (x0, x1, s, l) = (
            Key::new('x', 0),
            Key::new('x', 1),
            state_key("odom_scale"),
            state_key("gnss_lever_arm"),
        );
        let mut values = Values::new();
        values.insert(x0, SE2::new(0.3, -0.2, 0.7));
        values.insert(x1, SE2::new(1.4, 0.5, 1.1));
        values.insert(s, Rn::<1>::new(Vector1::new(0.97)));
        values.insert(l, Rn::<2>::new(Vector2::new(0.4, -0.25)));
        let odo = ScaledOdometryFactor::new(SE2::new(1.1, 0.3, 0.35), x0, x1, s, noise())
            .unwrap_or_else(|e| panic!("{e}"));
        let gnss_noise =
            Box::new(Diagonal::from_sigmas(&[0.5, 0.5]).unwrap_or_else(|e| panic!("{e}")));
        let gnss = BinaryFactor::new(
            LeverArmGnssResidual {
                z: Vector2::new(1.0, 2.0),
            },
            x1,
            l,
            gnss_noise,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let b = state_key("imu_yaw_offset");
        values.insert(b, Rn::<1>::new(Vector1::new(3.0)));
        let heading_noise =
            Box::new(Diagonal::from_sigmas(&[0.1]).unwrap_or_else(|e| panic!("{e}")));
        // θ + b − z = 1.1 + 3.0 + 2.0: across the seam.
        let heading = BinaryFactor::new(HeadingOffsetResidual { z: -2.0 }, x1, b, heading_noise)
            .unwrap_or_else(|e| panic!("{e}"));
        let r = heading
            .evaluate(&values, false)
            .unwrap_or_else(|e| panic!("{e}"));
        assert!((r.residual[0] - (6.1 - 2.0 * core::f64::consts::PI)).abs() < 1e-12);
        // The coloured GNSS error as a state, on SE(2) and on SE(3) with a lever arm.
        let (gb2, gb3, x3) = (
            state_key("gnss_bias"),
            state_key("gnss_bias_3d"),
            Key::new('x', 3),
        );
        values.insert(gb2, Rn::<2>::new(Vector2::new(0.3, -0.45)));
        values.insert(gb3, Rn::<3>::new(Vector3::new(-0.2, 0.1, 0.6)));
        values.insert(
            x3,
            estimate_manifold::SE3::exp(&nalgebra::Vector6::new(0.4, -1.2, 0.3, 0.2, -0.5, 0.9)),
        );
        let bias2 = BinaryFactor::new(
            GnssBiasResidual::<SE2, 3, 2>::new(
                Vector2::new(1.0, 2.0),
                Vector2::new(0.4, -0.3),
                0.0,
            ),
            x1,
            gb2,
            Box::new(Diagonal::from_sigmas(&[0.1, 0.1]).unwrap_or_else(|e| panic!("{e}"))),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let bias3 = BinaryFactor::new(
            GnssBiasResidual::<estimate_manifold::SE3, 6, 3>::new(
                Vector3::new(1.0, 2.0, 0.5),
                Vector3::new(0.4, -0.3, 0.8),
                0.0,
            ),
            x3,
            gb3,
            Box::new(Diagonal::from_sigmas(&[0.1, 0.1, 0.2]).unwrap_or_else(|e| panic!("{e}"))),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        // r = h(X) + b − z.
        let pose: &SE2 = values.get(x1).unwrap_or_else(|e| panic!("{e}"));
        let expected = lever_arm_se2(pose, &Vector2::new(0.4, -0.3)).0 + Vector2::new(0.3, -0.45)
            - Vector2::new(1.0, 2.0);
        let r = bias2
            .evaluate(&values, false)
            .unwrap_or_else(|e| panic!("{e}"));
        assert!((r.residual[0] - expected.x).abs() < 1e-12);
        assert!((r.residual[1] - expected.y).abs() < 1e-12);
        for f in [&odo as &dyn Factor, &gnss, &heading, &bias2, &bias3] {
            let analytic = f.evaluate(&values, true).unwrap_or_else(|e| panic!("{e}"));
            for (a, n) in analytic.jacobians.iter().zip(numerical(f, &values)) {
                assert!((a - &n).amax() < 1e-7, "{}: {a} vs {n}", f.name());
            }
        }
    }

    #[test]
    fn the_key_matches_the_fusion_convention() {
        // FNV-1a of "a" is 0xaf63dc4c8601ec8c; the key keeps its low 56 bits.
        assert_eq!(state_key("a").index(), 0xaf63dc4c8601ec8c & ((1 << 56) - 1));
        assert_eq!(state_key("a").symbol(), 'a');
    }
}
