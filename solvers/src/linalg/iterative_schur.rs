//! The step of a block problem by conjugate gradients on the Schur complement, applied
//! implicitly: Ceres' `ITERATIVE_SCHUR` with its `SCHUR_JACOBI` preconditioner.
//!
//! With the eliminated group `e` and the rest `f` as in the direct Schur path, the reduced
//! system `S δf = −(g_f − Fᵀ E A⁻¹ g_e)`, `S = FᵀF + μD_f − Fᵀ E A⁻¹ Eᵀ F`, is solved without
//! forming `S`: a product `S x` is one pass over the residual blocks, eliminated block by
//! eliminated block (`y = F x`, `v = A⁻¹ Eᵀ y`, then `Fᵀ(y − E v)` added into the f blocks),
//! each block Jacobian read once and in storage order. What is held is the Jacobian, the small
//! `A⁻¹` of each eliminated block and one dense block of `S` per `f` block, the
//! preconditioner: memory grows with the observations, not with the pairs of cameras that
//! share points, which is what makes the dense camera graphs of community-photo collections
//! solvable.
//!
//! The passes are cut into a fixed number of parts (set by the problem, not by the threads),
//! each adding into its own copy of the f-sized sums, and the copies are added in part order:
//! the step has the same bits on any number of threads.
//!
//! The step is inexact: conjugate gradients stop when the quadratic model
//! `Q(x) = ½ xᵀ S x − bᵀ x` has stopped falling, `i · (Q_i − Q_{i−1}) / Q_i < η` (Nash and
//! Sofer's test, Ceres' `eta`, [`Options::eta`](crate::Options::eta)), as a truncated Newton
//! method does; the solver's gain ratio uses the model decrease of the step actually taken.

use crate::EvalError;
use crate::blocks::layout::Layout;
use crate::eval::kernels;
use crate::eval::kernels::mirror_upper;
use crate::eval::parallel::{on_parts, parts_of, weighted_parts};
use crate::eval::pass::Linearization;
use crate::eval::pass::Pass;
use crate::linalg::dense::Singular;
use crate::linalg::schur::{invert_spd, jacobian_step_norm2};
use std::ops::Range;
use std::sync::Arc;

/// Marks a parameter block that has no coordinates in the reduced system (eliminated or
/// constant).
const NONE: usize = usize::MAX;

/// Residual blocks per group of those that touch no eliminated block.
const FREE_CHUNK: usize = 4096;

/// The most parts a pass is cut into, whatever the threads.
const MAX_PARTS: usize = 16;

/// Fewest residual blocks in a part.
const MIN_PART_RESIDUALS: usize = 2048;

/// The most values all parts' copies of the f-sized sums may hold together (32 MB).
const PART_SUMS_MAX: usize = 1 << 22;

/// One residual block of a group, and the eliminated block's first column in its Jacobian
/// (unused in the groups of residual blocks that touch no eliminated block).
#[derive(Debug, Clone, Copy)]
struct Term {
    residual: u32,
    column: u32,
}

/// Per parameter block: its index among the f blocks, where its coordinates sit in the
/// reduced system and its block of the preconditioner ([`NONE`] for eliminated and constant
/// blocks).
#[derive(Debug, Clone, Copy)]
struct Reduced {
    f: usize,
    start: usize,
    square: usize,
}

/// The linear model of a block problem whose reduced system is solved by preconditioned
/// conjugate gradients.
pub(crate) struct IterativeSchur {
    layout: Arc<Layout>,
    pub(crate) lin: Linearization,
    pub(crate) g: Vec<f64>,
    diag: Vec<f64>,
    threads: usize,
    /// The forcing tolerance of the inner iterations and their limit.
    eta: f64,
    max_iterations: usize,
    reduced: Vec<Reduced>,
    /// The groups of residual blocks: one per eliminated block (its residual blocks), then
    /// chunks of those that touch none; group `k`'s terms are `terms[groups[k]]`.
    terms: Vec<Term>,
    groups: Vec<Range<usize>>,
    /// The parts the passes are cut into (ranges of groups, fixed for the problem).
    parts: Vec<Range<usize>>,
    /// Per eliminated block: its coordinates in the step, where its `A⁻¹` (t × t) and its
    /// step start in their buffers (the end last), and its `A = EᵀE` and `Eᵀr` side by side,
    /// `[A (t²) | Eᵀr (t)]` from `value_offsets[k]` (one buffer, written by one pass).
    e_tangent: Vec<Range<usize>>,
    square_offsets: Vec<usize>,
    e_offsets: Vec<usize>,
    value_offsets: Vec<usize>,
    e_values: Vec<f64>,
    a_inverse: Vec<f64>,
    /// The eliminated blocks' step, at `e_offsets`.
    e_step: Vec<f64>,
    /// Per f block: its coordinates in the step and in the reduced system, and where its
    /// block of `FᵀF` and of the preconditioner start (the ends last).
    f_tangent: Vec<Range<usize>>,
    f_offset: Vec<usize>,
    h_offsets: Vec<usize>,
    h_values: Vec<f64>,
    preconditioner: Vec<f64>,
    /// Each part's copy of the f-sized sums of a pass.
    part_sums: Vec<f64>,
    /// Inner iterations of the last solve.
    iterations: usize,
}

