//! The `uwb_range` sensor: each [`UwbRange`] on its channel becomes a unary
//! [`UwbRangeResidual`] factor on the SE(2) state at the measurement's stamp.

use std::collections::BTreeMap;

use estimate::core::{
    BuildContext, ConfigError, Isotropic, Measurement, RobustConfig, RobustKernel, Sensor,
    SensorConfig, SensorContext, SensorError, SensorOutput, UnaryFactor, submit_plugin, typetag,
};
use estimate::manifold::{Erased, LieGroup, SE2};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::range::{UwbRange, UwbRangeResidual};

/// An outlier gate on the range residual at the estimator's current estimate of the state.
///
/// A range whose innovation `|‖p(X̂) − a‖ − d|` exceeds `max_residual` is dropped (no factor).
/// The gate stays open (accepts everything) for the first `after` ranges, so a filter started
/// far from the truth can converge before the gate bites; it is also open for a state the
/// estimator has no value for yet.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangeGate {
    /// The largest accepted innovation (m).
    pub max_residual: f64,
    /// How many ranges are accepted ungated first.
    #[serde(default)]
    pub after: usize,
}

/// Config of the `uwb_range` sensor.
///
/// ```toml
/// [[sensors]]
/// type = "uwb_range"
/// id = "uwb"                       # channel defaults to the id
/// anchors = { 105 = [-0.02, -0.01, 0.0], 107 = [-0.02, 2.365, 0.0] }   # [x, y] or [x, y, z]
/// sigma = 0.1                      # m; default: the log's reported variance
/// lever_arm = [0.0, 0.0, 0.0]      # tag in the body frame (z = tag height)
/// gate = { max_residual = 1.0, after = 20 }
/// robust = { kind = "huber", param = 1.345 }
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UwbRangeConfig {
    /// Sensor id.
    pub id: String,
    /// Input channel of the [`UwbRange`] payloads (defaults to the id).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// Anchor id → position `[x, y]` or `[x, y, z]` (m) in the navigation frame.
    pub anchors: BTreeMap<String, Vec<f64>>,
    /// Range standard deviation (m); when absent, the payload's variance is used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// The tag's position in the body frame (m) (`z` is the tag height above the state plane).
    #[serde(default)]
    pub lever_arm: [f64; 3],
    /// Outlier gate, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gate: Option<RangeGate>,
    /// Robust kernel on the range factor, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robust: Option<RobustConfig>,
}

impl UwbRangeConfig {
    /// The anchor positions, each padded to 3-D (z = 0), checked: at least one anchor, two or
    /// three finite coordinates each.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming `anchors.<id>`.
    pub fn anchor_positions(
        &self,
        ctx: &BuildContext,
    ) -> Result<BTreeMap<String, Vector3<f64>>, ConfigError> {
        if self.anchors.is_empty() {
            return Err(ctx.invalid("anchors", "at least one anchor `id = [x, y, z]`"));
        }
        let mut out = BTreeMap::new();
        for (id, p) in &self.anchors {
            let ok = (p.len() == 2 || p.len() == 3) && p.iter().all(|v| v.is_finite());
            if !ok {
                return Err(ctx.invalid(
                    &format!("anchors.{id}"),
                    format!("[x, y] or [x, y, z] of finite numbers, got {p:?}"),
                ));
            }
            let z = p.get(2).copied().unwrap_or(0.0);
            out.insert(id.clone(), Vector3::new(p[0], p[1], z));
        }
        Ok(out)
    }
}

/// The runtime sensor.
struct UwbRangeSensor {
    id: String,
    channel: String,
    anchors: BTreeMap<String, Vector3<f64>>,
    sigma: Option<f64>,
    lever: Vector3<f64>,
    gate: Option<RangeGate>,
    robust: Option<RobustConfig>,
    seen: usize,
}

impl UwbRangeSensor {
    fn sigma(&self, m: &Measurement, range: &UwbRange) -> Result<f64, SensorError> {
        match (self.sigma, range.variance) {
            (Some(s), _) => Ok(s),
            (None, Some(v)) if v.is_finite() && v > 0.0 => Ok(v.sqrt()),
            (None, Some(v)) => Err(SensorError::data(
                &m.origin,
                format!(
                    "sensor `{}`: the range variance {v} is not positive and the sensor has no `sigma`",
                    self.id
                ),
            )),
            (None, None) => Err(SensorError::data(
                &m.origin,
                format!(
                    "sensor `{}`: the range carries no variance; set `sigma` in the sensor's config",
                    self.id
                ),
            )),
        }
    }

    fn kernel(&self) -> Result<Option<Box<dyn RobustKernel>>, SensorError> {
        self.robust
            .map(|r| r.build())
            .transpose()
            .map_err(|e| SensorError::Failed(format!("sensor `{}`: {e}", self.id)))
    }
}

impl Sensor for UwbRangeSensor {
    fn id(&self) -> &str {
        &self.id
    }

