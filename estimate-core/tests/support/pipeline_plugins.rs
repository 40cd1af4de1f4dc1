//! Test-only plugins for every role, written exactly as a downstream plugin crate would write
//! them (each integration test is a separate crate): 1-D position readings from a tiny file or
//! from memory, a prior-factor sensor on a test manifold, a constant-position motion model, an
//! averaging estimator and a text output.
#![allow(dead_code)]

use std::io::BufRead;
use std::path::PathBuf;

use estimate_core::typetag;
use estimate_core::{
    BuildContext, ConfigError, Estimate, Estimator, EstimatorConfig, EstimatorError, Evaluation,
    Factor, FactorError, Isotropic, Key, Measurement, MotionConfig, MotionModel, NoiseModel,
    Origin, Output, OutputConfig, OutputReport, RunResult, Sensor, SensorConfig, SensorContext,
    SensorError, SensorOutput, Source, SourceConfig, SourceError, Timeline, Values, WriteError,
    submit_plugin, write_atomic,
};
use estimate_manifold::{Erased, Manifold};
use nalgebra::{DMatrix, DVector, SVector};
use serde::{Deserialize, Serialize};

// ------------------------------------------------------------------------------------------
// The test manifold and payload
// ------------------------------------------------------------------------------------------

/// A position on a line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pos1(pub f64);

impl Manifold<1> for Pos1 {
    fn plus(&self, delta: &SVector<f64, 1>) -> Self {
        Pos1(self.0 + delta[0])
    }
    fn minus(&self, other: &Self) -> SVector<f64, 1> {
        SVector::<f64, 1>::new(self.0 - other.0)
    }
}

/// The payload of a 1-D position reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionReading(pub f64);

// ------------------------------------------------------------------------------------------
// Sources
// ------------------------------------------------------------------------------------------

/// `stamp,value` lines from a file (`#` comments and blank lines skipped).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinesSource {
    pub path: PathBuf,
    #[serde(default = "default_channel")]
    pub channel: String,
}

fn default_channel() -> String {
    "position".into()
}

struct LinesReader {
    name: String,
    file: PathBuf,
    channel: String,
    lines: std::iter::Enumerate<std::io::Lines<std::io::BufReader<std::fs::File>>>,
}

#[typetag::serde(name = "test_lines")]
impl SourceConfig for LinesSource {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Source>, ConfigError> {
        let resolved = ctx.resolve(&self.path);
        let file = std::fs::File::open(&resolved).map_err(|source| ConfigError::Io {
            path: resolved.clone(),
            source,
        })?;
        Ok(Box::new(LinesReader {
            name: self.path.display().to_string(),
            file: self.path.clone(),
            channel: self.channel.clone(),
            lines: std::io::BufReader::new(file).lines().enumerate(),
        }))
    }
    fn clone_box(&self) -> Box<dyn SourceConfig> {
        Box::new(self.clone())
    }
}

impl Source for LinesReader {
    fn name(&self) -> &str {
        &self.name
    }
    fn next_measurement(&mut self) -> Option<Result<Measurement, SourceError>> {
        loop {
            let (i, line) = self.lines.next()?;
            let origin = Origin::new(&self.file, i + 1);
            let line = match line {
                Ok(l) => l,
                Err(source) => {
                    return Some(Err(SourceError::Io {
                        path: self.file.clone(),
                        source,
                    }));
                }
            };
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let parsed = line
                .split_once(',')
                .and_then(|(t, v)| Some((t.trim().parse::<f64>().ok()?, v.trim().parse().ok()?)));
            return Some(match parsed {
                Some((t, v)) => Ok(Measurement::new(
                    t,
                    self.channel.clone(),
                    origin,
                    PositionReading(v),
                )),
                None => Err(SourceError::parse(
                    origin,
                    format!("expected `stamp,value`, found {line:?}"),
                )),
            });
        }
    }
}

submit_plugin!(source, LinesSource, "1-D position readings, `stamp,value` per line (test)",
    example = LinesSource { path: "data/positions.txt".into(), channel: "position".into() });

/// Readings given inline: `readings = [[t, value], ...]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemorySource {
    #[serde(default = "default_channel")]
    pub channel: String,
    pub readings: Vec<(f64, f64)>,
}

struct MemoryReader {
    channel: String,
    readings: std::iter::Enumerate<std::vec::IntoIter<(f64, f64)>>,
}