impl IterativeSchur {
    /// The structure for `layout` with `eliminated` (an independent set of free parameter
    /// blocks, possibly empty), inner iterations stopped by the forcing tolerance `eta` or
    /// after `max_iterations`.
    pub(crate) fn new(
        layout: Arc<Layout>,
        eliminated: &[usize],
        threads: usize,
        eta: f64,
        max_iterations: usize,
    ) -> Result<Self, String> {
        let l = &*layout;
        let Eliminated {
            index: e_index,
            tangent: e_tangent,
            square_offsets,
            offsets: e_offsets,
        } = Eliminated::new(l, eliminated)?;
        let Free {
            reduced,
            tangent: f_tangent,
            offsets: f_offset,
            square_offsets: h_offsets,
        } = Free::new(l, &e_index);
        let (terms, groups) = terms_by_group(l, &e_index, eliminated.len())?;
        let count = l.num_residual_blocks();
        let nfb = f_tangent.len();
        let (nf, h_len) = (f_offset[nfb], h_offsets[nfb]);
        // As many parts as the work and the memory of their sums allow, the same on any
        // number of threads.
        let wanted = (count / MIN_PART_RESIDUALS)
            .min(PART_SUMS_MAX / (h_len + nf).max(1))
            .clamp(1, MAX_PARTS);
        let weights: Vec<usize> = std::iter::once(0)
            .chain(groups.iter().map(|g| g.end))
            .collect();
        let parts = weighted_parts(&weights, wanted);
        let (nsq, ne_values) = (
            square_offsets[eliminated.len()],
            e_offsets[eliminated.len()],
        );
        let value_offsets = (0..=eliminated.len())
            .map(|k| square_offsets[k] + e_offsets[k])
            .collect();
        Ok(Self {
            lin: Linearization::new(l, threads),
            g: vec![0.0; l.n],
            diag: vec![0.0; l.n],
            threads,
            eta,
            max_iterations,
            reduced,
            terms,
            groups,
            part_sums: vec![0.0; parts.len() * (h_len + nf)],
            parts,
            e_tangent,
            square_offsets,
            e_offsets,
            value_offsets,
            e_values: vec![0.0; nsq + ne_values],
            a_inverse: vec![0.0; nsq],
            e_step: vec![0.0; ne_values],
            f_tangent,
            f_offset,
            h_offsets,
            h_values: vec![0.0; h_len],
            preconditioner: vec![0.0; h_len],
            iterations: 0,
            layout,
        })
    }

    /// The size of the reduced system.
    fn nf(&self) -> usize {
        *self.f_offset.last().unwrap_or(&0)
    }

