//! The `constant_velocity` motion-model plugin.
//!
//! For every new state `X₂` the runner hands the model its predecessor `X₁`; with the state
//! before that, `X₀`, the model adds a [`ConstantVelocityFactor`] on `(X₀, X₁, X₂)` and the
//! extrapolated initial guess for `X₂`. With only one predecessor it adds no factor and guesses
//! `X₂ = X₁`.

use estimate_core::{
    BuildContext, ConfigError, Key, MotionConfig, MotionModel, SensorContext, SensorError,
    SensorOutput, submit_plugin,
};
use estimate_manifold::{Erased, SE2};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::constant_velocity_factor::ConstantVelocityFactor;

/// Config of the `constant_velocity` motion model.
///
/// ```toml
/// [motion]
/// type = "constant_velocity"
/// accel_psd = [0.5, 0.1, 0.2]   # white body acceleration PSD (q_x, q_y, q_ω): m²/s³, m²/s³, rad²/s³
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstantVelocityConfig {
    /// White body-frame acceleration PSD `(q_x, q_y, q_ω)`; all must be > 0.
    pub accel_psd: [f64; 3],
}

/// The runtime constant-velocity motion model.
#[derive(Debug, Clone)]
pub struct ConstantVelocityMotion {
    accel_psd: Vector3<f64>,
}

impl ConstantVelocityMotion {
    /// The model with acceleration PSD `accel_psd`.
    pub fn new(accel_psd: Vector3<f64>) -> Self {
        Self { accel_psd }
    }
}

#[typetag::serde(name = "constant_velocity")]
impl MotionConfig for ConstantVelocityConfig {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn MotionModel>, ConfigError> {
        if self.accel_psd.iter().any(|q| !q.is_finite() || *q <= 0.0) {
            return Err(ctx.invalid(
                "accel_psd",
                "three finite positive numbers [q_x, q_y, q_omega]",
            ));
        }
        Ok(Box::new(ConstantVelocityMotion::new(Vector3::from(
            self.accel_psd,
        ))))
    }
    fn clone_box(&self) -> Box<dyn MotionConfig> {
        Box::new(self.clone())
    }
}

impl MotionModel for ConstantVelocityMotion {
    fn factors(
        &mut self,
        from: (f64, Key),
        to: (f64, Key),
        ctx: &SensorContext<'_>,
    ) -> Result<SensorOutput, SensorError> {
        let mut out = SensorOutput::new();
        let current = ctx.current();
        let x1 = current.get::<SE2, 3>(from.1).ok().copied();
        let Some((t0, k0)) = ctx.state_before(from.0) else {
            if let Some(x1) = x1 {
                out = out.with_initial(to.1, Box::new(Erased(x1)));
            }
            return Ok(out);
        };
        let (dt1, dt2) = (from.0 - t0, to.0 - from.0);
        let factor = ConstantVelocityFactor::new([k0, from.1, to.1], dt1, dt2, &self.accel_psd)
            .map_err(|e| SensorError::Failed(format!("constant_velocity: {e}")))?;
        out = out.with_factor(factor);
        match (current.get::<SE2, 3>(k0).ok(), x1) {
            (Some(x0), Some(x1)) => {
                let guess = ConstantVelocityFactor::extrapolate(x0, &x1, dt1, dt2);
                out = out.with_initial(to.1, Box::new(Erased(guess)));
            }
            (None, Some(x1)) => out = out.with_initial(to.1, Box::new(Erased(x1))),
            _ => {}
        }
        Ok(out)
    }
}

submit_plugin!(
    motion,
    ConstantVelocityConfig,
    "Constant-velocity prior on consecutive SE(2) states (white body acceleration)",
    example = ConstantVelocityConfig {
        accel_psd: [0.5, 0.1, 0.2]
    }
);
