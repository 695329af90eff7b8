//! The step of a block problem by Schur complement (Ceres' `DENSE_SCHUR`, `SPARSE_SCHUR`)
//! or, with nothing eliminated, by Cholesky of the whole `JᵀJ` (`SPARSE_NORMAL_CHOLESKY`).
//!
//! Split the unknowns into an eliminated group `e` (an independent set: no residual block
//! touches two of its blocks, so `EᵀE` is block diagonal) and the rest `f`. The damped normal
//! equations `[A W; Wᵀ H] [δe; δf] = −[g_e; g_f]`, `A = EᵀE + μD_e`, reduce to
//!
//! `S δf = −(g_f − Wᵀ A⁻¹ g_e)`, `S = H + μD_f − Wᵀ A⁻¹ W`, then `δe = −A⁻¹ (g_e + W δf)`,
//!
//! with `A⁻¹` one small inverse per eliminated block. `S` is assembled block by block from the
//! pairs of `f` blocks that share a residual or an eliminated block, each `S` block summed by
//! one thread in a fixed order, so the step has the same bits on any number of threads.

use crate::EvalError;
use crate::SparseOrdering;
use crate::blocks::layout::Layout;
use crate::eval::kernels::mirror_upper;
use crate::eval::kernels::{self, add_outer, left_multiply, sub_wt_y};
use crate::eval::parallel::{on_items, on_parts, parts_of, split, split_weighted};
use crate::eval::pass::Linearization;
use crate::eval::pass::Pass;
use crate::linalg::dense::Singular;
use crate::linalg::sparse_llt::SparseLlt;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt;
use faer::{MatMut, MatRef, Par};
use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};
use std::ops::Range;
use std::sync::Arc;

/// A map keyed by pairs of block indices. The structure is built once per solve from millions
/// of such keys; a multiply-and-rotate hash of the two integers is enough for them, and
/// several times cheaper than the default DoS-resistant one.
type PairMap<V> = HashMap<(usize, usize), V, BuildHasherDefault<PairHasher>>;

/// The hasher of [`PairMap`]: `h = (rotl(h, 5) ^ v) · K` per integer written.
#[derive(Default)]
struct PairHasher(u64);

impl Hasher for PairHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
}

/// How the reduced system `S δf = −rhs` is solved.
/// How the reduced system is stored and factored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Storage {
    /// A dense matrix and its Cholesky.
    Dense,
    /// Its block pattern and a sparse Cholesky with this ordering.
    Sparse(SparseOrdering),
}

pub(crate) enum Reduced {
    /// Dense LLᵀ of `S` (column-major, lower).
    Dense { matrix: Vec<f64>, mem: MemBuffer },
    /// Sparse LLᵀ of `S` on its block pattern.
    Sparse {
        llt: Box<SparseLlt>,
        values: Vec<f64>,
        map: CscMap,
    },
}

/// Where each block of `S` sits in the CSC values of its lower triangle.
pub(crate) struct CscMap {
    /// Per S block and column of it: where the column's entries start in the values.
    positions: Vec<usize>,
    /// Per S block: its first entry in `positions`.
    position_start: Vec<usize>,
    /// The S blocks by block column (`col_blocks[col_block_start[c]..col_block_start[c + 1]]`
    /// lie in block column `c`), and where each block column's values start (the end last):
    /// block columns own contiguous values, copied in parallel.
    col_blocks: Vec<usize>,
    col_block_start: Vec<usize>,
    col_value_start: Vec<usize>,
}

impl CscMap {
    /// `S`'s lower triangle (blocks `s_blocks` with their values in `s_values`) into the CSC
    /// `values`, block column by block column.
    fn fill(
        &self,
        values: &mut [f64],
        s_blocks: &[SBlock],
        f_tangent: &[Range<usize>],
        s_values: &[f64],
        threads: usize,
    ) {
        let ranges = split_weighted(&self.col_value_start, threads, 32);
        on_items(
            &ranges,
            &self.col_value_start,
            values,
            threads,
            |range, out| {
                let base = self.col_value_start[range.start];
                for &i in &self.col_blocks
                    [self.col_block_start[range.start]..self.col_block_start[range.end]]
                {
                    let s = &s_blocks[i];
                    let (tr, tc) = (f_tangent[s.row].len(), f_tangent[s.col].len());
                    let v = &s_values[s.values.clone()];
                    for c in 0..tc {
                        let start = self.positions[self.position_start[i] + c] - base;
                        let first = if s.row == s.col { c } else { 0 };
                        for r in first..tr {
                            out[start + r - first] = v[r * tc + c];
                        }
                    }
                }
            },
        );
    }
}

/// The most `FᵀF` terms one work item sums.
const TERMS_PER_ITEM: usize = 512;
/// Fewest work items in a part of the `FᵀF` pass.
const MIN_ITEMS_PER_PART: usize = 16;

/// `W = EᵀF` of every eliminated block is kept per linearization when it has at most this
/// many values (32 MB), so that each damped solve, the back-substitution and the covariance
/// read it instead of making it again from the Jacobian; beyond (bundle adjustment at scale,
/// where `W` is as large as the Jacobian) it is made where it is used.
const KEPT_W_MAX: usize = 1 << 22;

/// One block of `S` (row ≥ column in f order), and the terms it sums.
struct SBlock {
    row: usize,
    col: usize,
    /// Its values (rows × cols, row-major) in `s_values` / `h_values`.
    values: Range<usize>,
    /// Terms `F_{b,row}ᵀ F_{b,col}`: (residual block, first column of each in its Jacobian).
    f_terms: Range<usize>,
}

/// A range of indices in 8 bytes: a solve holds six per eliminated block and one per slot
/// (a bundle adjustment of 400 000 points: 38 MB of ranges at 16 bytes each).
#[derive(Debug, Clone, Copy, Default)]
struct Span {
    start: u32,
    end: u32,
}

impl Span {
    /// The span of `r`; an error beyond 2³² entries.
    fn new(r: Range<usize>) -> Result<Self, &'static str> {
        let narrow = |v: usize| u32::try_from(v).map_err(|_| "more than 2³² Schur entries");
        Ok(Self {
            start: narrow(r.start)?,
            end: narrow(r.end)?,
        })
    }

    /// As a range.
    #[inline]
    fn range(self) -> Range<usize> {
        self.start as usize..self.end as usize
    }

    #[inline]
    fn len(self) -> usize {
        (self.end - self.start) as usize
    }
}

/// One eliminated block's `W` slot: an f block it shares residual blocks with, and where its
/// values sit in the block's `W`, counted from the block's `w.start`.
#[derive(Debug, Clone, Copy)]
struct Slot {
    f: u32,
    w: Span,
}

impl Slot {
    /// The f block and the range of its values.
    fn parts(&self) -> (usize, Range<usize>) {
        (self.f as usize, self.w.range())
    }
}

/// One residual block of an eliminated block: its index and the eliminated block's first
/// column in its Jacobian.
#[derive(Debug, Clone, Copy)]
struct EResidual {
    block: u32,
    column: u32,
}

/// One term `−W_iᵀ A⁻¹ W_j` of `S` from an eliminated block: its slots `i` and `j` and the
/// S block it adds into.
#[derive(Debug, Clone, Copy)]
struct EPair {
    i: u32,
    j: u32,
    s_block: u32,
}

/// One term of a slot's `W = EᵀF`: residual block `residual`'s columns of the f block (from
/// `f_column`) and of the eliminated block (from `e_column`) add into slot `slot`.
#[derive(Debug, Clone, Copy)]
struct SlotTerm {
    slot: u32,
    residual: u32,
    f_column: u16,
    e_column: u16,
}

/// One term `F_{b,row}ᵀ F_{b,col}` of an S block: residual block `residual`, the work item that
/// sums it, and the first column of the row and of the column f block in its Jacobian.
#[derive(Debug, Clone, Copy)]
struct FTerm {
    residual: u32,
    item: u32,
    row_column: u16,
    col_column: u16,
}

/// One eliminated block.
struct EBlock {
    /// Its coordinates in the step.
    tangent: Span,
    /// Its residual blocks and its first column in each one's Jacobian.
    residuals: Span,
    /// Its `W` slots: (f block, where its values sit in the block's `W`, counted from
    /// `w.start`; `W` is kept whole only up to [`KEPT_W_MAX`] values).
    slots: Span,
    /// `A` and `A⁻¹` values (t × t).
    square: Span,
    /// Its terms of `S` in `e_pairs`.
    pairs: Span,
    /// Its `W` values, all slots (a numbering of the slots' values; see `slots`).
    w: Span,
}

