//! The held previous state: a factor between the newest state and the one it was predicted from,
//! arriving in the `add` right after the prediction, is applied as a joint update.
//!
//! When a prediction introduces `X_k`, the state `X_{k−1}` it was predicted from leaves the
//! filter. Its cross-covariance with every variable that stays, and its own block, are kept
//! ([`Held`]). If the next `add` has a factor reading `X_{k−1}` (the `zero_velocity` sensor's
//! stop factor `Log(X_{k−1}⁻¹ X_k)`, made from the same wheel reading as the odometry that
//! predicted `X_k`, reaches the estimator in the next `add`) and the filter has not changed since
//! (no update, prediction or prior in between: the [`Counters`] are the same), `X_{k−1}`
//! re-enters with exactly the joint covariance it left with, the factor is an ordinary update on
//! `(X_{k−1}, X_k, …)`, and `X_{k−1}` leaves again with its updated value and marginal. Anything
//! else is unchanged: a state that no such factor reads keeps the value and marginal it left
//! with, and a factor on an older state, or after an intervening change, is still rejected (or
//! replayed with `max_lag > 0`).

use estimate_core::{Factor, Key};
use nalgebra::DMatrix;

use super::workspace::shaped;
use super::{Counters, Ekf, Slot, is_state};

/// The state that left the filter at the last prediction, with its covariances then.
#[derive(Debug, Default)]
pub(super) struct Held {
    /// The state, while it can re-enter.
    key: Option<Key>,
    /// `Cov(δ_rest, δ_held)`: rows in the order of the filter's layout after it left.
    cross: DMatrix<f64>,
    /// `Cov(δ_held)`.
    block: DMatrix<f64>,
    /// The filter's counters when it left (any change since makes `cross` stale).
    counters: Counters,
    /// Held by a one-pass prediction ([`Ekf::replace`]): the counters are taken at the
    /// marginalisation after the predictions, as for a state held there.
    fresh: bool,
}

impl Held {
    /// Holds `prev` as it leaves with a one-pass prediction: `fill` writes the column-major
    /// `rows × dim` cross-covariance (rows in the order of the layout after it left) and its
    /// `dim × dim` block.
    pub(super) fn hold(
        &mut self,
        prev: Slot,
        rows: usize,
        fill: impl FnOnce(&mut [f64], &mut [f64]),
    ) {
        shaped(&mut self.cross, rows, prev.dim);
        shaped(&mut self.block, prev.dim, prev.dim);
        fill(self.cross.as_mut_slice(), self.block.as_mut_slice());
        self.key = Some(prev.key);
        self.fresh = true;
    }
}

impl Ekf {
    /// Marginalises every state but `keep`, holding `previous` (if it leaves) for the next `add`.
    pub(super) fn marginalise_holding(&mut self, keep: Key, previous: Option<Key>) {
        if let Some(prev) = previous.filter(|p| *p != keep)
            && let Some(slot) = self.layout.find(prev)
        {
            let stays = |k: Key| !is_state(k) || k == keep;
            let rows: usize = self
                .layout
                .slots()
                .iter()
                .filter(|s| stays(s.key))
                .map(|s| s.dim)
                .sum();
            let held = &mut self.held;
            shaped(&mut held.cross, rows, slot.dim);
            let mut r = 0;
            for s in self.layout.slots().iter().filter(|s| stays(s.key)) {
                held.cross
                    .view_mut((r, 0), (s.dim, slot.dim))
                    .copy_from(&self.cov.view((s.offset, slot.offset), (s.dim, slot.dim)));
                r += s.dim;
            }
            shaped(&mut held.block, slot.dim, slot.dim);
            held.block.copy_from(
                &self
                    .cov
                    .view((slot.offset, slot.offset), (slot.dim, slot.dim)),
            );
            held.key = Some(prev);
            held.counters = self.counters;
            held.fresh = false;
        } else if self.held.fresh {
            self.held.counters = self.counters;
            self.held.fresh = false;
        }
        self.marginalise_states_except(keep);
    }

    /// Brings the held state back into the filter when one of `factors` reads it and nothing
    /// changed since it left; returns it (the caller marginalises it again after the `add`).
    pub(super) fn restore_held(&mut self, factors: &[Box<dyn Factor>]) -> Option<Key> {
        let key = self.held.key?;
        let valid = self.counters == self.held.counters
            && !self.layout.contains(key)
            && self.layout.dim() == self.held.cross.nrows()
            && factors.iter().any(|f| f.keys().contains(&key));
        if !valid {
            return None;
        }
        self.held.key = None;
        let dim = self.held.block.nrows();
        let cross = std::mem::replace(&mut self.held.cross, DMatrix::zeros(0, 0));
        let block = std::mem::replace(&mut self.held.block, DMatrix::zeros(0, 0));
        let mut w = self.take_work();
        self.grow(key, dim, &cross, &block, &mut w.spare);
        self.work = Some(w);
        self.held.cross = cross;
        self.held.block = block;
        self.marginals.remove(key);
        Some(key)
    }
}
