//! Delayed (out-of-sequence) measurements: the buffer of recent `add`s with the filter state
//! before each, and the replay that re-runs the filter from a delayed measurement's state.
//!
//! Every `add` within `max_lag` seconds of the newest state is kept as a [`Step`]: its stamp,
//! its factors and initial guesses, and a [`Snapshot`] of the filter before it. A factor on a
//! past state (one that has left the filter) at stamp `t ≥ newest − max_lag` becomes a new step
//! inserted after the last buffered step with stamp `≤ t`; the filter is restored to the snapshot
//! of the step after it and every later step is processed again. A factor on an older past
//! state is rejected ([`RejectReason::BeyondLag`]) with a warning on stderr.

use estimate_core::{EstimatorError, Factor, Key, SensorOutput, Timeline};
use estimate_manifold::DynManifold;
use nalgebra::DMatrix;

use super::{Counters, Ekf, Innovation, Layout, RejectReason};

/// The filter state before a step.
#[derive(Debug, Clone)]
pub(super) struct Snapshot {
    layout: Layout,
    cov: DMatrix<f64>,
    values: Vec<(Key, Box<dyn DynManifold>)>,
    newest: Option<(f64, Key)>,
    introduced: usize,
    rts: usize,
    rejections: usize,
    counters: Counters,
    last_innovation: Option<Innovation>,
    nis: super::Nis,
}

/// One buffered `add`.
#[derive(Debug)]
pub(super) struct Step {
    pub(super) stamp: f64,
    before: Snapshot,
    factors: Vec<Box<dyn Factor>>,
    initial: Vec<(Key, Box<dyn DynManifold>)>,
}

impl Ekf {
    fn snapshot(&self) -> Snapshot {
        Snapshot {
            layout: self.layout.clone(),
            cov: self.cov.clone(),
            values: self
                .layout
                .slots()
                .iter()
                .filter_map(|s| {
                    self.current
                        .get_dyn(s.key)
                        .ok()
                        .map(|v| (s.key, v.clone_box()))
                })
                .collect(),
            newest: self.newest,
            introduced: self.introduced.len(),
            rts: self.rts.len(),
            rejections: self.rejections.len(),
            counters: self.counters,
            last_innovation: self.last_innovation,
            nis: self.nis.clone(),
        }
    }

    fn restore(&mut self, s: &Snapshot) {
        for (key, _) in self.introduced.drain(s.introduced..) {
            self.known.remove(&key);
            self.current.remove(key);
            self.marginals.remove(key);
        }
        for (key, value) in &s.values {
            self.current.insert_dyn(*key, value.clone());
            self.marginals.remove(*key);
        }
        self.layout = s.layout.clone();
        self.cov = s.cov.clone();
        self.newest = s.newest;
        self.rts.truncate(s.rts);
        // Rejections recorded by the replayed steps are recorded again when they re-run.
        self.rejections.truncate(s.rejections);
        let replays = self.counters.replays;
        let delayed = self.counters.delayed;
        self.counters = s.counters;
        self.counters.replays = replays;
        self.counters.delayed = delayed;
        self.last_innovation = s.last_innovation;
        self.nis.clone_from(&s.nis);
        self.seed_declared();
    }

    /// Processes one step, buffering it when `max_lag > 0`.
    fn run_step(
        &mut self,
        stamp: f64,
        factors: Vec<Box<dyn Factor>>,
        initial: Vec<(Key, Box<dyn DynManifold>)>,
    ) -> Result<(), EstimatorError> {
        if self.settings.max_lag <= 0.0 {
            return self.process(stamp, &factors, initial);
        }
        let before = self.snapshot();
        self.process(stamp, &factors, initial.clone())?;
        self.steps.push_back(Step {
            stamp,
            before,
            factors,
            initial,
        });
        Ok(())
    }

