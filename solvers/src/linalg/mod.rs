//! Solving the linearized system: the dense model (Cholesky or QR), the Schur complement
//! (formed or iterative), sparse Cholesky and its orderings, all behind the one
//! [`Model`](model::Model) an algorithm sees.

pub(crate) mod dense;
pub(crate) mod dissection;
pub(crate) mod iterative_schur;
pub(crate) mod model;
pub(crate) mod ordering;
pub(crate) mod schur;
pub(crate) mod sparse_llt;
