//! The Moré–Garbow–Hillstrom least-squares test problems (ACM TOMS 7, 1981), as MINPACK's
//! test driver runs them: every problem from its standard start x0 and from 10·x0, by
//! Levenberg-Marquardt with each damping scaling (and the default with numeric differences too),
//! against the known minima.
//!
//! `cargo test --release --test mgh -- --nocapture` prints the table: per problem and
//! scaling the final ‖F‖² (the papers' f) and the iterations.

// The residuals are written with the papers' indices.
#![allow(clippy::needless_range_loop)]

use nlls::{
    Damping, Euclidean, EvalError, JacobianSource, LevenbergMarquardt, Options, Problem, Scalar,
    Solver, SolverEvent, TrustRegion,
};

/// One problem of the set.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fun {
    Rosenbrock,
    FreudensteinRoth,
    PowellBadlyScaled,
    BrownBadlyScaled,
    Beale,
    JennrichSampson,
    HelicalValley,
    Bard,
    Gaussian,
    Meyer,
    Box3d,
    PowellSingular,
    Wood,
    KowalikOsborne,
    BrownDennis,
    Osborne1,
    BiggsExp6,
    Watson,
    ExtendedRosenbrock,
    ExtendedPowell,
    PenaltyI,
    PenaltyII,
    VariablyDimensioned,
    Trigonometric,
    BrownAlmostLinear,
    DiscreteBoundary,
    DiscreteIntegral,
    BroydenTridiagonal,
    BroydenBanded,
    LinearFullRank,
    LinearRank1,
    LinearRank1Zero,
}

/// A problem instance: its function, sizes, standard start and the known minima of ‖F‖²
/// (some problems have local minima that MINPACK reaches from one of the starts).
struct Case {
    fun: Fun,
    n: usize,
    m: usize,
    x0: Vec<f64>,
    minima: &'static [f64],
}

const BARD_Y: [f64; 15] = [
    0.14, 0.18, 0.22, 0.25, 0.29, 0.32, 0.35, 0.39, 0.37, 0.58, 0.73, 0.96, 1.34, 2.10, 4.39,
];
const GAUSSIAN_Y: [f64; 15] = [
    0.0009, 0.0044, 0.0175, 0.0540, 0.1295, 0.2420, 0.3521, 0.3989, 0.3521, 0.2420, 0.1295, 0.0540,
    0.0175, 0.0044, 0.0009,
];
const MEYER_Y: [f64; 16] = [
    34780.0, 28610.0, 23650.0, 19630.0, 16370.0, 13720.0, 11540.0, 9744.0, 8261.0, 7030.0, 6005.0,
    5147.0, 4427.0, 3820.0, 3307.0, 2872.0,
];
const KOWALIK_Y: [f64; 11] = [
    0.1957, 0.1947, 0.1735, 0.1600, 0.0844, 0.0627, 0.0456, 0.0342, 0.0323, 0.0235, 0.0246,
];
const KOWALIK_U: [f64; 11] = [
    4.0, 2.0, 1.0, 0.5, 0.25, 0.167, 0.125, 0.1, 0.0833, 0.0714, 0.0625,
];
const OSBORNE1_Y: [f64; 33] = [
    0.844, 0.908, 0.932, 0.936, 0.925, 0.908, 0.881, 0.850, 0.818, 0.784, 0.751, 0.718, 0.685,
    0.658, 0.628, 0.603, 0.580, 0.558, 0.538, 0.522, 0.506, 0.490, 0.478, 0.467, 0.457, 0.448,
    0.438, 0.431, 0.424, 0.420, 0.414, 0.411, 0.406,
];

