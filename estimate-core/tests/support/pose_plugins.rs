//! Test-only plugins producing pose states, for the output tests: a source of ticks at given
//! stamps, a sensor that creates the state at each tick, and an estimator that returns fixed
//! poses (SE2, or SE3 with `spatial = true`) and covariances from its config.
#![allow(dead_code)]

use estimate_core::typetag;
use estimate_core::{
    BuildContext, ConfigError, Estimate, Estimator, EstimatorConfig, EstimatorError, Measurement,
    Origin, Sensor, SensorConfig, SensorContext, SensorError, SensorOutput, Source, SourceConfig,
    SourceError, Timeline, Values, submit_plugin,
};
use estimate_manifold::{SE2, SE3, SO3};
use nalgebra::{DMatrix, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The payload of a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick;

/// Ticks at the given stamps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TickSource {
    pub stamps: Vec<f64>,
}

struct Ticks(std::iter::Enumerate<std::vec::IntoIter<f64>>);

#[typetag::serde(name = "test_ticks")]
impl SourceConfig for TickSource {
    fn build(&self, _ctx: &BuildContext) -> Result<Box<dyn Source>, ConfigError> {
        Ok(Box::new(Ticks(self.stamps.clone().into_iter().enumerate())))
    }
    fn clone_box(&self) -> Box<dyn SourceConfig> {
        Box::new(self.clone())
    }
}

impl Source for Ticks {
    fn name(&self) -> &str {
        "ticks"
    }
    fn next_measurement(&mut self) -> Option<Result<Measurement, SourceError>> {
        let (i, t) = self.0.next()?;
        Some(Ok(Measurement::new(
            t,
            "tick",
            Origin::new("<ticks>", i + 1),
            Tick,
        )))
    }
}

submit_plugin!(
    source,
    TickSource,
    "Ticks at the given stamps (test)",
    example = TickSource {
        stamps: vec![0.0, 1.0]
    }
);

/// Creates the state at each tick; adds nothing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TickSensor {
    pub id: String,
}

#[typetag::serde(name = "test_tick_states")]
impl SensorConfig for TickSensor {
    fn id(&self) -> &str {
        &self.id
    }
    fn build(&self, _ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        Ok(Box::new(self.clone()))
    }
    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

impl Sensor for TickSensor {
    fn id(&self) -> &str {
        &self.id
    }
    fn accepts(&self, m: &Measurement) -> bool {
        m.payload.is::<Tick>()
    }
    fn process(
        &mut self,
        m: &Measurement,
        ctx: &mut SensorContext<'_>,
    ) -> Result<SensorOutput, SensorError> {
        let _ = ctx.state_at(m.stamp);
        Ok(SensorOutput::new())
    }
}

submit_plugin!(
    sensor,
    TickSensor,
    "Creates the state at each tick (test)",
    example = TickSensor { id: "ticks".into() }
);

/// Returns `poses[i] = [x, y, θ]` for the i-th state (in stamp order), as SE2, or with
/// `spatial = true` as SE3 at height `z = 0.1 i` rotated by θ about z; covariance
/// `diag(sigmas²)` (3 values for SE2, 6 for SE3) when `sigmas` is given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixedPoses {
    pub poses: Vec<[f64; 3]>,
    #[serde(default)]
    pub sigmas: Option<Vec<f64>>,
    #[serde(default)]
    pub spatial: bool,
}

/// The SE3 pose the estimator returns for `[x, y, θ]` at index `i` with `spatial = true`.
pub fn spatial_pose(p: [f64; 3], i: usize) -> SE3 {
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), p[2]);
    SE3::from_parts(
        SO3::from_quaternion(q),
        Vector3::new(p[0], p[1], 0.1 * i as f64),
    )
}

struct Fixed {
    config: FixedPoses,
    values: Values,
}

#[typetag::serde(name = "test_fixed_poses")]
impl EstimatorConfig for FixedPoses {
    fn build(&self, _ctx: &BuildContext) -> Result<Box<dyn Estimator>, ConfigError> {
        Ok(Box::new(Fixed {
            config: self.clone(),
            values: Values::new(),
        }))
    }
    fn clone_box(&self) -> Box<dyn EstimatorConfig> {
        Box::new(self.clone())
    }
}

impl Estimator for Fixed {
    fn name(&self) -> &str {
        "test_fixed_poses"
    }
    fn add(&mut self, _stamp: f64, _output: SensorOutput) -> Result<(), EstimatorError> {
        Ok(())
    }
    fn current(&self) -> &Values {
        &self.values
    }
    fn finish(&mut self, timeline: &Timeline) -> Result<Estimate, EstimatorError> {
        let mut estimate = Estimate::default();
        for (i, (_, key)) in timeline.states().enumerate() {
            let p =
                *self.config.poses.get(i).ok_or_else(|| {
                    EstimatorError::InvalidProblem(format!("no pose for state {i}"))
                })?;
            if self.config.spatial {
                estimate.values.insert(key, spatial_pose(p, i));
            } else {
                estimate.values.insert(key, SE2::new(p[0], p[1], p[2]));
            }
            if let Some(s) = &self.config.sigmas {
                let d = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
                    s.len(),
                    s.iter().map(|v| v * v),
                ));
                estimate.covariances.insert(key, d);
            }
        }
        estimate
            .metrics
            .insert("states".into(), timeline.len().into());
        estimate.metrics.insert("iterations".into(), 0.into());
        Ok(estimate)
    }
}

submit_plugin!(
    estimator,
    FixedPoses,
    "Fixed poses and covariances from config (test)",
    example = FixedPoses {
        poses: vec![[0.0, 0.0, 0.0]],
        sigmas: Some(vec![0.1, 0.1, 0.05]),
        spatial: false,
    }
);
