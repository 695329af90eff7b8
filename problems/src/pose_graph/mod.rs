//! Pose graphs: poses (2-D or 3-D) joined by measured relative poses, each weighted by its
//! information matrix — the first test every generic sparse solver is put to (g2o, GTSAM and
//! Ceres ship it as their first sparse example).
//!
//! The equation that holds when the poses are right, for an edge `a → b` measured as `a_T_b`:
//! `a_T_b = x_a⁻¹ · x_b` ([`RelativePose3`], [`RelativePose2`], Ceres' error terms), weighted by
//! the square root of the edge's information `Ω` ([`Weight::Information`]). The first pose is
//! held (the gauge); everything else is one sparse Cholesky of the normal equations per
//! iteration.
//!
//! ```
//! use nlls_problems::pose_graph::PoseGraph;
//! use nlls_solvers::{LevenbergMarquardt, Options};
//! let (graph, truth) = PoseGraph::synthetic_3d(60, 0.01, 0.005, 2);
//! let fit = graph.fit(&LevenbergMarquardt::new(Options::default()), &Default::default()).unwrap();
//! assert!(fit.solution.report.is_usable());
//! // χ² of a consistent graph is near its degrees of freedom.
//! let dof = 6 * (graph.edges().len() - (graph.vertices().len() - 1));
//! assert!((fit.chi2 / dof as f64 - 1.0).abs() < 0.3, "{} on {dof}", fit.chi2);
//! let _ = truth;
//! ```

mod model;
mod read;
mod synthetic;

pub use model::{RelativePose2, RelativePose3};

use crate::FitError;
use crate::geometry::{Se3, params_to_pose, pose_to_params};
use nalgebra::Isometry3;
use nlls_solvers::{
    AutoDiff, BlockProblem, Euclidean, Loss, ParameterBlockId, Solution, Solver, Weight,
};

/// A pose of the graph (or an edge's measurement).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Vertex {
    /// `[x, y, θ]`.
    Se2([f64; 3]),
    /// A 3-D pose.
    Se3(Isometry3<f64>),
}

/// A measured relative pose `from_T_to`.
#[derive(Debug, Clone, PartialEq)]
pub struct Edge {
    /// The first vertex (index into [`PoseGraph::vertices`]).
    pub from: usize,
    /// The second.
    pub to: usize,
    /// The measurement, `from_T_to`.
    pub measured: Vertex,
    /// The information matrix, full and row-major (3 × 3 or 6 × 6, translation first).
    pub information: Vec<f64>,
    /// The file's line, where it came from one.
    pub line: Option<usize>,
}

/// A pose graph: vertices (their ids and start poses) and edges.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseGraph {
    ids: Vec<u64>,
    vertices: Vec<Vertex>,
    edges: Vec<Edge>,
    file: Option<String>,
}

/// How to fit.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GraphSettings {
    /// Robust loss on each edge's whitened residual (for loop closures that may be wrong).
    pub loss: Loss,
}

/// The result of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphFit {
    /// The poses, in vertex order (the first held).
    pub vertices: Vec<Vertex>,
    /// `χ² = Σ rᵀ Ω r` at the estimate (twice the final cost).
    pub chi2: f64,
    /// Each edge's `√(rᵀ Ω r)`, its residual in σ, in edge order.
    pub edge_sigmas: Vec<f64>,
    /// Edges the outlier test flags (indices, worst first), with their size in σ.
    pub flagged_edges: Vec<(usize, f64)>,
    /// What the data leave weak.
    pub warnings: Vec<String>,
    /// The solve.
    pub solution: Solution,
}

impl PoseGraph {
    /// A graph from vertices `(id, pose)` and edges; the edges' `from`/`to` index the
    /// vertices.
    ///
    /// # Errors
    /// No vertex, mixed 2-D and 3-D poses, an edge naming a missing vertex or joining a vertex
    /// to itself, or an information matrix of the wrong size.
    pub fn new(
        vertices: Vec<(u64, Vertex)>,
        edges: Vec<Edge>,
    ) -> Result<Self, crate::io::DataError> {
        use crate::io::DataError;
        let Some(first) = vertices.first() else {
            return Err(DataError::new("no vertices"));
        };
        let three = matches!(first.1, Vertex::Se3(_));
        let dim = if three { 6 } else { 3 };
        if vertices
            .iter()
            .any(|v| matches!(v.1, Vertex::Se3(_)) != three)
        {
            return Err(DataError::new("2-D and 3-D vertices in one graph"));
        }
        for (k, e) in edges.iter().enumerate() {
            if e.from >= vertices.len() || e.to >= vertices.len() || e.from == e.to {
                return Err(DataError::new(format!(
                    "edge {k} joins vertices {} and {} of {}",
                    e.from,
                    e.to,
                    vertices.len()
                )));
            }
            if e.information.len() != dim * dim || matches!(e.measured, Vertex::Se3(_)) != three {
                return Err(DataError::new(format!(
                    "edge {k}: a {dim}-D pose edge needs a {dim}-D measurement and a {dim} × {dim} \
                     information"
                )));
            }
        }
        Ok(Self {
            ids: vertices.iter().map(|v| v.0).collect(),
            vertices: vertices.into_iter().map(|v| v.1).collect(),
            edges,
            file: None,
        })
    }