/// The residuals `F(x)` of `fun` (`r.len()` = m).
fn residuals<D: Scalar>(fun: Fun, x: &[D], r: &mut [D]) {
    let (n, m) = (x.len(), r.len());
    let c = |v: f64| D::from(v);
    match fun {
        Fun::Rosenbrock => {
            r[0] = (x[1] - x[0] * x[0]) * 10.0;
            r[1] = c(1.0) - x[0];
        }
        Fun::FreudensteinRoth => {
            r[0] = x[0] - 13.0 + ((c(5.0) - x[1]) * x[1] - 2.0) * x[1];
            r[1] = x[0] - 29.0 + ((x[1] + 1.0) * x[1] - 14.0) * x[1];
        }
        Fun::PowellBadlyScaled => {
            r[0] = x[0] * x[1] * 1e4 - 1.0;
            r[1] = (-x[0]).exp() + (-x[1]).exp() - 1.0001;
        }
        Fun::BrownBadlyScaled => {
            r[0] = x[0] - 1e6;
            r[1] = x[1] - 2e-6;
            r[2] = x[0] * x[1] - 2.0;
        }
        Fun::Beale => {
            for (i, y) in [1.5, 2.25, 2.625].iter().enumerate() {
                r[i] = c(*y) - x[0] * (c(1.0) - x[1].powi(i as i32 + 1));
            }
        }
        Fun::JennrichSampson => {
            for (i, ri) in r.iter_mut().enumerate() {
                let k = (i + 1) as f64;
                *ri = c(2.0 + 2.0 * k) - ((x[0] * k).exp() + (x[1] * k).exp());
            }
        }
        Fun::HelicalValley => {
            let tpi = 2.0 * std::f64::consts::PI;
            let mut theta = (x[1] / x[0]).atan() / tpi;
            if x[0].re() < 0.0 {
                theta += 0.5;
            }
            r[0] = (x[2] - theta * 10.0) * 10.0;
            r[1] = ((x[0] * x[0] + x[1] * x[1]).sqrt() - 1.0) * 10.0;
            r[2] = x[2];
        }
        Fun::Bard => {
            for i in 0..15 {
                let (u, v) = ((i + 1) as f64, (15 - i) as f64);
                let w = u.min(v);
                r[i] = c(BARD_Y[i]) - (x[0] + c(u) / (x[1] * v + x[2] * w));
            }
        }
        Fun::Gaussian => {
            for i in 0..15 {
                let t = (7.0 - i as f64) / 2.0;
                let d = c(t) - x[2];
                r[i] = x[0] * (-(x[1] * d * d) * 0.5).exp() - GAUSSIAN_Y[i];
            }
        }
        Fun::Meyer => {
            for i in 0..16 {
                let t = 45.0 + 5.0 * (i + 1) as f64;
                r[i] = x[0] * (x[1] / (x[2] + t)).exp() - MEYER_Y[i];
            }
        }
        Fun::Box3d => {
            for (i, ri) in r.iter_mut().enumerate() {
                let t = 0.1 * (i + 1) as f64;
                *ri =
                    (x[0] * -t).exp() - (x[1] * -t).exp() - x[2] * ((-t).exp() - (-10.0 * t).exp());
            }
        }
        Fun::PowellSingular => {
            r[0] = x[0] + x[1] * 10.0;
            r[1] = (x[2] - x[3]) * 5f64.sqrt();
            r[2] = (x[1] - x[2] * 2.0).powi(2);
            r[3] = (x[0] - x[3]).powi(2) * 10f64.sqrt();
        }
        Fun::Wood => {
            r[0] = (x[1] - x[0] * x[0]) * 10.0;
            r[1] = c(1.0) - x[0];
            r[2] = (x[3] - x[2] * x[2]) * 90f64.sqrt();
            r[3] = c(1.0) - x[2];
            r[4] = (x[1] + x[3] - 2.0) * 10f64.sqrt();
            r[5] = (x[1] - x[3]) / 10f64.sqrt();
        }
        Fun::KowalikOsborne => {
            for i in 0..11 {
                let u = KOWALIK_U[i];
                r[i] = c(KOWALIK_Y[i]) - x[0] * (x[1] * u + u * u) / (x[2] * u + x[3] + u * u);
            }
        }
        Fun::BrownDennis => {
            for (i, ri) in r.iter_mut().enumerate() {
                let t = (i + 1) as f64 / 5.0;
                let a = x[0] + x[1] * t - t.exp();
                let b = x[2] + x[3] * t.sin() - t.cos();
                *ri = a * a + b * b;
            }
        }
        Fun::Osborne1 => {
            for i in 0..33 {
                let t = 10.0 * i as f64;
                r[i] =
                    c(OSBORNE1_Y[i]) - (x[0] + x[1] * (x[3] * -t).exp() + x[2] * (x[4] * -t).exp());
            }
        }
        Fun::BiggsExp6 => {
            for (i, ri) in r.iter_mut().enumerate() {
                let t = 0.1 * (i + 1) as f64;
                let y = (-t).exp() - 5.0 * (-10.0 * t).exp() + 3.0 * (-4.0 * t).exp();
                *ri = x[2] * (x[0] * -t).exp() - x[3] * (x[1] * -t).exp()
                    + x[5] * (x[4] * -t).exp()
                    - y;
            }
        }
        Fun::Watson => {
            for i in 0..29 {
                let t = (i + 1) as f64 / 29.0;
                let mut s1 = c(0.0);
                for j in 1..n {
                    s1 += x[j] * (j as f64 * t.powi(j as i32 - 1));
                }
                let mut s2 = c(0.0);
                for j in 0..n {
                    s2 += x[j] * t.powi(j as i32);
                }
                r[i] = s1 - s2 * s2 - 1.0;
            }
            r[29] = x[0];
            r[30] = x[1] - x[0] * x[0] - 1.0;
        }
        Fun::ExtendedRosenbrock => {
            for k in 0..n / 2 {
                r[2 * k] = (x[2 * k + 1] - x[2 * k] * x[2 * k]) * 10.0;
                r[2 * k + 1] = c(1.0) - x[2 * k];
            }
        }
        Fun::ExtendedPowell => {
            for k in 0..n / 4 {
                let (a, b, cc, d) = (x[4 * k], x[4 * k + 1], x[4 * k + 2], x[4 * k + 3]);
                r[4 * k] = a + b * 10.0;
                r[4 * k + 1] = (cc - d) * 5f64.sqrt();
                r[4 * k + 2] = (b - cc * 2.0).powi(2);
                r[4 * k + 3] = (a - d).powi(2) * 10f64.sqrt();
            }
        }
        Fun::PenaltyI => {
            let a = 1e-5f64.sqrt();
            let mut s = c(-0.25);
            for j in 0..n {
                r[j] = (x[j] - 1.0) * a;
                s += x[j] * x[j];
            }
            r[n] = s;
        }
        Fun::PenaltyII => {
            let a = 1e-5f64.sqrt();
            r[0] = x[0] - 0.2;
            for i in 1..n {
                let y = ((i + 1) as f64 / 10.0).exp() + (i as f64 / 10.0).exp();
                r[i] = ((x[i] / 10.0).exp() + (x[i - 1] / 10.0).exp() - y) * a;
            }
            for i in n..2 * n - 1 {
                r[i] = ((x[i - n + 1] / 10.0).exp() - (-0.1f64).exp()) * a;
            }
            let mut s = c(-1.0);
            for j in 0..n {
                s += x[j] * x[j] * (n - j) as f64;
            }
            r[2 * n - 1] = s;
        }
        Fun::VariablyDimensioned => {
            let mut s = c(0.0);
            for j in 0..n {
                r[j] = x[j] - 1.0;
                s += (x[j] - 1.0) * (j + 1) as f64;
            }
            r[n] = s;
            r[n + 1] = s * s;
        }
        Fun::Trigonometric => {
            let mut s = c(0.0);
            for xj in x {
                s += xj.cos();
            }
            for i in 0..n {
                r[i] = c(n as f64) - s + (c(1.0) - x[i].cos()) * (i + 1) as f64 - x[i].sin();
            }
        }
        Fun::BrownAlmostLinear => {
            let mut s = c(0.0);
            let mut p = c(1.0);
            for xj in x {
                s += *xj;
                p *= *xj;
            }
            for i in 0..n - 1 {
                r[i] = x[i] + s - (n + 1) as f64;
            }
            r[n - 1] = p - 1.0;
        }
        Fun::DiscreteBoundary => {
            let h = 1.0 / (n + 1) as f64;
            for i in 0..n {
                let t = (i + 1) as f64 * h;
                let prev = if i > 0 { x[i - 1] } else { c(0.0) };
                let next = if i + 1 < n { x[i + 1] } else { c(0.0) };
                r[i] = x[i] * 2.0 - prev - next + (x[i] + t + 1.0).powi(3) * (h * h / 2.0);
            }
        }
        Fun::DiscreteIntegral => {
            let h = 1.0 / (n + 1) as f64;
            let t = |j: usize| (j + 1) as f64 * h;
            for i in 0..n {
                let (mut s1, mut s2) = (c(0.0), c(0.0));
                for j in 0..=i {
                    s1 += (x[j] + t(j) + 1.0).powi(3) * t(j);
                }
                for j in i + 1..n {
                    s2 += (x[j] + t(j) + 1.0).powi(3) * (1.0 - t(j));
                }
                r[i] = x[i] + (s1 * (1.0 - t(i)) + s2 * t(i)) * (h / 2.0);
            }
        }
        Fun::BroydenTridiagonal => {
            for i in 0..n {
                let prev = if i > 0 { x[i - 1] } else { c(0.0) };
                let next = if i + 1 < n { x[i + 1] } else { c(0.0) };
                r[i] = (c(3.0) - x[i] * 2.0) * x[i] - prev - next * 2.0 + 1.0;
            }
        }
        Fun::BroydenBanded => {
            for i in 0..n {
                let mut s = c(0.0);
                for j in i.saturating_sub(5)..(i + 2).min(n) {
                    if j != i {
                        s += x[j] * (x[j] + 1.0);
                    }
                }
                r[i] = x[i] * (x[i] * x[i] * 5.0 + 2.0) + 1.0 - s;
            }
        }
        Fun::LinearFullRank => {
            let mut s = c(0.0);
            for xj in x {
                s += *xj;
            }
            let t = s * (2.0 / m as f64) + 1.0;
            for (i, ri) in r.iter_mut().enumerate() {
                *ri = if i < n { x[i] - t } else { -t };
            }
        }
        Fun::LinearRank1 => {
            let mut s = c(0.0);
            for (j, xj) in x.iter().enumerate() {
                s += *xj * (j + 1) as f64;
            }
            for (i, ri) in r.iter_mut().enumerate() {
                *ri = s * (i + 1) as f64 - 1.0;
            }
        }
        Fun::LinearRank1Zero => {
            let mut s = c(0.0);
            for j in 1..n - 1 {
                s += x[j] * (j + 1) as f64;
            }
            for (i, ri) in r.iter_mut().enumerate() {
                *ri = if i == 0 || i == m - 1 {
                    c(-1.0)
                } else {
                    s * i as f64 - 1.0
                };
            }
        }
    }
}

