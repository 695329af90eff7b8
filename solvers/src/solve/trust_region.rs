//! Levenberg-Marquardt as a trust region: Moré's algorithm (1978), the one in MINPACK's
//! `lmder` and behind `scipy.optimize.least_squares(method="lm")`.
//!
//! Where [`LevenbergMarquardt`](crate::LevenbergMarquardt) adjusts the damping μ directly
//! (Ceres' way), this solver adjusts a trust radius Δ on the scaled step `‖D δ‖` and finds, for
//! each Δ, the damping λ whose step has `‖D δ(λ)‖ ≈ Δ` (to 10 %) by a safeguarded Newton
//! iteration on `φ(λ) = ‖D δ(λ)‖ − Δ` (`lmpar`), each trial a Givens elimination of `√λ D`
//! from the pivoted QR factor `R` of `J` (`qrsolv`), so `JᵀJ` is never formed. `D` is the
//! running maximum of the Jacobian's column norms; the radius starts at `100 ‖D x0‖` and is
//! updated from the gain ratio as MINPACK does; a step is taken when the ratio is at least
//! 1e-4. The tolerances mean what they mean in MINPACK and SciPy: `function_tolerance` bounds
//! both the actual and the predicted relative reduction of `‖r‖²`, `parameter_tolerance` the
//! radius relative to `‖D x‖`, `gradient_tolerance` the largest cosine between `r` and a
//! column of `J`.
//!
//! So the iterates, the evaluations and the minima reached are MINPACK's (to rounding):
//! a SciPy user who switches to `nlls.least_squares` gets the same answers for the same calls.
//! Dense problems only (it factors `J` by QR); a [`BlockProblem`](crate::BlockProblem) is
//! refused with [`Error::InvalidOptions`].

use crate::linalg::dense::LinearModel;
use crate::linalg::model::Model;
use crate::solve::solver::{Context, run};
use crate::{
    BlockProblem, Control, Error, LinearSolver, Observer, Options, Problem, Solution, Solver,
    Termination,
};

/// The first radius is this times `‖D x0‖` (or this, when `x0 = 0`): MINPACK's `factor`.
const INITIAL_RADIUS_FACTOR: f64 = 100.0;
/// Smallest gain ratio of an accepted step (MINPACK's 1e-4).
const MIN_GAIN_RATIO: f64 = 1e-4;
/// `lmpar` stops when `‖D δ‖` is within this fraction of the radius…
const RADIUS_FIT: f64 = 0.1;
/// …or after this many damped solves.
const MAX_DAMPING_ITERATIONS: usize = 10;

/// Moré's trust-region Levenberg-Marquardt (MINPACK's `lmder`).
///
/// ```
/// use nlls_solvers::{Euclidean, EvalError, Problem, Scalar, Solver, TrustRegion};
/// // Rosenbrock as least squares: r = (10 (x1 − x0²), 1 − x0).
/// struct Rosenbrock(Euclidean);
/// impl Problem for Rosenbrock {
///     type Manifold = Euclidean;
///     fn manifold(&self) -> &Euclidean { &self.0 }
///     fn num_blocks(&self) -> usize { 1 }
///     fn block_size(&self) -> usize { 2 }
///     fn residual<D: Scalar>(&self, x: &[D], _: usize, r: &mut [D]) -> Result<(), EvalError> {
///         r[0] = (x[1] - x[0] * x[0]) * 10.0;
///         r[1] = -x[0] + 1.0;
///         Ok(())
///     }
/// }
/// let sol = TrustRegion::default().solve(&Rosenbrock(Euclidean::new(2)), &[-1.2, 1.0]).unwrap();
/// assert!(sol.report.is_usable());
/// assert!((sol.params[0] - 1.0).abs() < 1e-8 && (sol.params[1] - 1.0).abs() < 1e-8);
/// ```
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrustRegion {
    /// Options of every solve. The linear solver must be `Auto` or `DenseQr` (it is QR); the
    /// damping options of [`LevenbergMarquardt`](crate::LevenbergMarquardt) do not apply.
    pub options: Options,
    /// The characteristic size of each unknown (SciPy's `x_scale`), fixing `D = 1/scale`;
    /// `None` (the default) takes the running maximum of the Jacobian's column norms, which
    /// makes the solve invariant to a rescaling of the unknowns.
    pub scale: Option<Vec<f64>>,
}

