//! What a solve keeps of its final Schur factorization for covariance queries: the data only
//! (built and read in `analysis/block_covariance.rs`), so that the problem can hold it without depending on
//! how it is computed.

use std::ops::Range;

/// `σ̂² (JᵀJ)⁻¹` from a solve's final linearization by its Schur complement: `S⁻¹` (`S` the
/// undamped reduced system there) and, per eliminated block, `A⁻¹` and `Y = A⁻¹W`, so that
/// every block of the inverse is at hand — `Σ_ff = S⁻¹`, `Σ_ef = −Y S⁻¹`,
/// `Σ_ee' = δ A⁻¹ + Y S⁻¹ Y'ᵀ`. Kept by the problem until it changes, so that
/// [`BlockProblem::covariance`](crate::BlockProblem::covariance) after a solve evaluates
/// nothing again.
#[derive(Debug, Clone)]
pub(crate) struct ReducedCovariance {
    /// Each parameter block's tangent coordinates (`None`: held constant).
    pub(crate) tangent: Vec<Option<Range<usize>>>,
    pub(crate) index: Vec<Coordinate>,
    /// `S⁻¹`, `size × size`, row-major (it is symmetric).
    pub(crate) inverse: Vec<f64>,
    pub(crate) size: usize,
    /// Per eliminated block: `A⁻¹` (`t × t`) and `Y` (`t × size`), row-major.
    pub(crate) eliminated: Vec<(usize, Vec<f64>, Vec<f64>)>,
    pub(crate) sigma2: f64,
    pub(crate) dof: usize,
}

/// Where a tangent coordinate sits in a [`ReducedCovariance`].
#[derive(Debug, Clone, Copy)]
pub(crate) enum Coordinate {
    /// In the reduced system, at this index.
    Reduced(usize),
    /// In eliminated block `k`, at local coordinate `p`.
    Eliminated(usize, usize),
    /// Not kept (an eliminated block beyond the budget).
    Missing,
}