/// The standard set: MINPACK's test driver's sizes, starts and known minima of ‖F‖².
fn cases() -> Vec<Case> {
    let case = |fun, n, m, x0: Vec<f64>, minima| Case {
        fun,
        n,
        m,
        x0,
        minima,
    };
    let ramp = |n: usize| (1..=n).map(|j| j as f64).collect::<Vec<_>>();
    let lin_rank1 = |m: usize| {
        let m = m as f64;
        m * (m - 1.0) / (2.0 * (2.0 * m + 1.0))
    };
    let lin_rank1_zero = |m: usize| {
        let m = m as f64;
        (m * m + 3.0 * m - 6.0) / (2.0 * (2.0 * m - 3.0))
    };
    let leak = |v: f64| -> &'static [f64] { Box::leak(Box::new([v])) };
    let h = |n: usize| 1.0 / (n + 1) as f64;
    vec![
        case(Fun::Rosenbrock, 2, 2, vec![-1.2, 1.0], &[0.0]),
        case(
            Fun::FreudensteinRoth,
            2,
            2,
            vec![0.5, -2.0],
            &[0.0, 48.98425367924],
        ),
        case(Fun::PowellBadlyScaled, 2, 2, vec![0.0, 1.0], &[0.0]),
        case(Fun::BrownBadlyScaled, 2, 3, vec![1.0, 1.0], &[0.0]),
        case(Fun::Beale, 2, 3, vec![1.0, 1.0], &[0.0]),
        case(
            Fun::JennrichSampson,
            2,
            10,
            vec![0.3, 0.4],
            &[124.3621823556],
        ),
        case(Fun::HelicalValley, 3, 3, vec![-1.0, 0.0, 0.0], &[0.0]),
        case(
            Fun::Bard,
            3,
            15,
            vec![1.0, 1.0, 1.0],
            &[8.214877306579e-3, 17.42869333333],
        ),
        case(
            Fun::Gaussian,
            3,
            15,
            vec![0.4, 1.0, 0.0],
            &[1.127932769619e-8],
        ),
        case(
            Fun::Meyer,
            3,
            16,
            vec![0.02, 4000.0, 250.0],
            &[87.94585517018],
        ),
        case(Fun::Box3d, 3, 10, vec![0.0, 10.0, 20.0], &[0.0]),
        case(Fun::PowellSingular, 4, 4, vec![3.0, -1.0, 0.0, 1.0], &[0.0]),
        case(Fun::Wood, 4, 6, vec![-3.0, -1.0, -3.0, -1.0], &[0.0]),
        case(
            Fun::KowalikOsborne,
            4,
            11,
            vec![0.25, 0.39, 0.415, 0.39],
            &[3.075056038492e-4, 1.027534597971e-3],
        ),
        case(
            Fun::BrownDennis,
            4,
            20,
            vec![25.0, 5.0, -5.0, -1.0],
            &[85822.20162636],
        ),
        case(
            Fun::Osborne1,
            5,
            33,
            vec![0.5, 1.5, -1.0, 0.01, 0.02],
            &[5.464894697483e-5],
        ),
        case(
            Fun::BiggsExp6,
            6,
            13,
            vec![1.0, 2.0, 1.0, 1.0, 1.0, 1.0],
            &[0.0, 5.655649925499e-3, 0.3064673386],
        ),
        case(Fun::Watson, 6, 31, vec![0.0; 6], &[2.287670053552e-3]),
        case(Fun::Watson, 9, 31, vec![0.0; 9], &[1.399760138097e-6]),
        case(
            Fun::ExtendedRosenbrock,
            10,
            10,
            [-1.2, 1.0].repeat(5),
            &[0.0],
        ),
        case(
            Fun::ExtendedPowell,
            8,
            8,
            [3.0, -1.0, 0.0, 1.0].repeat(2),
            &[0.0],
        ),
        case(Fun::PenaltyI, 4, 5, ramp(4), &[2.249978227447e-5]),
        case(Fun::PenaltyI, 10, 11, ramp(10), &[7.087651467091e-5]),
        case(Fun::PenaltyII, 4, 8, vec![0.5; 4], &[9.376293007170e-6]),
        case(Fun::PenaltyII, 10, 20, vec![0.5; 10], &[2.936605374107e-4]),
        case(
            Fun::VariablyDimensioned,
            10,
            12,
            (1..=10).map(|j| 1.0 - j as f64 / 10.0).collect(),
            &[0.0],
        ),
        case(
            Fun::Trigonometric,
            10,
            10,
            vec![0.1; 10],
            &[0.0, 2.795056121876e-5],
        ),
        case(Fun::BrownAlmostLinear, 10, 10, vec![0.5; 10], &[0.0, 1.0]),
        case(
            Fun::DiscreteBoundary,
            10,
            10,
            (1..=10)
                .map(|j| {
                    let t = j as f64 * h(10);
                    t * (t - 1.0)
                })
                .collect(),
            &[0.0],
        ),
        case(
            Fun::DiscreteIntegral,
            10,
            10,
            (1..=10)
                .map(|j| {
                    let t = j as f64 * h(10);
                    t * (t - 1.0)
                })
                .collect(),
            &[0.0],
        ),
        case(Fun::BroydenTridiagonal, 10, 10, vec![-1.0; 10], &[0.0]),
        case(Fun::BroydenBanded, 10, 10, vec![-1.0; 10], &[0.0]),
        case(Fun::LinearFullRank, 5, 10, vec![1.0; 5], leak(5.0)),
        case(Fun::LinearRank1, 5, 10, vec![1.0; 5], leak(lin_rank1(10))),
        case(
            Fun::LinearRank1Zero,
            5,
            10,
            vec![1.0; 5],
            leak(lin_rank1_zero(10)),
        ),
    ]
}

