//! Where a pose graph's fit starts: the file's poses, the edges composed along a spanning
//! tree, or the chordal relaxation (Carlone et al., "Initialization techniques for 3D SLAM",
//! ICRA 2015).
//!
//! Real files start from odometry, whose drift can put the start outside the basin of the
//! optimum. The chordal relaxation drops the constraint that rotations be orthonormal: every
//! edge `a → b` measured as `a_T_b = (t_ab, R_ab)` asks `R_b = R_a R_ab`, linear in the
//! rotations' entries, solved at once by least squares over the whole graph, each result then
//! projected onto the rotations; the translations follow from `R_aᵀ (t_b − t_a) = t_ab`, linear
//! once the rotations are known. Both are least-squares problems solved by the same sparse
//! engine as the fit (one Gauss-Newton step is exact for them).

use super::{PoseGraph, Vertex, build};
use crate::FitError;
use crate::geometry::nearest_rotation;
use nalgebra::{Isometry3, Matrix3, Translation3};
use nlls_solvers::{
    AutoDiff, BlockProblem, Euclidean, EvalError, GaussNewton, Options, ParameterBlockId, Residual,
    Scalar, Solver, Weight,
};
use std::collections::VecDeque;

/// Where the fit starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GraphInit {
    /// The poses the graph holds (a file's: odometry, usually).
    #[default]
    File,
    /// Each pose composed from the first along a breadth-first spanning tree of the edges
    /// (fewest edges from the first pose; the odometry chain where there are no shortcuts).
    Odometry,
    /// The chordal relaxation: rotations, then translations, each by linear least squares.
    Chordal,
}

impl GraphInit {
    /// The name on the command line: `file`, `odometry` or `chordal`.
    pub fn name(self) -> &'static str {
        match self {
            Self::File => "file",
            Self::Odometry => "odometry",
            Self::Chordal => "chordal",
        }
    }
}

impl std::str::FromStr for GraphInit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "file" => Ok(Self::File),
            "odometry" => Ok(Self::Odometry),
            "chordal" => Ok(Self::Chordal),
            _ => Err(format!(
                "unknown pose-graph start '{s}' (file, odometry or chordal)"
            )),
        }
    }
}

/// `a · d` for poses of the same kind.
pub(super) fn compose(a: &Vertex, d: &Vertex) -> Vertex {
    match (a, d) {
        (Vertex::Se2(a), Vertex::Se2(d)) => {
            let (c, s) = (a[2].cos(), a[2].sin());
            Vertex::Se2([
                a[0] + c * d[0] - s * d[1],
                a[1] + s * d[0] + c * d[1],
                a[2] + d[2],
            ])
        }
        (Vertex::Se3(a), Vertex::Se3(d)) => Vertex::Se3(a * d),
        _ => unreachable!("a graph holds one kind of pose (PoseGraph::new checks)"),
    }
}

/// `d⁻¹`.
pub(super) fn inverse(d: &Vertex) -> Vertex {
    match d {
        Vertex::Se2(d) => {
            let (c, s) = (d[2].cos(), d[2].sin());
            Vertex::Se2([-(c * d[0] + s * d[1]), s * d[0] - c * d[1], -d[2]])
        }
        Vertex::Se3(d) => Vertex::Se3(d.inverse()),
    }
}

impl PoseGraph {
    /// Which vertices a path of edges joins to the anchor ([`PoseGraph::anchor`]: the first
    /// pose, or the first `FIX` vertex), the ones holding it fixes.
    pub fn connected_to_anchor(&self) -> Vec<bool> {
        let (parent, _) = self.spanning_tree();
        parent.iter().map(Option::is_some).collect()
    }

    /// A breadth-first search from the anchor: for every vertex the edge that reaches it first
    /// (`Some(None)` for the anchor itself, `None` when no path joins it to the anchor), and
    /// the vertices in the order reached.
    fn spanning_tree(&self) -> (Vec<Option<Option<usize>>>, Vec<usize>) {
        let n = self.vertices.len();
        let mut adjacent: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (k, e) in self.edges.iter().enumerate() {
            adjacent[e.from].push(k);
            adjacent[e.to].push(k);
        }
        let root = self.anchor();
        let mut parent = vec![None; n];
        parent[root] = Some(None);
        let mut order = Vec::with_capacity(n);
        let mut queue = VecDeque::from([root]);
        while let Some(v) = queue.pop_front() {
            order.push(v);
            for &k in &adjacent[v] {
                let e = &self.edges[k];
                let w = if e.from == v { e.to } else { e.from };
                if parent[w].is_none() {
                    parent[w] = Some(Some(k));
                    queue.push_back(w);
                }
            }
        }
        (parent, order)
    }

    /// The start poses `init` gives; the anchor ([`PoseGraph::anchor`]) keeps the graph's own
    /// pose, and so do vertices no path joins to it.
    ///
    /// # Errors
    /// A failed linear solve of the chordal relaxation.
    pub fn start(&self, init: GraphInit) -> Result<Vec<Vertex>, FitError> {
        match init {
            GraphInit::File => Ok(self.vertices.clone()),
            GraphInit::Odometry => Ok(self.odometry()),
            GraphInit::Chordal => self.chordal(),
        }
    }