    /// Linearizes at `x`: residuals and block Jacobians, then `g = Jᵀr`, `diag(JᵀJ)`, each
    /// eliminated block's `A = EᵀE` and each f block's diagonal block of `FᵀF`.
    pub(crate) fn linearize(
        &mut self,
        pass: &mut dyn Pass,
        x: &[f64],
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError> {
        let cost = pass.linearize_blocks(x, &mut self.lin, squared_norms)?;
        self.accumulate();
        Ok(cost)
    }

    /// The gradient and residual norms at `x` (for the report at the solution), with the
    /// step's products, which cost one pass more.
    pub(crate) fn linearize_gradient(
        &mut self,
        pass: &mut dyn Pass,
        x: &[f64],
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError> {
        self.linearize(pass, x, squared_norms)
    }

    /// Runs `work` on every part on the threads: the part's range of groups, its share of
    /// `owned` (the values of its eliminated blocks, cut at `offsets`, counted from its first
    /// block's; empty without `owned`) and its zeroed copy of `width` sums. The copies are
    /// added in part order into `out` (`width` values); `false` when `work` returned `false`
    /// for a part.
    #[allow(clippy::too_many_arguments)]
    fn over_parts(
        parts: &[Range<usize>],
        ne: usize,
        threads: usize,
        owned: Option<(&[usize], &mut [f64])>,
        sums: &mut [f64],
        width: usize,
        out: &mut [f64],
        work: impl Fn(Range<usize>, &mut [f64], &mut [f64]) -> bool + Sync,
    ) -> bool {
        let e_ranges: Vec<Range<usize>> = parts
            .iter()
            .map(|r| r.start.min(ne)..r.end.min(ne))
            .collect();
        let owned_parts = match owned {
            Some((offsets, owned)) => parts_of(&e_ranges, offsets, owned),
            None => parts.iter().map(|_| &mut [][..]).collect(),
        };
        let sum_parts: Vec<&mut [f64]> = if width == 0 {
            parts.iter().map(|_| &mut [][..]).collect()
        } else {
            sums[..parts.len() * width].chunks_mut(width).collect()
        };
        let jobs: Vec<_> = parts
            .iter()
            .cloned()
            .zip(owned_parts)
            .zip(sum_parts)
            .collect();
        let ok = on_parts(jobs, threads, |((groups, own), sum)| {
            sum.fill(0.0);
            work(groups, own, sum)
        });
        out.fill(0.0);
        if width > 0 {
            for part in sums[..parts.len() * width].chunks_exact(width) {
                for (o, v) in out.iter_mut().zip(part) {
                    *o += v;
                }
            }
        }
        ok.into_iter().all(|b| b)
    }

    /// `A`, `Eᵀr`, the diagonal blocks of `FᵀF`, `Fᵀr` and the diagonal, from `lin`.
    fn accumulate(&mut self) {
        let l = &*self.layout;
        let (lin, terms, groups, reduced) = (&self.lin, &self.terms, &self.groups, &self.reduced);
        let e_tangent = &self.e_tangent;
        let ne = e_tangent.len();
        let (h_len, nf) = (self.h_values.len(), self.nf());
        let offsets = &self.value_offsets;
        let mut owned = std::mem::take(&mut self.e_values);
        let mut sums = vec![0.0; h_len + nf];
        Self::over_parts(
            &self.parts,
            ne,
            self.threads,
            Some((offsets, &mut owned)),
            &mut self.part_sums,
            h_len + nf,
            &mut sums,
            |range, own, sum| {
                let base = offsets[range.start.min(ne)];
                let (h, gf) = sum.split_at_mut(h_len);
                for k in range {
                    // The block's values of the last linearization are overwritten.
                    let mut e = (k < ne).then(|| {
                        let te = e_tangent[k].len();
                        let values = &mut own[offsets[k] - base..offsets[k + 1] - base];
                        values.fill(0.0);
                        let (a, g) = values.split_at_mut(te * te);
                        (te, a, g)
                    });
                    for t in &terms[groups[k].clone()] {
                        let b = t.residual as usize;
                        let (cols, j) = (l.columns(b), &lin.jacobian[l.jacobian(b)]);
                        let r = &lin.residuals[l.rows(b)];
                        if let Some((te, a, g)) = e.as_mut() {
                            let c = t.column as usize;
                            kernels::add_outer_upper_and_gradient(j, cols, (c, *te), r, a, g);
                        }
                        for (p, c0) in l.blocks(b) {
                            let red = reduced[p];
                            if red.start == NONE {
                                continue;
                            }
                            let tf = l.tangent_size[p];
                            let hv = &mut h[red.square..red.square + tf * tf];
                            let g = &mut gf[red.start..red.start + tf];
                            kernels::add_outer_upper_and_gradient(j, cols, (c0, tf), r, hv, g);
                        }
                    }
                    if let Some((te, a, _)) = e {
                        mirror_upper(a, te);
                    }
                }
                true
            },
        );
        self.e_values = owned;
        let (h, gf) = sums.split_at(h_len);
        self.h_values.copy_from_slice(h);
        for (k, t) in self.e_tangent.iter().enumerate() {
            let te = t.len();
            let vo = &self.value_offsets;
            let (a, g) = self.e_values[vo[k]..vo[k + 1]].split_at(te * te);
            self.g[t.clone()].copy_from_slice(g);
            for i in 0..te {
                self.diag[t.start + i] = a[i * te + i];
            }
        }
        for (f, t) in self.f_tangent.iter().enumerate() {
            let tf = t.len();
            let hv = &mut self.h_values[self.h_offsets[f]..self.h_offsets[f + 1]];
            mirror_upper(hv, tf);
            self.g[t.clone()].copy_from_slice(&gf[self.f_offset[f]..self.f_offset[f + 1]]);
            for i in 0..tf {
                self.diag[t.start + i] = hv[i * tf + i];
            }
        }
    }

    /// `diag(JᵀJ)`.
    pub(crate) fn diagonal(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.diag);
    }

    /// Inner iterations of the last solve.
    pub(crate) fn linear_iterations(&self) -> usize {
        self.iterations
    }

    /// Solves `(JᵀJ + μ diag(d)) δ = −Jᵀr` for the f blocks by preconditioned conjugate
    /// gradients (to the forcing tolerance), then the eliminated blocks exactly.
    pub(crate) fn solve(&mut self, mu: f64, d: &[f64], step: &mut [f64]) -> Result<(), Singular> {
        self.iterations = 0;
        self.invert_eliminated(mu, d)?;
        self.build_preconditioner(mu, d)?;
        let nf = self.nf();
        // b = −(g_f − Fᵀ E A⁻¹ g_e).
        let mut b = vec![0.0; nf];
        self.apply(None, &mut b);
        for (f, t) in self.f_tangent.iter().enumerate() {
            let o = self.f_offset[f];
            for (k, v) in b[o..o + t.len()].iter_mut().enumerate() {
                *v = -(self.g[t.start + k] + *v);
            }
        }
        let x = self.conjugate_gradients(&b, mu, d)?;
        for (f, t) in self.f_tangent.iter().enumerate() {
            step[t.clone()].copy_from_slice(&x[self.f_offset[f]..self.f_offset[f + 1]]);
        }
        self.back_substitute(&x, step);
        if step.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(Singular)
        }
    }

    /// `A⁻¹ = (EᵀE + μD_e)⁻¹` of every eliminated block.
    fn invert_eliminated(&mut self, mu: f64, d: &[f64]) -> Result<(), Singular> {
        for (k, t) in self.e_tangent.iter().enumerate() {
            let te = t.len();
            let sq = self.square_offsets[k]..self.square_offsets[k + 1];
            let a = &mut self.a_inverse[sq];
            let v0 = self.value_offsets[k];
            a.copy_from_slice(&self.e_values[v0..v0 + te * te]);
            for i in 0..te {
                a[i * te + i] += mu * d[t.start + i];
            }
            if !invert_spd(a, te) {
                return Err(Singular);
            }
        }
        Ok(())
    }