/// The linear model of a block problem with its Schur complement (possibly of nothing).
pub(crate) struct SchurModel {
    layout: Arc<Layout>,
    pub(crate) lin: Linearization,
    pub(crate) g: Vec<f64>,
    diag: Vec<f64>,
    threads: usize,
    // Eliminated blocks.
    e_blocks: Vec<EBlock>,
    e_residuals: Vec<EResidual>,
    /// (f block, W values, and per residual of the chunk: which residual terms add in).
    slots: Vec<Slot>,
    /// Per (eliminated block, residual, f block of it): one [`SlotTerm`].
    slot_terms: Vec<SlotTerm>,
    slot_term_start: Vec<usize>,
    a_values: Vec<f64>,
    a_inverse: Vec<f64>,
    /// Every eliminated block's `W` at its `w` range, when it is kept ([`KEPT_W_MAX`]), and
    /// whether it holds the current linearization's.
    w_values: Vec<f64>,
    w_offsets: Vec<usize>,
    w_ready: bool,
    // The reduced system.
    f_tangent: Vec<Range<usize>>,
    /// Per f block: its coordinates in the reduced system.
    f_offset: Vec<usize>,
    nf: usize,
    s_blocks: Vec<SBlock>,
    s_block_offsets: Vec<usize>,
    /// Terms `F_{b,row}ᵀ F_{b,col}` ([`FTerm`]), those of each range of `item_ranges`
    /// together and each range's in residual-block order (so that a thread reads only its own
    /// terms, and the Jacobian front to back); range `k`'s are
    /// `f_part_start[k]..f_part_start[k + 1]`.
    f_terms: Vec<FTerm>,
    item_ranges: Vec<Range<usize>>,
    f_part_start: Vec<usize>,
    /// Terms `−W_iᵀ A⁻¹ W_j` of `S`, eliminated block by eliminated block (so that its `W` and
    /// `Y` stay in cache while they are used): (slot i, slot j, S block).
    e_pairs: Vec<EPair>,
    h_values: Vec<f64>,
    /// `FᵀF` is summed in work items of at most [`TERMS_PER_ITEM`] terms of one S block (a
    /// block shared by every residual, as shared intrinsics, is then summed on every thread):
    /// (S block, its terms), and each item's partial sums (with `Fᵀr` on diagonal blocks).
    h_items: Vec<usize>,
    h_item_offsets: Vec<usize>,
    h_partials: Vec<f64>,
    /// `Eᵀr` per eliminated block, and where each block's starts.
    e_gradient: Vec<f64>,
    e_gradient_offsets: Vec<usize>,
    /// Where each eliminated block's square (`EᵀE`, `A⁻¹`) starts, and the end.
    e_square_offsets: Vec<usize>,
    /// The eliminated blocks' step, in the layout of `e_gradient`.
    e_step: Vec<f64>,
    s_values: Vec<f64>,
    /// The last damped step solved (μ > 0) at the current linearization, and its
    /// `μ δᵀ diag(d) δ` (none when there is no such step).
    solved_step: Vec<f64>,
    solved_damping: Option<f64>,
    rhs: Vec<f64>,
    /// What each pivot of `S` is tested against (`factor_reduced`), one value per coordinate.
    pivot_reference: Vec<f64>,
    reduced: Reduced,
}

impl SchurModel {
    /// The structure for `layout` with `eliminated` (parameter blocks, an independent set of
    /// free blocks; may be empty) and a dense or sparse reduced system: the f blocks, the
    /// eliminated blocks with their slots, the blocks of `S` with their terms, the work items
    /// that sum them, and the reduced system's storage, each by a function of its own.
    pub(crate) fn new(
        layout: Arc<Layout>,
        eliminated: &[usize],
        storage: Storage,
        threads: usize,
    ) -> Result<Self, String> {
        let l = &*layout;
        let f = FBlocks::new(l, eliminated);
        let mut e = EliminatedStructure::new(l, eliminated, &f)?;
        let s = SStructure::new(l, &f, &e.coupled)?;
        // The pair sets are the largest transient structures of a bundle adjustment: freed
        // as soon as they are used, before the next structure is built.
        e.coupled = Default::default();
        let e_pairs = e.pair_terms(&s.index)?;
        let SStructure {
            blocks: s_blocks,
            f_terms,
            block_offsets: s_block_offsets,
            values: v,
            index,
        } = s;
        drop(index);
        let items = WorkItems::new(&s_blocks, f_terms, &f.tangent, threads)?;
        let reduced = reduced_system(storage, &s_blocks, &f)?;
        let EliminatedStructure {
            blocks: e_blocks,
            residuals: e_residuals,
            slots,
            slot_terms,
            slot_term_start,
            w_len,
            square_len: sq_len,
            ..
        } = e;
        let e_square_offsets: Vec<usize> = std::iter::once(0)
            .chain(e_blocks.iter().map(|e| e.square.end as usize))
            .collect();
        let e_gradient_offsets: Vec<usize> = std::iter::once(0)
            .chain(e_blocks.iter().scan(0, |acc, e| {
                *acc += e.tangent.len();
                Some(*acc)
            }))
            .collect();
        let lin = Linearization::new(l, threads);
        let n = l.n;
        let w_offsets: Vec<usize> = std::iter::once(0)
            .chain(e_blocks.iter().map(|e| e.w.end as usize))
            .collect();
        let w_values = if w_len <= KEPT_W_MAX {
            crate::eval::parallel::zeros(w_len, threads)
        } else {
            Vec::new()
        };
        let nf = f.nf;
        Ok(Self {
            lin,
            g: vec![0.0; n],
            diag: vec![0.0; n],
            threads,
            e_blocks,
            e_residuals,
            slots,
            slot_terms,
            slot_term_start,
            a_values: vec![0.0; sq_len],
            a_inverse: vec![0.0; sq_len],
            w_values,
            w_offsets,
            w_ready: false,
            f_tangent: f.tangent,
            f_offset: f.offset,
            nf,
            h_values: vec![0.0; v],
            h_partials: vec![0.0; *items.offsets.last().unwrap_or(&0)],
            h_items: items.s_blocks,
            h_item_offsets: items.offsets,
            e_gradient: vec![0.0; *e_gradient_offsets.last().unwrap_or(&0)],
            e_step: vec![0.0; *e_gradient_offsets.last().unwrap_or(&0)],
            e_gradient_offsets,
            e_square_offsets,
            s_values: vec![0.0; v],
            s_blocks,
            s_block_offsets,
            f_terms: items.f_terms,
            item_ranges: items.ranges,
            f_part_start: items.part_start,
            e_pairs,
            rhs: vec![0.0; nf],
            pivot_reference: vec![0.0; nf],
            solved_step: Vec::new(),
            solved_damping: None,
            reduced,
            layout,
        })
    }

    /// Linearizes at `x`: residuals and block Jacobians, then `g = Jᵀr`, `diag(JᵀJ)`, the
    /// eliminated blocks' `EᵀE` and `W`, and the `f` blocks' `FᵀF`.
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

    /// The products of the Schur complement (`A`, `W`, `Eᵀr`, `FᵀF`, `Fᵀr`, the diagonal)
    /// from the residuals and block Jacobians in `lin`.
    pub(crate) fn accumulate(&mut self) {
        self.solved_damping = None;
        self.accumulate_eliminated();
        self.accumulate_free();
        self.sum_free_parts();
    }

    /// Per eliminated block, on its own and in one pass over its residual blocks (their
    /// Jacobians read once): `A = EᵀE`, `W = EᵀF` (when kept) and `Eᵀr`.
    fn accumulate_eliminated(&mut self) {
        let l = &*self.layout;
        let e_ranges = split(self.e_blocks.len(), self.threads, 256);
        {
            let (lin, e_blocks, e_residuals) = (&self.lin, &self.e_blocks, &self.e_residuals);
            let (slots, terms, starts) = (&self.slots, &self.slot_terms, &self.slot_term_start);
            let (sq_offsets, w_offsets, g_offsets) = (
                &self.e_square_offsets,
                &self.w_offsets,
                &self.e_gradient_offsets,
            );
            let keep_w = !self.w_values.is_empty();
            let a_parts = parts_of(&e_ranges, sq_offsets, &mut self.a_values);
            let g_parts = parts_of(&e_ranges, g_offsets, &mut self.e_gradient);
            let w_parts: Vec<&mut [f64]> = if keep_w {
                parts_of(&e_ranges, w_offsets, &mut self.w_values)
            } else {
                e_ranges.iter().map(|_| &mut [][..]).collect()
            };
            let parts = e_ranges
                .iter()
                .cloned()
                .zip(a_parts)
                .zip(w_parts)
                .zip(g_parts)
                .map(|(((r, a), w), g)| (r, a, w, g))
                .collect();
            on_parts(parts, self.threads, |(range, a_out, w_out, g_out)| {
                let (a_base, g_base) = (sq_offsets[range.start], g_offsets[range.start]);
                let w_base = if keep_w { w_offsets[range.start] } else { 0 };
                for k in range {
                    let e = &e_blocks[k];
                    let te = e.tangent.len();
                    let a = &mut a_out
                        [(e.square.start as usize) - a_base..(e.square.end as usize) - a_base];
                    let g = &mut g_out[g_offsets[k] - g_base..g_offsets[k + 1] - g_base];
                    a.fill(0.0);
                    g.fill(0.0);
                    // W's terms are in residual order, as `e_residuals`: each residual
                    // block's Jacobian is read once for A, Eᵀr and its W terms, and every W
                    // entry is summed in the order `fill_w_into` sums it.
                    let terms = &terms[starts[k]..starts[k + 1]];
                    let mut w = keep_w.then(|| {
                        let w =
                            &mut w_out[(e.w.start as usize) - w_base..(e.w.end as usize) - w_base];
                        w.fill(0.0);
                        w
                    });
                    let mut t = 0;
                    for &EResidual {
                        block: b,
                        column: c,
                    } in &e_residuals[e.residuals.range()]
                    {
                        let (b, c) = (b as usize, c as usize);
                        let (rows, cols) = (l.rows(b), l.columns(b));
                        let j = &lin.jacobian[l.jacobian(b)];
                        // A is symmetric: its upper triangle, mirrored below once summed.
                        let r = &lin.residuals[rows.clone()];
                        kernels::add_outer_upper_and_gradient(j, cols, (c, te), r, a, g);
                        if let Some(w) = w.as_deref_mut() {
                            while let Some(term) =
                                terms.get(t).filter(|term| term.residual as usize == b)
                            {
                                add_w_term(j, rows.len(), cols, e, slots, term, w);
                                t += 1;
                            }
                        }
                    }
                    mirror_upper(a, te);
                    debug_assert!(!keep_w || t == terms.len());
                }
            });
            self.w_ready = keep_w;
        }
    }

