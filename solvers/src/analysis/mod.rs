//! What an estimate is worth: rank and conditioning, covariances (dense and per block), the
//! χ² row test for outliers, and planning measurements before they are taken.

pub(crate) mod block_conditioning;
pub(crate) mod block_covariance;
pub(crate) mod chi2;
pub(crate) mod dense;
pub mod design;
pub(crate) mod outliers;
