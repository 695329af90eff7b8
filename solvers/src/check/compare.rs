//! Jacobian sources side by side: what each costs per residual block and how far it is from
//! dual numbers, for any problem. The tool for a user who hand-derives a model's columns
//! (the lecture's closed forms): are they right, and what do they buy over autodiff?

use crate::blocks::BlockProblem;
use crate::eval::block_evaluator::BlockEvaluator;
use crate::{Error, JacobianSource, Manifold, Problem};
use std::fmt;
use std::hint::black_box;
use std::time::{Duration, Instant};

/// Relative errors above this (against the largest magnitude of the same unknown's column)
/// mark an unknown as disagreeing: far above the rounding of a right closed form (~1e-14)
/// and of central differences on a well-scaled model (~1e-8), far below a wrong term.
pub const DISAGREEMENT_TOLERANCE: f64 = 1e-6;

/// Beyond this many residual blocks the values are compared on an even sample of this many
/// (a wrong column shows on every block that uses it); [`SourceComparison::compared_blocks`]
/// says how many.
pub(crate) const MAX_COMPARED_BLOCKS: usize = 200_000;

/// The timing runs over at most this many residual blocks (the first ones), so that a
/// measurement takes well under a second at any size.
pub(crate) const MAX_TIMED_BLOCKS: usize = 1 << 16;

/// One unknown: its parameter block and its coordinate in that block's tangent space (for a
/// [`Problem`], block 0 and the tangent coordinate).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Unknown {
    /// The parameter block.
    pub block: usize,
    /// The tangent coordinate in it.
    pub coordinate: usize,
}

/// One Jacobian source measured against the reference.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceComparison {
    /// The source: `analytic`, `autodiff`, `numeric`, or a block problem's label.
    pub name: String,
    /// Median time of one residual block's residual and Jacobian, nanoseconds (warm, evaluation
    /// only, repeated until stable).
    pub ns_per_block: f64,
    /// The relative spread of the timing batches (median absolute deviation / median).
    pub timing_spread: f64,
    /// Largest |this − reference| over the compared entries.
    pub max_absolute_error: f64,
    /// Largest |this − reference| / (largest |entry| of the unknown's column).
    pub max_relative_error: f64,
    /// (residual block, row in it, unknown) of the largest relative error; `None` when they
    /// agree exactly.
    pub worst: Option<(usize, usize, Unknown)>,
    /// The unknowns whose column differs by more than [`DISAGREEMENT_TOLERANCE`], worst
    /// first, with their relative error.
    pub disagreeing: Vec<(Unknown, f64)>,
    /// Residual blocks compared.
    pub compared_blocks: usize,
}

/// Every available source of one problem against the reference (dual numbers).
#[derive(Debug, Clone, PartialEq)]
pub struct JacobianComparison {
    /// The reference source's name.
    pub reference: String,
    /// Residual blocks in the problem.
    pub blocks: usize,
    /// Each source, the reference first (its errors are zero).
    pub sources: Vec<SourceComparison>,
}

impl JacobianComparison {
    /// The source of this name.
    pub fn source(&self, name: &str) -> Option<&SourceComparison> {
        self.sources.iter().find(|s| s.name == name)
    }

    /// Whether every source agrees with the reference within [`DISAGREEMENT_TOLERANCE`].
    pub fn all_agree(&self) -> bool {
        self.sources.iter().all(|s| s.disagreeing.is_empty())
    }
}

impl fmt::Display for JacobianComparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let reference = self.sources.first().map_or(f64::NAN, |s| s.ns_per_block);
        writeln!(
            f,
            "{:<12} {:>12} {:>10} {:>12} {:>12}  disagreeing unknowns (block.coordinate)",
            "source", "ns/block", "vs ref", "max abs err", "max rel err"
        )?;
        for s in &self.sources {
            let names: Vec<String> = s
                .disagreeing
                .iter()
                .map(|(u, e)| format!("{}.{} ({e:.1e})", u.block, u.coordinate))
                .collect();
            writeln!(
                f,
                "{:<12} {:>12.1} {:>9.2}x {:>12.2e} {:>12.2e}  {}",
                s.name,
                s.ns_per_block,
                s.ns_per_block / reference,
                s.max_absolute_error,
                s.max_relative_error,
                if names.is_empty() {
                    "none".to_string()
                } else {
                    names.join(", ")
                }
            )?;
        }
        write!(
            f,
            "reference: {} over {} residual blocks",
            self.reference, self.blocks
        )
    }
}

