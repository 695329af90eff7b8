//! Compare two Jacobian sources at a point (Ceres' `GradientChecker`).

use crate::{Error, JacobianSource, Linearizer, Manifold, Problem};

/// The worst disagreement between two Jacobians over all blocks.
///
/// Errors are relative to the largest magnitude in the same Jacobian column (over all blocks),
/// so entries that are zero in one source and rounding noise in the other do not count as
/// 100 % errors.
#[derive(Debug, Clone, PartialEq)]
pub struct JacobianCheck {
    /// Largest |a − b| / max|column|.
    pub max_relative_error: f64,
    /// Largest |a − b|.
    pub max_absolute_error: f64,
    /// (block, residual row in the block, tangent column) of the worst relative entry.
    pub worst: (usize, usize, usize),
    /// The two values there.
    pub values: (f64, f64),
    /// Largest residual difference between the sources (should be 0).
    pub max_residual_difference: f64,
}

/// Evaluates the Jacobian of every block of `problem` at `x` with sources `a` and `b` and
/// reports the worst entry.
///
/// ```
/// use nlls_solvers::{check_jacobians, Euclidean, EvalError, JacobianSource, Problem, Scalar};
/// struct Sine(Euclidean);
/// impl Problem for Sine {
///     type Manifold = Euclidean;
///     fn manifold(&self) -> &Euclidean { &self.0 }
///     fn num_blocks(&self) -> usize { 4 }
///     fn block_size(&self) -> usize { 1 }
///     fn residual<D: Scalar>(&self, b: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
///         r[0] = (b[0] * i as f64).sin() * b[1];
///         Ok(())
///     }
/// }
/// let c = check_jacobians(&Sine(Euclidean::new(2)), &[0.3, 2.0],
///                         JacobianSource::AutoDiff, JacobianSource::Numeric).unwrap();
/// assert!(c.max_relative_error < 1e-8);
/// ```
pub fn check_jacobians<P: Problem>(
    problem: &P,
    x: &[f64],
    a: JacobianSource,
    b: JacobianSource,
) -> Result<JacobianCheck, Error> {
    let a_size = problem.manifold().ambient_size();
    if x.len() != a_size {
        return Err(Error::DimensionMismatch {
            what: "point",
            expected: a_size,
            found: x.len(),
        });
    }
    let n = problem.manifold().tangent_size();
    let bs = problem.block_size();
    let nb = problem.num_blocks();
    let mut la = Linearizer::new(problem, a)?;
    let mut lb = Linearizer::new(problem, b)?;
    la.prepare(x);
    lb.prepare(x);
    let (mut ra, mut rb) = (vec![0.0; bs], vec![0.0; bs]);
    let mut ja = vec![0.0; nb * bs * n];
    let mut jb = vec![0.0; nb * bs * n];
    let mut max_residual_difference: f64 = 0.0;
    for i in 0..nb {
        let block = i * bs * n..(i + 1) * bs * n;
        la.linearize(x, i, &mut ra, &mut ja[block.clone()])
            .map_err(Error::InitialEvaluation)?;
        lb.linearize(x, i, &mut rb, &mut jb[block])
            .map_err(Error::InitialEvaluation)?;
        for (p, q) in ra.iter().zip(&rb) {
            max_residual_difference = max_residual_difference.max((p - q).abs());
        }
    }
    let mut scale = vec![0.0f64; n];
    for (k, (p, q)) in ja.iter().zip(&jb).enumerate() {
        scale[k % n] = scale[k % n].max(p.abs()).max(q.abs());
    }
    let mut check = JacobianCheck::new();
    check.max_residual_difference = max_residual_difference;
    for (k, (&p, &q)) in ja.iter().zip(&jb).enumerate() {
        let col = k % n;
        check.compare((k / (bs * n), (k / n) % bs, col), (p, q), scale[col]);
    }
    Ok(check)
}

impl JacobianCheck {
    /// No entry compared yet.
    pub(crate) fn new() -> Self {
        Self {
            max_relative_error: 0.0,
            max_absolute_error: 0.0,
            worst: (0, 0, 0),
            values: (0.0, 0.0),
            max_residual_difference: 0.0,
        }
    }

    /// One entry of both Jacobians, at `(residual block, row, column)`, its column's largest
    /// magnitude `scale`: the errors kept if they are the worst so far (a non-finite one is).
    pub(crate) fn compare(&mut self, at: (usize, usize, usize), (p, q): (f64, f64), scale: f64) {
        let abs = (p - q).abs();
        let rel = if scale > 0.0 { abs / scale } else { 0.0 };
        self.max_absolute_error = self.max_absolute_error.max(abs);
        if rel > self.max_relative_error || !rel.is_finite() {
            self.max_relative_error = if rel.is_finite() { rel } else { f64::INFINITY };
            self.worst = at;
            self.values = (p, q);
        }
    }
}