    /// The inverse of each f block's diagonal block of `S`,
    /// `FᵀF_ff + μD_f − Σ_e W_efᵀ A_e⁻¹ W_ef` with `W_ef = Σ E_bᵀ F_bf` over the residual
    /// blocks the two share: the Schur–Jacobi preconditioner.
    fn build_preconditioner(&mut self, mu: f64, d: &[f64]) -> Result<(), Singular> {
        let l = &*self.layout;
        let (lin, terms, groups, reduced) = (&self.lin, &self.terms, &self.groups, &self.reduced);
        let (e_tangent, a_inverse, sq) = (&self.e_tangent, &self.a_inverse, &self.square_offsets);
        let ne = e_tangent.len();
        let h_len = self.h_values.len();
        let nfb = self.f_tangent.len();
        let mut sums = vec![0.0; h_len];
        Self::over_parts(
            &self.parts,
            ne,
            self.threads,
            None,
            &mut self.part_sums,
            h_len,
            &mut sums,
            |range, _, sum| {
                // The W of each f block an eliminated block shares residual blocks with, by f
                // block (`slot_of` is cleared after each eliminated block).
                let mut slot_of = vec![NONE; nfb];
                let (mut slots, mut w, mut y) = (Vec::new(), Vec::new(), Vec::new());
                for k in range.start..range.end.min(ne) {
                    let te = e_tangent[k].len();
                    slots.clear();
                    w.clear();
                    for t in &terms[groups[k].clone()] {
                        let b = t.residual as usize;
                        let (rows, cols) = (l.rows(b).len(), l.columns(b));
                        let j = &lin.jacobian[l.jacobian(b)];
                        for (p, c0) in l.blocks(b) {
                            if reduced[p].start == NONE {
                                continue;
                            }
                            let (tf, f) = (l.tangent_size[p], reduced[p].f);
                            if slot_of[f] == NONE {
                                slot_of[f] = w.len();
                                slots.push(p);
                                w.resize(w.len() + te * tf, 0.0);
                            }
                            let ws = &mut w[slot_of[f]..slot_of[f] + te * tf];
                            kernels::add_outer(
                                j,
                                rows,
                                cols,
                                (t.column as usize, te),
                                (c0, tf),
                                ws,
                            );
                        }
                    }
                    let ainv = &a_inverse[sq[k]..sq[k + 1]];
                    for &p in &slots {
                        let (tf, f) = (l.tangent_size[p], reduced[p].f);
                        let ws = &w[slot_of[f]..slot_of[f] + te * tf];
                        y.clear();
                        y.resize(te * tf, 0.0);
                        kernels::left_multiply(ainv, ws, (te, tf), &mut y);
                        let square = reduced[p].square;
                        kernels::sub_wt_y(ws, &y, (te, tf, tf), &mut sum[square..square + tf * tf]);
                        slot_of[f] = NONE;
                    }
                }
                true
            },
        );
        for (f, t) in self.f_tangent.iter().enumerate() {
            let tf = t.len();
            let range = self.h_offsets[f]..self.h_offsets[f + 1];
            let p = &mut self.preconditioner[range.clone()];
            for ((pv, h), s) in p
                .iter_mut()
                .zip(&self.h_values[range.clone()])
                .zip(&sums[range])
            {
                *pv = h + s;
            }
            for i in 0..tf {
                p[i * tf + i] += mu * d[t.start + i];
            }
            if !invert_spd(p, tf) {
                return Err(Singular);
            }
        }
        Ok(())
    }

    /// `out = S x` without the damping of the f blocks (`x` given), or `−Fᵀ E A⁻¹ g_e` (`x`
    /// `None`, the eliminated blocks' part of the right-hand side): one pass over the
    /// residual blocks, `y = F x`, `v = A⁻¹ (Eᵀ y [+ g_e])`, `out += Fᵀ (y − E v)`.
    fn apply(&mut self, x: Option<&[f64]>, out: &mut [f64]) {
        let l = &*self.layout;
        let (lin, terms, groups, reduced) = (&self.lin, &self.terms, &self.groups, &self.reduced);
        let (e_tangent, a_inverse, sq) = (&self.e_tangent, &self.a_inverse, &self.square_offsets);
        let (e_values, vo) = (&self.e_values, &self.value_offsets);
        let ne = e_tangent.len();
        let nf = out.len();
        Self::over_parts(
            &self.parts,
            ne,
            self.threads,
            None,
            &mut self.part_sums,
            nf,
            out,
            |range, _, sum| {
                let (mut ys, mut z, mut v) = (Vec::new(), Vec::new(), Vec::new());
                for k in range {
                    let own = &terms[groups[k].clone()];
                    ys.clear();
                    for t in own {
                        let b = t.residual as usize;
                        let at = ys.len();
                        ys.resize(at + l.rows(b).len(), 0.0);
                        if let Some(x) = x {
                            f_times(l, lin, reduced, b, x, &mut ys[at..]);
                        }
                    }
                    if k < ne {
                        // The eliminated block: z = Eᵀ y (+ g_e), v = A⁻¹ z, y −= E v.
                        let te = e_tangent[k].len();
                        z.clear();
                        if x.is_some() {
                            z.resize(te, 0.0);
                            let mut at = 0;
                            for t in own {
                                let b = t.residual as usize;
                                let nr = l.rows(b).len();
                                let j = &lin.jacobian[l.jacobian(b)];
                                let c = t.column as usize;
                                kernels::add_transposed_product(
                                    j,
                                    l.columns(b),
                                    c,
                                    &ys[at..at + nr],
                                    &mut z,
                                );
                                at += nr;
                            }
                        } else {
                            z.extend_from_slice(&e_values[vo[k] + te * te..vo[k + 1]]);
                        }
                        let ainv = &a_inverse[sq[k]..sq[k + 1]];
                        v.clear();
                        v.extend(times(ainv, te, &z));
                        let mut at = 0;
                        for t in own {
                            let b = t.residual as usize;
                            let (nr, cols) = (l.rows(b).len(), l.columns(b));
                            let j = &lin.jacobian[l.jacobian(b)];
                            let c = t.column as usize;
                            for r in 0..nr {
                                let row = &j[r * cols + c..r * cols + c + te];
                                ys[at + r] -= row.iter().zip(&v).map(|(a, b)| a * b).sum::<f64>();
                            }
                            at += nr;
                        }
                    }
                    // out += Fᵀ y.
                    let mut at = 0;
                    for t in own {
                        let b = t.residual as usize;
                        let (nr, cols) = (l.rows(b).len(), l.columns(b));
                        let j = &lin.jacobian[l.jacobian(b)];
                        for (p, c0) in l.blocks(b) {
                            let s = reduced[p].start;
                            if s == NONE {
                                continue;
                            }
                            let tf = l.tangent_size[p];
                            kernels::add_transposed_product(
                                j,
                                cols,
                                c0,
                                &ys[at..at + nr],
                                &mut sum[s..s + tf],
                            );
                        }
                        at += nr;
                    }
                }
                true
            },
        );
    }