/// A case as an nlls problem: one block of m residuals.
struct Mgh {
    fun: Fun,
    m: usize,
    space: Euclidean,
}

impl Problem for Mgh {
    type Manifold = Euclidean;
    fn manifold(&self) -> &Euclidean {
        &self.space
    }
    fn num_blocks(&self) -> usize {
        1
    }
    fn block_size(&self) -> usize {
        self.m
    }
    fn residual<D: Scalar>(&self, x: &[D], _: usize, r: &mut [D]) -> Result<(), EvalError> {
        residuals(self.fun, x, r);
        Ok(())
    }
}

/// A short tag for the log: `switched@40`, `restarted@14(f=9.77e3)`, `kept@57(f=1.17e3)`.
fn event_tag(e: &SolverEvent) -> String {
    match *e {
        SolverEvent::DampingSwitched { iteration, .. } => format!("switched@{iteration}"),
        SolverEvent::Restarted { iteration, cost } => {
            format!("restarted@{iteration}(f={:.6e})", 2.0 * cost)
        }
        SolverEvent::RestartEnded {
            iteration,
            cost,
            kept,
        } => format!(
            "{}@{iteration}(f={:.6e})",
            if kept { "kept" } else { "discarded" },
            2.0 * cost
        ),
    }
}

/// Whether `f` is one of the minima: within 1e-5 relative (and 1e-10 absolute for the
/// zero-residual problems, where the last digits are rounding).
fn at_a_minimum(f: f64, minima: &[f64]) -> bool {
    minima.iter().any(|&v| (f - v).abs() <= 1e-5 * v + 1e-10)
}