/// Compares every Jacobian source of `problem` at `x`: dual numbers (the reference), the
/// problem's analytic Jacobian if it has one, and central differences. Each is timed over the
/// residual blocks alone through a [`Linearizer`](crate::Linearizer) built outside the timed
/// loop (what `benches/modules.rs` times, so the two agree), and
/// compared entry by entry with the reference, column by column, so a wrong hand-derived
/// column is named by its unknown.
///
/// ```
/// use nlls_solvers::{compare_jacobians, Euclidean, EvalError, Problem, Scalar};
/// /// y = b0 · exp(b1 · t), with a deliberately wrong ∂/∂b1.
/// struct Exp(Euclidean);
/// impl Problem for Exp {
///     type Manifold = Euclidean;
///     fn manifold(&self) -> &Euclidean { &self.0 }
///     fn num_blocks(&self) -> usize { 50 }
///     fn block_size(&self) -> usize { 1 }
///     fn residual<D: Scalar>(&self, b: &[D], i: usize, r: &mut [D]) -> Result<(), EvalError> {
///         r[0] = b[0] * (b[1] * (i as f64 * 0.1)).exp() - 1.0;
///         Ok(())
///     }
///     fn has_analytic_jacobian(&self) -> bool { true }
///     fn jacobian(&self, b: &[f64], i: usize, r: &mut [f64], j: &mut [f64]) -> Result<(), EvalError> {
///         let e = (b[1] * (i as f64 * 0.1)).exp();
///         r[0] = b[0] * e - 1.0;
///         j[0] = e;
///         j[1] = b[0] * e; // wrong: the chain rule's factor t = 0.1 i is missing
///         Ok(())
///     }
/// }
/// let c = compare_jacobians(&Exp(Euclidean::new(2)), &[2.0, -0.5]).unwrap();
/// let analytic = c.source("analytic").unwrap();
/// assert_eq!(analytic.disagreeing.len(), 1);
/// assert_eq!(analytic.disagreeing[0].0.coordinate, 1);
/// assert!(c.source("numeric").unwrap().disagreeing.is_empty());
/// ```
pub fn compare_jacobians<P: Problem>(problem: &P, x: &[f64]) -> Result<JacobianComparison, Error> {
    let ambient = problem.manifold().ambient_size();
    if x.len() != ambient {
        return Err(Error::DimensionMismatch {
            what: "point",
            expected: ambient,
            found: x.len(),
        });
    }
    let blocks = problem.num_blocks();
    let (rows, n) = (problem.block_size(), problem.manifold().tangent_size());
    let mut sources = vec![JacobianSource::AutoDiff];
    if problem.has_analytic_jacobian() {
        sources.push(JacobianSource::Analytic);
    }
    sources.push(JacobianSource::Numeric);
    let shape = Shape {
        blocks,
        rows: &|_| rows,
        columns: &|_| n,
        unknown: &|_, c| Unknown {
            block: 0,
            coordinate: c,
        },
        slots: n,
        slot: &|_, c| c,
    };
    let mut out = Vec::new();
    for source in sources {
        let ns = {
            let mut lin = crate::Linearizer::new(problem, source)?;
            let (mut r, mut j) = (vec![0.0; rows], vec![0.0; rows * n]);
            let mut failed = None;
            let t = time_blocks(blocks, &mut |range| {
                lin.prepare(x);
                let mut s = 0.0;
                for b in range {
                    if let Err(e) = lin.linearize(x, b, &mut r, &mut j) {
                        failed.get_or_insert(e);
                    }
                    s += r.first().copied().unwrap_or(0.0) + j.first().copied().unwrap_or(0.0);
                }
                s
            });
            if let Some(e) = failed {
                return Err(Error::InitialEvaluation(e));
            }
            t
        };
        let mut reference = crate::Linearizer::new(problem, JacobianSource::AutoDiff)?;
        let mut this = crate::Linearizer::new(problem, source)?;
        reference.prepare(x);
        this.prepare(x);
        let errors = compare_values(
            &shape,
            &mut |b, r, j| {
                reference
                    .linearize(x, b, r, j)
                    .map_err(Error::InitialEvaluation)
            },
            &mut |b, r, j| this.linearize(x, b, r, j).map_err(Error::InitialEvaluation),
        )?;
        out.push(SourceComparison {
            name: source.name().to_string(),
            ns_per_block: ns.0,
            timing_spread: ns.1,
            ..errors
        });
    }
    Ok(JacobianComparison {
        reference: JacobianSource::AutoDiff.name().to_string(),
        blocks,
        sources: out,
    })
}