    fn accepts(&self, m: &Measurement) -> bool {
        m.channel == self.channel && m.payload.is::<UwbRange>()
    }

    fn process(
        &mut self,
        m: &Measurement,
        ctx: &mut SensorContext<'_>,
    ) -> Result<SensorOutput, SensorError> {
        let range = m.payload_as::<UwbRange>().ok_or_else(|| {
            SensorError::data(
                &m.origin,
                format!(
                    "sensor `{}` expects a UwbRange payload, got {}",
                    self.id,
                    m.payload.type_name()
                ),
            )
        })?;
        let anchor = *self.anchors.get(&range.anchor).ok_or_else(|| {
            SensorError::data(
                &m.origin,
                format!(
                    "sensor `{}`: anchor `{}` is not in its `anchors` table (known: {})",
                    self.id,
                    range.anchor,
                    self.anchors.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            )
        })?;
        if !range.range.is_finite() || range.range < 0.0 {
            return Err(SensorError::data(
                &m.origin,
                format!(
                    "sensor `{}`: range {} is not a finite non-negative distance",
                    self.id, range.range
                ),
            ));
        }
        let sigma = self.sigma(m, range)?;
        let residual = UwbRangeResidual::new(anchor, self.lever, range.range);

        let key = ctx.state_at(m.stamp);
        let mut out = SensorOutput::new();
        match ctx.current().get::<SE2, 3>(key) {
            Ok(x) => {
                if let Some(gate) = self.gate {
                    let innovation = (residual.predicted(x) - range.range).abs();
                    if self.seen >= gate.after && innovation > gate.max_residual {
                        self.seen += 1;
                        return Ok(out);
                    }
                }
            }
            Err(_) => {
                // A state nobody has a value for (no odometry at this stamp): start it at the
                // newest estimated pose, or at the identity.
                let guess = ctx
                    .latest_state()
                    .filter(|&(_, k)| k != key)
                    .and_then(|(_, k)| ctx.current().get::<SE2, 3>(k).ok().copied())
                    .unwrap_or_else(SE2::identity);
                out = out.with_initial(key, Box::new(Erased(guess)));
            }
        }
        self.seen += 1;

        let noise = Isotropic::from_sigma(1, sigma)
            .map_err(|e| SensorError::data(&m.origin, format!("sensor `{}`: {e}", self.id)))?;
        let mut factor = UnaryFactor::new(residual, key, Box::new(noise))
            .map_err(|e| SensorError::Failed(format!("sensor `{}`: {e}", self.id)))?;
        if let Some(kernel) = self.kernel()? {
            factor = factor.with_robust(kernel);
        }
        Ok(out.with_factor(factor))
    }
}

#[typetag::serde(name = "uwb_range")]
impl SensorConfig for UwbRangeConfig {
    fn id(&self) -> &str {
        &self.id
    }

    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        let anchors = self.anchor_positions(ctx)?;
        if let Some(s) = self.sigma
            && !(s.is_finite() && s > 0.0)
        {
            return Err(ctx.invalid("sigma", format!("a finite positive number, got {s}")));
        }
        if !self.lever_arm.iter().all(|v| v.is_finite()) {
            return Err(ctx.invalid("lever_arm", "three finite numbers"));
        }
        if let Some(g) = self.gate
            && !(g.max_residual.is_finite() && g.max_residual > 0.0)
        {
            return Err(ctx.invalid(
                "gate.max_residual",
                format!("a finite positive distance, got {}", g.max_residual),
            ));
        }
        if let Some(r) = self.robust {
            r.build()
                .map_err(|e| ctx.invalid("robust", format!("a valid robust kernel ({e})")))?;
        }
        let [lx, ly, lz] = self.lever_arm;
        Ok(Box::new(UwbRangeSensor {
            id: self.id.clone(),
            channel: self.channel.clone().unwrap_or_else(|| self.id.clone()),
            anchors,
            sigma: self.sigma,
            lever: Vector3::new(lx, ly, lz),
            gate: self.gate,
            robust: self.robust,
            seen: 0,
        }))
    }

    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    sensor,
    UwbRangeConfig,
    "UWB range to a known anchor: unary factor ‖t + R·l − a‖ − d on the SE(2) state (analytic Jacobian, gate, robust kernel)",
    example = UwbRangeConfig {
        id: "uwb".into(),
        channel: None,
        anchors: BTreeMap::from([
            ("105".to_owned(), vec![-0.02, -0.01, 0.0]),
            ("107".to_owned(), vec![-0.02, 2.365, 0.0]),
            ("108".to_owned(), vec![2.385, 2.36, 0.0]),
            ("109".to_owned(), vec![2.385, -0.005, 0.0]),
        ]),
        sigma: Some(0.1),
        lever_arm: [0.0, 0.0, 0.0],
        gate: Some(RangeGate {
            max_residual: 1.0,
            after: 20
        }),
        robust: None,
    }
);