    /// `FᵀF` (and `Fᵀr`) in work items, each part summing its own items.
    fn accumulate_free(&mut self) {
        let l = &*self.layout;
        let lin = &self.lin;
        let (s_blocks, f_tangent, items) = (&self.s_blocks, &self.f_tangent, &self.h_items);
        let offsets = &self.h_item_offsets;
        let outs = parts_of(&self.item_ranges, offsets, &mut self.h_partials);
        let parts = (self.item_ranges.iter().cloned())
            .zip(outs)
            .zip(self.f_part_start.windows(2))
            .map(|((r, out), w)| (r, out, &self.f_terms[w[0]..w[1]]))
            .collect();
        on_parts(
            parts,
            self.threads,
            |(range, out, terms): (Range<usize>, &mut [f64], _)| {
                let base = offsets[range.start];
                out.fill(0.0);
                // Each part sums its own items' terms, reading the Jacobian front to back.
                for &FTerm {
                    residual: b,
                    item,
                    row_column: cr,
                    col_column: cc,
                } in terms
                {
                    let (b, i, cr, cc) = (b as usize, item as usize, cr as usize, cc as usize);
                    let s = &s_blocks[items[i]];
                    let (tr, tc) = (f_tangent[s.row].len(), f_tangent[s.col].len());
                    let part = &mut out[offsets[i] - base..offsets[i + 1] - base];
                    let (h, g) = part.split_at_mut(tr * tc);
                    let (rows, cols) = (l.rows(b), l.columns(b));
                    let j = &lin.jacobian[l.jacobian(b)];
                    if s.row == s.col {
                        // A diagonal block is symmetric: its upper triangle, mirrored below;
                        // with it, its part of the gradient.
                        let r = &lin.residuals[rows];
                        kernels::add_outer_upper_and_gradient(j, cols, (cr, tr), r, h, g);
                    } else {
                        add_outer(j, rows.len(), cols, (cr, tr), (cc, tc), h);
                        debug_assert!(g.is_empty(), "off-diagonal items carry no gradient");
                    }
                }
            },
        );
    }

    /// The work items' sums into the reduced system's blocks and gradient, summed per S block
    /// in item order; then the gradient's eliminated part and `diag(JᵀJ)`.
    fn sum_free_parts(&mut self) {
        self.h_values.fill(0.0);
        self.g.fill(0.0);
        for (i, sb) in self.h_items.iter().enumerate() {
            let s = &self.s_blocks[*sb];
            let part = &self.h_partials[self.h_item_offsets[i]..self.h_item_offsets[i + 1]];
            let (h, g) = part.split_at(s.values.len());
            for (a, b) in self.h_values[s.values.clone()].iter_mut().zip(h) {
                *a += b;
            }
            for (a, b) in self.g[self.f_tangent[s.row].clone()].iter_mut().zip(g) {
                *a += b;
            }
        }
        for s in self.s_blocks.iter().filter(|s| s.row == s.col) {
            mirror_upper(
                &mut self.h_values[s.values.clone()],
                self.f_tangent[s.row].len(),
            );
        }
        for (k, e) in self.e_blocks.iter().enumerate() {
            self.g[e.tangent.range()].copy_from_slice(
                &self.e_gradient[self.e_gradient_offsets[k]..self.e_gradient_offsets[k + 1]],
            );
        }
        // diag(JᵀJ) from the diagonal blocks.
        for e in &self.e_blocks {
            let t = e.tangent.len();
            let a = &self.a_values[e.square.range()];
            for k in 0..t {
                self.diag[(e.tangent.start as usize) + k] = a[k * t + k];
            }
        }
        for s in self.s_blocks.iter().filter(|s| s.row == s.col) {
            let t = &self.f_tangent[s.row];
            let h = &self.h_values[s.values.clone()];
            for k in 0..t.len() {
                self.diag[t.start + k] = h[k * t.len() + k];
            }
        }
    }

    /// The residuals, Jacobian and gradient `Jᵀr` at `x` without the products of a step (the
    /// model cannot solve a step until the next [`SchurModel::linearize`]); returns the cost.
    pub(crate) fn linearize_gradient(
        &mut self,
        pass: &mut dyn Pass,
        x: &[f64],
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError> {
        self.solved_damping = None;
        self.w_ready = false;
        let cost = pass.linearize_blocks(x, &mut self.lin, squared_norms)?;
        let l = &*self.layout;
        self.g.fill(0.0);
        for b in 0..l.num_residual_blocks() {
            for (p, c) in l.blocks(b) {
                if let Some(t) = &l.tangent[p] {
                    add_gradient(&self.lin, l, b, c, &mut self.g[t.clone()]);
                }
            }
        }
        Ok(cost)
    }

    /// `diag(JᵀJ)`.
    pub(crate) fn diagonal(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.diag);
    }

    /// Solves `(JᵀJ + μ diag(d)) δ = −Jᵀr`.
    pub(crate) fn solve(&mut self, mu: f64, d: &[f64], step: &mut [f64]) -> Result<(), Singular> {
        self.eliminate(mu, d)?;
        self.solve_factored();
        for (f, t) in self.f_tangent.iter().enumerate() {
            let o = self.f_offset[f];
            step[t.clone()].copy_from_slice(&self.rhs[o..o + t.len()]);
        }
        self.back_substitute(step);
        if !step.iter().all(|v| v.is_finite()) {
            return Err(Singular);
        }
        if mu > 0.0 {
            self.solved_step.clear();
            self.solved_step.extend_from_slice(step);
            self.solved_damping =
                Some(mu * step.iter().zip(d).map(|(s, d)| d * s * s).sum::<f64>());
        }
        Ok(())
    }

