//! `correlated_fusion` from a TOML pipeline through the runner, with test-only source and sensor
//! plugins (the real odometry and GNSS plugins live in `estimate-sensors`): a planar robot on
//! a straight line with biased (coloured) GNSS fixes and an outage.
#![allow(clippy::unwrap_used)]

use estimate_core::typetag;
use estimate_core::{
    BetweenResidual, BinaryFactor, BuildContext, ConfigError, Diagonal, Isotropic, Measurement,
    Origin, Residual1, Sensor, SensorConfig, SensorContext, SensorError, SensorOutput, Source,
    SourceConfig, SourceError, UnaryFactor, submit_plugin,
};
use estimate_manifold::{Erased, LieGroup, SE2};
use nalgebra::{SMatrix, SVector, Vector2};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy)]
struct OdometryReading(SE2);

#[derive(Debug, Clone, Copy)]
struct GnssReading(Vector2<f64>);

/// Inline odometry increments `[t, dx, dy, dθ]` and GNSS fixes `[t, x, y]`, merged by stamp
/// (odometry first at equal stamps).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanarLog {
    odometry: Vec<[f64; 4]>,
    gnss: Vec<[f64; 3]>,
}

struct PlanarReader(std::vec::IntoIter<Measurement>);

#[typetag::serde(name = "test_planar_log")]
impl SourceConfig for PlanarLog {
    fn build(&self, _ctx: &BuildContext) -> Result<Box<dyn Source>, ConfigError> {
        let mut all: Vec<(f64, u8, Measurement)> = Vec::new();
        for (i, o) in self.odometry.iter().enumerate() {
            let m = Measurement::new(
                o[0],
                "odom",
                Origin::new("<memory>", i + 1),
                OdometryReading(SE2::new(o[1], o[2], o[3])),
            );
            all.push((o[0], 0, m));
        }
        for (i, g) in self.gnss.iter().enumerate() {
            let m = Measurement::new(
                g[0],
                "gnss",
                Origin::new("<memory>", i + 1),
                GnssReading(Vector2::new(g[1], g[2])),
            );
            all.push((g[0], 1, m));
        }
        all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        Ok(Box::new(PlanarReader(
            all.into_iter()
                .map(|(_, _, m)| m)
                .collect::<Vec<_>>()
                .into_iter(),
        )))
    }
    fn clone_box(&self) -> Box<dyn SourceConfig> {
        Box::new(self.clone())
    }
}

impl Source for PlanarReader {
    fn name(&self) -> &str {
        "planar"
    }
    fn next_measurement(&mut self) -> Option<Result<Measurement, SourceError>> {
        self.0.next().map(Ok)
    }
}

submit_plugin!(
    source,
    PlanarLog,
    "Inline planar odometry and GNSS (test)",
    example = PlanarLog {
        odometry: vec![[0.0, 0.0, 0.0, 0.0]],
        gnss: vec![]
    }
);

/// Between factors from the previous state to the state at each increment's stamp.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanarOdometry {
    id: String,
    sigmas: [f64; 3],
}

#[typetag::serde(name = "test_planar_odometry")]
impl SensorConfig for PlanarOdometry {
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

impl Sensor for PlanarOdometry {
    fn id(&self) -> &str {
        &self.id
    }
    fn accepts(&self, m: &Measurement) -> bool {
        m.channel == "odom"
    }
    fn process(
        &mut self,
        m: &Measurement,
        ctx: &mut SensorContext<'_>,
    ) -> Result<SensorOutput, SensorError> {
        let Some(&OdometryReading(z)) = m.payload_as::<OdometryReading>() else {
            return Err(SensorError::data(&m.origin, "not odometry"));
        };
        let prev = ctx.latest_state();
        let key = ctx.state_at(m.stamp);
        let Some((_, prev)) = prev.filter(|(_, k)| *k != key) else {
            return Ok(SensorOutput::new().with_initial(key, Box::new(Erased(SE2::identity()))));
        };
        let noise =
            Diagonal::from_sigmas(&self.sigmas).map_err(|e| SensorError::Failed(e.to_string()))?;
        let factor = BinaryFactor::new(BetweenResidual::new(z), prev, key, Box::new(noise))
            .map_err(|e| SensorError::Failed(e.to_string()))?;
        let mut out = SensorOutput::new().with_factor(factor);
        if let Ok(x) = ctx.current().get::<SE2, 3>(prev) {
            out = out.with_initial(key, Box::new(Erased(x.compose(&z))));
        }
        Ok(out)
    }
}

submit_plugin!(
    sensor,
    PlanarOdometry,
    "Between factors from inline increments (test)",
    example = PlanarOdometry {
        id: "wheels".into(),
        sigmas: [0.02, 0.02, 0.005]
    }
);

#[derive(Debug)]
struct GnssPosition(Vector2<f64>);

impl Residual1<3, 2> for GnssPosition {
    type A = SE2;
    fn name(&self) -> &str {
        "gnss_position"
    }
    fn residual(&self, x: &SE2) -> SVector<f64, 2> {
        x.translation() - self.0
    }
    fn jacobian(&self, x: &SE2) -> Option<SMatrix<f64, 2, 3>> {
        let mut h = SMatrix::<f64, 2, 3>::zeros();
        h.fixed_view_mut::<2, 2>(0, 0)
            .copy_from(&x.rotation().matrix());
        Some(h)
    }
}

/// GNSS position factors (`gnss_position`) on the state at each fix's stamp.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanarGnss {
    id: String,
    sigma: f64,
}

