//! The graph optimisers as pipeline plugins: the batch estimator `type = "graph"`
//! ([`GraphEstimatorConfig`]) and the output `type = "g2o"` ([`G2oOutput`]) that writes the
//! optimised pose graph it leaves in [`Estimate::artifacts`] under [`POSE_GRAPH_ARTIFACT`].
//!
//! The estimator collects every factor and initial guess during the run, and in `finish` fixes
//! the gauge (the first timeline state, when `fix_first`), optimises with LM or GN, and computes
//! the marginal covariances of the timeline states ([`Marginals`]) when asked.
//!
//! **Not converging is not an error here**: the estimate is returned with `converged: false` and
//! the termination reason in its metrics, and the runner decides the exit code.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::Arc;

use estimate_core::typetag;
use estimate_core::{
    BuildContext, ConfigError, Estimate, Estimator, EstimatorConfig, EstimatorError, Factor, Key,
    Output, OutputConfig, OutputReport, RobustConfig, RunResult, SensorOutput, Timeline, Values,
    WriteError, submit_plugin,
};
use estimate_manifold::{LieGroup, SE2, SE3};
use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::graph::FactorGraph;
use crate::io::{FileEdge, FilePose, FileVertex, PoseGraphFile, format_g2o};
use crate::marginals::Marginals;
use crate::optimizer::{GnParams, LmParams, gauss_newton, levenberg_marquardt};
use crate::robust::{RobustScope, attach_robust};

/// The key of the optimised pose graph in [`Estimate::artifacts`]: an `Arc<PoseGraphFile>`.
pub const POSE_GRAPH_ARTIFACT: &str = "pose_graph";

/// The estimators known to provide [`POSE_GRAPH_ARTIFACT`] (for the `g2o` output's error).
pub const POSE_GRAPH_PROVIDERS: &[&str] = &["graph"];

/// Which optimiser the `graph` estimator runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GraphSolver {
    /// Levenberg-Marquardt ([`levenberg_marquardt`]).
    #[default]
    Lm,
    /// Gauss-Newton ([`gauss_newton`]).
    Gn,
}

impl GraphSolver {
    /// `"lm"` or `"gn"`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Lm => "lm",
            Self::Gn => "gn",
        }
    }
}

/// The config of the batch graph estimator (`[estimator] type = "graph"`).
///
/// ```toml
/// [estimator]
/// type = "graph"
/// solver = "lm"                       # or "gn"
/// lm = { max_iterations = 100 }       # LmParams (defaults)
/// gn = { max_iterations = 50 }        # GnParams, used with solver = "gn"
/// robust = { kind = "huber", param = 1.345 }   # optional kernel on the factors
/// robust_scope = "all"                # or "loop_closures"
/// covariances = true                  # marginal covariances of every timeline state
/// fix_first = true                    # hold the first state fixed (the gauge)
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraphEstimatorConfig {
    /// The optimiser.
    #[serde(default)]
    pub solver: GraphSolver,
    /// Levenberg-Marquardt parameters (used with `solver = "lm"`).
    #[serde(default)]
    pub lm: LmParams,
    /// Gauss-Newton parameters (used with `solver = "gn"`).
    #[serde(default)]
    pub gn: GnParams,
    /// A robust kernel given to the factors selected by [`robust_scope`](Self::robust_scope).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robust: Option<RobustConfig>,
    /// Which factors get the kernel.
    #[serde(default)]
    pub robust_scope: RobustScope,
    /// Whether `finish` computes the marginal covariances of the timeline states.
    #[serde(default = "yes")]
    pub covariances: bool,
    /// Whether the first timeline state is held fixed (fixing the gauge of a pose graph).
    #[serde(default = "yes")]
    pub fix_first: bool,
}

fn yes() -> bool {
    true
}

impl Default for GraphEstimatorConfig {
    fn default() -> Self {
        Self {
            solver: GraphSolver::Lm,
            lm: LmParams::default(),
            gn: GnParams::default(),
            robust: None,
            robust_scope: RobustScope::All,
            covariances: true,
            fix_first: true,
        }
    }
}