    fn odometry(&self) -> Vec<Vertex> {
        let (parent, order) = self.spanning_tree();
        let mut poses = self.vertices.clone();
        // Breadth-first: a vertex's parent is placed before it.
        for &v in &order[1..] {
            let Some(Some(k)) = parent[v] else {
                unreachable!("every vertex after the anchor is reached by an edge")
            };
            let e = &self.edges[k];
            poses[v] = if e.to == v {
                compose(&poses[e.from], &e.measured)
            } else {
                compose(&poses[e.to], &inverse(&e.measured))
            };
        }
        poses
    }

    fn chordal(&self) -> Result<Vec<Vertex>, FitError> {
        let reached = self.connected_to_anchor();
        let root = self.anchor();
        let three = self.is_3d();
        let (rd, td) = if three { (9, 3) } else { (2, 2) };
        // The rotations, relaxed: row-major entries (3-D) or (cos θ, sin θ) (2-D).
        let rotations = {
            let first: Vec<f64> = match &self.vertices[root] {
                Vertex::Se2(p) => vec![p[2].cos(), p[2].sin()],
                Vertex::Se3(p) => row_major(&p.rotation.to_rotation_matrix().into_inner()).to_vec(),
            };
            let mut problem = BlockProblem::new();
            let blocks = self.linear_blocks(&mut problem, &reached, rd, |v| {
                if v == root {
                    first.clone()
                } else {
                    vec![0.0; rd]
                }
            })?;
            for e in &self.edges {
                let pair = [blocks[e.from], blocks[e.to]];
                let dim = if three { 6 } else { 3 };
                // Isotropic: the relaxed residual has no frame in which Ω's rotation block
                // would apply; its mean precision keeps the edges' relative weights.
                let precision = (dim - td..dim)
                    .map(|i| e.information[i * dim + i])
                    .sum::<f64>()
                    / (dim - td) as f64;
                let id = match &e.measured {
                    Vertex::Se3(m) => problem.add_residual_block(
                        AutoDiff::<_, 9, 18>::new(ChordalRotation3 {
                            r_ab: row_major(&m.rotation.to_rotation_matrix().into_inner()),
                        }),
                        &pair,
                    ),
                    Vertex::Se2(m) => problem.add_residual_block(
                        AutoDiff::<_, 2, 4>::new(ChordalRotation2 {
                            cos: m[2].cos(),
                            sin: m[2].sin(),
                        }),
                        &pair,
                    ),
                }
                .map_err(build)?;
                problem
                    .set_weight(id, Weight::Sigma(1.0 / precision.sqrt()))
                    .map_err(build)?;
            }
            solve_linear(&mut problem)?;
            blocks
                .iter()
                .map(|&b| problem.values(b).map(<[f64]>::to_vec).map_err(build))
                .collect::<Result<Vec<_>, _>>()?
        };
        // Each projected onto the rotations.
        let projected: Vec<Vec<f64>> = rotations
            .iter()
            .enumerate()
            .map(|(v, r)| {
                if !reached[v] {
                    return match &self.vertices[v] {
                        Vertex::Se2(p) => vec![p[2].cos(), p[2].sin()],
                        Vertex::Se3(p) => {
                            row_major(&p.rotation.to_rotation_matrix().into_inner()).to_vec()
                        }
                    };
                }
                if three {
                    let m = Matrix3::from_row_slice(r);
                    row_major(&nearest_rotation(&m).to_rotation_matrix().into_inner()).to_vec()
                } else {
                    let a = r[1].atan2(r[0]);
                    vec![a.cos(), a.sin()]
                }
            })
            .collect();
        // The translations, the rotations held.
        let mut problem = BlockProblem::new();
        let blocks =
            self.linear_blocks(&mut problem, &reached, td, |v| match &self.vertices[v] {
                Vertex::Se2(p) if v == root => vec![p[0], p[1]],
                Vertex::Se3(p) if v == root => p.translation.vector.as_slice().to_vec(),
                _ => vec![0.0; td],
            })?;
        for e in &self.edges {
            let pair = [blocks[e.from], blocks[e.to]];
            let dim = if three { 6 } else { 3 };
            let omega_tt: Vec<f64> = (0..td)
                .flat_map(|i| (0..td).map(move |j| (i, j)))
                .map(|(i, j)| e.information[i * dim + j])
                .collect();
            let ra = &projected[e.from];
            let id = match &e.measured {
                Vertex::Se3(m) => {
                    let mut r_a = [0.0; 9];
                    r_a.copy_from_slice(ra);
                    let t = m.translation.vector;
                    problem.add_residual_block(
                        AutoDiff::<_, 3, 6>::new(ChordalTranslation3 {
                            r_a,
                            t_ab: [t.x, t.y, t.z],
                        }),
                        &pair,
                    )
                }
                Vertex::Se2(m) => problem.add_residual_block(
                    AutoDiff::<_, 2, 4>::new(ChordalTranslation2 {
                        cos: ra[0],
                        sin: ra[1],
                        t_ab: [m[0], m[1]],
                    }),
                    &pair,
                ),
            }
            .map_err(build)?;
            // Ω is positive definite (checked by the fit before the start is asked for), so
            // its translation block is too.
            problem
                .set_weight(id, Weight::Information(omega_tt))
                .map_err(build)?;
        }
        solve_linear(&mut problem)?;
        let mut poses = self.vertices.clone();
        for (v, pose) in poses.iter_mut().enumerate() {
            if v == root || !reached[v] {
                continue;
            }
            let t = problem.values(blocks[v]).map_err(build)?;
            let r = &projected[v];
            *pose = if three {
                let m = Matrix3::from_row_slice(r);
                Vertex::Se3(Isometry3::from_parts(
                    Translation3::new(t[0], t[1], t[2]),
                    nearest_rotation(&m),
                ))
            } else {
                Vertex::Se2([t[0], t[1], r[1].atan2(r[0])])
            };
        }
        Ok(poses)
    }

