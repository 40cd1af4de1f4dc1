//! What flows out of the plugins: a sensor's [`SensorOutput`], an estimator's [`Estimate`], the
//! whole run's [`RunResult`] and an output's [`OutputReport`].

use std::collections::BTreeMap;
use std::path::PathBuf;

use estimate_manifold::DynManifold;
use nalgebra::{DMatrix, Vector3};

use crate::{Factor, Key, ReferenceConfig, Timeline, Trajectory, Values};

/// What a sensor (or motion model) adds for one measurement: factors, and initial guesses for
/// the variables it introduced.
#[derive(Debug, Default)]
pub struct SensorOutput {
    /// New factors.
    pub factors: Vec<Box<dyn Factor>>,
    /// Initial guesses for new variables (an estimator keeps the first guess it gets for a key).
    pub initial: Vec<(Key, Box<dyn DynManifold>)>,
}

impl SensorOutput {
    /// Nothing to add.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether there are neither factors nor initial guesses.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.factors.is_empty() && self.initial.is_empty()
    }

    /// Adds a factor (builder style).
    #[must_use]
    pub fn with_factor(mut self, factor: impl Factor + 'static) -> Self {
        self.factors.push(Box::new(factor));
        self
    }

    /// Adds an initial guess (builder style).
    #[must_use]
    pub fn with_initial(mut self, key: Key, value: Box<dyn DynManifold>) -> Self {
        self.initial.push((key, value));
        self
    }

    /// Appends another output.
    pub fn extend(&mut self, other: SensorOutput) {
        self.factors.extend(other.factors);
        self.initial.extend(other.initial);
    }
}

/// A backend artefact shared with the outputs (see [`Estimate::artifacts`]).
pub type Artifact = std::sync::Arc<dyn core::any::Any + Send + Sync>;

/// An estimator's final answer.
#[derive(Clone, Default)]
pub struct Estimate {
    /// The estimated variables (states are `x*` keys, see the run's [`Timeline`]).
    pub values: Values,
    /// Marginal covariances in each variable's tangent space, where the backend provides them.
    pub covariances: BTreeMap<Key, DMatrix<f64>>,
    /// Backend metrics (iterations, final cost, ...), reported by `estimate run --json`.
    pub metrics: serde_json::Map<String, serde_json::Value>,
    /// Backend artefacts that outputs may use, by name, downcast with
    /// `artifact.downcast_ref::<T>()` (e.g. `"pose_graph"` → an
    /// `estimate_graph::io::PoseGraphFile` from the `graph` estimator, written by the `g2o`
    /// output). Shared (`Arc`), so cloning an estimate is cheap; an output that finds no artefact
    /// of the name and type it needs reports a [`WriteError::Missing`](crate::WriteError).
    pub artifacts: BTreeMap<String, Artifact>,
}

impl core::fmt::Debug for Estimate {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Estimate")
            .field("values", &self.values)
            .field("covariances", &self.covariances)
            .field("metrics", &self.metrics)
            .field("artifacts", &self.artifacts.keys().collect::<Vec<_>>())
            .finish()
    }
}

/// Counts of what a run consumed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunStats {
    /// Measurements read from the sources.
    pub measurements: usize,
    /// Measurements no sensor accepted.
    pub unused: usize,
    /// Factors added to the estimator.
    pub factors: usize,
    /// Measurements read per channel.
    pub per_channel: BTreeMap<String, usize>,
    /// Wall time of the run up to the outputs, in seconds.
    pub seconds: f64,
}

/// Everything an [`Output`](crate::Output) may write.
#[derive(Debug, Clone, Default)]
pub struct RunResult {
    /// The estimator's answer.
    pub estimate: Estimate,
    /// The states' stamps and keys, and the named variables.
    pub timeline: Timeline,
    /// The reference trajectory from the config, its path resolved against the config file.
    pub reference: Option<ReferenceConfig>,
    /// The ground truth a source knew ([`Source::truth`](crate::Source::truth)), used as the
    /// reference when there is no `[reference]` file.
    pub truth: Option<Trajectory>,
    /// Counts and timing.
    pub stats: RunStats,
    /// The positions the sensors withheld from the estimator to evaluate it
    /// ([`SensorContext::withhold`](crate::SensorContext::withhold)), in stamp order.
    pub withheld: Vec<WithheldPosition>,
}

/// A position measurement withheld from the estimator to evaluate the estimate where there is no
/// ground truth (a GNSS fix inside an artificial outage): the `fix_evaluation` output compares
/// it with the estimated antenna position `t + R·lever_arm` of the state nearest `stamp`.
///
/// # Example
/// ```
/// use estimate_core::WithheldPosition;
/// use nalgebra::Vector3;
/// let fix = WithheldPosition {
///     sensor: "gps".into(),
///     stamp: 612.4,
///     position: Vector3::new(10.0, -3.0, 0.0),
///     lever_arm: Vector3::zeros(),
///     horizontal: true,
///     interval: [610.0, 640.0],
/// };
/// assert!(fix.interval[0] <= fix.stamp && fix.stamp <= fix.interval[1]);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct WithheldPosition {
    /// The id of the sensor that withheld it.
    pub sensor: String,
    /// The measurement's stamp.
    pub stamp: f64,
    /// The measured position in the estimate's frame (for GNSS: ENU in the sensor's datum) [m].
    pub position: Vector3<f64>,
    /// Where the measured point is in the body frame (the antenna's lever arm) [m].
    pub lever_arm: Vector3<f64>,
    /// Compare the horizontal components `(x, y)` only (planar states, or GNSS height left out).
    pub horizontal: bool,
    /// The withholding interval `[t0, t1]` it fell in (the artificial outage).
    pub interval: [f64; 2],
}

/// What an output did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OutputReport {
    /// The file written, if any.
    pub path: Option<PathBuf>,
    /// Metrics it computed (e.g. `ate_rmse`).
    pub metrics: serde_json::Map<String, serde_json::Value>,
}
