//! The Rauch-Tung-Striebel smoother on manifold states, run backwards over the EKF's
//! prediction records.
//!
//! For each prediction `k → k+1` the filter stores the filtered moments `(x̂_k, P_k)` over its
//! variables just before the prediction, the predicted moments `(x̂_{k+1|k}, P_{k+1|k})` over
//! the variables just after it (the new state plus the carried augmented variables) and the
//! transition Jacobian `F_k = ∂δ_{k+1}/∂δ_k` (`−J_n⁻¹ J_a` rows for the new state, identity rows
//! for carried variables, `I` for a random-walk state). The backward pass is
//!
//! - `G_k = P_k F_kᵀ P_{k+1|k}⁻¹`,
//! - `x_k^s = x̂_k ⊕ G_k (x_{k+1}^s ⊖ x̂_{k+1|k})`,
//! - `P_k^s = P_k + G_k (P_{k+1}^s − P_{k+1|k}) G_kᵀ`,
//!
//! with `⊖` per variable in the right-perturbation tangent of the predicted value, and
//! `x_{k+1}^s`, `P_{k+1}^s` restricted to the predicted variables (an augmented variable
//! introduced after the prediction is not part of it). The tangent-frame difference between
//! `x̂_{k+1|k}` and `x_{k+1}^s` is neglected (first order, as in every manifold RTS). Variables
//! never marginalised (augmented ones) keep their final filtered value, which for a constant
//! variable is its smoothed value.

use std::collections::BTreeMap;

use estimate_core::{Estimate, EstimatorError, Key, Values};
use estimate_manifold::DynManifold;
use nalgebra::{DMatrix, DVector};

use crate::ekf::Layout;

/// The moments the smoother needs from one prediction.
#[derive(Debug, Clone)]
pub struct RtsStep {
    /// The filter's variables before the prediction.
    pub filtered_layout: Layout,
    /// Their filtered values, in layout order.
    pub filtered_values: Vec<Box<dyn DynManifold>>,
    /// `P_k`.
    pub filtered_cov: DMatrix<f64>,
    /// The variables after the prediction (old states marginalised).
    pub predicted_layout: Layout,
    /// Their predicted values.
    pub predicted_values: Vec<Box<dyn DynManifold>>,
    /// `P_{k+1|k}`.
    pub predicted_cov: DMatrix<f64>,
    /// `F_k` (`predicted dim × filtered dim`).
    pub transition: DMatrix<f64>,
}

/// A joint Gaussian over some variables: values by key and the covariance in layout order.
struct Joint {
    layout: Layout,
    values: BTreeMap<Key, Box<dyn DynManifold>>,
    cov: DMatrix<f64>,
}

impl Joint {
    /// The rows of `layout`'s variables in this joint's covariance, or `None` if one is missing.
    fn rows_of(&self, layout: &Layout) -> Option<Vec<usize>> {
        let mut rows = Vec::with_capacity(layout.dim());
        for s in layout.slots() {
            let mine = self.layout.find(s.key)?;
            if mine.dim != s.dim {
                return None;
            }
            rows.extend(mine.offset..mine.offset + mine.dim);
        }
        Some(rows)
    }
}

/// Runs the backward pass over `steps`, starting from the final filter state, and overwrites
/// the smoothed variables' values and covariances in `estimate`.
///
/// # Errors
/// [`EstimatorError::Failed`] when a stored predicted covariance is singular or a value cannot
/// be moved.
pub fn smooth(
    steps: &[RtsStep],
    layout: &Layout,
    current: &Values,
    cov: &DMatrix<f64>,
    estimate: &mut Estimate,
) -> Result<(), EstimatorError> {
    let mut values = BTreeMap::new();
    for s in layout.slots() {
        values.insert(s.key, current.get_dyn(s.key)?.clone_box());
    }
    let mut next = Joint {
        layout: layout.clone(),
        values,
        cov: cov.clone(),
    };
    for step in steps.iter().rev() {
        let Some(rows) = next.rows_of(&step.predicted_layout) else {
            return Err(EstimatorError::Failed(
                "RTS: the smoothed state does not hold a stored prediction's variables".into(),
            ));
        };
        let ps_next = crate::ekf::select_square(&next.cov, &rows);
        // Δ = x_{k+1}^s ⊖ x̂_{k+1|k}.
        let mut delta = DVector::zeros(step.predicted_layout.dim());
        for (s, pred) in step.predicted_layout.slots().iter().zip(&step.predicted_values) {
            let smoothed = next
                .values
                .get(&s.key)
                .ok_or_else(|| EstimatorError::Failed(format!("RTS: no smoothed {}", s.key)))?;
            smoothed
                .minus_into(pred.as_ref(), &mut delta.as_mut_slice()[s.offset..s.offset + s.dim])
                .map_err(|e| EstimatorError::Failed(format!("RTS: {e}")))?;
        }
        // G = P_k Fᵀ P_{k+1|k}⁻¹ = (P_{k+1|k}⁻¹ F P_k)ᵀ (both covariances symmetric).
        let fp = &step.transition * &step.filtered_cov;
        let solved = match step.predicted_cov.clone().cholesky() {
            Some(c) => c.solve(&fp),
            None => step
                .predicted_cov
                .clone()
                .lu()
                .solve(&fp)
                .ok_or_else(|| EstimatorError::Failed("RTS: singular predicted covariance".into()))?,
        };
        let g = solved.transpose();
        let correction = &g * &delta;
        let mut p = &step.filtered_cov + &g * (ps_next - &step.predicted_cov) * g.transpose();
        crate::ekf::symmetrise(&mut p);
        let mut values = BTreeMap::new();
        for (s, filtered) in step.filtered_layout.slots().iter().zip(&step.filtered_values) {
            let mut v = filtered.clone_box();
            v.plus_assign(&correction.as_slice()[s.offset..s.offset + s.dim])
                .map_err(|e| EstimatorError::Failed(format!("RTS: {e}")))?;
            let block = p.view((s.offset, s.offset), (s.dim, s.dim)).into_owned();
            if crate::ekf::is_state(s.key) {
                estimate.values.insert_dyn(s.key, v.clone_box());
                estimate.covariances.insert(s.key, block);
            }
            values.insert(s.key, v);
        }
        next = Joint {
            layout: step.filtered_layout.clone(),
            values,
            cov: p,
        };
    }
    Ok(())
}