    /// One Euclidean block of `size` per vertex, starting at `start(v)`; the anchor and the
    /// vertices not joined to it held (the relaxation's gauge).
    fn linear_blocks(
        &self,
        problem: &mut BlockProblem,
        reached: &[bool],
        size: usize,
        start: impl Fn(usize) -> Vec<f64>,
    ) -> Result<Vec<ParameterBlockId>, FitError> {
        let blocks = (0..self.vertices.len())
            .map(|v| {
                let x = if reached[v] {
                    start(v)
                } else {
                    vec![0.0; size]
                };
                problem.add_parameter_block(&x, Euclidean::new(size))
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(build)?;
        for (v, &b) in blocks.iter().enumerate() {
            if v == self.anchor() || !reached[v] {
                problem.set_constant(b).map_err(build)?;
            }
        }
        problem.set_dense_analysis(false);
        Ok(blocks)
    }
}

/// A linear least-squares problem: one Gauss-Newton step is its solution; the second
/// iteration confirms it.
fn solve_linear(problem: &mut BlockProblem) -> Result<(), FitError> {
    let solver = GaussNewton::new(Options {
        max_iterations: 5,
        ..Options::default()
    });
    solver.solve_blocks(problem)?;
    Ok(())
}

/// A rotation's entries, row by row.
pub(super) fn row_major(m: &Matrix3<f64>) -> [f64; 9] {
    let mut r = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            r[3 * i + j] = m[(i, j)];
        }
    }
    r
}

/// `R_b − R_a R_ab` over the blocks `[R_a, R_b]` (9 entries each, row-major).
struct ChordalRotation3 {
    r_ab: [f64; 9],
}

impl Residual for ChordalRotation3 {
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let (ra, rb) = (b[0], b[1]);
        for i in 0..3 {
            for j in 0..3 {
                let mut s = rb[3 * i + j];
                for k in 0..3 {
                    s -= ra[3 * i + k] * self.r_ab[3 * k + j];
                }
                r[3 * i + j] = s;
            }
        }
        Ok(())
    }
}

/// `(c_b, s_b) − (c_a, s_a) · (c_ab, s_ab)` (as complex numbers) over `[(c_a, s_a), (c_b, s_b)]`.
struct ChordalRotation2 {
    cos: f64,
    sin: f64,
}

impl Residual for ChordalRotation2 {
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let (a, c) = (b[0], b[1]);
        r[0] = c[0] - (a[0] * self.cos - a[1] * self.sin);
        r[1] = c[1] - (a[1] * self.cos + a[0] * self.sin);
        Ok(())
    }
}

/// `R_aᵀ (t_b − t_a) − t_ab` over `[t_a, t_b]`, `R_a` held.
struct ChordalTranslation3 {
    r_a: [f64; 9],
    t_ab: [f64; 3],
}

impl Residual for ChordalTranslation3 {
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let d = [b[1][0] - b[0][0], b[1][1] - b[0][1], b[1][2] - b[0][2]];
        for i in 0..3 {
            r[i] =
                d[0] * self.r_a[i] + d[1] * self.r_a[3 + i] + d[2] * self.r_a[6 + i] - self.t_ab[i];
        }
        Ok(())
    }
}

/// `R(θ_a)ᵀ (p_b − p_a) − p_ab` over `[p_a, p_b]`, θ_a held as `(cos, sin)`.
struct ChordalTranslation2 {
    cos: f64,
    sin: f64,
    t_ab: [f64; 2],
}

impl Residual for ChordalTranslation2 {
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let (dx, dy) = (b[1][0] - b[0][0], b[1][1] - b[0][1]);
        r[0] = dx * self.cos + dy * self.sin - self.t_ab[0];
        r[1] = dy * self.cos - dx * self.sin - self.t_ab[1];
        Ok(())
    }
}
