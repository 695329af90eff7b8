//! Which parameter blocks to eliminate by the Schur complement when the user names none: a
//! greedy independent set of the Hessian graph (blocks joined when they share a residual
//! block), lowest degree first (Ceres' `IndependentSetOrdering`, after Li and Saad): points
//! before cameras, view poses before shared intrinsics.

use super::evaluate::Layout;

/// An independent set of the free parameter blocks, in parameter order.
pub(crate) fn independent_set(layout: &Layout) -> Vec<usize> {
    let np = layout.tangent.len();
    let free = |p: usize| layout.tangent[p].is_some();
    // Neighbours of every free block (sorted, deduplicated).
    let mut neighbours: Vec<Vec<usize>> = vec![Vec::new(); np];
    for b in 0..layout.num_residual_blocks() {
        let list = layout.blocks(b);
        for &(p, _) in list {
            if !free(p) {
                continue;
            }
            for &(q, _) in list {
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