    /// The elimination of the damped system: `A⁻¹` of every eliminated block, the reduced
    /// system `S` factored, and its right-hand side `−(g_f − Σ Yᵀ g_e)` in `rhs`.
    // Over 100 lines, kept whole: its two strategies (few S values, summed per chunk; many,
    // owned per thread) share `parts` and `damp`, which borrow a dozen of the model's fields
    // at once; apart, each would take them all as arguments.
    fn eliminate(&mut self, mu: f64, d: &[f64]) -> Result<(), Singular> {
        self.solved_damping = None;
        self.invert_damped_a(mu, d)?;
        // S = H + μD_f − Σ W_iᵀ Y_j and rhs = g_f − Σ Y_fᵀ g_e, with W made from the Jacobian
        // and Y = A⁻¹ W once per eliminated block (not once per pair of its f blocks), used
        // while in cache. Every sum has the same order whatever the number of threads.
        let parts = EliminationParts {
            s_blocks: &self.s_blocks,
            e_pairs: &self.e_pairs,
            f_tangent: &self.f_tangent,
            f_offset: &self.f_offset,
            slots: &self.slots,
            a_inverse: &self.a_inverse,
            g: &self.g,
            layout: &self.layout,
            lin: &self.lin,
            slot_terms: &self.slot_terms,
            starts: &self.slot_term_start,
            kept_w: self.w_ready.then_some(&self.w_values[..]),
        };
        let (e_blocks, h_values, f_tangent) = (&self.e_blocks, &self.h_values, &self.f_tangent);
        let nf = self.nf;
        let s_len = self.s_values.len();
        let damp = |values: &mut [f64], s: &SBlock| {
            if s.row == s.col {
                let (t0, tr) = (f_tangent[s.row].start, f_tangent[s.row].len());
                for k in 0..tr {
                    values[k * tr + k] += mu * d[t0 + k];
                }
            }
        };
        let partial_rhs = if nf == 0 {
            // Every free block is eliminated (independent blocks, no reduced system): the
            // step is the block-diagonal one, δe = −A⁻¹ g_e.
            Vec::new()
        } else if s_len + nf <= FEW_S_VALUES {
            // Few S values (one block of shared intrinsics): fixed chunks of eliminated blocks,
            // each summing into its own copy of S and rhs, added in chunk order.
            let chunks = e_blocks.len().div_ceil(E_CHUNK);
            let size = s_len + nf;
            let offsets: Vec<usize> = (0..=chunks).map(|c| c * size).collect();
            let mut partials = vec![0.0; chunks * size];
            on_items(
                &split(chunks, self.threads, 1),
                &offsets,
                &mut partials,
                self.threads,
                |range, out| {
                    let base = offsets[range.start];
                    let (mut w, mut y) = (Vec::new(), Vec::new());
                    for c in range {
                        let (sv, rhs) =
                            out[offsets[c] - base..offsets[c + 1] - base].split_at_mut(s_len);
                        let ks = c * E_CHUNK..((c + 1) * E_CHUNK).min(e_blocks.len());
                        for k in ks {
                            parts.eliminate(k, &e_blocks[k], |_| true, sv, 0, rhs, &mut w, &mut y);
                        }
                    }
                },
            );
            self.s_values.copy_from_slice(h_values);
            for s in &self.s_blocks {
                damp(&mut self.s_values[s.values.clone()], s);
            }
            let mut rhs = vec![0.0; nf];
            for part in partials.chunks_exact(size) {
                let (sv, r) = part.split_at(s_len);
                for (a, b) in self.s_values.iter_mut().zip(sv) {
                    *a += b;
                }
                for (a, b) in rhs.iter_mut().zip(r) {
                    *a += b;
                }
            }
            vec![rhs]
        } else {
            // Many S blocks: each thread owns a range of them (and the rhs of the f blocks
            // whose diagonal block it owns) and walks the eliminated blocks in order.
            let s_ranges = split(self.s_blocks.len(), self.threads, 256);
            let offsets = &self.s_block_offsets;
            let s_blocks = &self.s_blocks;
            on_items(
                &s_ranges,
                offsets,
                &mut self.s_values,
                self.threads,
                |range, out| {
                    let base = offsets[range.start];
                    for s in &s_blocks[range.clone()] {
                        let v = &mut out[s.values.start - base..s.values.end - base];
                        v.copy_from_slice(&h_values[s.values.clone()]);
                        damp(v, s);
                    }
                    let mut rhs = vec![0.0; nf];
                    let (mut w, mut y) = (Vec::new(), Vec::new());
                    for (k, e) in e_blocks.iter().enumerate() {
                        let owns = |sb: usize| range.contains(&sb);
                        if !parts.e_pairs[e.pairs.range()]
                            .iter()
                            .any(|p| owns(p.s_block as usize))
                        {
                            continue;
                        }
                        parts.eliminate(k, e, owns, out, base, &mut rhs, &mut w, &mut y);
                    }
                    rhs
                },
            )
        };
        self.finish_rhs(&partial_rhs);
        self.factor_reduced(mu == 0.0)
    }

    /// `(A + μD_e)⁻¹` per eliminated block, into `a_inverse`.
    fn invert_damped_a(&mut self, mu: f64, d: &[f64]) -> Result<(), Singular> {
        let e_ranges = split(self.e_blocks.len(), self.threads, 256);
        let square_offsets = &self.e_square_offsets;
        let (e_blocks, a_values) = (&self.e_blocks, &self.a_values);
        let inverted = on_items(
            &e_ranges,
            square_offsets,
            &mut self.a_inverse,
            self.threads,
            |range, out| {
                let base = square_offsets[range.start];
                range.into_iter().all(|k| {
                    let e = &e_blocks[k];
                    let te = e.tangent.len();
                    let a =
                        &mut out[(e.square.start as usize) - base..(e.square.end as usize) - base];
                    a.copy_from_slice(&a_values[e.square.range()]);
                    for i in 0..te {
                        a[i * te + i] += mu * d[(e.tangent.start as usize) + i];
                    }
                    invert_spd(a, te)
                })
            },
        );
        if !inverted.into_iter().all(|ok| ok) {
            return Err(Singular);
        }
        Ok(())
    }

    /// `rhs = −(g_f − Σ Yᵀ g_e)` from the threads' partial sums `Σ Yᵀ g_e` (each f block's
    /// sum made by one thread), the right side of `S δf = rhs`.
    fn finish_rhs(&mut self, partial_rhs: &[Vec<f64>]) {
        for (f, t) in self.f_tangent.iter().enumerate() {
            let o = self.f_offset[f];
            self.rhs[o..o + t.len()].copy_from_slice(&self.g[t.clone()]);
        }
        for part in partial_rhs {
            for (r, p) in self.rhs.iter_mut().zip(part) {
                *r -= p;
            }
        }
        for v in &mut self.rhs {
            *v = -*v;
        }
    }

    /// `δe = −A⁻¹ (g_e + W δf)`, block by block, from `δf` in `rhs` into `step`.
    fn back_substitute(&mut self, step: &mut [f64]) {
        let e_ranges = split(self.e_blocks.len(), self.threads, 256);
        let (e_blocks, slots, a_inverse, g, rhs) = (
            &self.e_blocks,
            &self.slots,
            &self.a_inverse,
            &self.g,
            &self.rhs,
        );
        let (f_tangent, f_offset) = (&self.f_tangent, &self.f_offset);
        let (l, lin, slot_terms, starts) = (
            &*self.layout,
            &self.lin,
            &self.slot_terms,
            &self.slot_term_start,
        );
        let e_offsets = &self.e_gradient_offsets;
        let kept_w = self.w_ready.then_some(&self.w_values[..]);
        on_items(
            &e_ranges,
            e_offsets,
            &mut self.e_step,
            self.threads,
            |range, out| {
                let base = e_offsets[range.start];
                let (mut scratch, mut u) = (Vec::new(), Vec::new());
                for k in range {
                    let e = &e_blocks[k];
                    let te = e.tangent.len();
                    let terms = &slot_terms[starts[k]..starts[k + 1]];
                    let w = w_of(kept_w, l, lin, e, slots, terms, &mut scratch);
                    u.clear();
                    u.extend_from_slice(&g[e.tangent.range()]);
                    for (f, sw) in slots[e.slots.range()].iter().map(Slot::parts) {
                        let tf = f_tangent[f].len();
                        let o = f_offset[f];
                        let wv = &w[sw.start - (e.w.start as usize)..sw.end - (e.w.start as usize)];
                        for p in 0..te {
                            u[p] += (0..tf).map(|c| wv[p * tf + c] * rhs[o + c]).sum::<f64>();
                        }
                    }
                    let ainv = &a_inverse[e.square.range()];
                    let de = &mut out[e_offsets[k] - base..e_offsets[k + 1] - base];
                    for p in 0..te {
                        de[p] = -(0..te).map(|q| ainv[p * te + q] * u[q]).sum::<f64>();
                    }
                }
            },
        );
        for (k, e) in self.e_blocks.iter().enumerate() {
            step[e.tangent.range()].copy_from_slice(
                &self.e_step[self.e_gradient_offsets[k]..self.e_gradient_offsets[k + 1]],
            );
        }
    }

    /// Factors `S` (for [`Self::solve_factored`]).
    fn factor_reduced(&mut self, undamped: bool) -> Result<(), Singular> {
        let nf = self.nf;
        if nf == 0 {
            return Ok(());
        }
        // Undamped, each pivot is tested against the diagonal of H_ff before the elimination:
        // S's own diagonal cancels with S when the eliminated blocks take up a direction of
        // the f blocks (a gauge freedom shared between them). Damped, S is positive definite
        // by its damping and the test is against its own diagonal.
        let source = if undamped {
            &self.h_values
        } else {
            &self.s_values
        };
        for s in self.s_blocks.iter().filter(|s| s.row == s.col) {
            let (o, tr) = (self.f_offset[s.row], self.f_tangent[s.row].len());
            for k in 0..tr {
                self.pivot_reference[o + k] = source[s.values.start + k * tr + k];
            }
        }
        let threshold = SINGULAR_PIVOT * nf as f64;
        match &mut self.reduced {
            Reduced::Dense { matrix, mem } => {
                matrix.fill(0.0);
                for s in &self.s_blocks {
                    let (r0, c0) = (self.f_offset[s.row], self.f_offset[s.col]);
                    let (tr, tc) = (self.f_tangent[s.row].len(), self.f_tangent[s.col].len());
                    let v = &self.s_values[s.values.clone()];
                    for r in 0..tr {
                        for c in 0..tc {
                            // Lower triangle, column-major.
                            if r0 + r >= c0 + c {
                                matrix[(c0 + c) * nf + r0 + r] = v[r * tc + c];
                            }
                        }
                    }
                }
                let a = MatMut::from_column_major_slice_mut(matrix, nf, nf);
                llt::factor::cholesky_in_place(
                    a,
                    Default::default(),
                    Par::Seq,
                    MemStack::new(mem),
                    Default::default(),
                )
                .map_err(|_| Singular)?;
                for (i, d) in self.pivot_reference.iter().enumerate() {
                    let pivot = matrix[i * nf + i] * matrix[i * nf + i];
                    if !(pivot > threshold * d) {
                        return Err(Singular);
                    }
                }
            }
            Reduced::Sparse { llt, values, map } => {
                map.fill(
                    values,
                    &self.s_blocks,
                    &self.f_tangent,
                    &self.s_values,
                    self.threads,
                );
                if !llt.factor(values)
                    || (undamped && !llt.pivots_exceed(&self.pivot_reference, threshold))
                {
                    return Err(Singular);
                }
            }
        }
        Ok(())
    }

