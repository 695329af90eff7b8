//! The linearized model a solver iterates on: the dense one of a [`Problem`](crate::Problem)
//! (QR or normal Cholesky) or a block problem's Schur or sparse one. The solver loops see only
//! this, so Gauss-Newton and Levenberg-Marquardt are written once for both.

use crate::EvalError;
use crate::eval::pass::Pass;
use crate::linalg::dense::{LinearModel, Singular};
use crate::linalg::iterative_schur::IterativeSchur;
use crate::linalg::schur::SchurModel;

// The dense model is the common case and lives inline; the block model is boxed.
#[allow(clippy::large_enum_variant)]
pub(crate) enum Model {
    Dense(LinearModel),
    Blocks(Box<SchurModel>),
    Iterative(Box<IterativeSchur>),
}

impl Model {
    /// Linearizes at `x`; returns the cost.
    pub(crate) fn linearize(
        &mut self,
        pass: &mut dyn Pass,
        x: &[f64],
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError> {
        match self {
            Model::Dense(m) => m.linearize(pass, x, squared_norms),
            Model::Blocks(m) => m.linearize(pass, x, squared_norms),
            Model::Iterative(m) => m.linearize(pass, x, squared_norms),
        }
    }

    /// Residual norms and the gradient `Jᵀr` at `x`, for the report at the solution: the
    /// block model skips the products only a step needs (`EᵀE`, `FᵀF`). Returns the cost.
    pub(crate) fn linearize_gradient(
        &mut self,
        pass: &mut dyn Pass,
        x: &[f64],
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError> {
        match self {
            Model::Dense(m) => m.linearize(pass, x, squared_norms),
            Model::Blocks(m) => m.linearize_gradient(pass, x, squared_norms),
            Model::Iterative(m) => m.linearize_gradient(pass, x, squared_norms),
        }
    }

    /// `Jᵀr`.
    pub(crate) fn gradient(&self) -> &[f64] {
        match self {
            Model::Dense(m) => &m.g,
            Model::Blocks(m) => &m.g,
            Model::Iterative(m) => &m.g,
        }
    }

    /// `diag(JᵀJ)`.
    pub(crate) fn diagonal(&self, out: &mut [f64]) {
        match self {
            Model::Dense(m) => m.diagonal(out),
            Model::Blocks(m) => m.diagonal(out),
            Model::Iterative(m) => m.diagonal(out),
        }
    }

    /// Solves `(JᵀJ + μ diag(d)) δ = −Jᵀr`.
    pub(crate) fn solve(&mut self, mu: f64, d: &[f64], step: &mut [f64]) -> Result<(), Singular> {
        match self {
            Model::Dense(m) => m.solve(mu, d, step),
            Model::Blocks(m) => m.solve(mu, d, step),
            Model::Iterative(m) => m.solve(mu, d, step),
        }
    }

    /// Decrease of the model cost for `step`.
    pub(crate) fn predicted_reduction(&self, step: &[f64]) -> f64 {
        match self {
            Model::Dense(m) => m.predicted_reduction(step),
            Model::Blocks(m) => m.predicted_reduction(step),
            Model::Iterative(m) => m.predicted_reduction(step),
        }
    }

    /// Inner iterations of the last solve (conjugate gradients; 0 for a factorization).
    pub(crate) fn linear_iterations(&self) -> usize {
        match self {
            Model::Iterative(m) => m.linear_iterations(),
            _ => 0,
        }
    }

    /// Whether `J v` products are available (for the restart with acceleration).
    pub(crate) fn has_jacobian(&self) -> bool {
        match self {
            Model::Dense(m) => m.has_jacobian(),
            Model::Blocks(_) | Model::Iterative(_) => false,
        }
    }

    pub(crate) fn jacobian_times(&self, v: &[f64], out: &mut [f64]) -> bool {
        match self {
            Model::Dense(m) => m.jacobian_times(v, out),
            Model::Blocks(_) | Model::Iterative(_) => false,
        }
    }

    pub(crate) fn jacobian_transpose_times(&self, w: &[f64], out: &mut [f64]) -> bool {
        match self {
            Model::Dense(m) => m.jacobian_transpose_times(w, out),
            Model::Blocks(_) | Model::Iterative(_) => false,
        }
    }

    pub(crate) fn solve_normal(
        &mut self,
        mu: f64,
        d: &[f64],
        rhs: &[f64],
        out: &mut [f64],
    ) -> Result<(), Singular> {
        match self {
            Model::Dense(m) => m.solve_normal(mu, d, rhs, out),
            Model::Blocks(_) | Model::Iterative(_) => Err(Singular),
        }
    }
}
