//! The [`LinearSolver`] trait and its sparse-Cholesky implementation on faer.
//!
//! [`SparseCholesky`] splits the work the way a Gauss-Newton loop with a fixed sparsity pattern
//! wants: [`analyze`](LinearSolver::analyze) computes the fill-reducing ordering and the symbolic
//! factor once (faer's `factorize_symbolic_cholesky` with `SymmetricOrdering::Amd`, i.e. the
//! approximate minimum degree ordering of Amestoy, Davis & Duff, computed on the scalar pattern;
//! faer then picks a simplicial or supernodal factor from the predicted flop count), and every
//! [`factorize`](LinearSolver::factorize) reuses it, writing the numeric factor into a buffer
//! allocated once. Everything runs with `Par::Seq`: the machines this targets are shared and the
//! per-iteration problems are small.
//!
//! The trait insulates the optimisers from faer's API, which is renamed between releases.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltError;
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

use super::SparsePattern;

/// Why a linear solve failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LinearSolverError {
    /// The matrix is not (numerically) positive definite: the Cholesky pivot of scalar column
    /// `column` (in the caller's, unpermuted numbering) was not positive.
    #[error("the normal equations are not positive definite (pivot at column {column})")]
    NotPositiveDefinite {
        /// The column whose pivot failed.
        column: usize,
    },
    /// `factorize` or `solve` called before `analyze`, or with values of the wrong length.
    #[error("linear solver misuse: {0}")]
    Usage(&'static str),
    /// faer ran out of memory or reported another non-numerical failure.
    #[error("sparse Cholesky failed: {0}")]
    Backend(String),
}

/// A solver for the symmetric positive-definite systems `H x = b` of the optimisers, with the
/// symbolic analysis of the (fixed) pattern separated from the numeric factorisation.
pub trait LinearSolver {
    /// Analyses the sparsity pattern (ordering, symbolic factor). Called once per pattern.
    ///
    /// # Errors
    /// [`LinearSolverError::Backend`] on allocation failure.
    fn analyze(&mut self, pattern: &SparsePattern) -> Result<(), LinearSolverError>;

    /// Factorises `H` given by `values` aligned with the analysed pattern.
    ///
    /// # Errors
    /// [`LinearSolverError::NotPositiveDefinite`] naming the failing column.
    fn factorize(&mut self, values: &[f64]) -> Result<(), LinearSolverError>;

    /// Solves `H x = rhs` in place with the last factorisation.
    ///
    /// # Errors
    /// [`LinearSolverError::Usage`] when nothing has been factorised.
    fn solve_in_place(&mut self, rhs: &mut [f64]) -> Result<(), LinearSolverError>;
}

/// Sparse `LLᵀ` on faer with the AMD ordering and a cached symbolic factor (see the module doc).
#[derive(Default)]
pub struct SparseCholesky {
    pattern: Option<SparsePattern>,
    symbolic: Option<SymbolicCholesky<usize>>,
    factor: Vec<f64>,
    factorized: bool,
    stack: Option<MemBuffer>,
}

impl core::fmt::Debug for SparseCholesky {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("SparseCholesky")
            .field("dim", &self.pattern.as_ref().map(|p| p.dim))
            .field("factor_nnz", &self.factor_nnz())
            .field("factorized", &self.factorized)
            .finish_non_exhaustive()
    }
}

impl SparseCholesky {
    /// A solver with nothing analysed yet.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// The number of non-zeros of the Cholesky factor (after analysis).
    #[must_use]
    pub fn factor_nnz(&self) -> Option<usize> {
        self.symbolic.as_ref().map(SymbolicCholesky::len_val)
    }
}

impl LinearSolver for SparseCholesky {
    fn analyze(&mut self, pattern: &SparsePattern) -> Result<(), LinearSolverError> {
        let n = pattern.dim;
        let sym =
            SymbolicSparseColMatRef::new_checked(n, n, &pattern.col_ptr, None, &pattern.row_idx);
        let symbolic = factorize_symbolic_cholesky(
            sym,
            Side::Upper,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                ..Default::default()
            },
        )
        .map_err(|e| LinearSolverError::Backend(format!("{e:?}")))?;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        let stack =
            MemBuffer::try_new(req).map_err(|e| LinearSolverError::Backend(format!("{e:?}")))?;
        self.factor = vec![0.0; symbolic.len_val()];
        self.symbolic = Some(symbolic);
        self.stack = Some(stack);
        self.pattern = Some(pattern.clone());
        self.factorized = false;
        Ok(())
    }

    fn factorize(&mut self, values: &[f64]) -> Result<(), LinearSolverError> {
        let (Some(pattern), Some(symbolic), Some(stack)) =
            (&self.pattern, &self.symbolic, &mut self.stack)
        else {
            return Err(LinearSolverError::Usage("factorize before analyze"));
        };
        if values.len() != pattern.row_idx.len() {
            return Err(LinearSolverError::Usage(
                "values do not match the analysed pattern",
            ));
        }
        self.factorized = false;
        let n = pattern.dim;
        let sym =
            SymbolicSparseColMatRef::new_checked(n, n, &pattern.col_ptr, None, &pattern.row_idx);
        let a = SparseColMatRef::new(sym, values);
        let result = symbolic.factorize_numeric_llt::<f64>(
            &mut self.factor,
            a,
            Side::Upper,
            LltRegularization::default(),
            Par::Seq,
            MemStack::new(stack),
            Default::default(),
        );
        match result {
            Ok(_) => {
                self.factorized = true;
                Ok(())
            }
            Err(LltError::NonPositivePivot { index }) => {
                let column = symbolic
                    .perm()
                    .map_or(index, |p| p.arrays().0.get(index).copied().unwrap_or(index));
                Err(LinearSolverError::NotPositiveDefinite { column })
            }
        }
    }

    fn solve_in_place(&mut self, rhs: &mut [f64]) -> Result<(), LinearSolverError> {
        let (Some(symbolic), Some(stack)) = (&self.symbolic, &mut self.stack) else {
            return Err(LinearSolverError::Usage("solve before analyze"));
        };
        if !self.factorized {
            return Err(LinearSolverError::Usage(
                "solve without a successful factorize",
            ));
        }
        if rhs.len() != symbolic.nrows() {
            return Err(LinearSolverError::Usage(
                "right-hand side has the wrong length",
            ));
        }
        let llt = faer::sparse::linalg::cholesky::LltRef::new(symbolic, &self.factor);
        let n = rhs.len();
        let x = MatMut::from_column_major_slice_mut(rhs, n, 1);
        llt.solve_in_place_with_conj(Conj::No, x, Par::Seq, MemStack::new(stack));
        Ok(())
    }
}
