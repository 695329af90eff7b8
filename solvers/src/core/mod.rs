//! The vocabulary every layer above speaks: scalars (f64 or dual numbers), errors, losses,
//! manifolds and rotations, the one-block [`Problem`](crate::Problem) trait, and the options,
//! report and observer of a solve.

pub(crate) mod error;
pub(crate) mod loss;
pub(crate) mod manifold;
pub(crate) mod observer;
pub(crate) mod options;
pub(crate) mod problem;
pub(crate) mod quaternion;
pub(crate) mod report;
pub mod rotation;
pub(crate) mod scalar;
pub(crate) mod subset;