    /// `S x` into `out`.
    fn product(&mut self, mu: f64, d: &[f64], x: &[f64], out: &mut [f64]) {
        self.apply(Some(x), out);
        for (f, t) in self.f_tangent.iter().enumerate() {
            let o = self.f_offset[f];
            for i in 0..t.len() {
                out[o + i] += mu * d[t.start + i] * x[o + i];
            }
        }
    }

    /// `z = M⁻¹ r`, the block-diagonal preconditioner.
    fn precondition(&self, r: &[f64], z: &mut [f64]) {
        for (f, t) in self.f_tangent.iter().enumerate() {
            let tf = t.len();
            let p = &self.preconditioner[self.h_offsets[f]..self.h_offsets[f + 1]];
            let o = self.f_offset[f];
            for (zi, v) in z[o..o + tf].iter_mut().zip(times(p, tf, &r[o..o + tf])) {
                *zi = v;
            }
        }
    }

    /// Preconditioned conjugate gradients on `S x = b` from `x = 0`, stopped by Nash and
    /// Sofer's test on the quadratic model, by a residual that vanishes, or after
    /// `max_iterations`; [`Singular`] when `S` is not positive along the first direction.
    fn conjugate_gradients(&mut self, b: &[f64], mu: f64, d: &[f64]) -> Result<Vec<f64>, Singular> {
        let nf = b.len();
        let mut x = vec![0.0; nf];
        let dot = |a: &[f64], c: &[f64]| a.iter().zip(c).map(|(p, q)| p * q).sum::<f64>();
        let b_norm = dot(b, b).sqrt();
        if nf == 0 || b_norm == 0.0 {
            return Ok(x);
        }
        let mut r = b.to_vec();
        let (mut z, mut p, mut q) = (vec![0.0; nf], vec![0.0; nf], vec![0.0; nf]);
        let (mut rho_last, mut q_last) = (0.0, 0.0);
        for i in 1..=self.max_iterations.max(1) {
            self.precondition(&r, &mut z);
            let rho = dot(&r, &z);
            if !rho.is_finite() {
                return Err(Singular);
            }
            if i == 1 {
                p.copy_from_slice(&z);
            } else {
                let beta = rho / rho_last;
                for (pk, zk) in p.iter_mut().zip(&z) {
                    *pk = zk + beta * *pk;
                }
            }
            self.product(mu, d, &p, &mut q);
            let pq = dot(&p, &q);
            self.iterations = i;
            if !(pq > 0.0 && pq.is_finite()) {
                if i == 1 {
                    return Err(Singular);
                }
                break;
            }
            let alpha = rho / pq;
            for k in 0..nf {
                x[k] += alpha * p[k];
                r[k] -= alpha * q[k];
            }
            rho_last = rho;
            // Q(x) = ½ xᵀSx − bᵀx = −½ xᵀ(b + r), since S x = b − r.
            let qx = -0.5 * (0..nf).map(|k| x[k] * (b[k] + r[k])).sum::<f64>();
            let zeta = i as f64 * (qx - q_last) / qx;
            q_last = qx;
            if zeta < self.eta || dot(&r, &r).sqrt() <= f64::EPSILON * b_norm {
                break;
            }
        }
        Ok(x)
    }

