//! Checking Jacobians: a problem's or a cost's analytic Jacobian against central differences,
//! and every source against the others.

pub(crate) mod blocks;
pub(crate) mod compare;
pub(crate) mod problem;