#[typetag::serde(name = "graph")]
impl EstimatorConfig for GraphEstimatorConfig {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Estimator>, ConfigError> {
        match self.solver {
            GraphSolver::Lm => self
                .lm
                .validate()
                .map_err(|e| ctx.invalid(&format!("lm.{}", e.field), e.to_string()))?,
            GraphSolver::Gn => self
                .gn
                .validate()
                .map_err(|e| ctx.invalid(&format!("gn.{}", e.field), e.to_string()))?,
        }
        if let Some(r) = &self.robust {
            r.build()
                .map_err(|e| ctx.invalid("robust", e.to_string()))?;
        }
        Ok(Box::new(GraphEstimator::new(self.clone())))
    }
    fn clone_box(&self) -> Box<dyn EstimatorConfig> {
        Box::new(self.clone())
    }
}

/// The example registered with the `graph` plugin.
#[must_use]
pub fn example() -> GraphEstimatorConfig {
    GraphEstimatorConfig::default()
}

submit_plugin!(
    estimator,
    GraphEstimatorConfig,
    "Batch factor-graph optimisation of everything the sensors produced (LM or GN, optional \
     robust kernel), marginal covariances of the states; leaves the pose graph for `g2o`",
    example = example()
);

/// The runtime `graph` estimator: collects factors and initial guesses, solves in `finish`.
#[derive(Debug)]
pub struct GraphEstimator {
    config: GraphEstimatorConfig,
    factors: Vec<Box<dyn Factor>>,
    values: Values,
}

impl GraphEstimator {
    /// An empty estimator with `config` (not validated: [`EstimatorConfig::build`] does that).
    #[must_use]
    pub fn new(config: GraphEstimatorConfig) -> Self {
        Self {
            config,
            factors: Vec::new(),
            values: Values::new(),
        }
    }
}

impl Estimator for GraphEstimator {
    fn name(&self) -> &str {
        "graph"
    }

    fn add(&mut self, _stamp: f64, output: SensorOutput) -> Result<(), EstimatorError> {
        for (key, value) in output.initial {
            if !self.values.contains(key) {
                self.values.insert_dyn(key, value);
            }
        }
        self.factors.extend(output.factors);
        Ok(())
    }

    fn current(&self) -> &Values {
        &self.values
    }

    fn finish(&mut self, timeline: &Timeline) -> Result<Estimate, EstimatorError> {
        let mut missing: BTreeSet<Key> = BTreeSet::new();
        for f in &self.factors {
            for &k in f.keys() {
                if !self.values.contains(k) {
                    missing.insert(k);
                }
            }
        }
        if !missing.is_empty() {
            let names: Vec<String> = missing.iter().map(ToString::to_string).collect();
            return Err(EstimatorError::InvalidProblem(format!(
                "no initial guess for variable(s) {}: the graph estimator needs one for every \
                 variable a factor reads (a sensor's `initial`, or a prior)",
                names.join(", ")
            )));
        }
        let mut graph = FactorGraph {
            factors: core::mem::take(&mut self.factors),
            values: self.values.clone(),
            fixed: BTreeSet::new(),
        };
        if self.config.fix_first {
            let first = timeline
                .states()
                .map(|(_, k)| k)
                .find(|&k| graph.values.contains(k))
                .or_else(|| graph.values.keys().next());
            if let Some(k) = first {
                graph.fixed.insert(k);
            }
        }
        if let Some(r) = &self.config.robust {
            attach_robust(&mut graph, r, self.config.robust_scope)
                .map_err(|e| EstimatorError::InvalidProblem(e.to_string()))?;
        }
        let failed = |e: crate::optimizer::OptimizeError| EstimatorError::Failed(e.to_string());
        let report = match self.config.solver {
            GraphSolver::Lm => levenberg_marquardt(&mut graph, &self.config.lm).map_err(failed)?,
            GraphSolver::Gn => gauss_newton(&mut graph, &self.config.gn).map_err(failed)?,
        };
        let mut estimate = Estimate::default();
        for (k, v) in graph.values.iter() {
            estimate.values.insert_dyn(k, v.clone_box());
        }
        if self.config.covariances {
            let keys: Vec<Key> = timeline
                .states()
                .map(|(_, k)| k)
                .filter(|&k| graph.values.contains(k))
                .collect();
            if !keys.is_empty() {
                let marginals = Marginals::compute(&graph, &keys)
                    .map_err(|e| EstimatorError::Failed(format!("marginal covariances: {e}")))?;
                for &k in &keys {
                    if let Some(c) = marginals.covariance(k) {
                        estimate.covariances.insert(k, c);
                    }
                }
            }
        }
        let (file, skipped) = pose_graph_of(&graph);
        let m = &mut estimate.metrics;
        m.insert("solver".into(), self.config.solver.name().into());
        m.insert("initial_cost".into(), report.initial_cost.into());
        m.insert("final_cost".into(), report.final_cost.into());
        m.insert("iterations".into(), report.iterations.into());
        m.insert("converged".into(), report.converged.into());
        m.insert(
            "termination".into(),
            format!("{:?}", report.termination).into(),
        );
        m.insert("seconds".into(), report.seconds.into());
        m.insert("factors".into(), graph.factors.len().into());
        m.insert("variables".into(), graph.values.len().into());
        m.insert("skipped_factors".into(), skipped.into());
        estimate
            .artifacts
            .insert(POSE_GRAPH_ARTIFACT.to_owned(), Arc::new(file));
        self.factors = graph.factors;
        Ok(estimate)
    }
}