/// Compares block problems of the same structure whose costs differ (an analytic [`Cost`]
/// against [`AutoDiff`](crate::AutoDiff) or [`Numeric`](crate::Numeric) of the same
/// residual), each labelled: the first is the reference. Each is timed over its residual
/// blocks at the current values (weights applied, losses not), and compared with the first
/// as [`check_block_jacobians`](crate::check_block_jacobians) does, unknown by unknown.
///
/// [`Cost`]: crate::Cost
pub fn compare_block_jacobians(
    problems: &[(&str, &BlockProblem)],
) -> Result<JacobianComparison, Error> {
    let Some(&(reference_name, reference)) = problems.first() else {
        return Err(Error::InvalidOptions(
            "compare_block_jacobians needs at least one problem".into(),
        ));
    };
    for (_, p) in &problems[1..] {
        crate::check::blocks::same_structure(reference, p)?;
    }
    let reference_eval = BlockEvaluator::new(reference);
    let layout = reference_eval.layout();
    let blocks = layout.num_residual_blocks();
    let (first, total) = layout.tangent_starts();
    let shape = Shape {
        blocks,
        rows: &|b| layout.rows(b).len(),
        columns: &|b| layout.columns(b),
        unknown: &|b, c| {
            let (block, coordinate) = layout.column_owner(b, c);
            Unknown { block, coordinate }
        },
        slots: total,
        slot: &|b, c| {
            let (p, k) = layout.column_owner(b, c);
            first[p] + k
        },
    };
    let mut out = Vec::new();
    for &(name, problem) in problems {
        let eval = BlockEvaluator::new(problem);
        let (mut r, mut j) = (Vec::new(), Vec::new());
        let ns = time_blocks(blocks, &mut |range| {
            let mut s = 0.0;
            for b in range {
                r.resize(layout.rows(b).len(), 0.0);
                j.resize(layout.jacobian(b).len(), 0.0);
                s += eval.linearize(b, &mut r, &mut j).unwrap_or(f64::NAN);
            }
            s
        });
        let errors = compare_values(
            &shape,
            &mut |b, r, j| {
                reference_eval
                    .linearize(b, r, j)
                    .map(|_| ())
                    .map_err(Error::InitialEvaluation)
            },
            &mut |b, r, j| {
                eval.linearize(b, r, j)
                    .map(|_| ())
                    .map_err(Error::InitialEvaluation)
            },
        )?;
        out.push(SourceComparison {
            name: name.to_string(),
            ns_per_block: ns.0,
            timing_spread: ns.1,
            ..errors
        });
    }
    Ok(JacobianComparison {
        reference: reference_name.to_string(),
        blocks,
        sources: out,
    })
}

/// How the residual blocks' Jacobians map onto the unknowns.
struct Shape<'a> {
    blocks: usize,
    rows: &'a dyn Fn(usize) -> usize,
    columns: &'a dyn Fn(usize) -> usize,
    unknown: &'a dyn Fn(usize, usize) -> Unknown,
    /// Distinct unknowns, and the index of (block, column)'s unknown among them.
    slots: usize,
    slot: &'a dyn Fn(usize, usize) -> usize,
}

type Eval<'a> = dyn FnMut(usize, &mut [f64], &mut [f64]) -> Result<(), Error> + 'a;

/// The residual blocks compared: all of them, or an even sample of [`MAX_COMPARED_BLOCKS`].
fn compared(blocks: usize) -> impl Iterator<Item = usize> + Clone {
    let step = blocks.div_ceil(MAX_COMPARED_BLOCKS).max(1);
    (0..blocks).step_by(step)
}

