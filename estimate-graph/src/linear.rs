//! The linear algebra of one Gauss-Newton step: the block-sparse normal equations
//! [`NormalEquations`] (`H = AᵀA`, `g = Aᵀb` over the free variables) and the [`LinearSolver`]
//! that solves `H δ = −g`, with faer's sparse Cholesky behind it ([`SparseCholesky`]).

mod solver;
mod system;

pub use solver::{LinearSolver, LinearSolverError, SparseCholesky};
pub use system::{NormalEquations, SparsePattern, VariableLayout};
