//! The number type residuals are written in.

pub use num_dual::DualNum;

/// A number a residual can be evaluated in: `f64` itself, or a num-dual dual number.
///
/// Write a residual once, generic over `D: Scalar`, and nlls evaluates it with `f64` for the
/// cost and with dual numbers for an exact Jacobian. Constants enter with `D::from(c)`, the value
/// of a dual is `x.re()`. A `Scalar` is also nalgebra's `RealField`, so residuals may use
/// `Vector3<D>`, `Matrix3<D>` and their products; but build rotations with
/// [`rotation`](crate::rotation), not with nalgebra's `Rotation3::new` or
/// `UnitQuaternion::from_scaled_axis`, which drop the derivative at the zero rotation.
///
/// # Constants in arithmetic
///
/// A constant may stand on the right of any operator: `x * 2.0`, `x + 1.0`, `x / 3.0`,
/// `x.powi(2)`. On the left it cannot in generic code: `2.0 * x` needs `f64: Mul<D>`, which
/// num-dual implements for each dual type but a generic bound on `D` cannot promise (Rust
/// does not carry such a bound over from a trait's definition to its users). Write
/// `x * 2.0`, `-x + 1.0` for `1 − x`, and `D::from(2.0) / x` for `2 / x`:
///
/// ```
/// use nlls_solvers::Scalar;
/// fn model<D: Scalar>(b: &[D], x: f64) -> D {
///     // b0 (1 − exp(−b1 x)) + 2 / b1
///     b[0] * (-(-(b[1] * x)).exp() + 1.0) + D::from(2.0) / b[1]
/// }
/// let expected = 2.0 * (1.0 - (-0.5f64).exp()) + 4.0;
/// assert!((model(&[2.0, 0.5], 1.0) - expected).abs() < 1e-15);
/// ```
pub trait Scalar: DualNum<f64> + nalgebra::RealField + Copy {}

impl<T: DualNum<f64> + nalgebra::RealField + Copy> Scalar for T {}

/// The central-difference step for a coordinate of size `scale`: `∛ε · scale`, which balances
/// the truncation error (`h²`) against rounding (`ε/h`). Both numeric Jacobians use it, the
/// dense problem's and a parameter-block cost's.
pub(crate) fn central_step(scale: f64) -> f64 {
    f64::EPSILON.cbrt() * scale
}