    /// Decrease of the model cost for `step`: `−gᵀδ − ½ ‖Jδ‖²`. For the damped step the last
    /// solve returned, from the normal equations; for any other (a step projected onto
    /// bounds, a Gauss-Newton step of a singular system), `Jδ` block by block, summed in
    /// chunks of fixed size so the bits do not depend on the threads.
    pub(crate) fn predicted_reduction(&self, step: &[f64]) -> f64 {
        let lin: f64 = self.g.iter().zip(step).map(|(g, s)| g * s).sum();
        // The damped step itself, unchanged: (JᵀJ + μD)δ = −g gives δᵀJᵀJδ = −gᵀδ − μδᵀDδ,
        // so the decrease is ½(−gᵀδ + μδᵀDδ), a sum of positive terms, without a pass over
        // the Jacobian.
        if let Some(damping) = self.solved_damping {
            if self.solved_step.as_slice() == step {
                return 0.5 * (-lin + damping);
            }
        }
        -lin - 0.5 * jacobian_step_norm2(&self.layout, &self.lin, step, self.threads)
    }
}

/// `‖J δ‖²` of a linearization, residual block by residual block, summed in chunks of fixed
/// size (so the bits do not depend on the threads): the model decrease of a step that does not
/// satisfy the damped normal equations exactly.
pub(crate) fn jacobian_step_norm2(
    l: &Layout,
    lin: &Linearization,
    step: &[f64],
    threads: usize,
) -> f64 {
    const CHUNK: usize = 4096;
    let count = l.num_residual_blocks();
    let chunks = count.div_ceil(CHUNK);
    let offsets: Vec<usize> = (0..=chunks).collect();
    let mut sums = vec![0.0; chunks];
    let jac = &lin.jacobian;
    on_items(
        &split(chunks, threads, 4),
        &offsets,
        &mut sums,
        threads,
        |range, out| {
            let first = range.start;
            let mut jd = Vec::new();
            for c in range {
                let mut sum = 0.0;
                for b in c * CHUNK..((c + 1) * CHUNK).min(count) {
                    let (rows, cols) = (l.rows(b).len(), l.columns(b));
                    let j = &jac[l.jacobian(b)];
                    jd.clear();
                    jd.resize(rows, 0.0);
                    for (p, c0) in l.blocks(b) {
                        let Some(t) = &l.tangent[p] else { continue };
                        let dp = &step[t.clone()];
                        for (r, v) in jd.iter_mut().enumerate() {
                            let row = &j[r * cols + c0..r * cols + c0 + dp.len()];
                            *v += row.iter().zip(dp).map(|(a, b)| a * b).sum::<f64>();
                        }
                    }
                    sum += jd.iter().map(|v| v * v).sum::<f64>();
                }
                out[c - first] = sum;
            }
        },
    );
    sums.iter().sum::<f64>()
}

/// Below this many values of `S` and `rhs` together, the Schur complement is summed in fixed
/// chunks of eliminated blocks with a copy of `S` each (so that one shared block still
/// spreads over threads); above, each thread owns S blocks.
const FEW_S_VALUES: usize = 4096;

/// Eliminated blocks per chunk on that path.
const E_CHUNK: usize = 64;

/// A pivot `L_ii²` of the reduced system at most this × its size × its reference diagonal is
/// singular to working precision.
const SINGULAR_PIVOT: f64 = 16.0 * f64::EPSILON;

/// A structure's index in 4 bytes (a bundle adjustment has millions of terms).
fn narrow(v: usize) -> Result<u32, &'static str> {
    u32::try_from(v).map_err(|_| "more than 2³² Schur terms")
}

/// A column within one residual block's Jacobian in 2 bytes.
fn column(v: usize) -> Result<u16, &'static str> {
    u16::try_from(v).map_err(|_| "a residual block of 2¹⁶ columns")
}

/// The parameter blocks the reduced system keeps (free, not eliminated), in tangent order.
struct FBlocks {
    /// Per parameter block: its index among the eliminated ones, or `usize::MAX`.
    e_index: Vec<usize>,
    /// Per parameter block: its index among the f blocks, or `usize::MAX`.
    index: Vec<usize>,
    /// Per f block: its tangent coordinates in the step.
    tangent: Vec<Range<usize>>,
    /// Per f block: its coordinates in the reduced system.
    offset: Vec<usize>,
    /// The reduced system's size.
    nf: usize,
}

impl FBlocks {
    fn new(l: &Layout, eliminated: &[usize]) -> Self {
        let np = l.tangent.len();
        let mut e_index = vec![usize::MAX; np];
        for (k, &p) in eliminated.iter().enumerate() {
            e_index[p] = k;
        }
        let mut index = vec![usize::MAX; np];
        let mut tangent = Vec::new();
        let mut offset = Vec::new();
        let mut nf = 0;
        for p in 0..np {
            if let (Some(t), usize::MAX) = (&l.tangent[p], e_index[p]) {
                index[p] = tangent.len();
                tangent.push(t.clone());
                offset.push(nf);
                nf += t.len();
            }
        }
        Self {
            e_index,
            index,
            tangent,
            offset,
            nf,
        }
    }
}

/// The eliminated blocks: their residuals, their slots (one per f block they share a residual
/// with, holding that `W`), the terms that fill each slot, and which blocks of `S` they couple.
struct EliminatedStructure {
    blocks: Vec<EBlock>,
    residuals: Vec<EResidual>,
    slots: Vec<Slot>,
    slot_terms: Vec<SlotTerm>,
    slot_term_start: Vec<usize>,
    /// The `W` values of all slots, and the eliminated blocks' squares (`EᵀE`, `A⁻¹`).
    w_len: usize,
    square_len: usize,
    /// The blocks of `S` that eliminated blocks couple: (row f block, column f block).
    coupled: HashSet<(usize, usize), BuildHasherDefault<PairHasher>>,
}

impl EliminatedStructure {
    fn new(l: &Layout, eliminated: &[usize], f: &FBlocks) -> Result<Self, String> {
        // Residuals of each eliminated block.
        let mut chunks: Vec<Vec<(usize, usize)>> = vec![Vec::new(); eliminated.len()];
        for (b, list) in (0..l.num_residual_blocks()).map(|b| (b, l.blocks(b))) {
            for (p, c) in list {
                if f.e_index[p] != usize::MAX {
                    chunks[f.e_index[p]].push((b, c));
                }
            }
        }
        let mut e_blocks = Vec::with_capacity(eliminated.len());
        let mut e_residuals = Vec::new();
        let mut slots: Vec<Slot> = Vec::new();
        let mut slot_terms = Vec::new();
        let mut slot_term_start = vec![0];
        let (mut w_len, mut sq_len) = (0, 0);
        let mut e_keys: HashSet<(usize, usize), BuildHasherDefault<PairHasher>> =
            Default::default();
        for (k, &p) in eliminated.iter().enumerate() {
            let te = l.tangent_size[p];
            let tangent = l.tangent[p]
                .clone()
                .ok_or("an eliminated block is held constant")?;
            let r0 = e_residuals.len();
            for &(b, c) in &chunks[k] {
                e_residuals.push(EResidual {
                    block: narrow(b)?,
                    column: narrow(c)?,
                });
            }
            let s0 = slots.len();
            let w0 = w_len;
            for &(b, ce) in &chunks[k] {
                for (q, cq) in l.blocks(b) {
                    let fq = f.index[q];
                    if fq == usize::MAX {
                        continue;
                    }
                    let slot = match slots[s0..].iter().position(|s| s.f as usize == fq) {
                        Some(i) => s0 + i,
                        None => {
                            let len = te * f.tangent[fq].len();
                            slots.push(Slot {
                                f: narrow(fq)?,
                                w: Span::new(w_len..w_len + len)?,
                            });
                            w_len += len;
                            slots.len() - 1
                        }
                    };
                    slot_terms.push(SlotTerm {
                        slot: narrow(slot)?,
                        residual: narrow(b)?,
                        f_column: column(cq)?,
                        e_column: column(ce)?,
                    });
                }
            }
            slot_term_start.push(slot_terms.len());
            // Pairs of this block's f neighbours: terms of S.
            for i in s0..slots.len() {
                for j in s0..slots.len() {
                    let (fi, fj) = (slots[i].f as usize, slots[j].f as usize);
                    if fi >= fj {
                        e_keys.insert((fi, fj));
                    }
                }
            }
            e_blocks.push(EBlock {
                tangent: Span::new(tangent)?,
                residuals: Span::new(r0..e_residuals.len())?,
                slots: Span::new(s0..slots.len())?,
                square: Span::new(sq_len..sq_len + te * te)?,
                pairs: Span::default(),
                w: Span::new(w0..w_len)?,
            });
            sq_len += te * te;
        }
        Ok(Self {
            blocks: e_blocks,
            residuals: e_residuals,
            slots,
            slot_terms,
            slot_term_start,
            w_len,
            square_len: sq_len,
            coupled: e_keys,
        })
    }