/// The relative measurement of a binary factor between two poses of `G`, when it is a between
/// factor `r = Log(Z⁻¹ Xi⁻¹ Xj)`: `Z = Xi⁻¹ Xj Exp(−r)`, recovered at the current values and
/// checked at a perturbed `Xj` (a factor of another form does not give back the same `Z`).
fn between_measurement<G: LieGroup<D>, const D: usize>(
    factor: &dyn Factor,
    values: &Values,
) -> Option<G> {
    let [a, b] = factor.keys() else {
        return None;
    };
    if factor.dim() != D {
        return None;
    }
    let xi = *values.get::<G, D>(*a).ok()?;
    let xj = *values.get::<G, D>(*b).ok()?;
    let z_at = |xj: G| -> Option<G> {
        let mut v = Values::new();
        v.insert(*a, xi);
        v.insert(*b, xj);
        let r = factor.evaluate(&v, false).ok()?.residual;
        if r.len() != D {
            return None;
        }
        let r = SVector::<f64, D>::from_column_slice(r.as_slice());
        Some(xi.between(&xj).compose(&G::exp(&(-r))))
    };
    let z = z_at(xj)?;
    let delta = SVector::<f64, D>::from_fn(|k, _| 0.1 + 0.05 * k as f64);
    let z2 = z_at(xj.compose(&G::exp(&delta)))?;
    (z.between(&z2).log().norm() < 1e-6).then_some(z)
}