/// Runs every case from x0 and 10·x0 with `damping`; returns (cases at a minimum, total, log).
/// Asserts that the damping never falls below its floor.
fn run(damping: Damping, jacobian: JacobianSource) -> (usize, usize, Vec<String>) {
    let options = Options {
        max_iterations: 10_000,
        function_tolerance: 1e-15,
        parameter_tolerance: 1e-15,
        gradient_tolerance: 0.0,
        damping,
        jacobian,
        ..Options::default()
    };
    let lm = LevenbergMarquardt::new(options.clone());
    let (mut ok, mut total, mut log) = (0, 0, Vec::new());
    for c in cases() {
        let problem = Mgh {
            fun: c.fun,
            m: c.m,
            space: Euclidean::new(c.n),
        };
        for scale in [1.0, 10.0] {
            let x0: Vec<f64> = c.x0.iter().map(|v| v * scale).collect();
            total += 1;
            let (f, iterations, events) = match lm.solve(&problem, &x0) {
                Ok(s) => {
                    // One iteration budget for the whole solve, retries included.
                    assert!(s.report.num_iterations() <= options.max_iterations);
                    // The damping has a floor.
                    let mut damping = s.report.iterations.iter().map(|r| r.damping);
                    assert!(damping.all(|mu| mu >= LevenbergMarquardt::MIN_DAMPING));
                    let events: Vec<String> = s.report.events.iter().map(event_tag).collect();
                    (
                        2.0 * s.report.final_cost,
                        s.report.num_iterations(),
                        events.join(" "),
                    )
                }
                Err(_) => (f64::NAN, 0, String::new()),
            };
            let hit = at_a_minimum(f, c.minima);
            ok += usize::from(hit);
            log.push(format!(
                "{:<22} n={:<2} m={:<2} x0·{scale:<3} {damping:?} {}: f = {f:.6e} in {iterations:>5} iterations{}{}",
                format!("{:?}", c.fun),
                c.n,
                c.m,
                jacobian.name(),
                if hit { "" } else { "  (not a known minimum)" },
                if events.is_empty() { String::new() } else { format!("  [{events}]") }
            ));
        }
    }
    (ok, total, log)
}

