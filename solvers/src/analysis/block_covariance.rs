//! Covariance of chosen parameter blocks (Ceres' `Covariance`): blocks of `σ̂² (JᵀJ)⁻¹` at the
//! current values, from a sparse factorization, so that it works at any size.

use crate::blocks::layout::Layout;
use crate::blocks::problem::{BlockProblem, ParameterBlockId};
use crate::blocks::reduced_covariance::Coordinate;
pub(crate) use crate::blocks::reduced_covariance::ReducedCovariance;
use crate::eval::block_evaluator::BlockPass;
use crate::linalg::schur::{SchurModel, Storage};
use crate::{Covariance, Error, SparseOrdering};
use std::ops::Range;
use std::sync::Arc;

/// `σ̂² (JᵀJ)⁻¹` restricted to chosen parameter blocks, in their tangent coordinates, with
/// `σ̂² = 2·cost / (m − n)` (the residuals' variance estimated from the fit; with weights
/// `1/σ` that are right, it is near 1). Where a residual block has a robust loss: the
/// sandwich `A⁻¹BA⁻¹ · m/(m − n)` of the M-estimate instead (`sigma2` 1: it takes its scale
/// from the residuals), as for [`Covariance`](crate::Covariance).
///
/// It is a [`Covariance`] over the chosen blocks' coordinates (its `matrix`, `size`, `sigma2`
/// and `dof` read through it) with the blocks' places in it.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockCovariance {
    /// The blocks, in the order asked for.
    pub blocks: Vec<ParameterBlockId>,
    /// Each block's coordinates in the covariance.
    pub ranges: Vec<Range<usize>>,
    /// The covariance over the blocks' coordinates, in `ranges` order: `size` is the sum of the
    /// blocks' tangent sizes.
    pub covariance: Covariance,
}

impl std::ops::Deref for BlockCovariance {
    type Target = Covariance;
    fn deref(&self) -> &Covariance {
        &self.covariance
    }
}

impl BlockCovariance {
    /// `σ̂²` times the columns of an inverse normal matrix, restricted to the coordinates
    /// `read` (entry `c` of column `a` is row `c`): the chosen blocks' covariance.
    fn from_inverse_columns(
        blocks: &[ParameterBlockId],
        ranges: Vec<Range<usize>>,
        inverse: &[Vec<f64>],
        read: &[usize],
        sigma2: f64,
        dof: usize,
    ) -> Self {
        let k = read.len();
        let mut matrix = vec![0.0; k * k];
        for (a, col) in inverse.iter().enumerate() {
            for (b, &c) in read.iter().enumerate() {
                matrix[b * k + a] = sigma2 * col[c];
            }
        }
        Self {
            blocks: blocks.to_vec(),
            ranges,
            covariance: Covariance {
                matrix,
                size: k,
                sigma2,
                dof,
            },
        }
    }

    /// The covariance with the residual blocks' weights taken as their true `1/σ` (SciPy's
    /// `curve_fit(absolute_sigma=True)`): `(JᵀJ)⁻¹` restricted, not scaled by σ̂².
    pub fn with_known_sigma(self) -> Self {
        Self {
            covariance: self.covariance.with_known_sigma(),
            ..self
        }
    }

    /// Standard errors of one of the chosen blocks (its tangent coordinates).
    pub fn std_errors(&self, block: ParameterBlockId) -> Option<Vec<f64>> {
        let k = self.blocks.iter().position(|b| *b == block)?;
        Some(
            self.ranges[k]
                .clone()
                .map(|i| self.get(i, i).max(0.0).sqrt())
                .collect(),
        )
    }

    /// The cross-covariance of blocks `a` and `b` (rows: `a`'s coordinates), row-major.
    pub fn between(&self, a: ParameterBlockId, b: ParameterBlockId) -> Option<Vec<f64>> {
        let ka = self.blocks.iter().position(|x| *x == a)?;
        let kb = self.blocks.iter().position(|x| *x == b)?;
        let (ra, rb) = (self.ranges[ka].clone(), self.ranges[kb].clone());
        Some(
            ra.flat_map(|i| rb.clone().map(move |j| (i, j)))
                .map(|(i, j)| self.get(i, j))
                .collect(),
        )
    }
}

