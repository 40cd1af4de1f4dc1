//! The linear algebra of one Kalman update — the gain `K = P Hᵀ S⁻¹` with the innovation
//! distance `d² = νᵀ S⁻¹ ν`, and the Joseph form `(I − K H) P (I − K H)ᵀ + K R Kᵀ` (Bakirci et
//! al., eq. 32) — with fixed-size fast paths: states of up to 6 tangent dimensions and residuals
//! of up to 3 run on stack-allocated nalgebra matrices (the single-pose filter's hot path), the
//! rest on `DMatrix`.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

/// Calls `$dispatch!` with the (state, residual) dimensions that have fixed-size fast paths:
/// states up to 6, residuals up to 3 (no larger than the state).
macro_rules! with_fixed_sizes {
    ($dispatch:ident) => {
        $dispatch!(
            (1, 1),
            (2, 1),
            (3, 1),
            (4, 1),
            (5, 1),
            (6, 1),
            (2, 2),
            (3, 2),
            (4, 2),
            (5, 2),
            (6, 2),
            (3, 3),
            (4, 3),
            (5, 3),
            (6, 3)
        )
    };
}

/// `(d², K)` for prior covariance `p`, Jacobian `h`, noise `rcov` and innovation `nu`, or `None`
/// when `S = H P Hᵀ + R` is not positive definite.
#[must_use]
pub fn gain(
    p: &DMatrix<f64>,
    h: &DMatrix<f64>,
    rcov: &DMatrix<f64>,
    nu: &DVector<f64>,
) -> Option<(f64, DMatrix<f64>)> {
    macro_rules! dispatch {
        ($(($n:literal, $m:literal)),*) => {
            match (p.nrows(), h.nrows()) {
                $(($n, $m) => return gain_fixed::<$n, $m>(p, h, rcov, nu),)*
                _ => {}
            }
        };
    }
    with_fixed_sizes!(dispatch);
    let pht = p * h.transpose();
    let mut s = h * &pht + rcov;
    super::layout::symmetrise(&mut s);
    let chol = s.cholesky()?;
    let d2 = nu.dot(&chol.solve(nu));
    Some((d2, chol.solve(&pht.transpose()).transpose()))
}

fn gain_fixed<const N: usize, const M: usize>(
    p: &DMatrix<f64>,
    h: &DMatrix<f64>,
    rcov: &DMatrix<f64>,
    nu: &DVector<f64>,
) -> Option<(f64, DMatrix<f64>)> {
    let p = SMatrix::<f64, N, N>::from_column_slice(p.as_slice());
    let h = SMatrix::<f64, M, N>::from_column_slice(h.as_slice());
    let r = SMatrix::<f64, M, M>::from_column_slice(rcov.as_slice());
    let nu = SVector::<f64, M>::from_column_slice(nu.as_slice());
    let pht = p * h.transpose();
    let s = h * pht + r;
    let s = (s + s.transpose()) * 0.5;
    let chol = s.cholesky()?;
    let d2 = nu.dot(&chol.solve(&nu));
    let k = chol.solve(&pht.transpose()).transpose();
    Some((d2, DMatrix::from_column_slice(N, M, k.as_slice())))
}

/// The Joseph form `(I − K H) P (I − K H)ᵀ + K R Kᵀ`, symmetrised.
#[must_use]
pub fn joseph(
    p: &DMatrix<f64>,
    k: &DMatrix<f64>,
    h: &DMatrix<f64>,
    rcov: &DMatrix<f64>,
) -> DMatrix<f64> {
    macro_rules! dispatch {
        ($(($n:literal, $m:literal)),*) => {
            match (p.nrows(), h.nrows()) {
                $(($n, $m) => return joseph_fixed::<$n, $m>(p, k, h, rcov),)*
                _ => {}
            }
        };
    }
    with_fixed_sizes!(dispatch);
    let n = p.nrows();
    let ikh = DMatrix::<f64>::identity(n, n) - k * h;
    let mut out = &ikh * p * ikh.transpose() + k * rcov * k.transpose();
    super::layout::symmetrise(&mut out);
    out
}

fn joseph_fixed<const N: usize, const M: usize>(
    p: &DMatrix<f64>,
    k: &DMatrix<f64>,
    h: &DMatrix<f64>,
    rcov: &DMatrix<f64>,
) -> DMatrix<f64> {
    let p = SMatrix::<f64, N, N>::from_column_slice(p.as_slice());
    let k = SMatrix::<f64, N, M>::from_column_slice(k.as_slice());
    let h = SMatrix::<f64, M, N>::from_column_slice(h.as_slice());
    let r = SMatrix::<f64, M, M>::from_column_slice(rcov.as_slice());
    let ikh = SMatrix::<f64, N, N>::identity() - k * h;
    let out = ikh * p * ikh.transpose() + k * r * k.transpose();
    let out = (out + out.transpose()) * 0.5;
    DMatrix::from_column_slice(N, N, out.as_slice())
}