    /// The terms `−W_iᵀ A⁻¹ W_j` of `S`, eliminated block by eliminated block (each block's
    /// `pairs` set to its range): (slot i, slot j, index of the S block in `index`).
    fn pair_terms(&mut self, index: &PairMap<usize>) -> Result<Vec<EPair>, String> {
        let mut e_pairs = Vec::new();
        for e in &mut self.blocks {
            let p0 = e_pairs.len();
            for i in e.slots.range() {
                for j in e.slots.range() {
                    let (fi, fj) = (self.slots[i].f as usize, self.slots[j].f as usize);
                    if fi >= fj {
                        e_pairs.push(EPair {
                            i: narrow(i)?,
                            j: narrow(j)?,
                            s_block: narrow(index[&(fi, fj)])?,
                        });
                    }
                }
            }
            e.pairs = Span::new(p0..e_pairs.len())?;
        }
        Ok(e_pairs)
    }
}

/// The blocks of `S` (the lower block triangle, column-major: column, then row) and the
/// residual terms `F_{b,row}ᵀ F_{b,col}` each sums.
struct SStructure {
    blocks: Vec<SBlock>,
    f_terms: Vec<FTerm>,
    block_offsets: Vec<usize>,
    /// The values of all blocks.
    values: usize,
    /// Each block's index by (row, column).
    index: PairMap<usize>,
}

impl SStructure {
    fn new(
        l: &Layout,
        f: &FBlocks,
        coupled: &HashSet<(usize, usize), BuildHasherDefault<PairHasher>>,
    ) -> Result<Self, String> {
        let nfb = f.tangent.len();
        // Residual terms of S: pairs of f blocks in one residual block.
        let mut pairs: PairMap<Vec<usize>> = PairMap::default();
        for (b, list) in (0..l.num_residual_blocks()).map(|b| (b, l.blocks(b))) {
            for (p, _) in list.clone() {
                for (q, _) in list.clone() {
                    let (fp, fq) = (f.index[p], f.index[q]);
                    if fp != usize::MAX && fq != usize::MAX && fp >= fq {
                        pairs.entry((fp, fq)).or_default().push(b);
                    }
                }
            }
        }
        let mut keys: Vec<(usize, usize)> = pairs
            .keys()
            .chain(coupled.iter())
            .copied()
            .chain((0..nfb).map(|f| (f, f)))
            .collect();
        // Column-major order of the lower block triangle: column, then row.
        keys.sort_unstable_by_key(|&(r, c)| (c, r));
        keys.dedup();
        let mut s_blocks = Vec::with_capacity(keys.len());
        let mut f_terms = Vec::new();
        let mut s_block_offsets = vec![0];
        let mut v = 0;
        for &(r, c) in &keys {
            let (tr, tc) = (f.tangent[r].len(), f.tangent[c].len());
            let f0 = f_terms.len();
            for &b in pairs.get(&(r, c)).map(|v| v.as_slice()).unwrap_or(&[]) {
                let col_of = |fb: usize| {
                    l.blocks(b)
                        .find(|&(p, _)| f.index[p] == fb)
                        .map(|(_, cp)| cp)
                        .expect("the block is in the residual")
                };
                f_terms.push(FTerm {
                    residual: narrow(b)?,
                    item: 0,
                    row_column: column(col_of(r))?,
                    col_column: column(col_of(c))?,
                });
            }
            s_blocks.push(SBlock {
                row: r,
                col: c,
                values: v..v + tr * tc,
                f_terms: f0..f_terms.len(),
            });
            v += tr * tc;
            s_block_offsets.push(v);
        }
        let index: PairMap<usize> = keys.iter().enumerate().map(|(i, &k)| (k, i)).collect();
        Ok(Self {
            blocks: s_blocks,
            f_terms,
            block_offsets: s_block_offsets,
            values: v,
            index,
        })
    }
}

/// How the `FᵀF` sums are shared out: work items of at most [`TERMS_PER_ITEM`] terms of one
/// S block, the ranges of items the threads take (fixed for the solve), and the terms
/// ordered by range, then by residual block.
struct WorkItems {
    /// Per item: its S block.
    s_blocks: Vec<usize>,
    /// Per item: where its partial sums start (one past the last at the end).
    offsets: Vec<usize>,
    /// The terms, each with its item.
    f_terms: Vec<FTerm>,
    ranges: Vec<Range<usize>>,
    /// Range `k`'s terms are `part_start[k]..part_start[k + 1]`.
    part_start: Vec<usize>,
}

impl WorkItems {
    fn new(
        s_blocks: &[SBlock],
        mut f_terms: Vec<FTerm>,
        f_tangent: &[Range<usize>],
        threads: usize,
    ) -> Result<Self, String> {
        let mut h_items = Vec::new();
        let mut h_item_offsets = vec![0];
        for (i, sb) in s_blocks.iter().enumerate() {
            let size = sb.values.len()
                + if sb.row == sb.col {
                    f_tangent[sb.row].len()
                } else {
                    0
                };
            let mut start = sb.f_terms.start;
            loop {
                let end = (start + TERMS_PER_ITEM).min(sb.f_terms.end);
                let item = narrow(h_items.len())?;
                for t in &mut f_terms[start..end] {
                    t.item = item;
                }
                h_items.push(i);
                h_item_offsets.push(h_item_offsets.last().copied().unwrap_or(0) + size);
                start = end;
                if start >= sb.f_terms.end {
                    break;
                }
            }
        }
        // Residual order, then grouped by the range of items the threads share (fixed for the
        // solve); stable sorts keep each item's terms in their order.
        f_terms.sort_by_key(|t| t.residual);
        let item_ranges = split(h_items.len(), threads, MIN_ITEMS_PER_PART);
        let mut part_of = vec![0; h_items.len()];
        for (k, r) in item_ranges.iter().enumerate() {
            part_of[r.clone()].fill(k);
        }
        f_terms.sort_by_key(|t| part_of[t.item as usize]);
        let mut f_part_start = vec![0; item_ranges.len() + 1];
        for t in &f_terms {
            f_part_start[part_of[t.item as usize] + 1] += 1;
        }
        for k in 0..item_ranges.len() {
            f_part_start[k + 1] += f_part_start[k];
        }
        Ok(Self {
            s_blocks: h_items,
            offsets: h_item_offsets,
            f_terms,
            ranges: item_ranges,
            part_start: f_part_start,
        })
    }
}

/// The reduced system's storage: a dense matrix and its factorization's scratch, or the
/// sparse pattern of `S`'s lower triangle (CSC) with where each block's columns sit in it.
fn reduced_system(storage: Storage, s_blocks: &[SBlock], f: &FBlocks) -> Result<Reduced, String> {
    let (nf, nfb) = (f.nf, f.tangent.len());
    let Storage::Sparse(ordering) = storage else {
        let req = StackReq::any_of(&[
            llt::factor::cholesky_in_place_scratch::<f64>(nf, Par::Seq, Default::default()),
            llt::solve::solve_in_place_scratch::<f64>(nf, 1, Par::Seq),
        ]);
        return Ok(Reduced::Dense {
            matrix: vec![0.0; nf * nf],
            mem: MemBuffer::new(req),
        });
    };
    // CSC of the lower triangle: per scalar column, the rows of its blocks in order.
    let mut col_ptr = vec![0usize; nf + 1];
    let mut row_idx = Vec::new();
    let mut positions = vec![0usize; 0];
    let mut position_start = vec![0usize; s_blocks.len()];
    let mut by_col: Vec<Vec<usize>> = vec![Vec::new(); nfb];
    for (i, s) in s_blocks.iter().enumerate() {
        by_col[s.col].push(i);
    }
    // First pass: the rows of every scalar column.
    let mut block_col_pos: Vec<Vec<usize>> = vec![Vec::new(); s_blocks.len()];
    for (c, blocks) in by_col.iter().enumerate() {
        for k in 0..f.tangent[c].len() {
            let col = f.offset[c] + k;
            for &i in blocks {
                let s = &s_blocks[i];
                let first_row = if s.row == c { k } else { 0 };
                block_col_pos[i].push(row_idx.len());
                for rr in first_row..f.tangent[s.row].len() {
                    row_idx.push(f.offset[s.row] + rr);
                }
            }
            col_ptr[col + 1] = row_idx.len();
        }
    }
    for (i, p) in block_col_pos.into_iter().enumerate() {
        position_start[i] = positions.len();
        positions.extend(p);
    }
    let values = vec![0.0; row_idx.len()];
    let col_value_start: Vec<usize> = (0..=nfb)
        .map(|c| col_ptr[f.offset.get(c).copied().unwrap_or(nf)])
        .collect();
    let col_block_start: Vec<usize> = std::iter::once(0)
        .chain(by_col.iter().scan(0, |acc, b| {
            *acc += b.len();
            Some(*acc)
        }))
        .collect();
    let dissection = || block_dissection(s_blocks, f);
    // Blocks of 3 coordinates or more (poses, cameras) make supernodes worth their dense
    // kernels; scalar patterns are left to faer's own choice.
    let supernodal = nf >= 3 * nfb;
    let llt = match ordering {
        SparseOrdering::Amd => SparseLlt::new(nf, col_ptr, row_idx, None, supernodal)?,
        SparseOrdering::NestedDissection => {
            SparseLlt::new(nf, col_ptr, row_idx, Some(dissection()?), supernodal)?
        }
        SparseOrdering::Auto => {
            // The fewer flops: AMD on graphs of few long loops and dense laps (a sphere of
            // rings up to 2 500 poses, a garage), nested dissection on large meshes (a
            // sphere of 10 000).
            let amd = SparseLlt::new(nf, col_ptr.clone(), row_idx.clone(), None, supernodal)?;
            let nd = SparseLlt::new(nf, col_ptr, row_idx, Some(dissection()?), supernodal)?;
            if nd.factor_flops() < amd.factor_flops() {
                nd
            } else {
                amd
            }
        }
    };
    Ok(Reduced::Sparse {
        llt: Box::new(llt),
        values,
        map: CscMap {
            positions,
            position_start,
            col_blocks: by_col.into_iter().flatten().collect(),
            col_block_start,
            col_value_start,
        },
    })
}