impl BlockProblem {
    /// The covariance of the chosen (free) parameter blocks at their current values, usually
    /// right after [`Solver::solve_blocks`](crate::Solver::solve_blocks).
    ///
    /// A Schur solve whose solution carries no covariance (more than
    /// [`DENSE_ANALYSIS_MAX`](crate::DENSE_ANALYSIS_MAX) unknowns, or
    /// [`set_dense_analysis(false)`](BlockProblem::set_dense_analysis)) keeps the inverse of its
    /// last reduced system, when that has at most `DENSE_ANALYSIS_MAX` coordinates and no
    /// residual block has a robust loss, with each eliminated block's part of the inverse:
    /// every block's covariance and cross-covariance is then read without evaluating the
    /// problem again (the intrinsics and each view's pose after a camera calibration). Any
    /// change to the problem drops it. Otherwise the covariance is evaluated here: from the
    /// reduced system of the elimination group when no chosen block is in it, else from a
    /// sparse factorization of the whole `JᵀJ`.
    ///
    /// # Errors
    /// A block held constant or of another problem; no redundancy (m ≤ n); a residual that
    /// cannot be evaluated; `JᵀJ` singular (the data leave a direction free: a gauge, a block
    /// no residual touches), named by block and coordinate where it can be found.
    pub fn covariance(&self, blocks: &[ParameterBlockId]) -> Result<BlockCovariance, Error> {
        let indices = blocks
            .iter()
            .map(|&b| self.parameter_index(b))
            .collect::<Result<Vec<usize>, _>>()?;
        // What the last solve kept answers without evaluating anything (it is dropped when
        // the problem changes; a constant block falls through to its error below).
        if let Some(c) = self
            .reduced
            .as_ref()
            .and_then(|k| k.restrict(blocks, &indices))
        {
            return Ok(c);
        }
        let layout = Arc::new(Layout::new(self));
        let (n, m) = (layout.n, layout.m);
        let mut columns = Vec::new();
        let mut ranges = Vec::new();
        for &b in blocks {
            let i = self.parameter_index(b)?;
            let t = layout.tangent[i].clone().ok_or_else(|| {
                Error::InvalidOptions(format!(
                    "parameter block {i} is held constant: it has no covariance"
                ))
            })?;
            ranges.push(columns.len()..columns.len() + t.len());
            columns.extend(t);
        }
        if m <= n {
            return Err(Error::NotEnoughData {
                residuals: m,
                unknowns: n,
            });
        }
        let robust = self
            .residuals
            .iter()
            .any(|r| r.loss != crate::Loss::Trivial);
        if !robust {
            // Blocks outside the Schur elimination group: their marginal covariance is the
            // inverse of the reduced system alone.
            if let Some(c) = self.reduced_covariance(&layout, blocks, &ranges, &columns)? {
                return Ok(c);
            }
        }
        let mut model =
            SchurModel::new(layout.clone(), &[], Storage::Sparse(SparseOrdering::Amd), 1)
                .map_err(Error::LinearAlgebra)?;
        let mut pass = BlockPass::new(self, layout.clone(), 1);
        let mut x = Vec::with_capacity(layout.ambient_size());
        for p in &self.parameters {
            x.extend_from_slice(&p.values);
        }
        let mut norms = vec![0.0; self.residuals.len()];
        let cost = model
            .linearize(&mut pass, &x, &mut norms)
            .map_err(Error::InitialEvaluation)?;
        drop(pass);
        if robust {
            return self.sandwich(blocks, ranges, &columns, layout, model, &x, norms);
        }
        let sigma2 = 2.0 * cost / (m - n) as f64;
        let inverse = model.normal_inverse_columns(&columns).map_err(|()| {
            Error::LinearAlgebra(singular_message(self, &layout, &model, n, m, cost))
        })?;
        Ok(BlockCovariance::from_inverse_columns(
            blocks,
            ranges,
            &inverse,
            &columns,
            sigma2,
            m - n,
        ))
    }

