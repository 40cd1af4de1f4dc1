//! The `se2_initial_pose` sensor: a prior `N(pose, diag(σ²))` on the SE(2) state of the first
//! measurement on a channel — how a pipeline states a known start pose (here, for the
//! Labyrinth run, the heading the UWB ranges cannot give a robot standing still).

use estimate::core::{
    BuildContext, ConfigError, Diagonal, Measurement, PriorResidual, Sensor, SensorConfig,
    SensorContext, SensorError, SensorOutput, UnaryFactor, submit_plugin, typetag,
};
use estimate::manifold::{Erased, SE2};
use serde::{Deserialize, Serialize};

/// Config of the `se2_initial_pose` sensor.
///
/// ```toml
/// [[sensors]]
/// type = "se2_initial_pose"
/// id = "start"
/// channel = "wheels"              # the first measurement on it gets the prior
/// pose = [1.18, 1.18, -3.12]     # x (m), y (m), θ (rad)
/// sigmas = [1.0, 1.0, 0.3]
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialPoseConfig {
    /// Sensor id.
    pub id: String,
    /// The channel whose first measurement's state gets the prior (any payload type).
    pub channel: String,
    /// The prior mean `(x, y, θ)`.
    pub pose: [f64; 3],
    /// The prior standard deviations `(σx, σy, σθ)`, in the tangent space at the mean.
    pub sigmas: [f64; 3],
}

struct InitialPose {
    config: InitialPoseConfig,
    done: bool,
}

impl Sensor for InitialPose {
    fn id(&self) -> &str {
        &self.config.id
    }

    fn accepts(&self, m: &Measurement) -> bool {
        !self.done && m.channel == self.config.channel
    }

    fn process(
        &mut self,
        m: &Measurement,
        ctx: &mut SensorContext<'_>,
    ) -> Result<SensorOutput, SensorError> {
        self.done = true;
        let [x, y, theta] = self.config.pose;
        let mean = SE2::new(x, y, theta);
        let key = ctx.state_at(m.stamp);
        let fail = |e: &dyn core::fmt::Display| {
            SensorError::Failed(format!("sensor `{}`: {e}", self.config.id))
        };
        let noise = Diagonal::from_sigmas(&self.config.sigmas).map_err(|e| fail(&e))?;
        let factor = UnaryFactor::new(
            PriorResidual::new(mean).with_name("se2_initial_pose"),
            key,
            Box::new(noise),
        )
        .map_err(|e| fail(&e))?;
        let mut out = SensorOutput::new().with_factor(factor);
        if !ctx.current().contains(key) {
            out = out.with_initial(key, Box::new(Erased(mean)));
        }
        Ok(out)
    }
}

#[typetag::serde(name = "se2_initial_pose")]
impl SensorConfig for InitialPoseConfig {
    fn id(&self) -> &str {
        &self.id
    }

    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        if !self.pose.iter().all(|v| v.is_finite()) {
            return Err(ctx.invalid("pose", "three finite numbers [x, y, theta]"));
        }
        if !self.sigmas.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(ctx.invalid("sigmas", "three finite positive standard deviations"));
        }
        Ok(Box::new(InitialPose {
            config: self.clone(),
            done: false,
        }))
    }

    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    sensor,
    InitialPoseConfig,
    "A prior N(pose, diag(sigma²)) on the SE(2) state of the first measurement on a channel (known start pose)",
    example = InitialPoseConfig {
        id: "start".into(),
        channel: "wheels".into(),
        pose: [1.18, 1.18, -3.12],
        sigmas: [1.0, 1.0, 0.3],
    }
);