/// Two passes (the column scales, then the errors), so no Jacobian is held for all blocks.
fn compare_values(
    shape: &Shape<'_>,
    reference: &mut Eval<'_>,
    this: &mut Eval<'_>,
) -> Result<SourceComparison, Error> {
    let (mut ra, mut rb, mut ja, mut jb) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut scale = vec![0.0f64; shape.slots];
    let mut column_error = vec![0.0f64; shape.slots];
    let mut column_unknown = vec![None; shape.slots];
    let mut result = SourceComparison {
        name: String::new(),
        ns_per_block: f64::NAN,
        timing_spread: f64::NAN,
        max_absolute_error: 0.0,
        max_relative_error: 0.0,
        worst: None,
        disagreeing: Vec::new(),
        compared_blocks: compared(shape.blocks).count(),
    };
    for pass in 0..2 {
        for b in compared(shape.blocks) {
            let (rows, cols) = ((shape.rows)(b), (shape.columns)(b));
            for v in [&mut ra, &mut rb] {
                v.clear();
                v.resize(rows, 0.0);
            }
            for v in [&mut ja, &mut jb] {
                v.clear();
                v.resize(rows * cols, 0.0);
            }
            reference(b, &mut ra, &mut ja)?;
            this(b, &mut rb, &mut jb)?;
            for (k, (&p, &q)) in ja.iter().zip(&jb).enumerate() {
                let s = (shape.slot)(b, k % cols);
                if pass == 0 {
                    scale[s] = scale[s].max(p.abs()).max(q.abs());
                    continue;
                }
                let abs = (p - q).abs();
                let rel = if scale[s] > 0.0 { abs / scale[s] } else { 0.0 };
                let rel = if rel.is_finite() { rel } else { f64::INFINITY };
                result.max_absolute_error = result.max_absolute_error.max(abs);
                if rel > column_error[s] {
                    column_error[s] = rel;
                    column_unknown[s] = Some((shape.unknown)(b, k % cols));
                }
                if rel > result.max_relative_error {
                    result.max_relative_error = rel;
                    result.worst = Some((b, k / cols, (shape.unknown)(b, k % cols)));
                }
            }
        }
    }
    let mut disagreeing: Vec<(Unknown, f64)> = column_error
        .iter()
        .zip(&column_unknown)
        .filter(|(e, _)| **e > DISAGREEMENT_TOLERANCE)
        .filter_map(|(e, u)| u.map(|u| (u, *e)))
        .collect();
    disagreeing.sort_by(|a, b| b.1.total_cmp(&a.1));
    result.disagreeing = disagreeing;
    Ok(result)
}

/// Median nanoseconds per block of `pass` over the first [`MAX_TIMED_BLOCKS`] blocks, and the
/// batches' relative spread: one warm-up pass, then batches of at least 5 ms for at least
/// 200 ms, until the batches agree within 2 % (median absolute deviation) or 1 s has passed.
/// The 200 ms are there because a shared machine has slow spells of tens of milliseconds: five
/// batches could all fall in one, and the median of forty is not moved by it.
fn time_blocks(blocks: usize, pass: &mut dyn FnMut(std::ops::Range<usize>) -> f64) -> (f64, f64) {
    let timed = blocks.min(MAX_TIMED_BLOCKS);
    if timed == 0 {
        return (0.0, 0.0);
    }
    let t = Instant::now();
    black_box(pass(0..timed));
    let once = t.elapsed().max(Duration::from_nanos(1));
    let repeats = (Duration::from_millis(5).as_nanos() / once.as_nanos()).max(1) as usize;
    let start = Instant::now();
    let mut batches = Vec::new();
    loop {
        let t = Instant::now();
        for _ in 0..repeats {
            black_box(pass(black_box(0..timed)));
        }
        batches.push(t.elapsed().as_secs_f64() * 1e9 / (repeats * timed) as f64);
        if batches.len() >= 5 && start.elapsed() >= Duration::from_millis(200) {
            let (median, spread) = median_spread(&batches);
            if spread <= 0.02 || start.elapsed() > Duration::from_secs(1) {
                return (median, spread);
            }
        }
    }
}

fn median_spread(v: &[f64]) -> (f64, f64) {
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let m = median(&mut v.to_vec());
    let mad = median(&mut v.iter().map(|x| (x - m).abs()).collect());
    (m, mad / m)
}