#[typetag::serde(name = "test_planar_gnss")]
impl SensorConfig for PlanarGnss {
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

impl Sensor for PlanarGnss {
    fn id(&self) -> &str {
        &self.id
    }
    fn accepts(&self, m: &Measurement) -> bool {
        m.channel == "gnss"
    }
    fn process(
        &mut self,
        m: &Measurement,
        ctx: &mut SensorContext<'_>,
    ) -> Result<SensorOutput, SensorError> {
        let Some(&GnssReading(z)) = m.payload_as::<GnssReading>() else {
            return Err(SensorError::data(&m.origin, "not a GNSS fix"));
        };
        let key = ctx.state_at(m.stamp);
        let noise =
            Isotropic::from_sigma(2, self.sigma).map_err(|e| SensorError::Failed(e.to_string()))?;
        let factor = UnaryFactor::new(GnssPosition(z), key, Box::new(noise))
            .map_err(|e| SensorError::Failed(e.to_string()))?;
        Ok(SensorOutput::new().with_factor(factor))
    }
}

submit_plugin!(
    sensor,
    PlanarGnss,
    "GNSS position factors from inline fixes (test)",
    example = PlanarGnss {
        id: "dgps".into(),
        sigma: 0.4
    }
);

#[test]
fn runs_from_a_toml_pipeline() {
    // Link estimate-fusion (and with it its registrations): a crate nothing names is not linked.
    let _ = estimate_fusion::CorrelatedFusionConfig::new(30.0);
    // 1 m/s along x for 40 s; odometry slightly long (bias 1%), GNSS with a slowly varying offset
    // and an outage from 15 to 24 s.
    let odometry: Vec<String> = (0..=40)
        .map(|k| {
            let d = if k == 0 { 0.0 } else { 1.01 };
            format!("[{k}.0, {d}, 0.0, 0.0]")
        })
        .collect();
    let gnss: Vec<String> = (0..=40)
        .filter(|k| !(15..25).contains(k))
        .map(|k| {
            let offset = 0.3 * (f64::from(k) / 20.0).sin();
            format!("[{k}.0, {}, {offset}]", f64::from(k) + offset)
        })
        .collect();
    let text = format!(
        r#"
[source]
type = "test_planar_log"
odometry = [{}]
gnss = [{}]

[[sensors]]
type = "test_planar_odometry"
id = "wheels"
sigmas = [0.02, 0.02, 0.005]

[[sensors]]
type = "test_planar_gnss"
id = "dgps"
sigma = 0.4

[estimator]
type = "correlated_fusion"
gnss = {{ tau = 30.0 }}
initial_sigmas = [0.5, 0.5, 0.1]
gate = {{ chi2 = 13.82 }}
"#,
        odometry.join(", "),
        gnss.join(", ")
    );
    let outcome = estimate_core::run_str(&text, estimate_core::ConfigFormat::Toml).unwrap();
    let result = &outcome.result;
    assert_eq!(result.timeline.len(), 41);
    let m = &result.estimate.metrics;
    assert_eq!(m["predictions"], 40);
    assert_eq!(m["gnss_fixes"], 31);
    assert_eq!(m["dropped_factors"], 0);
    for (stamp, key) in result.timeline.states() {
        let x: &SE2 = result.estimate.values.get(key).unwrap();
        assert!((x.x() - stamp).abs() < 1.0, "t = {stamp}: {x:?}");
        assert!(result.estimate.covariances.contains_key(&key));
    }
}