    /// The vertex ids, in file order.
    pub fn ids(&self) -> &[u64] {
        &self.ids
    }

    /// The start poses.
    pub fn vertices(&self) -> &[Vertex] {
        &self.vertices
    }

    /// The edges.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// Whether the poses are 3-D.
    pub fn is_3d(&self) -> bool {
        matches!(self.vertices[0], Vertex::Se3(_))
    }

    /// Fits the poses from the file's (the odometry's, usually), the first held.
    ///
    /// # Errors
    /// An information matrix that is not symmetric positive definite (naming the edge and its
    /// line), or a failed solve.
    pub fn fit(
        &self,
        solver: &impl Solver,
        settings: &GraphSettings,
    ) -> Result<GraphFit, FitError> {
        let mut problem = BlockProblem::new();
        let build = |e: nlls_solvers::BuildError| {
            FitError::Solve(nlls_solvers::Error::InvalidOptions(e.to_string()))
        };
        let blocks: Vec<ParameterBlockId> = self
            .vertices
            .iter()
            .map(|v| match v {
                Vertex::Se2(p) => problem.add_parameter_block(p, Euclidean::new(3)),
                Vertex::Se3(p) => problem.add_parameter_block(&pose_to_params(p), Se3::default()),
            })
            .collect::<Result<_, _>>()
            .map_err(build)?;
        problem.set_constant(blocks[0]).map_err(build)?;
        for (k, e) in self.edges.iter().enumerate() {
            let pair = [blocks[e.from], blocks[e.to]];
            let id = match e.measured {
                Vertex::Se2(m) => problem.add_residual_block(
                    AutoDiff::<_, 3, 6>::new(RelativePose2 { measured: m }),
                    &pair,
                ),
                Vertex::Se3(m) => {
                    let r = m.rotation.to_rotation_matrix();
                    let mut r_ab = [0.0; 9];
                    for i in 0..3 {
                        for j in 0..3 {
                            r_ab[3 * i + j] = r[(i, j)];
                        }
                    }
                    let t = m.translation.vector;
                    problem.add_residual_block(
                        AutoDiff::<_, 6, 12>::new(RelativePose3 {
                            t_ab: [t.x, t.y, t.z],
                            r_ab,
                        }),
                        &pair,
                    )
                }
            }
            .map_err(build)?;
            problem
                .set_weight(id, Weight::Information(e.information.clone()))
                .map_err(|err| {
                    let at = e.line.map_or(String::new(), |l| format!(" (line {l})"));
                    let mut d = crate::io::DataError::new(format!(
                        "edge {k}{at}, {} → {}: {err}",
                        self.ids[e.from], self.ids[e.to]
                    ));
                    d.file = self.file.clone();
                    d.line = e.line;
                    FitError::Data(d)
                })?;
            if settings.loss != Loss::Trivial {
                problem.set_loss(id, settings.loss).map_err(build)?;
            }
        }
        problem.set_dense_analysis(false);
        let solution = solver.solve_blocks(&mut problem)?;
        let vertices = blocks
            .iter()
            .zip(&self.vertices)
            .map(|(&b, v)| {
                let x = problem.values(b).map_err(build)?;
                Ok(match v {
                    Vertex::Se2(_) => Vertex::Se2([x[0], x[1], x[2]]),
                    Vertex::Se3(_) => Vertex::Se3(params_to_pose(x)),
                })
            })
            .collect::<Result<Vec<_>, FitError>>()?;
        let edge_sigmas = solution.block_norms.clone();
        let chi2 = 2.0 * solution.report.final_cost;
        let test = nlls_solvers::outlier_test(
            &edge_sigmas,
            &nlls_solvers::BlockSizes::Uniform(if self.is_3d() { 6 } else { 3 }),
            nlls_solvers::OUTLIER_FAMILY_RATE,
        );
        let flagged_edges: Vec<(usize, f64)> =
            test.rows.iter().map(|&i| (i, edge_sigmas[i])).collect();
        let mut warnings = Vec::new();
        let dim = if self.is_3d() { 6 } else { 3 };
        let dof = (dim * self.edges.len()).saturating_sub(dim * (self.vertices.len() - 1));
        if dof > 0 {
            // With the information matrices right, χ² ~ χ²(dof): far above, the noise is
            // larger than the files say (or loop closures are wrong).
            let ratio = chi2 / dof as f64;
            let p = nlls_solvers::chi2_tail(dof, chi2);
            if p < 1e-3 {
                warnings.push(format!(
                    "χ² = {chi2:.1} on {dof} degrees of freedom ({ratio:.2} per degree, p = {p:.1e}): the \
                     edges disagree beyond their information matrices; look at the flagged edges, \
                     or fit with a robust loss for loop closures"
                ));
            }
        }
        if !flagged_edges.is_empty() {
            let names: Vec<String> = flagged_edges
                .iter()
                .take(5)
                .map(|&(k, s)| {
                    let e = &self.edges[k];
                    format!("{} → {} ({s:.1} σ)", self.ids[e.from], self.ids[e.to])
                })
                .collect();
            warnings.push(format!(
                "{} suspect edge(s): {}",
                flagged_edges.len(),
                names.join(", ")
            ));
        }
        Ok(GraphFit {
            vertices,
            chi2,
            edge_sigmas,
            flagged_edges,
            warnings,
            solution,
        })
    }
}