/// The optimised pose graph of `graph` as a file: one vertex per SE(2)/SE(3) variable (ids: the
/// key indices when all poses share one symbol, else 0, 1, ... in key order) and one edge per
/// between factor on two poses, with the factor's information matrix scaled by its
/// [`weight`](Factor::weight) (a factor switched off, weight 0 — a loop closure that graduated
/// non-convexity rejected — is left out). Returns it with the number of factors that are not such
/// edges.
fn pose_graph_of(graph: &FactorGraph) -> (PoseGraphFile, usize) {
    let mut poses: Vec<(Key, FilePose)> = Vec::new();
    for k in graph.values.keys() {
        if let Ok(p) = graph.values.get::<SE2, 3>(k) {
            poses.push((k, se2_pose(p)));
        } else if let Ok(p) = graph.values.get::<SE3, 6>(k) {
            poses.push((k, se3_pose(p)));
        }
    }
    let one_symbol = poses.windows(2).all(|w| w[0].0.symbol() == w[1].0.symbol());
    let ids: BTreeMap<Key, u64> = poses
        .iter()
        .enumerate()
        .map(|(n, (k, _))| (*k, if one_symbol { k.index() } else { n as u64 }))
        .collect();
    let mut file = PoseGraphFile {
        vertices: poses
            .iter()
            .map(|(k, pose)| FileVertex {
                id: ids[k],
                pose: *pose,
                line: 0,
            })
            .collect(),
        ..PoseGraphFile::default()
    };
    for k in &graph.fixed {
        if let Some(&id) = ids.get(k) {
            file.fixed.insert(id);
        }
    }
    let mut skipped = 0;
    for f in &graph.factors {
        let f = f.as_ref();
        let weight = f.weight();
        if weight == 0.0 {
            continue;
        }
        let measurement = between_measurement::<SE2, 3>(f, &graph.values)
            .map(|z| se2_pose(&z))
            .or_else(|| between_measurement::<SE3, 6>(f, &graph.values).map(|z| se3_pose(&z)));
        let (Some(measurement), [a, b]) = (measurement, f.keys()) else {
            skipped += 1;
            continue;
        };
        let (Some(&from), Some(&to)) = (ids.get(a), ids.get(b)) else {
            skipped += 1;
            continue;
        };
        file.edges.push(FileEdge {
            from,
            to,
            measurement,
            information: f.noise().information() * weight,
            line: 0,
        });
    }
    (file, skipped)
}

fn se2_pose(p: &SE2) -> FilePose {
    FilePose::Se2 {
        x: p.x(),
        y: p.y(),
        theta: p.theta(),
    }
}

fn se3_pose(p: &SE3) -> FilePose {
    let q = p.rotation().quaternion();
    let t = p.translation();
    FilePose::Se3 {
        translation: [t.x, t.y, t.z],
        quaternion_xyzw: [q.i, q.j, q.k, q.w],
    }
}

// ---------------------------------------------------------------------------------------------
// The g2o output
// ---------------------------------------------------------------------------------------------

/// Config of the `g2o` output: the optimised pose graph of an estimator that provides one
/// ([`POSE_GRAPH_PROVIDERS`]).
///
/// ```toml
/// [[outputs]]
/// type = "g2o"
/// path = "out/optimized.g2o"   # relative to the config file
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct G2oOutput {
    /// The g2o file to write (through a temporary file renamed into place).
    pub path: PathBuf,
}

/// The runtime `g2o` writer.
#[derive(Debug, Clone)]
struct G2oWriter {
    path: PathBuf,
}

#[typetag::serde(name = "g2o")]
impl OutputConfig for G2oOutput {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Output>, ConfigError> {
        Ok(Box::new(G2oWriter {
            path: ctx.resolve(&self.path),
        }))
    }
    fn clone_box(&self) -> Box<dyn OutputConfig> {
        Box::new(self.clone())
    }
}

impl Output for G2oWriter {
    fn write(&self, result: &RunResult) -> Result<OutputReport, WriteError> {
        let file = result
            .estimate
            .artifacts
            .get(POSE_GRAPH_ARTIFACT)
            .and_then(|a| a.downcast_ref::<PoseGraphFile>())
            .ok_or_else(|| {
                WriteError::Missing(format!(
                    "the g2o output needs the pose graph of the estimator (artefact `{}`), \
                     which only these estimators provide: {}",
                    POSE_GRAPH_ARTIFACT,
                    POSE_GRAPH_PROVIDERS.join(", ")
                ))
            })?;
        let text = format_g2o(file);
        estimate_core::write_atomic(&self.path, |w| w.write_all(text.as_bytes()))?;
        let mut metrics = serde_json::Map::new();
        metrics.insert("vertices".into(), file.vertices.len().into());
        metrics.insert("edges".into(), file.edges.len().into());
        if let Some(s) = result.estimate.metrics.get("skipped_factors") {
            metrics.insert("skipped_factors".into(), s.clone());
        }
        Ok(OutputReport {
            path: Some(self.path.clone()),
            metrics,
        })
    }
}

submit_plugin!(
    output,
    G2oOutput,
    "The optimised pose graph as a g2o file (vertices, between edges with their information)",
    example = G2oOutput {
        path: "out/optimized.g2o".into(),
    }
);