    /// The entry point of `Estimator::add`: routes factors on past states to the replay.
    pub(super) fn add_output(
        &mut self,
        stamp: f64,
        output: SensorOutput,
    ) -> Result<(), EstimatorError> {
        let SensorOutput { factors, initial } = output;
        let restored = self.restore_held(&factors);
        let is_delayed = |f: &dyn Factor| f.keys().iter().any(|k| self.is_past(*k));
        let (delayed, now): (Vec<_>, Vec<_>) = if factors.iter().any(|f| is_delayed(f.as_ref())) {
            factors.into_iter().partition(|f| is_delayed(f.as_ref()))
        } else {
            (Vec::new(), factors)
        };
        if !now.is_empty() || !initial.is_empty() {
            self.run_step(stamp, now, initial)?;
        }
        for f in delayed {
            self.delayed(stamp, f)?;
        }
        if let Some(key) = restored {
            self.marginalise_states_where(|k| k == key);
        }
        self.prune();
        Ok(())
    }

    /// A factor on a past state: replay within the lag, reject beyond it.
    ///
    /// A factor that links a past (already marginalised) state with a state still in the filter
    /// or entering it, such as the `gauss_markov` GNSS factor chaining the previous fix's state
    /// with the current one, cannot be replayed: at the past stamp its newer state does not
    /// exist yet. Within the lag it is an [`EstimatorError::InvalidProblem`] naming the factor
    /// and the backends that can use it; beyond the lag it is rejected like any late factor, the
    /// rejection's detail saying the same.
    fn delayed(&mut self, stamp: f64, f: Box<dyn Factor>) -> Result<(), EstimatorError> {
        let newer = f.keys().iter().find(|k| !self.is_past(**k)).copied();
        let chained = |current: Key| {
            format!(
                "factor `{}` links a state the filter has already marginalised with {current}, \
                 which is newer: a filter keeps only its newest state, so chained measurements \
                 (e.g. gnss `noise.kind = \"gauss_markov\"`) need a smoother (estimator \
                 `fixed_lag` or `graph`) or, for coloured GNSS noise, the `correlated_fusion` \
                 estimator; with the EKF use `noise.kind = \"white\"`, and for coloured \
                 errors add `bias_state = \"gnss_bias\"` to the gnss sensor with the \
                 Gauss-Markov state `augment = [{{ name = \"gnss_bias\", dim = 2, prior = \
                 [0.0, 0.0], sigma = [σ], gauss_markov = {{ tau = τ }} }}]` in [estimator] (the \
                 shaping-filter augmentation)",
                f.name()
            )
        };
        let at = f
            .keys()
            .iter()
            .filter(|k| self.is_past(**k))
            .filter_map(|k| self.known.get(k).copied())
            .fold(f64::NEG_INFINITY, f64::max);
        let newest = self.newest.map_or(stamp, |(s, _)| s);
        let lag = self.settings.max_lag;
        let position = self
            .steps
            .partition_point(|s| s.stamp <= at + Timeline::TOLERANCE);
        if lag <= 0.0 || at < newest - lag || position == self.steps.len() {
            let mut detail = format!(
                "on the state at t = {at} s, {:.6} s behind the newest state (max_lag = {lag} s)",
                newest - at
            );
            if let Some(current) = newer {
                detail = format!("{detail}; {}", chained(current));
            }
            self.reject(stamp, f.as_ref(), None, RejectReason::BeyondLag, detail);
            return Ok(());
        }
        if let Some(current) = newer {
            return Err(EstimatorError::InvalidProblem(format!(
                "t = {stamp} s: {}",
                chained(current)
            )));
        }
        let tail: Vec<Step> = self.steps.drain(position..).collect();
        let Some(first) = tail.first() else {
            return Ok(());
        };
        let before = first.before.clone();
        self.restore(&before);
        self.counters.replays += 1;
        self.counters.delayed += 1;
        self.run_step(at, vec![f], Vec::new())?;
        for step in tail {
            self.run_step(step.stamp, step.factors, step.initial)?;
        }
        Ok(())
    }

    /// Drops buffered steps older than `max_lag` behind the newest state.
    fn prune(&mut self) {
        let Some((newest, _)) = self.newest else {
            return;
        };
        let lag = self.settings.max_lag;
        while self
            .steps
            .front()
            .is_some_and(|s| s.stamp < newest - lag - Timeline::TOLERANCE)
        {
            self.steps.pop_front();
        }
    }
}