/// A fill-reducing order of the reduced system's coordinates: nested dissection of the
/// block graph, each block's coordinates kept together.
fn block_dissection(s_blocks: &[SBlock], f: &FBlocks) -> Result<Vec<usize>, String> {
    let nfb = f.tangent.len();
    let mut adjacent: Vec<Vec<usize>> = vec![Vec::new(); nfb];
    for s in s_blocks.iter().filter(|s| s.row != s.col) {
        adjacent[s.row].push(s.col);
        adjacent[s.col].push(s.row);
    }
    let blocks = crate::linalg::dissection::nested_dissection(&adjacent);
    let mut seen = vec![false; nfb];
    if blocks.len() != nfb
        || blocks
            .iter()
            .any(|&b| std::mem::replace(&mut seen[b], true))
    {
        return Err("nested dissection did not order every block once".into());
    }
    Ok(blocks
        .into_iter()
        .flat_map(|b| f.offset[b]..f.offset[b] + f.tangent[b].len())
        .collect())
}

/// What eliminating one block needs to read.
struct EliminationParts<'a> {
    s_blocks: &'a [SBlock],
    e_pairs: &'a [EPair],
    f_tangent: &'a [Range<usize>],
    f_offset: &'a [usize],
    slots: &'a [Slot],
    a_inverse: &'a [f64],
    g: &'a [f64],
    layout: &'a Layout,
    lin: &'a Linearization,
    slot_terms: &'a [SlotTerm],
    starts: &'a [usize],
    /// Every block's `W`, when kept.
    kept_w: Option<&'a [f64]>,
}

impl EliminationParts<'_> {
    /// Eliminated block `k`'s terms: `−W_iᵀ Y_j` into the S blocks `owns` accepts (their
    /// values at `s.values − s_base` in `s_out`), and `Y_fᵀ g_e` into `rhs` for the f blocks
    /// whose diagonal block it accepts.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn eliminate(
        &self,
        k: usize,
        e: &EBlock,
        owns: impl Fn(usize) -> bool,
        s_out: &mut [f64],
        s_base: usize,
        rhs: &mut [f64],
        w: &mut Vec<f64>,
        y: &mut Vec<f64>,
    ) {
        let te = e.tangent.len();
        let terms = &self.slot_terms[self.starts[k]..self.starts[k + 1]];
        let w = w_of(self.kept_w, self.layout, self.lin, e, self.slots, terms, w);
        let ainv = &self.a_inverse[e.square.range()];
        y.clear();
        y.resize(w.len(), 0.0);
        for (_, sw) in self.slots[e.slots.range()].iter().map(Slot::parts) {
            let tf = sw.len() / te;
            let at = sw.start - (e.w.start as usize)..sw.end - (e.w.start as usize);
            left_multiply(ainv, &w[at.clone()], (te, tf), &mut y[at]);
        }
        let ge = &self.g[e.tangent.range()];
        for &EPair {
            i: si,
            j: sj,
            s_block: sb,
        } in &self.e_pairs[e.pairs.range()]
        {
            let sb = sb as usize;
            if !owns(sb) {
                continue;
            }
            let s = &self.s_blocks[sb];
            let (tr, tc) = (self.f_tangent[s.row].len(), self.f_tangent[s.col].len());
            let wi = &self.slots[si as usize].w.range();
            let wi = &w[wi.start - (e.w.start as usize)..wi.end - (e.w.start as usize)];
            let wj = &self.slots[sj as usize].w.range();
            let yj = &y[wj.start - (e.w.start as usize)..wj.end - (e.w.start as usize)];
            let v = &mut s_out[s.values.start - s_base..s.values.end - s_base];
            sub_wt_y(wi, yj, (te, tr, tc), v);
            if si == sj {
                let o = self.f_offset[s.row];
                for c in 0..tc {
                    rhs[o + c] += (0..te).map(|p| yj[p * tc + c] * ge[p]).sum::<f64>();
                }
            }
        }
    }
}

/// `W = EᵀF` of eliminated block `e` from the Jacobian, into `out` (its slots one after the
/// other, each `te × tf` row-major, at their offsets from `(e.w.start as usize)`); `terms` are the
/// block's slot terms (slot, residual block, first column of the f block, of `e`).
#[inline]
fn fill_w(
    l: &Layout,
    lin: &Linearization,
    e: &EBlock,
    slots: &[Slot],
    terms: &[SlotTerm],
    out: &mut Vec<f64>,
) {
    out.resize(e.w.len(), 0.0);
    fill_w_into(l, lin, e, slots, terms, out);
}

/// Block `e`'s `W`: its part of the kept values, or made into `scratch` when none are kept.
#[inline]
fn w_of<'w>(
    kept: Option<&'w [f64]>,
    l: &Layout,
    lin: &Linearization,
    e: &EBlock,
    slots: &[Slot],
    terms: &[SlotTerm],
    scratch: &'w mut Vec<f64>,
) -> &'w [f64] {
    match kept {
        Some(kept) => &kept[e.w.range()],
        None => {
            fill_w(l, lin, e, slots, terms, scratch);
            scratch
        }
    }
}

/// [`fill_w`] into a slice of `e.w.len()` values.
#[inline]
fn fill_w_into(
    l: &Layout,
    lin: &Linearization,
    e: &EBlock,
    slots: &[Slot],
    terms: &[SlotTerm],
    out: &mut [f64],
) {
    out.fill(0.0);
    for term in terms {
        let b = term.residual as usize;
        add_w_term(
            &lin.jacobian[l.jacobian(b)],
            l.rows(b).len(),
            l.columns(b),
            e,
            slots,
            term,
            out,
        );
    }
}

/// `W_slot += EᵀF` of one slot term `(slot, residual block, first column of f, of e)`, from
/// that residual block's Jacobian `j` (`rows × cols`), into `e`'s `W` values `out`.
#[inline]
fn add_w_term(
    j: &[f64],
    rows: usize,
    cols: usize,
    e: &EBlock,
    slots: &[Slot],
    &SlotTerm {
        slot,
        f_column: cf,
        e_column: ce,
        ..
    }: &SlotTerm,
    out: &mut [f64],
) {
    let te = e.tangent.len();
    let w = &slots[slot as usize].w.range();
    let at = w.start - (e.w.start as usize)..w.end - (e.w.start as usize);
    add_outer(
        j,
        rows,
        cols,
        (ce as usize, te),
        (cf as usize, w.len() / te),
        &mut out[at],
    );
}

/// `g += J_bᵀ r_b` over the columns of `g` from `c` in residual block `b`.
#[inline]
fn add_gradient(lin: &Linearization, l: &Layout, b: usize, c: usize, g: &mut [f64]) {
    let cols = l.columns(b);
    let r = &lin.residuals[l.rows(b)];
    let j = &lin.jacobian[l.jacobian(b)];
    kernels::add_transposed_product(j, cols, c, r, g);
}

