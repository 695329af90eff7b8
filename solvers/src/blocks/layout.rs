//! Where every parameter and residual block sits in the state, the step, the residual vector
//! and the Jacobian store: fixed for a solve, read by the evaluator, the costs' plus-Jacobians
//! and the linear solvers.

use std::ops::Range;

/// Where every block sits, fixed for a solve.
pub(crate) struct Layout {
    /// Per parameter block: its ambient values in the state `x`.
    pub(crate) ambient: Vec<Range<usize>>,
    /// Per parameter block: its tangent size.
    pub(crate) tangent_size: Vec<usize>,
    /// Per parameter block: its tangent coordinates in the step, `None` when held constant.
    pub(crate) tangent: Vec<Option<Range<usize>>>,
    /// Per parameter block: its plus-Jacobian in the plus buffer (empty for Euclidean blocks,
    /// whose plus-Jacobian is the identity).
    pub(crate) plus: Vec<Range<usize>>,
    /// Per parameter block, the first ambient value (one past the last at the end), for
    /// splitting the state over threads.
    pub(crate) ambient_offsets: Vec<usize>,
    /// Number of unknowns.
    pub(crate) n: usize,
    /// Per residual block: its Jacobian's columns (the tangent sizes of its blocks summed).
    pub(crate) columns: Vec<u32>,
    /// The parameter blocks of every residual block and their first column in its Jacobian,
    /// one after the other (one list for all: no allocation per residual block).
    /// (4-byte indices: a bundle adjustment of 1.6 M observations keeps 3.2 M entries).
    pub(crate) block_list: Vec<(u32, u32)>,
    /// Per residual block, where its parameter blocks start in `block_list` (one past the
    /// last at the end).
    pub(crate) block_start: Vec<usize>,
    /// Number of residuals.
    pub(crate) m: usize,
    /// Per residual block, the first element in the Jacobian store and the residual vector
    /// (one past the last at the end), for splitting the stores over threads.
    pub(crate) jacobian_offsets: Vec<usize>,
    pub(crate) row_offsets: Vec<usize>,
}

impl Layout {
    /// Total ambient size of the state.
    pub(crate) fn ambient_size(&self) -> usize {
        self.ambient.last().map_or(0, |r| r.end)
    }

    /// Number of residual blocks.
    pub(crate) fn num_residual_blocks(&self) -> usize {
        self.columns.len()
    }

    /// Residual block `b`'s residuals in the residual vector.
    #[inline]
    pub(crate) fn rows(&self, b: usize) -> Range<usize> {
        self.row_offsets[b]..self.row_offsets[b + 1]
    }

    /// Residual block `b`'s Jacobian (rows × columns, row-major) in the Jacobian store.
    #[inline]
    pub(crate) fn jacobian(&self, b: usize) -> Range<usize> {
        self.jacobian_offsets[b]..self.jacobian_offsets[b + 1]
    }

    /// Residual block `b`'s Jacobian columns (the tangent sizes of its blocks summed).
    #[inline]
    pub(crate) fn columns(&self, b: usize) -> usize {
        self.columns[b] as usize
    }

    /// Where each parameter block's tangent coordinates start when every block is counted,
    /// constant ones included, and their total: one slot per unknown for checks that compare
    /// Jacobians column by column.
    pub(crate) fn tangent_starts(&self) -> (Vec<usize>, usize) {
        let mut first = Vec::with_capacity(self.tangent_size.len());
        let mut total = 0;
        for &t in &self.tangent_size {
            first.push(total);
            total += t;
        }
        (first, total)
    }

    /// The parameter block owning column `col` of residual block `b`'s Jacobian, and the
    /// coordinate in that block's tangent space.
    pub(crate) fn column_owner(&self, b: usize, col: usize) -> (usize, usize) {
        let mut list = self.blocks(b);
        let first = list.clone().next().unwrap_or((0, 0));
        let (p, c0) = list.rfind(|&(_, c)| c <= col).unwrap_or(first);
        (p, col - c0)
    }

    /// Residual block `b`'s parameter blocks and their first column in its Jacobian.
    #[inline]
    pub(crate) fn blocks(&self, b: usize) -> BlockColumns<'_> {
        BlockColumns(self.block_pairs(b).iter())
    }

    /// [`Layout::blocks`] as stored.
    #[inline]
    pub(crate) fn block_pairs(&self, b: usize) -> &[(u32, u32)] {
        &self.block_list[self.block_start[b]..self.block_start[b + 1]]
    }
}

/// A residual block's parameter blocks and their first columns in its Jacobian, as
/// `(block, column)`.
#[derive(Debug, Clone)]
pub(crate) struct BlockColumns<'a>(std::slice::Iter<'a, (u32, u32)>);

impl Iterator for BlockColumns<'_> {
    type Item = (usize, usize);
    #[inline]
    fn next(&mut self) -> Option<(usize, usize)> {
        self.0.next().map(|&(p, c)| (p as usize, c as usize))
    }
    #[inline]
    fn size_hint(&self) -> (usize, Option<usize>) {
        self.0.size_hint()
    }
}

impl DoubleEndedIterator for BlockColumns<'_> {
    #[inline]
    fn next_back(&mut self) -> Option<(usize, usize)> {
        self.0.next_back().map(|&(p, c)| (p as usize, c as usize))
    }
}

impl ExactSizeIterator for BlockColumns<'_> {}