    /// The covariance of chosen blocks that all lie outside the elimination group, from the
    /// reduced system of a Schur model linearized here (`Ok(None)`: no group, a chosen block
    /// in it, or `S` singular — the full path then names what is free).
    fn reduced_covariance(
        &self,
        layout: &Arc<Layout>,
        blocks: &[ParameterBlockId],
        ranges: &[Range<usize>],
        columns: &[usize],
    ) -> Result<Option<BlockCovariance>, Error> {
        let Some(group) = &self.elimination else {
            return Ok(None);
        };
        let eliminated: Vec<usize> = group
            .iter()
            .copied()
            .filter(|&p| layout.tangent[p].is_some())
            .collect();
        let mut model = SchurModel::new(layout.clone(), &eliminated, Storage::Dense, 1)
            .map_err(Error::LinearAlgebra)?;
        let Some(reduced) = columns
            .iter()
            .map(|&c| model.reduced_coordinate(c))
            .collect::<Option<Vec<usize>>>()
        else {
            return Ok(None);
        };
        let mut pass = BlockPass::new(self, layout.clone(), 1);
        let x: Vec<f64> = self
            .parameters
            .iter()
            .flat_map(|p| p.values.iter().copied())
            .collect();
        let mut norms = vec![0.0; self.residuals.len()];
        let cost = model
            .linearize(&mut pass, &x, &mut norms)
            .map_err(Error::InitialEvaluation)?;
        drop(pass);
        let Some(inverse) = model.reduced_inverse_columns(&reduced) else {
            return Ok(None);
        };
        let (n, m) = (layout.n, layout.m);
        Ok(Some(BlockCovariance::from_inverse_columns(
            blocks,
            ranges.to_vec(),
            &inverse,
            &reduced,
            2.0 * cost / (m - n) as f64,
            m - n,
        )))
    }

    /// Under robust losses: the sandwich `(A⁻¹ B A⁻¹)` restricted to `columns`, times
    /// `m/(m − n)` (`m` the residuals of the blocks with a nonzero weight), as the dense
    /// problems' ([`Covariance`](crate::Covariance)): `A` the robust cost's Hessian, `B = Σ g_i
    /// g_iᵀ` with `g_i = ρ'_i J_iᵀ r_i` each residual block's score. `model` holds the solver's
    /// linearization at `x` (its `J̃ᵀr̃` are the scores); `A⁻¹`'s columns come from a second
    /// linearization with [`BlockPass::with_exact_hessian`].
    #[allow(clippy::too_many_arguments)]
    fn sandwich(
        &self,
        blocks: &[ParameterBlockId],
        ranges: Vec<Range<usize>>,
        columns: &[usize],
        layout: Arc<Layout>,
        mut model: SchurModel,
        x: &[f64],
        mut norms: Vec<f64>,
    ) -> Result<BlockCovariance, Error> {
        let n = layout.n;
        // Each residual block's score in its own columns, and the residuals that count.
        let mut score_at = Vec::with_capacity(self.residuals.len() + 1);
        let mut scores = Vec::new();
        let mut used = 0;
        for (b, res) in self.residuals.iter().enumerate() {
            score_at.push(scores.len());
            let (rows, cols) = (layout.rows(b), layout.columns(b));
            let (r, j) = (
                &model.lin.residuals[rows.clone()],
                &model.lin.jacobian[layout.jacobian(b)],
            );
            for c in 0..cols {
                scores.push((0..rows.len()).map(|k| j[k * cols + c] * r[k]).sum::<f64>());
            }
            if res.loss.evaluate(norms[b])[1] > 0.0 {
                used += rows.len();
            }
        }
        score_at.push(scores.len());
        if used <= n {
            return Err(Error::NotEnoughData {
                residuals: used,
                unknowns: n,
            });
        }
        let mut exact = BlockPass::new(self, layout.clone(), 1).with_exact_hessian();
        let cost = model
            .linearize(&mut exact, x, &mut norms)
            .map_err(Error::InitialEvaluation)?;
        let inverse = model.normal_inverse_columns(columns).map_err(|()| {
            Error::LinearAlgebra(singular_message(self, &layout, &model, n, layout.m, cost))
        })?;
        // (A⁻¹BA⁻¹)_ac = Σ_i (X_aᵀ g_i)(X_cᵀ g_i), X_a = A⁻¹ e_a.
        let k = columns.len();
        let mut matrix = vec![0.0; k * k];
        let mut proj = vec![0.0; k];
        for b in 0..self.residuals.len() {
            let g = &scores[score_at[b]..score_at[b + 1]];
            for (a, col) in inverse.iter().enumerate() {
                let mut v = 0.0;
                for (p, first) in layout.blocks(b) {
                    if let Some(t) = &layout.tangent[p] {
                        for (q, i) in t.clone().enumerate() {
                            v += col[i] * g[first + q];
                        }
                    }
                }
                proj[a] = v;
            }
            for a in 0..k {
                for c in 0..k {
                    matrix[a * k + c] += proj[a] * proj[c];
                }
            }
        }
        let f = used as f64 / (used - n) as f64;
        matrix.iter_mut().for_each(|v| *v *= f);
        Ok(BlockCovariance {
            blocks: blocks.to_vec(),
            ranges,
            covariance: Covariance {
                matrix,
                size: k,
                sigma2: 1.0,
                dof: used - n,
            },
        })
    }
}