/// Inverts a small symmetric positive definite matrix (row-major t × t) in place by LLᵀ;
/// `false` when a pivot is not safely positive.
pub(crate) fn invert_spd(a: &mut [f64], t: usize) -> bool {
    let mut l = [0.0; 144];
    let mut heap = Vec::new();
    let l: &mut [f64] = if t <= 12 {
        &mut l[..t * t]
    } else {
        heap.resize(t * t, 0.0);
        &mut heap
    };
    for j in 0..t {
        let mut d = a[j * t + j];
        for k in 0..j {
            d -= l[j * t + k] * l[j * t + k];
        }
        if !(d > 16.0 * t as f64 * f64::EPSILON * a[j * t + j].abs()) || !(d > 0.0) {
            return false;
        }
        let d = d.sqrt();
        l[j * t + j] = d;
        for i in j + 1..t {
            let mut s = a[i * t + j];
            for k in 0..j {
                s -= l[i * t + k] * l[j * t + k];
            }
            l[i * t + j] = s / d;
        }
    }
    // A⁻¹ = L⁻ᵀ L⁻¹: columns of L⁻¹ by forward substitution, then the product.
    let mut inv_l = vec![0.0; t * t];
    for c in 0..t {
        for i in c..t {
            let mut s = if i == c { 1.0 } else { 0.0 };
            for k in c..i {
                s -= l[i * t + k] * inv_l[k * t + c];
            }
            inv_l[i * t + c] = s / l[i * t + i];
        }
    }
    for i in 0..t {
        for j in 0..=i {
            let v: f64 = (i..t).map(|k| inv_l[k * t + i] * inv_l[k * t + j]).sum();
            a[i * t + j] = v;
            a[j * t + i] = v;
        }
    }
    true
}

impl SchurModel {
    /// `JᵀJ` (n × n, row-major, full) of the last linearization, from its pieces: the
    /// eliminated blocks' `EᵀE`, their `W = EᵀF` and the `FᵀF` blocks.
    pub(crate) fn dense_normal_matrix(&self) -> Vec<f64> {
        let n = self.layout.n;
        let mut h = vec![0.0; n * n];
        let mut put = |r0: usize, c0: usize, rows: usize, cols: usize, v: &[f64]| {
            for r in 0..rows {
                for c in 0..cols {
                    h[(r0 + r) * n + c0 + c] = v[r * cols + c];
                    h[(c0 + c) * n + r0 + r] = v[r * cols + c];
                }
            }
        };
        let mut w = Vec::new();
        for (k, e) in self.e_blocks.iter().enumerate() {
            let t = e.tangent.len();
            put(
                e.tangent.start as usize,
                e.tangent.start as usize,
                t,
                t,
                &self.a_values[e.square.range()],
            );
            let terms = &self.slot_terms[self.slot_term_start[k]..self.slot_term_start[k + 1]];
            fill_w(&self.layout, &self.lin, e, &self.slots, terms, &mut w);
            for (f, sw) in self.slots[e.slots.range()].iter().map(Slot::parts) {
                let tf = &self.f_tangent[f];
                put(
                    e.tangent.start as usize,
                    tf.start,
                    t,
                    tf.len(),
                    &w[sw.start - (e.w.start as usize)..sw.end - (e.w.start as usize)],
                );
            }
        }
        for s in &self.s_blocks {
            let (tr, tc) = (&self.f_tangent[s.row], &self.f_tangent[s.col]);
            put(
                tr.start,
                tc.start,
                tr.len(),
                tc.len(),
                &self.h_values[s.values.clone()],
            );
        }
        h
    }

    /// Columns `cols` of `(JᵀJ)⁻¹` (nothing eliminated); `Err` when `JᵀJ` is singular.
    pub(crate) fn normal_inverse_columns(&mut self, cols: &[usize]) -> Result<Vec<Vec<f64>>, ()> {
        debug_assert!(self.e_blocks.is_empty());
        self.s_values.copy_from_slice(&self.h_values);
        let n = self.nf;
        self.factor_reduced(true).map_err(|_| ())?;
        let mut out = Vec::with_capacity(cols.len());
        for &c in cols {
            self.rhs.fill(0.0);
            self.rhs[c] = 1.0;
            self.solve_factored();
            if self.rhs.iter().any(|v| !v.is_finite()) {
                return Err(());
            }
            out.push(self.rhs[..n].to_vec());
        }
        Ok(out)
    }

    /// The null space of the undamped `JᵀJ` at the last linearization, with no eliminated
    /// blocks and a sparse reduced system ([`SparseLlt::null_space`]): unit directions in the
    /// free tangent coordinates, one per pivot at rounding level (the threshold of
    /// [`Self::factor_reduced`]'s singularity test, on the unit diagonal).
    pub(crate) fn normal_null_space(&mut self) -> Result<Vec<Vec<f64>>, String> {
        debug_assert!(self.e_blocks.is_empty());
        let nf = self.nf;
        let mut diagonal = vec![0.0; nf];
        for s in self.s_blocks.iter().filter(|s| s.row == s.col) {
            let (o, tr) = (self.f_offset[s.row], self.f_tangent[s.row].len());
            for k in 0..tr {
                diagonal[o + k] = self.h_values[s.values.start + k * tr + k];
            }
        }
        let Reduced::Sparse { llt, values, map } = &mut self.reduced else {
            return Err("the null space needs the sparse normal equations".into());
        };
        map.fill(
            values,
            &self.s_blocks,
            &self.f_tangent,
            &self.h_values,
            self.threads,
        );
        llt.null_space(values, &diagonal, SINGULAR_PIVOT * nf.max(1) as f64)
    }

    /// Columns `cols` (reduced coordinates, [`Self::reduced_coordinate`]) of `S⁻¹`, the
    /// inverse of the undamped reduced system at the last linearization: the marginal
    /// `(JᵀJ)⁻¹` of the blocks that are not eliminated. `None` without eliminated blocks, or
    /// when `S` (or an eliminated block's `A`) is singular or a column is not finite.
    pub(crate) fn reduced_inverse_columns(&mut self, cols: &[usize]) -> Option<Vec<Vec<f64>>> {
        if self.e_blocks.is_empty() {
            return None;
        }
        // The undamped elimination; no step is wanted.
        self.eliminate(0.0, &vec![0.0; self.layout.n]).ok()?;
        let nf = self.nf;
        let mut out = Vec::with_capacity(cols.len());
        for &c in cols {
            self.rhs.fill(0.0);
            self.rhs[c] = 1.0;
            self.solve_factored();
            let column = self.rhs[..nf].to_vec();
            if column.iter().any(|v| !v.is_finite()) {
                return None;
            }
            out.push(column);
        }
        Some(out)
    }

    /// For each eliminated block, after [`Self::reduced_inverse_columns`] (which leaves the
    /// undamped `A⁻¹` in place): its tangent coordinates, `A⁻¹` (`t × t`, row-major) and
    /// `Y = A⁻¹ W` (`t × nf`, row-major, `W = EᵀF` scattered into the reduced coordinates):
    /// with `S⁻¹` the whole inverse, `Σ_ef = −Y S⁻¹` and `Σ_ee' = δ A⁻¹ + Y S⁻¹ Y'ᵀ`.
    pub(crate) fn eliminated_parts(&self) -> Vec<(Range<usize>, Vec<f64>, Vec<f64>)> {
        let nf = self.nf;
        let mut scratch = Vec::new();
        let kept = self.w_ready.then_some(&self.w_values[..]);
        self.e_blocks
            .iter()
            .enumerate()
            .map(|(k, e)| {
                let te = e.tangent.len();
                let terms = &self.slot_terms[self.slot_term_start[k]..self.slot_term_start[k + 1]];
                let w = w_of(
                    kept,
                    &self.layout,
                    &self.lin,
                    e,
                    &self.slots,
                    terms,
                    &mut scratch,
                );
                let mut scattered = vec![0.0; te * nf];
                for (f, sw) in self.slots[e.slots.range()].iter().map(Slot::parts) {
                    let (tf, o) = (self.f_tangent[f].len(), self.f_offset[f]);
                    let wv = &w[sw.start - (e.w.start as usize)..sw.end - (e.w.start as usize)];
                    for p in 0..te {
                        for c in 0..tf {
                            scattered[p * nf + o + c] += wv[p * tf + c];
                        }
                    }
                }
                let ainv = self.a_inverse[e.square.range()].to_vec();
                let mut y = vec![0.0; te * nf];
                for p in 0..te {
                    for q in 0..te {
                        let a = ainv[p * te + q];
                        for c in 0..nf {
                            y[p * nf + c] += a * scattered[q * nf + c];
                        }
                    }
                }
                (e.tangent.range(), ainv, y)
            })
            .collect()
    }

    /// The reduced-system coordinate of tangent coordinate `t`, `None` when `t` belongs to an
    /// eliminated block.
    pub(crate) fn reduced_coordinate(&self, t: usize) -> Option<usize> {
        self.f_tangent
            .iter()
            .zip(&self.f_offset)
            .find(|(range, _)| range.contains(&t))
            .map(|(range, o)| o + t - range.start)
    }

    /// The size of the reduced system.
    pub(crate) fn reduced_size(&self) -> usize {
        self.nf
    }

    /// Solves `S x = rhs` in place with the factorization of the last `factor_reduced`.
    fn solve_factored(&mut self) {
        let nf = self.nf;
        if nf == 0 {
            return;
        }
        match &mut self.reduced {
            Reduced::Dense { matrix, mem } => {
                let l = MatRef::from_column_major_slice(matrix, nf, nf);
                let x = MatMut::from_column_major_slice_mut(&mut self.rhs, nf, 1);
                llt::solve::solve_in_place(l, x, Par::Seq, MemStack::new(mem));
            }
            Reduced::Sparse { llt, .. } => llt.solve(&mut self.rhs),
        }
    }
}
