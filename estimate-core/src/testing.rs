//! Test harnesses for factor authors: [`check_factor_jacobians`] is the one-line test every
//! sensor model adds for each factor it produces.

use nalgebra::{DMatrix, DVector};

use crate::{Factor, Key, Values};

/// The finite-difference step of [`check_factor_jacobians`].
pub const CHECK_STEP: f64 = 1e-6;

/// Checks every analytic Jacobian of `factor` at `values` against central differences.
///
/// The Jacobians come from `factor.evaluate(values, true)`; the reference for key `k` and tangent
/// direction `i` is `(r(x_k ⊕ h eᵢ) − r(x_k ⊖ h eᵢ)) / 2h` with `h = 1e-6`, each perturbation
/// applied through the type-erased [`DynManifold::plus_assign`](estimate_manifold::DynManifold)
/// on a copy of `values` (so it exercises the same right-perturbation chart the optimisers use).
/// A Jacobian passes when `‖J − J_num‖_F / max(1, ‖J_num‖_F) ≤ tol`.
///
/// # Errors
/// A message naming the factor, the key, the relative error, the worst entry (row, column,
/// analytic and numerical values) and both matrices; or why the factor could not be evaluated
/// (a missing key, wrong shapes, a failed perturbation).
///
/// # Example
/// ```
/// use estimate_core::testing::check_factor_jacobians;
/// use estimate_core::{BetweenResidual, BinaryFactor, Isotropic, Key, Values};
/// use estimate_manifold::SE2;
///
/// let (a, b) = (Key::new('x', 0), Key::new('x', 1));
/// let factor = BinaryFactor::new(
///     BetweenResidual::new(SE2::new(1.0, 0.2, 0.3)),
///     a,
///     b,
///     Box::new(Isotropic::from_sigma(3, 0.1)?),
/// )?;
/// let mut values = Values::new();
/// values.insert(a, SE2::new(0.5, -1.0, 2.0));
/// values.insert(b, SE2::new(1.2, 0.3, -2.5));
/// check_factor_jacobians(&factor, &values, 1e-6)?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn check_factor_jacobians(
    factor: &dyn Factor,
    values: &Values,
    tol: f64,
) -> Result<(), String> {
    let name = factor.name();
    let eval = factor
        .evaluate(values, true)
        .map_err(|e| format!("factor {name}: cannot evaluate: {e}"))?;
    let keys = factor.keys();
    if eval.jacobians.len() != keys.len() {
        return Err(format!(
            "factor {name}: {} Jacobians for {} keys {keys:?}",
            eval.jacobians.len(),
            keys.len()
        ));
    }
    let m = eval.residual.len();
    for (&key, j) in keys.iter().zip(&eval.jacobians) {
        let dim = values
            .get_dyn(key)
            .map_err(|e| format!("factor {name}: {e}"))?
            .dim();
        if j.shape() != (m, dim) {
            return Err(format!(
                "factor {name}: Jacobian w.r.t. {key} is {}×{}, expected {m}×{dim} (residual × tangent)",
                j.nrows(),
                j.ncols()
            ));
        }
        let mut j_num = DMatrix::<f64>::zeros(m, dim);
        for c in 0..dim {
            let plus = perturbed_residual(factor, values, key, c, CHECK_STEP, m)?;
            let minus = perturbed_residual(factor, values, key, c, -CHECK_STEP, m)?;
            j_num.set_column(c, &((plus - minus) / (2.0 * CHECK_STEP)));
        }
        let diff = j - &j_num;
        let relative = diff.norm() / j_num.norm().max(1.0);
        if relative.is_nan() || relative > tol {
            let (mut row, mut col, mut worst) = (0, 0, f64::NEG_INFINITY);
            for cc in 0..dim {
                for rr in 0..m {
                    let d = diff[(rr, cc)].abs();
                    if d > worst || d.is_nan() {
                        (row, col, worst) = (rr, cc, d);
                    }
                }
            }
            return Err(format!(
                "factor {name}: Jacobian w.r.t. {key} is off: relative error {relative:.3e} > tolerance \
                 {tol:.1e}; worst entry ({row}, {col}): analytic {:.9e}, numerical {:.9e}\n\
                 analytic:{j}numerical:{j_num}",
                j[(row, col)],
                j_num[(row, col)],
            ));
        }
    }
    Ok(())
}

/// The residual at `values` with variable `key` perturbed by `step` along tangent direction `c`.
fn perturbed_residual(
    factor: &dyn Factor,
    values: &Values,
    key: Key,
    c: usize,
    step: f64,
    m: usize,
) -> Result<DVector<f64>, String> {
    let name = factor.name();
    let mut shifted = values.clone();
    let var = shifted
        .get_dyn_mut(key)
        .map_err(|e| format!("factor {name}: {e}"))?;
    let mut delta = vec![0.0; var.dim()];
    delta[c] = step;
    var.plus_assign(&delta)
        .map_err(|e| format!("factor {name}: cannot perturb {key}: {e}"))?;
    let r = factor
        .evaluate(&shifted, false)
        .map_err(|e| format!("factor {name}: cannot evaluate at {key} perturbed: {e}"))?
        .residual;
    if r.len() != m {
        return Err(format!(
            "factor {name}: residual length changed from {m} to {} when {key} was perturbed",
            r.len()
        ));
    }
    Ok(r)
}