impl TrustRegion {
    /// A solver with `options`.
    pub fn new(options: Options) -> Self {
        Self {
            options,
            scale: None,
        }
    }

    /// The same solver with a fixed characteristic size of each unknown (see
    /// [`TrustRegion::scale`]).
    pub fn with_scale(self, scale: Vec<f64>) -> Self {
        Self {
            scale: Some(scale),
            ..self
        }
    }
}

impl Solver for TrustRegion {
    fn solve_with_observer<P: Problem>(
        &self,
        problem: &P,
        x0: &[f64],
        observer: &mut dyn Observer,
    ) -> Result<Solution, Error> {
        let options = match self.options.linear_solver {
            LinearSolver::Auto | LinearSolver::DenseQr => Options {
                linear_solver: LinearSolver::DenseQr,
                ..self.options.clone()
            },
            other => {
                return Err(Error::InvalidOptions(format!(
                    "the trust-region solver factors the Jacobian by QR: linear solver must be \
                     \"auto\" or \"qr\", not {:?}",
                    other.name()
                )));
            }
        };
        let n = crate::Manifold::tangent_size(problem.manifold());
        if let Some(scale) = &self.scale {
            if scale.len() != n {
                return Err(Error::DimensionMismatch {
                    what: "scale of the unknowns",
                    expected: n,
                    found: scale.len(),
                });
            }
            if scale.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
                return Err(Error::InvalidOptions(
                    "the scale of every unknown must be positive and finite".into(),
                ));
            }
        }
        let fixed = self
            .scale
            .as_ref()
            .map(|s| s.iter().map(|v| 1.0 / v).collect());
        run(problem, x0, &options, observer, "trust-region", |ctx| {
            iterate(ctx, fixed)
        })
    }

    fn solve_blocks_with_observer(
        &self,
        _problem: &mut BlockProblem,
        _observer: &mut dyn Observer,
    ) -> Result<Solution, Error> {
        Err(Error::InvalidOptions(
            "the trust-region solver works on dense problems (it factors J by QR); solve a \
             block problem with Levenberg-Marquardt or Gauss-Newton"
                .into(),
        ))
    }
}