#[typetag::serde(name = "test_memory")]
impl SourceConfig for MemorySource {
    fn build(&self, _ctx: &BuildContext) -> Result<Box<dyn Source>, ConfigError> {
        Ok(Box::new(MemoryReader {
            channel: self.channel.clone(),
            readings: self.readings.clone().into_iter().enumerate(),
        }))
    }
    fn clone_box(&self) -> Box<dyn SourceConfig> {
        Box::new(self.clone())
    }
}

impl Source for MemoryReader {
    fn name(&self) -> &str {
        &self.channel
    }
    fn next_measurement(&mut self) -> Option<Result<Measurement, SourceError>> {
        let (i, (t, v)) = self.readings.next()?;
        Some(Ok(Measurement::new(
            t,
            self.channel.clone(),
            Origin::new("<memory>", i + 1),
            PositionReading(v),
        )))
    }
}

submit_plugin!(source, MemorySource, "1-D position readings given inline (test)",
    example = MemorySource { channel: "position".into(), readings: vec![(0.0, 1.0), (1.0, 1.5)] });

// ------------------------------------------------------------------------------------------
// Sensor: a prior factor on the state at each reading's stamp
// ------------------------------------------------------------------------------------------

/// `x(t) ~ N(reading, sigma²)`.
#[derive(Debug)]
pub struct PositionPrior {
    keys: [Key; 1],
    measured: f64,
    noise: Isotropic,
}

impl PositionPrior {
    pub fn new(key: Key, measured: f64, sigma: f64) -> Result<Self, SensorError> {
        let noise = Isotropic::from_sigma(1, sigma).map_err(|e| SensorError::Failed(e.to_string()))?;
        Ok(Self { keys: [key], measured, noise })
    }
}

impl Factor for PositionPrior {
    fn name(&self) -> &str {
        "position_prior"
    }
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn dim(&self) -> usize {
        1
    }
    fn noise(&self) -> &dyn NoiseModel {
        &self.noise
    }
    fn evaluate(&self, values: &Values, jacobians: bool) -> Result<Evaluation, FactorError> {
        let x: &Pos1 = values.get(self.keys[0])?;
        Ok(Evaluation {
            residual: DVector::from_element(1, x.0 - self.measured),
            jacobians: if jacobians { vec![DMatrix::identity(1, 1)] } else { Vec::new() },
        })
    }
}

/// The sensor config: which channel, and the reading noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PositionSensor {
    pub id: String,
    #[serde(default = "default_channel")]
    pub channel: String,
    pub sigma: f64,
}

#[typetag::serde(name = "test_position")]
impl SensorConfig for PositionSensor {
    fn id(&self) -> &str {
        &self.id
    }
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Sensor>, ConfigError> {
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return Err(ctx.invalid("sigma", format!("a positive standard deviation, not {}", self.sigma)));
        }
        Ok(Box::new(self.clone()))
    }
    fn clone_box(&self) -> Box<dyn SensorConfig> {
        Box::new(self.clone())
    }
}

impl Sensor for PositionSensor {
    fn id(&self) -> &str {
        &self.id
    }
    fn accepts(&self, m: &Measurement) -> bool {
        m.channel == self.channel && m.payload.is::<PositionReading>()
    }
    fn process(&mut self, m: &Measurement, ctx: &mut SensorContext<'_>) -> Result<SensorOutput, SensorError> {
        let Some(&PositionReading(z)) = m.payload_as::<PositionReading>() else {
            return Err(SensorError::data(&m.origin, "not a position reading"));
        };
        if !z.is_finite() {
            return Err(SensorError::data(&m.origin, format!("position is {z}")));
        }
        let key = ctx.state_at(m.stamp);
        let mut out = SensorOutput::new().with_factor(PositionPrior::new(key, z, self.sigma)?);
        if !ctx.current().contains(key) {
            out = out.with_initial(key, Box::new(Erased(Pos1(z))));
        }
        Ok(out)
    }
}

submit_plugin!(sensor, PositionSensor, "Prior factor on the state from a 1-D position reading (test)",
    example = PositionSensor { id: "pos".into(), channel: "position".into(), sigma: 0.1 });

// ------------------------------------------------------------------------------------------
// Motion model: counts its calls (constant position, no factors)
// ------------------------------------------------------------------------------------------

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HoldMotion {}

/// Predicts `x(to) = x(from)` as an initial guess; adds no factor.
pub struct Hold;

#[typetag::serde(name = "test_hold")]
impl MotionConfig for HoldMotion {
    fn build(&self, _ctx: &BuildContext) -> Result<Box<dyn MotionModel>, ConfigError> {
        Ok(Box::new(Hold))
    }
    fn clone_box(&self) -> Box<dyn MotionConfig> {
        Box::new(self.clone())
    }
}