/// MINPACK itself (SciPy's `least_squares(method="lm")`, `scripts/mgh_minpack.py`, SciPy
/// 1.17) reaches a known minimum on 64 of the 70 cases; it misses Powell badly scaled, Beale,
/// Jennrich–Sampson, Meyer, Box 3-D and Kowalik–Osborne from 10·x0.
const MINPACK_CASES: usize = 64;

/// Every case runs with dual-number Jacobians for each scaling, and with numeric differences
/// for the default (the problems have no analytic Jacobian). The default scaling (`Damping::Auto`: Ceres' until progress is slow, then MINPACK's) and
/// MINPACK's own (the running maximum of the column norms) reach at least as many known minima
/// as MINPACK. Ceres' scaling alone (which reaches LRE 6 on all 54 NIST cases where the running
/// maximum reaches 52) stalls on Penalty I and II as Ceres does: it is held to its measured
/// count, so that a regression shows; so is the default.
#[test]
fn levenberg_marquardt_reaches_the_known_minima() {
    assert_eq!(Options::default().damping, Damping::Auto);
    let mut counts = Vec::new();
    for damping in [Damping::Jacobian, Damping::RunningMax, Damping::Auto] {
        let (ok, total, log) = run(damping, JacobianSource::AutoDiff);
        for line in &log {
            println!("{line}");
        }
        println!("{damping:?}: {ok} of {total} cases at a known minimum");
        counts.push((damping, ok, total));
    }
    let (numeric, total, log) = run(Damping::Auto, JacobianSource::Numeric);
    for line in &log {
        println!("{line}");
    }
    println!("Auto, numeric differences: {numeric} of {total} cases at a known minimum");
    assert!(counts[1].1 >= MINPACK_CASES, "{counts:?}");
    assert!(counts[2].1 >= 67, "{counts:?}");
    assert!(counts[0].1 >= 60, "{counts:?}");
    // Central differences in place of dual numbers (67 measured).
    assert!(numeric >= MINPACK_CASES, "numeric: {numeric}");
}

