//! Which parameter blocks to eliminate by the Schur complement when the user names none: a
//! greedy independent set of the Hessian graph (blocks joined when they share a residual
//! block), lowest degree first (Ceres' `IndependentSetOrdering`, after Li and Saad): points
//! before cameras, view poses before shared intrinsics.

use crate::blocks::layout::Layout;

/// An independent set of the free parameter blocks, in parameter order.
pub(crate) fn independent_set(layout: &Layout) -> Vec<usize> {
    let np = layout.tangent.len();
    let free = |p: usize| layout.tangent[p].is_some();
    // Neighbours of every free block (sorted, deduplicated).
    let mut neighbours: Vec<Vec<usize>> = vec![Vec::new(); np];
    for b in 0..layout.num_residual_blocks() {
        let list = layout.blocks(b);
        for (p, _) in list.clone() {
            if !free(p) {
                continue;
            }
            for (q, _) in list.clone() {
                if q != p && free(q) {
                    neighbours[p].push(q);
                }
            }
        }
    }
    for v in &mut neighbours {
        v.sort_unstable();
        v.dedup();
    }
    let mut order: Vec<usize> = (0..np).filter(|&p| free(p)).collect();
    // Stable: ties stay in parameter order.
    order.sort_by_key(|&p| neighbours[p].len());
    let mut taken = vec![false; np];
    let mut blocked = vec![false; np];
    for p in order {
        if blocked[p] {
            continue;
        }
        taken[p] = true;
        for &q in &neighbours[p] {
            blocked[q] = true;
        }
    }
    (0..np).filter(|&p| taken[p]).collect()
}

/// The share of the reduced system's blocks that are nonzero once `eliminated` is eliminated:
/// the pairs of remaining free blocks coupled through a residual block or an eliminated block,
/// over all pairs (1 when the reduced system is dense, as in a bundle adjustment whose
/// cameras all see the same scene). 0 when no block remains.
pub(crate) fn reduced_density(layout: &Layout, eliminated: &[usize]) -> f64 {
    let np = layout.tangent.len();
    let mut is_eliminated = vec![false; np];
    for &p in eliminated {
        is_eliminated[p] = true;
    }
    let kept = |p: usize| layout.tangent[p].is_some() && !is_eliminated[p];
    let nk = (0..np).filter(|&p| kept(p)).count();
    if nk == 0 {
        return 0.0;
    }
    // Groups that couple the blocks they touch: each eliminated block (with every residual
    // block on it), and each other residual block alone. (group, kept block) pairs, sorted
    // and deduplicated, are the groups' members; sorted by block, each block's groups.
    let mut group_of_e = vec![usize::MAX; np];
    for (k, &p) in eliminated.iter().enumerate() {
        group_of_e[p] = k;
    }
    let mut next_group = eliminated.len();
    let mut pairs_gp: Vec<(usize, usize)> = Vec::new();
    for b in 0..layout.num_residual_blocks() {
        let list = layout.blocks(b);
        let group = list
            .clone()
            .find_map(|(p, _)| (group_of_e[p] != usize::MAX).then_some(group_of_e[p]))
            .unwrap_or_else(|| {
                next_group += 1;
                next_group - 1
            });
        pairs_gp.extend(
            list.map(|(p, _)| p)
                .filter(|&p| kept(p))
                .map(|p| (group, p)),
        );
    }
    pairs_gp.sort_unstable();
    pairs_gp.dedup();
    let members = Csr::new(next_group, pairs_gp.iter().copied());
    let of_block = Csr::new(np, pairs_gp.iter().map(|&(g, p)| (p, g)));
    // Distinct neighbours of each kept block (itself included), by marking.
    let mut mark = vec![usize::MAX; np];
    let mut pairs = 0usize;
    for p in (0..np).filter(|&p| kept(p)) {
        for &g in of_block.row(p) {
            for &q in members.row(g) {
                if mark[q] != p {
                    mark[q] = p;
                    pairs += 1;
                }
            }
        }
    }
    pairs as f64 / (nk * nk) as f64
}

/// Rows of indices in one list: row `r` is `values[start[r]..start[r + 1]]`.
struct Csr {
    start: Vec<usize>,
    values: Vec<usize>,
}

impl Csr {
    /// `rows` rows from `(row, value)` pairs, each row's values in the pairs' order.
    fn new(rows: usize, pairs: impl Iterator<Item = (usize, usize)> + Clone) -> Self {
        let mut start = vec![0; rows + 1];
        for (r, _) in pairs.clone() {
            start[r + 1] += 1;
        }
        for r in 0..rows {
            start[r + 1] += start[r];
        }
        let mut fill = start.clone();
        let mut values = vec![0; start[rows]];
        for (r, v) in pairs {
            values[fill[r]] = v;
            fill[r] += 1;
        }
        Self { start, values }
    }

    fn row(&self, r: usize) -> &[usize] {
        &self.values[self.start[r]..self.start[r + 1]]
    }
}