impl MotionModel for Hold {
    fn factors(&mut self, from: (f64, Key), to: (f64, Key), ctx: &SensorContext<'_>) -> Result<SensorOutput, SensorError> {
        let mut out = SensorOutput::new();
        if let Ok(x) = ctx.current().get::<Pos1, 1>(from.1) {
            out = out.with_initial(to.1, Box::new(Erased(*x)));
        }
        Ok(out)
    }
}

submit_plugin!(motion, HoldMotion, "Constant position: the previous state as the initial guess (test)",
    example = HoldMotion {});

// ------------------------------------------------------------------------------------------
// Estimator: the information-weighted mean of each state's unary factors
// ------------------------------------------------------------------------------------------

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeanEstimator {
    /// Fail in `finish` (to test exit code 1).
    #[serde(default)]
    pub fail: bool,
}

#[derive(Default)]
pub struct Mean {
    fail: bool,
    values: Values,
    /// Per key: (Σ w z, Σ w).
    sums: std::collections::BTreeMap<Key, (f64, f64)>,
    added: usize,
}

#[typetag::serde(name = "test_mean")]
impl EstimatorConfig for MeanEstimator {
    fn build(&self, _ctx: &BuildContext) -> Result<Box<dyn Estimator>, ConfigError> {
        Ok(Box::new(Mean { fail: self.fail, ..Mean::default() }))
    }
    fn clone_box(&self) -> Box<dyn EstimatorConfig> {
        Box::new(self.clone())
    }
}

impl Estimator for Mean {
    fn name(&self) -> &str {
        "test_mean"
    }
    fn add(&mut self, _stamp: f64, output: SensorOutput) -> Result<(), EstimatorError> {
        for (key, value) in output.initial {
            if !self.values.contains(key) {
                self.values.insert_dyn(key, value);
            }
        }
        for f in output.factors {
            let [key] = f.keys() else {
                return Err(EstimatorError::InvalidProblem(format!("{} is not unary", f.name())));
            };
            // The residual at x = 0 is −z; the noise gives the weight.
            let mut zero = Values::new();
            zero.insert(*key, Pos1(0.0));
            let r = f.evaluate(&zero, false)?.residual;
            let mut one = DVector::from_element(1, 1.0);
            f.noise().whiten(&mut one);
            let w = one[0] * one[0];
            let e = self.sums.entry(*key).or_default();
            e.0 += -r[0] * w;
            e.1 += w;
            self.values.insert(*key, Pos1(e.0 / e.1));
            self.added += 1;
        }
        Ok(())
    }
    fn current(&self) -> &Values {
        &self.values
    }
    fn finish(&mut self, timeline: &Timeline) -> Result<Estimate, EstimatorError> {
        if self.fail {
            return Err(EstimatorError::NotConverged { reason: "asked to fail".into() });
        }
        let mut estimate = Estimate { values: self.values.clone(), ..Estimate::default() };
        estimate.metrics.insert("factors".into(), self.added.into());
        estimate.metrics.insert("states".into(), timeline.len().into());
        Ok(estimate)
    }
}

submit_plugin!(estimator, MeanEstimator, "Information-weighted mean of unary 1-D factors (test)",
    example = MeanEstimator { fail: false });

// ------------------------------------------------------------------------------------------
// Output: `stamp value` per state
// ------------------------------------------------------------------------------------------

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TextOutput {
    pub path: PathBuf,
}

struct TextWriter {
    path: PathBuf,
}

#[typetag::serde(name = "test_text")]
impl OutputConfig for TextOutput {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Output>, ConfigError> {
        Ok(Box::new(TextWriter { path: ctx.resolve(&self.path) }))
    }
    fn clone_box(&self) -> Box<dyn OutputConfig> {
        Box::new(self.clone())
    }
}

impl Output for TextWriter {
    fn write(&self, result: &RunResult) -> Result<OutputReport, WriteError> {
        let mut rows = Vec::new();
        for (stamp, key) in result.timeline.states() {
            let x: &Pos1 = result
                .estimate
                .values
                .get(key)
                .map_err(|e| WriteError::Failed(e.to_string()))?;
            rows.push((stamp, x.0));
        }
        write_atomic(&self.path, |w| {
            for (t, x) in &rows {
                writeln!(w, "{t} {x}")?;
            }
            Ok(())
        })?;
        let mut report = OutputReport { path: Some(self.path.clone()), ..OutputReport::default() };
        report.metrics.insert("rows".into(), rows.len().into());
        Ok(report)
    }
}

submit_plugin!(output, TextOutput, "`stamp value` per state (test)",
    example = TextOutput { path: "out/estimate.txt".into() });