/// Collects what the solver tells an observer.
#[derive(Default)]
struct Events(Vec<SolverEvent>);

impl nlls::Observer for Events {
    fn observe(&mut self, _: &nlls::IterationRecord, _: &[f64]) -> nlls::Control {
        nlls::Control::Continue
    }
    fn event(&mut self, event: &SolverEvent) {
        self.0.push(*event);
    }
}

/// Penalty I (n = 4) from x0: Ceres' scaling creeps for the whole budget; the default switches
/// to the running maximum once, says so in the report, its log and to the observer, and
/// reaches the minimum.
#[test]
fn the_damping_switch_is_recorded_where_it_happens() {
    let c = cases()
        .into_iter()
        .find(|c| c.fun == Fun::PenaltyI && c.n == 4)
        .unwrap();
    let problem = Mgh {
        fun: c.fun,
        m: c.m,
        space: Euclidean::new(c.n),
    };
    let options = |damping| Options {
        max_iterations: 2_000,
        damping,
        ..Options::default()
    };
    let ceres = LevenbergMarquardt::new(options(Damping::Jacobian))
        .solve(&problem, &c.x0)
        .unwrap();
    assert!(ceres.report.events.is_empty());
    assert!(!at_a_minimum(2.0 * ceres.report.final_cost, c.minima));

    let mut seen = Events::default();
    let auto = LevenbergMarquardt::new(options(Damping::Auto))
        .solve_with_observer(&problem, &c.x0, &mut seen)
        .unwrap();
    assert!(at_a_minimum(2.0 * auto.report.final_cost, c.minima));
    let [SolverEvent::DampingSwitched { iteration, cost }] = auto.report.events[..] else {
        panic!("one switch expected: {:?}", auto.report.events);
    };
    assert_eq!(seen.0, auto.report.events);
    // The switch happened after an accepted step of slow progress, at that step's cost.
    let at = &auto.report.iterations[iteration - 1];
    assert!(at.accepted && at.cost == cost && at.damping > 1.0);
    let log = auto.report.to_string();
    let line = log
        .lines()
        .position(|l| l.contains("running maximum"))
        .expect("the switch is in the log");
    assert!(
        log.lines()
            .nth(line - 1)
            .unwrap()
            .trim_start()
            .starts_with(&iteration.to_string())
    );
}