/// What the data leave free, by the unknowns' names (dense analysis where it is affordable).
fn singular_message(
    problem: &BlockProblem,
    layout: &Layout,
    model: &SchurModel,
    n: usize,
    m: usize,
    cost: f64,
) -> String {
    let mut msg = String::from("JᵀJ is singular: the data do not determine every unknown");
    if n <= crate::analysis::dense::DENSE_ANALYSIS_MAX {
        let h = model.dense_normal_matrix();
        let (c, _) = crate::analysis::dense::analyze_normal(&h, n, m, cost);
        let name = |k: usize| {
            (0..problem.parameters.len()).find_map(|p| {
                let t = layout.tangent[p].as_ref()?;
                t.contains(&k).then(|| problem.name_of(p, k - t.start))
            })
        };
        for d in c.null_directions.iter().take(MESSAGE_DIRECTIONS) {
            msg.push_str("; a free direction: ");
            msg.push_str(&direction_in_words(d, &h, n, name));
        }
    }
    msg
}

/// Free directions a message spells out; more only repeat the point.
const MESSAGE_DIRECTIONS: usize = 3;
/// Terms of a direction a message names, and the smallest share of the largest it names.
const MESSAGE_TERMS: usize = 4;
const MESSAGE_SHARE: f64 = 0.2;

/// A free direction `d` as its largest terms, each coordinate weighted by its column norm
/// `√(JᵀJ)ᵢᵢ` (how much a unit move of it alone changes the residuals), so that the words do
/// not depend on the coordinates' units: "0.71 camera 0 k1 − 0.70 camera 0 k4".
fn direction_in_words(
    d: &[f64],
    h: &[f64],
    n: usize,
    name: impl Fn(usize) -> Option<String>,
) -> String {
    let w: Vec<f64> = (0..n)
        .map(|i| d[i] * h[i * n + i].max(0.0).sqrt())
        .collect();
    let norm = w.iter().map(|v| v * v).sum::<f64>().sqrt();
    // A direction no residual sees at all (an unused block): its own coordinates.
    let w: Vec<f64> = if norm > 0.0 && norm.is_finite() {
        w.iter().map(|v| v / norm).collect()
    } else {
        d.to_vec()
    };
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| w[b].abs().total_cmp(&w[a].abs()));
    let top = w[order[0]].abs();
    let sign = w[order[0]].signum();
    let mut out = String::new();
    for (rank, &k) in order
        .iter()
        .take(MESSAGE_TERMS)
        .take_while(|&&k| w[k].abs() >= MESSAGE_SHARE * top)
        .enumerate()
    {
        let v = sign * w[k];
        let label = name(k).unwrap_or_else(|| format!("coordinate {k}"));
        if rank == 0 {
            out.push_str(&format!("{:.2} {label}", v.abs()));
        } else {
            let op = if v < 0.0 { '−' } else { '+' };
            out.push_str(&format!(" {op} {:.2} {label}", v.abs()));
        }
    }
    out
}

/// The budget of kept values of the eliminated blocks' parts (`Y = A⁻¹W`, `t × nf` each).
const KEPT_VALUES_MAX: usize = 1 << 22;