/// The QR factors of the current linearization: `R` (n × n, column-major, upper, pivoted
/// order), `Qᵀr` and the permutation (`perm[a]` is the unknown of column `a`).
fn factors(model: &Model) -> (&[f64], &[f64], &[usize]) {
    match model {
        Model::Dense(LinearModel { r, qtr, perm, .. }) => (r, qtr, perm),
        // `solve_with_observer` always builds the dense QR model.
        Model::Blocks(_) | Model::Iterative(_) => {
            unreachable!("the trust-region solver runs on the dense QR model")
        }
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// `‖D v‖`.
fn scaled_norm(v: &[f64], d: &[f64]) -> f64 {
    v.iter()
        .zip(d)
        .map(|(v, d)| (v * d) * (v * d))
        .sum::<f64>()
        .sqrt()
}

/// `‖D x‖`, the scale the radius is measured against (on a manifold, `D` times the tangent
/// scale of its coordinates).
fn scaled_x_norm(ctx: &Context<'_>, d: &[f64], scale: &mut [f64]) -> f64 {
    if ctx.x.len() == ctx.n {
        scale.copy_from_slice(&ctx.x);
    } else {
        ctx.pass.tangent_scale(&ctx.x, scale);
    }
    scaled_norm(scale, d)
}

/// The iterations; `fixed`: `D` given (MINPACK's `mode = 2`), else the column norms'
/// running maximum.
///
/// Over 100 lines on purpose: it is `lmder`'s outer and inner loops in `lmder`'s order (the
/// scaling, the step for the radius, the ratio, the radius update, the tests), so that it can
/// be read beside MINPACK line by line and every figure compared to it (the same calls as
/// SciPy's `method="lm"`) traced; its parts share the loop's state (radius, `par`, `D`,
/// `xnorm`, the counters) at every step.
// Over 100 lines, kept whole: it is MINPACK's `lmder` outer and inner loops with their tests in
// `lmder`'s order, read against it statement by statement; its arithmetic is in the functions
// below, and what is left is the state (radius, damping, scaling, the first step) they share.
fn iterate(ctx: &mut Context<'_>, fixed: Option<Vec<f64>>) -> Termination {
    let n = ctx.n;
    let o = ctx.options;
    let eps = f64::EPSILON;
    let is_fixed = fixed.is_some();
    let mut d = fixed.unwrap_or_else(|| vec![0.0; n]);
    let mut col_norms = vec![0.0; n];
    let mut scale = vec![0.0; n];
    let mut step = vec![0.0; n];
    let mut work = Workspace::new(n);
    let mut radius = 0.0;
    let mut xnorm = 0.0;
    let mut par = 0.0;
    // No step accepted yet: the first radius is cut to the first step's length.
    let mut first = true;
    // The cost before the last accepted step, while the Jacobian at its end is not evaluated
    // yet (as MINPACK, the stopping tests come first: a solve that stops there needs none).
    let mut unlinearized: Option<f64> = None;
    loop {
        if let Some(previous) = unlinearized.take() {
            if ctx.ensure_linearized().is_err() {
                // No Jacobian at the new point: back, and a smaller region.
                ctx.revert(previous);
                if ctx.linearize().is_err() {
                    return Termination::DampingLimit;
                }
                radius *= 0.1;
            }
        }
        let fnorm = (2.0 * ctx.cost).sqrt();
        if fnorm == 0.0 {
            return Termination::ZeroCost;
        }
        ctx.model.diagonal(&mut col_norms);
        for c in &mut col_norms {
            *c = c.max(0.0).sqrt();
        }
        if first {
            if !is_fixed {
                for (dk, &c) in d.iter_mut().zip(&col_norms) {
                    *dk = if c == 0.0 { 1.0 } else { c };
                }
            }
            xnorm = scaled_x_norm(ctx, &d, &mut scale);
            radius = INITIAL_RADIUS_FACTOR * xnorm;
            if radius == 0.0 {
                radius = INITIAL_RADIUS_FACTOR;
            }
        }
        let (r, qtr, perm) = factors(&ctx.model);
        let cosine = max_cosine((r, qtr, perm), &col_norms, fnorm);
        if cosine <= o.gradient_tolerance {
            return Termination::GradientTolerance;
        }
        if !is_fixed {
            for (dk, &c) in d.iter_mut().zip(&col_norms) {
                *dk = dk.max(c);
            }
        }
        loop {
            let gnorm = ctx.gradient_max_norm();
            let (r, qtr, perm) = factors(&ctx.model);
            par = work.damping_for_radius(r, qtr, perm, &d, radius, par, &mut step);
            // `step` solves J δ ≈ r: the step is its negative.
            for s in &mut step {
                *s = -*s;
            }
            let pnorm = scaled_norm(&step, &d);
            if first {
                radius = radius.min(pnorm);
            }
            let (predicted, directional) = model_reduction((r, perm), &step, par, pnorm, fnorm);
            let old_cost = ctx.cost;
            let trial = ctx.trial_cost(&step);
            let fnorm1 = trial.map_or(f64::INFINITY, |c| (2.0 * c).sqrt());
            let actual = if 0.1 * fnorm1 < fnorm {
                1.0 - (fnorm1 / fnorm) * (fnorm1 / fnorm)
            } else {
                -1.0
            };
            let ratio = if predicted != 0.0 {
                actual / predicted
            } else {
                0.0
            };
            let gain = Gain {
                ratio,
                actual,
                directional,
                too_far: 0.1 * fnorm1 >= fnorm,
            };
            update_radius(gain, pnorm, &mut radius, &mut par);
            let accepted = ratio >= MIN_GAIN_RATIO;
            let change = trial.map_or(f64::NEG_INFINITY, |c| old_cost - c);
            if let (true, Some(c)) = (accepted, trial) {
                ctx.accept(c);
                unlinearized = Some(old_cost);
                first = false;
                xnorm = scaled_x_norm(ctx, &d, &mut scale);
            }
            let control = ctx.record(change, gnorm, norm(&step), par, ratio, accepted);
            let small_reduction =
                |tol: f64| actual.abs() <= tol && predicted <= tol && 0.5 * ratio <= 1.0;
            if small_reduction(o.function_tolerance) {
                return Termination::FunctionTolerance;
            }
            if radius <= o.parameter_tolerance * xnorm {
                return Termination::ParameterTolerance;
            }
            if control == Control::Stop {
                return Termination::ObserverStopped;
            }
            if ctx.iterations() >= o.max_iterations {
                return Termination::MaxIterations;
            }
            // Tolerances below rounding: nothing more can be gained.
            if small_reduction(eps) {
                return Termination::FunctionTolerance;
            }
            if radius <= eps * xnorm {
                return Termination::ParameterTolerance;
            }
            if cosine <= eps {
                return Termination::GradientTolerance;
            }
            if accepted {
                break;
            }
        }
    }
}

/// The largest cosine between `r` and a column of `J`, from the QR factors (`R`, `Qᵀr`, the
/// column permutation) and `J`'s column norms; `fnorm = ‖r‖`.
fn max_cosine((r, qtr, perm): (&[f64], &[f64], &[usize]), col_norms: &[f64], fnorm: f64) -> f64 {
    let n = col_norms.len();
    let mut cosine = 0.0f64;
    for a in 0..n {
        let l = perm[a];
        if col_norms[l] != 0.0 {
            let s: f64 = (0..=a).map(|i| r[a * n + i] * (qtr[i] / fnorm)).sum();
            cosine = cosine.max((s / col_norms[l]).abs());
        }
    }
    cosine
}

/// The model's reduction for `step`, relative to `‖r‖² = fnorm²`, and the directional
/// derivative, as MINPACK's `lmder` computes them (`par` the damping, `pnorm = ‖D step‖`).
fn model_reduction(
    (r, perm): (&[f64], &[usize]),
    step: &[f64],
    par: f64,
    pnorm: f64,
    fnorm: f64,
) -> (f64, f64) {
    let n = step.len();
    let mut rz = 0.0;
    for i in 0..n {
        let w: f64 = (i..n).map(|c| r[c * n + i] * step[perm[c]]).sum();
        rz += w * w;
    }
    let t1 = rz.sqrt() / fnorm;
    let t2 = par.sqrt() * pnorm / fnorm;
    (t1 * t1 + t2 * t2 / 0.5, -(t1 * t1 + t2 * t2))
}

/// What a trial step gained, as the radius update reads it.
#[derive(Debug, Clone, Copy)]
struct Gain {
    /// Actual over predicted reduction.
    ratio: f64,
    /// The actual reduction relative to `‖r‖²`.
    actual: f64,
    /// The directional derivative.
    directional: f64,
    /// The trial's `‖r‖` is at least 10 times the current one.
    too_far: bool,
}

/// MINPACK's update of the trust region's radius and the damping from a trial's gain.
fn update_radius(gain: Gain, pnorm: f64, radius: &mut f64, par: &mut f64) {
    if gain.ratio <= 0.25 {
        let mut t = if gain.actual >= 0.0 {
            0.5
        } else {
            0.5 * gain.directional / (gain.directional + 0.5 * gain.actual)
        };
        if gain.too_far || t < 0.1 {
            t = 0.1;
        }
        *radius = t * radius.min(pnorm / 0.1);
        *par /= t;
    } else if *par == 0.0 || gain.ratio >= 0.75 {
        *radius = pnorm / 0.5;
        *par *= 0.5;
    }
}

/// Buffers of the damped solves.
struct Workspace {
    n: usize,
    /// `S`, upper triangular (column-major): `[R; √λ PᵀDP]` = `Q' S`.
    s: Vec<f64>,
    /// The row of `√λ D` being rotated in, and the rotated `Qᵀr`.
    row: Vec<f64>,
    z: Vec<f64>,
    /// Scratch of length n.
    w: Vec<f64>,
    /// `D x` of the current trial, in the unknowns' order.
    dx: Vec<f64>,
    /// `√λ D`.
    scaled: Vec<f64>,
}

impl Workspace {
    fn new(n: usize) -> Self {
        Self {
            n,
            s: vec![0.0; n * n],
            row: vec![0.0; n],
            z: vec![0.0; n],
            w: vec![0.0; n],
            dx: vec![0.0; n],
            scaled: vec![0.0; n],
        }
    }

    /// MINPACK's `lmpar`: the damping λ ≥ 0 (starting from the last one, `par`) whose
    /// solution `x` of `min ‖J x − r‖² + λ ‖D x‖²` has `‖D x‖` within 10 % of `radius`, or
    /// λ = 0 when the Gauss-Newton solution is already inside; `x` (the unknowns' order) into
    /// `out`. Returns λ.
    ///
    /// Over 100 lines on purpose: `lmpar` in its order (the Gauss-Newton step, the bounds on
    /// λ, the safeguarded Newton iteration on `‖D x‖ = radius`), to be read beside MINPACK.
    #[allow(clippy::too_many_arguments)]
    // 101 lines, kept whole: MINPACK's `lmpar` (the damping whose step reaches the radius),
    // statement by statement, so that it reads against the reference.
    fn damping_for_radius(
        &mut self,
        r: &[f64],
        qtr: &[f64],
        perm: &[usize],
        d: &[f64],
        radius: f64,
        par: f64,
        out: &mut [f64],
    ) -> f64 {
        let n = self.n;
        let tiny = f64::MIN_POSITIVE;
        // The Gauss-Newton solution, a least-squares one if R is singular.
        let rank = (0..n).find(|&j| r[j * n + j] == 0.0).unwrap_or(n);
        let w = &mut self.w;
        for j in 0..n {
            w[j] = if j < rank { qtr[j] } else { 0.0 };
        }
        for k in (0..rank).rev() {
            w[k] /= r[k * n + k];
            let t = w[k];
            for i in 0..k {
                w[i] -= r[k * n + i] * t;
            }
        }
        for j in 0..n {
            out[perm[j]] = w[j];
        }
        let mut dxnorm = self.scaled_norm(out, d);
        let mut fp = dxnorm - radius;
        if fp <= RADIUS_FIT * radius {
            return 0.0;
        }
        // A lower bound of λ from the Newton step at λ = 0 (when R is nonsingular)…
        let mut parl = 0.0;
        if rank == n {
            self.direction(perm, d, dxnorm);
            let w = &mut self.w;
            for j in 0..n {
                let s: f64 = (0..j).map(|i| r[j * n + i] * w[i]).sum();
                w[j] = (w[j] - s) / r[j * n + j];
            }
            let t = norm(w);
            parl = ((fp / radius) / t) / t;
        }
        // …and an upper bound from the gradient.
        for j in 0..n {
            let s: f64 = (0..=j).map(|i| r[j * n + i] * qtr[i]).sum();
            self.w[j] = s / d[perm[j]];
        }
        let gnorm = norm(&self.w);
        let mut paru = gnorm / radius;
        if paru == 0.0 {
            paru = tiny / radius.min(0.1);
        }
        let mut par = par.max(parl).min(paru);
        if par == 0.0 {
            par = gnorm / dxnorm;
        }
        let mut iterations = 0;
        loop {
            iterations += 1;
            if par == 0.0 {
                par = tiny.max(0.001 * paru);
            }
            let sq = par.sqrt();
            for (s, dk) in self.scaled.iter_mut().zip(d) {
                *s = sq * dk;
            }
            self.damped_solve(r, qtr, perm, out);
            dxnorm = self.scaled_norm(out, d);
            let previous = fp;
            fp = dxnorm - radius;
            if fp.abs() <= RADIUS_FIT * radius
                || (parl == 0.0 && fp <= previous && previous < 0.0)
                || iterations == MAX_DAMPING_ITERATIONS
            {
                break;
            }
            // Newton's correction of λ: φ'(λ) from Sᵀ q = Pᵀ D (D x) / ‖D x‖.
            self.direction(perm, d, dxnorm);
            let (s, w) = (&self.s, &mut self.w);
            for j in 0..n {
                let acc: f64 = (0..j).map(|i| s[j * n + i] * w[i]).sum();
                w[j] = (w[j] - acc) / s[j * n + j];
            }
            let t = norm(w);
            let correction = ((fp / radius) / t) / t;
            if fp > 0.0 {
                parl = parl.max(par);
            }
            if fp < 0.0 {
                paru = paru.min(par);
            }
            par = parl.max(par + correction);
            if !par.is_finite() {
                par = paru;
            }
        }
        par
    }

    /// `‖D x‖`, with `D x` kept in `dx`.
    fn scaled_norm(&mut self, x: &[f64], d: &[f64]) -> f64 {
        for ((o, xk), dk) in self.dx.iter_mut().zip(x).zip(d) {
            *o = xk * dk;
        }
        norm(&self.dx)
    }

    /// `w = Pᵀ D (D x) / ‖D x‖` from `dx` (the derivative direction of `‖D x(λ)‖`).
    fn direction(&mut self, perm: &[usize], d: &[f64], dxnorm: f64) {
        for (j, wj) in self.w.iter_mut().enumerate() {
            let l = perm[j];
            *wj = d[l] * (self.dx[l] / dxnorm);
        }
    }

    /// MINPACK's `qrsolv`: `x` minimizing `‖R Pᵀx − Qᵀr‖² + ‖√λ D x‖²` (`√λ D` in
    /// `scaled`), by Givens rotations that fold each row of `√λ PᵀDP` into `R`; the result's
    /// triangle `S` stays in `s` for the Newton correction. A singular `S` gives the
    /// least-squares solution with the dependent coordinates at zero.
    fn damped_solve(&mut self, r: &[f64], qtr: &[f64], perm: &[usize], x: &mut [f64]) {
        let n = self.n;
        let (s, row, z) = (&mut self.s, &mut self.row, &mut self.z);
        s.copy_from_slice(r);
        z.copy_from_slice(qtr);
        for j in 0..n {
            let dj = self.scaled[perm[j]];
            if dj == 0.0 {
                continue;
            }
            row.fill(0.0);
            row[j] = dj;
            // The rotated right-hand side of the new row (it starts at zero).
            let mut extra = 0.0;
            for k in j..n {
                if row[k] == 0.0 {
                    continue;
                }
                let skk = s[k * n + k];
                let (c, sn) = if skk.abs() < row[k].abs() {
                    let cot = skk / row[k];
                    let sn = 0.5 / (0.25 + 0.25 * cot * cot).sqrt();
                    (sn * cot, sn)
                } else {
                    let tan = row[k] / skk;
                    let c = 0.5 / (0.25 + 0.25 * tan * tan).sqrt();
                    (c, c * tan)
                };
                s[k * n + k] = c * skk + sn * row[k];
                let t = c * z[k] + sn * extra;
                extra = -sn * z[k] + c * extra;
                z[k] = t;
                for i in k + 1..n {
                    let ski = s[i * n + k];
                    s[i * n + k] = c * ski + sn * row[i];
                    row[i] = -sn * ski + c * row[i];
                }
            }
        }
        let rank = (0..n).find(|&j| s[j * n + j] == 0.0).unwrap_or(n);
        let w = &mut self.w;
        for j in 0..n {
            w[j] = if j < rank { z[j] } else { 0.0 };
        }
        for j in (0..rank).rev() {
            let acc: f64 = (j + 1..rank).map(|i| s[i * n + j] * w[i]).sum();
            w[j] = (w[j] - acc) / s[j * n + j];
        }
        for j in 0..n {
            x[perm[j]] = w[j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Euclidean, EvalError, Scalar};

    /// `r = (x0 − 1, 10 (x1 − x0²))`.
    struct Rosenbrock(Euclidean);
    impl Problem for Rosenbrock {
        type Manifold = Euclidean;
        fn manifold(&self) -> &Euclidean {
            &self.0
        }
        fn num_blocks(&self) -> usize {
            1
        }
        fn block_size(&self) -> usize {
            2
        }
        fn residual<D: Scalar>(&self, x: &[D], _: usize, r: &mut [D]) -> Result<(), EvalError> {
            r[0] = x[0] - 1.0;
            r[1] = (x[1] - x[0] * x[0]) * 10.0;
            Ok(())
        }
    }

    #[test]
    fn a_fixed_scale_reaches_the_minimum_and_bad_settings_are_refused() {
        let p = Rosenbrock(Euclidean::new(2));
        for scale in [vec![1.0, 1.0], vec![1e3, 1e-2]] {
            let s = TrustRegion::default()
                .with_scale(scale.clone())
                .solve(&p, &[-1.2, 1.0])
                .unwrap();
            assert!(s.report.is_usable(), "{scale:?}");
            assert!((s.params[0] - 1.0).abs() < 1e-7 && (s.params[1] - 1.0).abs() < 1e-7);
        }
        let wrong = TrustRegion::default()
            .with_scale(vec![1.0])
            .solve(&p, &[0.0, 0.0]);
        assert!(matches!(
            wrong,
            Err(Error::DimensionMismatch { expected: 2, .. })
        ));
        let zero = TrustRegion::default()
            .with_scale(vec![1.0, 0.0])
            .solve(&p, &[0.0, 0.0]);
        assert!(matches!(zero, Err(Error::InvalidOptions(_))));
        let cholesky = TrustRegion::new(Options {
            linear_solver: LinearSolver::DenseNormalCholesky,
            ..Options::default()
        })
        .solve(&p, &[0.0, 0.0]);
        assert!(matches!(cholesky, Err(Error::InvalidOptions(_))));
    }

    /// `qrsolv` against the normal equations of the stacked system, on a random-looking
    /// triangle with a permutation.
    #[test]
    fn the_damped_solve_solves_the_stacked_least_squares_problem() {
        let n = 4;
        // R column-major upper, pivoted order.
        let mut r = vec![0.0; n * n];
        for c in 0..n {
            for i in 0..=c {
                r[c * n + i] =
                    1.0 + ((3 * c + 5 * i) % 7) as f64 * 0.37 - if i == c { 0.0 } else { 1.1 };
            }
        }
        let qtr = [0.3, -1.2, 2.0, 0.7];
        let perm = [2, 0, 3, 1];
        let d = [0.5, 2.0, 1.5, 0.8];
        let lambda: f64 = 0.7;
        let mut ws = Workspace::new(n);
        for (s, dk) in ws.scaled.iter_mut().zip(&d) {
            *s = lambda.sqrt() * dk;
        }
        let mut x = vec![0.0; n];
        ws.damped_solve(&r, &qtr, &perm, &mut x);
        // (Rᵀ R + λ PᵀD²P) z = Rᵀ qtr with z = Pᵀ x.
        let z: Vec<f64> = (0..n).map(|a| x[perm[a]]).collect();
        for a in 0..n {
            let mut lhs = lambda * d[perm[a]] * d[perm[a]] * z[a];
            for b in 0..n {
                let rtr: f64 = (0..n).map(|i| r[a * n + i] * r[b * n + i]).sum();
                lhs += rtr * z[b];
            }
            let rhs: f64 = (0..n).map(|i| r[a * n + i] * qtr[i]).sum();
            assert!((lhs - rhs).abs() < 1e-12, "row {a}: {lhs} vs {rhs}");
        }
        // And SᵀS = RᵀR + λ PᵀD²P.
        for a in 0..n {
            for b in 0..n {
                let sts: f64 = (0..n).map(|i| ws.s[a * n + i] * ws.s[b * n + i]).sum();
                let rtr: f64 = (0..n).map(|i| r[a * n + i] * r[b * n + i]).sum();
                let extra = if a == b {
                    lambda * d[perm[a]] * d[perm[a]]
                } else {
                    0.0
                };
                assert!((sts - rtr - extra).abs() < 1e-12);
            }
        }
    }
}