/// The cases MINPACK misses (`scripts/mgh_minpack.py`), all from 10·x0.
const MINPACK_MISSES: [Fun; 6] = [
    Fun::PowellBadlyScaled,
    Fun::Beale,
    Fun::JennrichSampson,
    Fun::Meyer,
    Fun::Box3d,
    Fun::KowalikOsborne,
];

/// The trust-region solver is MINPACK's algorithm: with the script's tolerances (1e-14) it
/// reaches a known minimum on every case MINPACK reaches one, and at least as many in all.
#[test]
fn the_trust_region_solver_reaches_every_minimum_minpack_reaches() {
    let solver = TrustRegion::new(Options {
        max_iterations: 100_000,
        function_tolerance: 1e-14,
        parameter_tolerance: 1e-14,
        gradient_tolerance: 1e-14,
        jacobian: JacobianSource::AutoDiff,
        ..Options::default()
    });
    let (mut ok, mut missed) = (0, Vec::new());
    for c in cases() {
        let problem = Mgh {
            fun: c.fun,
            m: c.m,
            space: Euclidean::new(c.n),
        };
        for scale in [1.0, 10.0] {
            let x0: Vec<f64> = c.x0.iter().map(|v| v * scale).collect();
            let (f, iterations) = match solver.solve(&problem, &x0) {
                Ok(s) => (2.0 * s.report.final_cost, s.report.num_iterations()),
                Err(_) => (f64::NAN, 0),
            };
            let hit = at_a_minimum(f, c.minima);
            println!(
                "{:<22} n={:<2} m={:<2} x0·{scale:<3} trust region: f = {f:.6e} in {iterations:>5} iterations{}",
                format!("{:?}", c.fun),
                c.n,
                c.m,
                if hit { "" } else { "  (not a known minimum)" },
            );
            if hit {
                ok += 1;
            } else {
                missed.push((c.fun, scale));
            }
        }
    }
    println!("trust region: {ok} of 70 cases at a known minimum");
    assert!(ok >= MINPACK_CASES, "{ok}: {missed:?}");
    for (fun, scale) in &missed {
        assert!(
            *scale == 10.0 && MINPACK_MISSES.contains(fun),
            "MINPACK reaches a minimum of {fun:?} from {scale}·x0: {missed:?}"
        );
    }
}