impl ReducedCovariance {
    /// From a Schur model linearized at the solution (`cost` there); `None` when the reduced
    /// system is larger than [`DENSE_ANALYSIS_MAX`](crate::DENSE_ANALYSIS_MAX) (its inverse
    /// would cost more than the solve), singular, or there is no redundancy. The eliminated
    /// blocks' parts are kept up to a budget of values, so that a pose's covariance after a
    /// camera calibration costs nothing; beyond it their covariance is evaluated on demand.
    pub(crate) fn from_model(model: &mut SchurModel, layout: &Layout, cost: f64) -> Option<Self> {
        let (n, m) = (layout.n, layout.m);
        let size = model.reduced_size();
        if size > crate::analysis::dense::DENSE_ANALYSIS_MAX || m <= n {
            return None;
        }
        let all: Vec<usize> = (0..size).collect();
        let inverse = model.reduced_inverse_columns(&all)?.concat();
        let mut index: Vec<Coordinate> = (0..n)
            .map(|t| {
                model
                    .reduced_coordinate(t)
                    .map_or(Coordinate::Missing, Coordinate::Reduced)
            })
            .collect();
        let mut eliminated = Vec::new();
        if (n - size) * size <= KEPT_VALUES_MAX {
            for (k, (t, ainv, y)) in model.eliminated_parts().into_iter().enumerate() {
                for (p, c) in t.clone().enumerate() {
                    index[c] = Coordinate::Eliminated(k, p);
                }
                eliminated.push((t.len(), ainv, y));
            }
        }
        if !eliminated
            .iter()
            .all(|(_, a, y)| a.iter().chain(y).all(|v| v.is_finite()))
        {
            return None;
        }
        Some(Self {
            tangent: layout.tangent.clone(),
            index,
            inverse,
            size,
            eliminated,
            sigma2: 2.0 * cost / (m - n) as f64,
            dof: m - n,
        })
    }

    /// The covariance of `blocks` (indices of parameter blocks, in the order of the handles
    /// `ids`); `None` when a block is held constant or not kept.
    fn restrict(&self, ids: &[ParameterBlockId], blocks: &[usize]) -> Option<BlockCovariance> {
        let mut ranges = Vec::with_capacity(blocks.len());
        let mut coords = Vec::new();
        for &b in blocks {
            let t = self.tangent.get(b)?.clone()?;
            ranges.push(coords.len()..coords.len() + t.len());
            for c in t {
                match self.index[c] {
                    Coordinate::Missing => return None,
                    other => coords.push(other),
                }
            }
        }
        let size = self.size;
        // Z = Y S⁻¹ of the eliminated blocks involved, each made once.
        let mut z: Vec<Option<Vec<f64>>> = vec![None; self.eliminated.len()];
        for c in &coords {
            if let Coordinate::Eliminated(k, _) = *c {
                if z[k].is_none() {
                    let (te, _, y) = &self.eliminated[k];
                    let mut zk = vec![0.0; te * size];
                    for p in 0..*te {
                        for q in 0..size {
                            let v = y[p * size + q];
                            for j in 0..size {
                                zk[p * size + j] += v * self.inverse[q * size + j];
                            }
                        }
                    }
                    z[k] = Some(zk);
                }
            }
        }
        let entry = |a: Coordinate, b: Coordinate| -> f64 {
            use Coordinate::{Eliminated, Reduced};
            match (a, b) {
                (Reduced(i), Reduced(j)) => self.inverse[i * size + j],
                (Eliminated(k, p), Reduced(j)) | (Reduced(j), Eliminated(k, p)) => {
                    -z[k].as_ref().expect("made above")[p * size + j]
                }
                (Eliminated(k, p), Eliminated(l, q)) => {
                    let zk = &z[k].as_ref().expect("made above")[p * size..(p + 1) * size];
                    let (tl, ainv, yl) = &self.eliminated[l];
                    let yq = &yl[q * size..(q + 1) * size];
                    let cross: f64 = zk.iter().zip(yq).map(|(a, b)| a * b).sum();
                    cross + if k == l { ainv[p * tl + q] } else { 0.0 }
                }
                _ => unreachable!("missing coordinates are refused above"),
            }
        };
        let k = coords.len();
        let mut matrix = vec![0.0; k * k];
        for (a, &ca) in coords.iter().enumerate() {
            for (b, &cb) in coords.iter().enumerate().skip(a) {
                let v = self.sigma2 * entry(ca, cb);
                matrix[a * k + b] = v;
                matrix[b * k + a] = v;
            }
        }
        Some(BlockCovariance {
            blocks: ids.to_vec(),
            ranges,
            covariance: Covariance {
                matrix,
                size: k,
                sigma2: self.sigma2,
                dof: self.dof,
            },
        })
    }
}
