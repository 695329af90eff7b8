//! The number type residuals are written in.

pub use num_dual::DualNum;

/// A number a residual can be evaluated in: `f64` itself, or a num-dual dual number.
///
/// Write a residual once, generic over `D: Scalar`, and nlls evaluates it with `f64` for the
/// cost and with dual numbers for an exact Jacobian. Constants enter with `D::from(c)`, the value
/// of a dual is `x.re()`.
///
/// ```
/// use nlls_solvers::Scalar;
/// fn model<D: Scalar>(b: &[D], x: f64) -> D {
///     b[0] * (-(-(b[1] * x)).exp() + 1.0)
/// }
/// assert!((model(&[2.0, 0.5], 1.0) - 2.0 * (1.0 - (-0.5f64).exp())).abs() < 1e-15);
/// ```
pub trait Scalar: DualNum<f64> + Copy {}

impl<T: DualNum<f64> + Copy> Scalar for T {}