    /// `δe = −A⁻¹ (g_e + Eᵀ F δf)` per eliminated block, `δf` (reduced) in `x`.
    fn back_substitute(&mut self, x: &[f64], step: &mut [f64]) {
        let l = &*self.layout;
        let (lin, terms, groups, reduced) = (&self.lin, &self.terms, &self.groups, &self.reduced);
        let (e_tangent, a_inverse, sq) = (&self.e_tangent, &self.a_inverse, &self.square_offsets);
        let (e_values, vo) = (&self.e_values, &self.value_offsets);
        let eo = &self.e_offsets;
        let ne = e_tangent.len();
        let mut de = std::mem::take(&mut self.e_step);
        Self::over_parts(
            &self.parts,
            ne,
            self.threads,
            Some((eo, &mut de)),
            &mut self.part_sums,
            0,
            &mut [],
            |range, out, _| {
                let base = eo[range.start.min(ne)];
                let (mut y, mut z) = (Vec::new(), Vec::new());
                for k in range.start..range.end.min(ne) {
                    let te = e_tangent[k].len();
                    z.clear();
                    z.extend_from_slice(&e_values[vo[k] + te * te..vo[k + 1]]);
                    for t in &terms[groups[k].clone()] {
                        let b = t.residual as usize;
                        y.clear();
                        y.resize(l.rows(b).len(), 0.0);
                        f_times(l, lin, reduced, b, x, &mut y);
                        let j = &lin.jacobian[l.jacobian(b)];
                        kernels::add_transposed_product(
                            j,
                            l.columns(b),
                            t.column as usize,
                            &y,
                            &mut z,
                        );
                    }
                    let ainv = &a_inverse[sq[k]..sq[k + 1]];
                    let de = &mut out[eo[k] - base..eo[k + 1] - base];
                    for (d, v) in de.iter_mut().zip(times(ainv, te, &z)) {
                        *d = -v;
                    }
                }
                true
            },
        );
        for (k, t) in e_tangent.iter().enumerate() {
            step[t.clone()].copy_from_slice(&de[eo[k]..eo[k + 1]]);
        }
        self.e_step = de;
    }

    /// Decrease of the model cost for `step`: `−gᵀδ − ½ ‖Jδ‖²`, `Jδ` block by block (an
    /// inexact step does not satisfy the normal equations, so the decrease is not read off
    /// them).
    pub(crate) fn predicted_reduction(&self, step: &[f64]) -> f64 {
        let lin_term: f64 = self.g.iter().zip(step).map(|(g, s)| g * s).sum();
        -lin_term - 0.5 * jacobian_step_norm2(&self.layout, &self.lin, step, self.threads)
    }
}

/// `A x` for a `t × t` matrix `A` (row-major), row by row.
#[inline]
fn times<'a>(a: &'a [f64], t: usize, x: &'a [f64]) -> impl Iterator<Item = f64> + 'a {
    (0..t).map(move |p| (0..t).map(|q| a[p * t + q] * x[q]).sum::<f64>())
}

/// `y += F_b x`: residual block `b`'s Jacobian columns of the blocks in the reduced system
/// times their coordinates in `x`.
#[inline]
fn f_times(
    l: &Layout,
    lin: &Linearization,
    reduced: &[Reduced],
    b: usize,
    x: &[f64],
    y: &mut [f64],
) {
    let cols = l.columns(b);
    let j = &lin.jacobian[l.jacobian(b)];
    for (p, c0) in l.blocks(b) {
        let s = reduced[p].start;
        if s == NONE {
            continue;
        }
        let t = l.tangent_size[p];
        let xp = &x[s..s + t];
        for (r, v) in y.iter_mut().enumerate() {
            let row = &j[r * cols + c0..r * cols + c0 + t];
            *v += row.iter().zip(xp).map(|(a, b)| a * b).sum::<f64>();
        }
    }
}

/// The eliminated blocks' indices and offsets, in the order given.
struct Eliminated {
    /// Per parameter block, its index among the eliminated ones, or [`NONE`].
    index: Vec<usize>,
    tangent: Vec<Range<usize>>,
    /// Where each eliminated block's `t × t` square starts (one past the last at the end).
    square_offsets: Vec<usize>,
    /// Where each eliminated block's `t` coordinates start.
    offsets: Vec<usize>,
}

impl Eliminated {
    fn new(l: &Layout, eliminated: &[usize]) -> Result<Self, String> {
        let np = l.tangent.len();
        let mut index = vec![NONE; np];
        let mut tangent = Vec::with_capacity(eliminated.len());
        let (mut square_offsets, mut offsets) = (vec![0], vec![0]);
        for (k, &p) in eliminated.iter().enumerate() {
            let t = l.tangent[p]
                .clone()
                .ok_or("an eliminated block is held constant")?;
            if index[p] != NONE {
                return Err("a block is eliminated twice".into());
            }
            index[p] = k;
            square_offsets.push(square_offsets[k] + t.len() * t.len());
            offsets.push(offsets[k] + t.len());
            tangent.push(t);
        }
        Ok(Self {
            index,
            tangent,
            square_offsets,
            offsets,
        })
    }
}

/// The blocks left in the reduced system (neither eliminated nor held), in order.
struct Free {
    /// Per parameter block, where it sits in the reduced system.
    reduced: Vec<Reduced>,
    tangent: Vec<Range<usize>>,
    /// Where each free block's coordinates start in the reduced system.
    offsets: Vec<usize>,
    /// Where each free block's diagonal square starts.
    square_offsets: Vec<usize>,
}

impl Free {
    fn new(l: &Layout, e_index: &[usize]) -> Self {
        let none = Reduced {
            f: NONE,
            start: NONE,
            square: NONE,
        };
        let mut reduced = vec![none; l.tangent.len()];
        let (mut tangent, mut offsets, mut square_offsets) = (Vec::new(), vec![0], vec![0]);
        for (p, r) in reduced.iter_mut().enumerate() {
            if let (Some(t), NONE) = (&l.tangent[p], e_index[p]) {
                let f = tangent.len();
                *r = Reduced {
                    f,
                    start: offsets[f],
                    square: square_offsets[f],
                };
                offsets.push(offsets[f] + t.len());
                square_offsets.push(square_offsets[f] + t.len() * t.len());
                tangent.push(t.clone());
            }
        }
        Self {
            reduced,
            tangent,
            offsets,
            square_offsets,
        }
    }
}

