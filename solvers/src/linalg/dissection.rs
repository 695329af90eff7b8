//! Nested dissection of a graph (George, 1973): split it by a small separator, order each
//! side first and the separator last, recursively. The separators here are level sets of a
//! breadth-first search from a pseudo-peripheral vertex, the middle level by count: for the
//! meshes and corridors a pose graph or a camera graph forms, small, and found in linear time.
//! Parts at most [`LEAF`] vertices are ordered by the search itself.

use std::collections::VecDeque;

/// Parts this small are not split further.
const LEAF: usize = 64;

/// An elimination order of the vertices of the graph (`adjacent[v]`: the neighbours of `v`,
/// symmetric): `order[k]` is the vertex eliminated `k`-th.
pub(crate) fn nested_dissection(adjacent: &[Vec<usize>]) -> Vec<usize> {
    let n = adjacent.len();
    // Which part each vertex is in (parts are numbered as they are made) and its BFS level.
    let mut part = vec![0usize; n];
    let mut level = vec![usize::MAX; n];
    let mut order = Vec::with_capacity(n);
    // Each task: a part's vertices, split or ordered; separators are pushed to be emitted after
    // both sides, which the stack guarantees by pushing (separator, B, A) in that order.
    enum Task {
        Split(Vec<usize>),
        Emit(Vec<usize>),
    }
    let mut next_part = 1;
    let mut stack = vec![Task::Split((0..n).collect())];
    while let Some(task) = stack.pop() {
        let vertices = match task {
            Task::Emit(v) => {
                order.extend(v);
                continue;
            }
            Task::Split(v) if v.is_empty() => continue,
            Task::Split(v) => v,
        };
        let id = next_part;
        next_part += 1;
        for &v in &vertices {
            part[v] = id;
        }
        if vertices.len() <= LEAF {
            let reached = search(adjacent, &part, id, vertices[0], &mut level, &vertices);
            if reached.len() < vertices.len() {
                stack.push(Task::Split(unreached(vertices, &level)));
            }
            order.extend(reached);
            continue;
        }
        // A pseudo-peripheral start: the farthest vertex from the farthest one.
        let mut start = vertices[0];
        for _ in 0..2 {
            let reached = search(adjacent, &part, id, start, &mut level, &vertices);
            start = *reached.last().expect("the search reaches its start");
        }
        let reached = search(adjacent, &part, id, start, &mut level, &vertices);
        if reached.len() < vertices.len() {
            // Not connected: the reached component and the rest, no separator needed.
            stack.push(Task::Split(unreached(vertices, &level)));
            stack.push(Task::Split(reached));
            continue;
        }
        // The level where half the vertices have been reached.
        let half = reached.len() / 2;
        let middle = level[reached[half]];
        let (mut a, mut b, mut separator) = (Vec::new(), Vec::new(), Vec::new());
        for &v in &reached {
            match level[v].cmp(&middle) {
                std::cmp::Ordering::Less => a.push(v),
                std::cmp::Ordering::Equal => separator.push(v),
                std::cmp::Ordering::Greater => b.push(v),
            }
        }
        if a.is_empty() || b.is_empty() {
            // A graph too dense to split by levels (a clique, a star): ordered as searched.
            order.extend(reached);
            continue;
        }
        stack.push(Task::Emit(separator));
        stack.push(Task::Split(b));
        stack.push(Task::Split(a));
    }
    debug_assert_eq!(order.len(), n);
    order
}

/// The vertices a search left without a level.
fn unreached(vertices: Vec<usize>, level: &[usize]) -> Vec<usize> {
    vertices
        .into_iter()
        .filter(|&v| level[v] == usize::MAX)
        .collect()
}

/// The vertices of part `id` reached from `start` in breadth-first order, with their levels.
fn search(
    adjacent: &[Vec<usize>],
    part: &[usize],
    id: usize,
    start: usize,
    level: &mut [usize],
    vertices: &[usize],
) -> Vec<usize> {
    for &v in vertices {
        level[v] = usize::MAX;
    }
    let mut out = Vec::with_capacity(vertices.len());
    let mut queue = VecDeque::from([start]);
    level[start] = 0;
    while let Some(v) = queue.pop_front() {
        out.push(v);
        for &w in &adjacent[v] {
            if part[w] == id && level[w] == usize::MAX {
                level[w] = level[v] + 1;
                queue.push_back(w);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_vertex_is_ordered_once_and_a_separator_comes_after_its_sides() {
        // A 30 × 30 grid and a second, disconnected one.
        let side = 30;
        let n = 2 * side * side;
        let mut adjacent = vec![Vec::new(); n];
        for g in 0..2 {
            for i in 0..side {
                for j in 0..side {
                    let v = g * side * side + i * side + j;
                    if i + 1 < side {
                        adjacent[v].push(v + side);
                        adjacent[v + side].push(v);
                    }
                    if j + 1 < side {
                        adjacent[v].push(v + 1);
                        adjacent[v + 1].push(v);
                    }
                }
            }
        }
        let order = nested_dissection(&adjacent);
        let mut seen = vec![false; n];
        for &v in &order {
            assert!(!seen[v]);
            seen[v] = true;
        }
        assert!(seen.iter().all(|s| *s));
        let position: Vec<usize> = {
            let mut p = vec![0; n];
            for (k, &v) in order.iter().enumerate() {
                p[v] = k;
            }
            p
        };
        // The elimination tree is short (a grid in natural order makes it a path of n).
        let mut parent = vec![usize::MAX; n];
        let mut ancestor = vec![usize::MAX; n];
        for &v in &order {
            let k = position[v];
            for &w in &adjacent[v] {
                let mut i = position[w];
                if i >= k {
                    continue;
                }
                // Path compression up the elimination tree.
                while ancestor[i] != usize::MAX && ancestor[i] != k {
                    let next = ancestor[i];
                    ancestor[i] = k;
                    i = next;
                }
                if ancestor[i] == usize::MAX {
                    ancestor[i] = k;
                    parent[i] = k;
                }
            }
        }
        let mut height = vec![0usize; n];
        for k in 0..n {
            if parent[k] != usize::MAX {
                height[parent[k]] = height[parent[k]].max(height[k] + 1);
            }
        }
        let tallest = *height.iter().max().unwrap();
        assert!(tallest < n / 4, "elimination tree height {tallest} of {n}");
    }
}