/// The residual blocks as terms, grouped: one group per eliminated block (the residual blocks
/// that touch it), then chunks of [`FREE_CHUNK`] of the others.
fn terms_by_group(
    l: &Layout,
    e_index: &[usize],
    ne: usize,
) -> Result<(Vec<Term>, Vec<Range<usize>>), String> {
    let narrow = |v: usize| u32::try_from(v).map_err(|_| "more than 2³² residual blocks");
    // Each residual block's eliminated block and that block's column in it.
    let count = l.num_residual_blocks();
    let mut of_residual = vec![(NONE, 0); count];
    let mut starts = vec![0usize; ne + 1];
    for (b, slot) in of_residual.iter_mut().enumerate() {
        for (p, c) in l.blocks(b) {
            if e_index[p] != NONE {
                if slot.0 != NONE {
                    return Err("a residual block touches two eliminated blocks".into());
                }
                *slot = (e_index[p], c);
                starts[e_index[p] + 1] += 1;
            }
        }
    }
    for k in 0..ne {
        starts[k + 1] += starts[k];
    }
    let mut terms = vec![
        Term {
            residual: 0,
            column: 0,
        };
        count
    ];
    let mut fill = starts.clone();
    let mut free = starts[ne];
    for (b, &(e, c)) in of_residual.iter().enumerate() {
        let at = if e == NONE { &mut free } else { &mut fill[e] };
        terms[*at] = Term {
            residual: narrow(b)?,
            column: narrow(c)?,
        };
        *at += 1;
    }
    let mut groups: Vec<Range<usize>> = starts.windows(2).map(|w| w[0]..w[1]).collect();
    let mut s = starts[ne];
    while s < count {
        groups.push(s..(s + FREE_CHUNK).min(count));
        s += FREE_CHUNK;
    }
    Ok((terms, groups))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::block_evaluator::BlockPass;
    use crate::{AutoDiff, BlockProblem, Euclidean, Residual, Scalar};

    /// A camera-like block of 3 and a point-like block of 2, coupled nonlinearly.
    struct Seen {
        at: [f64; 2],
    }

    impl Residual for Seen {
        fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
            let (c, p) = (b[0], b[1]);
            r[0] = c[0] * p[0] + c[1].sin() * p[1] + c[2] - self.at[0];
            r[1] = c[0] * p[1] * p[1] + p[0] * c[2] + c[1] * D::from(0.3) - self.at[1];
            Ok(())
        }
    }

    /// 6 cameras, `points` points each seen by 2–4 cameras, one constant camera and a
    /// residual between two cameras (no eliminated block).
    fn problem(points: usize) -> (BlockProblem, Vec<usize>) {
        let mut p = BlockProblem::new();
        let value = |i: usize, k: usize| ((i * 37 + k * 11) % 17) as f64 / 7.0 - 1.1;
        let cams: Vec<_> = (0..6)
            .map(|i| {
                let v = [1.0 + value(i, 0), value(i, 1), value(i, 2)];
                p.add_parameter_block(&v, Euclidean::new(3)).unwrap()
            })
            .collect();
        p.set_constant(cams[5]).unwrap();
        let mut eliminated = Vec::new();
        for j in 0..points {
            let v = [value(j, 3), value(j, 4)];
            let id = p.add_parameter_block(&v, Euclidean::new(2)).unwrap();
            eliminated.push(id.index());
            for k in 0..2 + j % 3 {
                let at = [value(j, k + 5), value(j + k, 6)];
                let cost = AutoDiff::<_, 2, 5>::new(Seen { at });
                p.add_residual_block(cost, &[cams[(j + k) % 6], id])
                    .unwrap();
            }
        }
        struct Tie;
        impl Residual for Tie {
            fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
                r[0] = b[0][0] * b[1][1] - b[1][2];
                Ok(())
            }
        }
        p.add_residual_block(AutoDiff::<_, 1, 6>::new(Tie), &[cams[0], cams[1]])
            .unwrap();
        (p, eliminated)
    }

    /// The dense `JᵀJ` (n × n, row-major) of a linearization.
    fn normal_matrix(l: &Layout, lin: &Linearization) -> Vec<f64> {
        let n = l.n;
        let mut h = vec![0.0; n * n];
        for b in 0..l.num_residual_blocks() {
            let (rows, cols) = (l.rows(b).len(), l.columns(b));
            let j = &lin.jacobian[l.jacobian(b)];
            let blocks = l.blocks(b);
            for (p, cp) in blocks.clone() {
                let Some(tp) = &l.tangent[p] else { continue };
                for (q, cq) in blocks.clone() {
                    let Some(tq) = &l.tangent[q] else { continue };
                    for r in 0..rows {
                        for a in 0..tp.len() {
                            for c in 0..tq.len() {
                                h[(tp.start + a) * n + tq.start + c] +=
                                    j[r * cols + cp + a] * j[r * cols + cq + c];
                            }
                        }
                    }
                }
            }
        }
        h
    }

    #[test]
    fn the_implicit_product_the_preconditioner_and_the_step_match_the_explicit_schur_complement() {
        let (problem, eliminated) = problem(25);
        let layout = Arc::new(Layout::new(&problem));
        let mut model = IterativeSchur::new(layout.clone(), &eliminated, 1, 1e-14, 1000).unwrap();
        let mut pass = BlockPass::new(&problem, layout.clone(), 1);
        let x: Vec<f64> = problem
            .parameters
            .iter()
            .flat_map(|p| p.values.clone())
            .collect();
        let mut norms = vec![0.0; layout.num_residual_blocks()];
        model.linearize(&mut pass, &x, &mut norms).unwrap();
        let n = layout.n;
        let (mu, d) = (
            0.3,
            (0..n).map(|i| 1.0 + (i % 5) as f64).collect::<Vec<_>>(),
        );
        let mut damped = normal_matrix(&layout, &model.lin);
        for i in 0..n {
            damped[i * n + i] += mu * d[i];
        }
        let h = nalgebra::DMatrix::from_row_slice(n, n, &damped);
        // The reduced coordinates of the f blocks, and the step coordinates of the e blocks.
        let f: Vec<usize> = model.f_tangent.iter().flat_map(|t| t.clone()).collect();
        let e: Vec<usize> = model.e_tangent.iter().flat_map(|t| t.clone()).collect();
        let sub = |rows: &[usize], cols: &[usize]| {
            nalgebra::DMatrix::from_fn(rows.len(), cols.len(), |r, c| h[(rows[r], cols[c])])
        };
        let (hff, hfe, hee) = (sub(&f, &f), sub(&f, &e), sub(&e, &e));
        let s = &hff - &hfe * hee.clone().try_inverse().unwrap() * hfe.transpose();
        model.invert_eliminated(mu, &d).unwrap();
        model.build_preconditioner(mu, &d).unwrap();
        // S x against the explicit S.
        let xf: Vec<f64> = (0..f.len()).map(|i| (i as f64 * 0.7).sin()).collect();
        let mut sx = vec![0.0; f.len()];
        model.product(mu, &d, &xf, &mut sx);
        let want = &s * nalgebra::DVector::from_column_slice(&xf);
        for (a, b) in sx.iter().zip(want.iter()) {
            assert!((a - b).abs() < 1e-11 * (1.0 + b.abs()), "{a} {b}");
        }
        // A second linearization at the same point makes the same sums (none accumulates
        // onto the last one's).
        model.linearize(&mut pass, &x, &mut norms).unwrap();
        model.invert_eliminated(mu, &d).unwrap();
        let mut again = vec![0.0; f.len()];
        model.product(mu, &d, &xf, &mut again);
        assert_eq!(again, sx);
        model.build_preconditioner(mu, &d).unwrap();
        // The preconditioner: the inverse of each diagonal block of S.
        for (k, t) in model.f_tangent.iter().enumerate() {
            let o = model.f_offset[k];
            let tf = t.len();
            let block = s
                .view((o, o), (tf, tf))
                .clone_owned()
                .try_inverse()
                .unwrap();
            let p = &model.preconditioner[model.h_offsets[k]..model.h_offsets[k + 1]];
            for r in 0..tf {
                for c in 0..tf {
                    let (a, b) = (p[r * tf + c], block[(r, c)]);
                    assert!(
                        (a - b).abs() < 1e-10 * (1.0 + b.abs()),
                        "block {k}: {a} {b}"
                    );
                }
            }
        }
        // The step, solved to a tight tolerance, against the dense solve.
        let mut step = vec![0.0; n];
        model.solve(mu, &d, &mut step).unwrap();
        assert!(model.linear_iterations() > 1);
        let g = nalgebra::DVector::from_column_slice(&model.g);
        let want = h.clone().lu().solve(&(-g)).unwrap();
        for (a, b) in step.iter().zip(want.iter()) {
            assert!((a - b).abs() < 1e-8 * (1.0 + b.abs()), "{a} {b}");
        }
        // The model decrease of that step: ½(−gᵀδ + μδᵀDδ) for an exact step.
        let exact = 0.5
            * (-model.g.iter().zip(&step).map(|(g, s)| g * s).sum::<f64>()
                + mu * step.iter().zip(&d).map(|(s, d)| d * s * s).sum::<f64>());
        let predicted = model.predicted_reduction(&step);
        assert!(
            (predicted / exact - 1.0).abs() < 1e-8,
            "{predicted} {exact}"
        );
    }

    #[test]
    fn the_parts_and_so_the_bits_do_not_depend_on_the_threads() {
        let (problem, eliminated) = problem(3000);
        let layout = Arc::new(Layout::new(&problem));
        let x: Vec<f64> = problem
            .parameters
            .iter()
            .flat_map(|p| p.values.clone())
            .collect();
        let n = layout.n;
        let d = vec![1.0; n];
        let steps: Vec<Vec<f64>> = [1, 2, 3]
            .into_iter()
            .map(|threads| {
                let mut model =
                    IterativeSchur::new(layout.clone(), &eliminated, threads, 0.1, 50).unwrap();
                let mut pass = BlockPass::new(&problem, layout.clone(), threads);
                let mut norms = vec![0.0; layout.num_residual_blocks()];
                model.linearize(&mut pass, &x, &mut norms).unwrap();
                assert!(model.parts.len() > 2, "{} parts", model.parts.len());
                let mut step = vec![0.0; n];
                model.solve(1e-2, &d, &mut step).unwrap();
                step
            })
            .collect();
        assert!(steps.iter().all(|s| s == &steps[0]));
    }
}
