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

mod init;
mod model;
mod read;
mod synthetic;

pub use init::GraphInit;
pub use model::{RelativePose2, RelativePose3};

use crate::FitError;
use crate::geometry::{Se3, params_to_pose, pose_to_params};
use nalgebra::Isometry3;
use nlls_solvers::{
    AutoDiff, BlockProblem, Euclidean, Loss, ParameterBlockId, Solution, Solver, Weight,
};

/// A builder's error (which the module's own calls do not make) as a fit error.
fn build(e: nlls_solvers::BuildError) -> FitError {
    FitError::Solve(nlls_solvers::Error::InvalidOptions(e.to_string()))
}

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
    /// The vertices a file's `FIX` lines hold (indices).
    fixed: Vec<usize>,
    file: Option<String>,
}

/// How to fit.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GraphSettings {
    /// Robust loss on each edge's whitened residual (for loop closures that may be wrong).
    pub loss: Loss,
    /// Where the fit starts.
    pub init: GraphInit,
    /// What fixes the graph as a whole.
    pub gauge: GraphGauge,
}

/// What fixes a pose graph as a whole: the edges measure poses relative to one another only,
/// so one pose (or a prior on it) must fix where the graph is.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum GraphGauge {
    /// The first pose held at its start (Ceres' and g2o's examples), or the vertices the
    /// file's `FIX` lines name.
    #[default]
    HoldFirst,
    /// The first pose (the first `FIX` vertex, if any) free, with a prior at its start pose:
    /// translation σ in the file's unit, rotation σ in radians (the prior is an edge from a
    /// held origin, weighted alike); no other vertex held.
    Prior {
        /// Translation σ.
        sigma_t: f64,
        /// Rotation σ (rad).
        sigma_r: f64,
    },
    /// Nothing: the fit reports the directions it leaves free (the whole graph's pose).
    Free,
}

impl std::fmt::Display for GraphGauge {
    /// As `FromStr` reads it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::HoldFirst => write!(f, "first"),
            Self::Free => write!(f, "free"),
            Self::Prior { sigma_t, sigma_r } => write!(f, "prior:{sigma_t},{sigma_r}"),
        }
    }
}

impl std::str::FromStr for GraphGauge {
    type Err = String;
    /// `first`, `free` or `prior:SIGMA_T,SIGMA_R`.
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("unknown gauge '{s}' (first, free or prior:SIGMA_T,SIGMA_R)");
        match s {
            "first" => Ok(Self::HoldFirst),
            "free" => Ok(Self::Free),
            _ => {
                let sigmas = s.strip_prefix("prior:").ok_or_else(bad)?;
                let v: Vec<f64> = sigmas
                    .split(',')
                    .map(|x| x.trim().parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| bad())?;
                match v[..] {
                    [t, r] if t > 0.0 && r > 0.0 && t.is_finite() && r.is_finite() => {
                        Ok(Self::Prior {
                            sigma_t: t,
                            sigma_r: r,
                        })
                    }
                    _ => Err(format!(
                        "gauge '{s}': a prior needs two positive, finite σ (translation, rotation)"
                    )),
                }
            }
        }
    }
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
    /// Where the fit started.
    pub init: GraphInit,
    /// What fixed the graph.
    pub gauge: GraphGauge,
    /// Directions of the poses the edges (and the gauge) leave free: 0 when every pose is
    /// determined; 6 (3 in 2-D) for a free gauge, and as many more for every part of the
    /// graph no edge joins to the rest ([`BlockProblem::conditioning`]).
    pub free_directions: usize,
    /// Seconds spent finding the start (the chordal relaxation's two linear solves).
    pub start_seconds: f64,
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
            fixed: Vec::new(),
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

    /// The vertices the file's `FIX` lines hold (indices, in file order).
    pub fn fixed(&self) -> &[usize] {
        &self.fixed
    }

    /// The graph with these vertices (indices) held by the default gauge instead of the first.
    ///
    /// # Errors
    /// An index past the vertices.
    pub fn with_fixed(mut self, fixed: Vec<usize>) -> Result<Self, crate::io::DataError> {
        if let Some(v) = fixed.iter().find(|&&v| v >= self.vertices.len()) {
            return Err(crate::io::DataError::new(format!(
                "vertex index {v} held, of {} vertices",
                self.vertices.len()
            )));
        }
        self.fixed = fixed;
        Ok(self)
    }

    /// The vertex the starts and the prior are anchored at: the first held by `FIX`, else the
    /// first.
    pub fn anchor(&self) -> usize {
        self.fixed.first().copied().unwrap_or(0)
    }

    /// Whether the poses are 3-D.
    pub fn is_3d(&self) -> bool {
        matches!(self.vertices[0], Vertex::Se3(_))
    }

    /// Fits the poses from the start `settings.init` gives (the file's, by default), the first
    /// held.
    ///
    /// # Errors
    /// An information matrix that is not symmetric positive definite (naming the edge and its
    /// line), or a failed solve.
    pub fn fit(
        &self,
        solver: &impl Solver,
        settings: &GraphSettings,
    ) -> Result<GraphFit, FitError> {
        let (mut problem, blocks) = self.block_problem(settings)?;
        // The start, once every edge's information is known to be positive definite.
        let clock = std::time::Instant::now();
        if settings.init != GraphInit::File {
            for (&b, v) in blocks.iter().zip(self.start(settings.init)?) {
                match v {
                    Vertex::Se2(p) => problem.set_values(b, &p),
                    Vertex::Se3(p) => problem.set_values(b, &pose_to_params(&p)),
                }
                .map_err(build)?;
            }
        }
        let start_seconds = clock.elapsed().as_secs_f64();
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
        // The prior's block, if any, comes after the file's edges.
        let edge_sigmas = solution.block_norms[..self.edges.len()].to_vec();
        let chi2 = 2.0 * solution.report.final_cost;
        let conditioning = problem.conditioning()?;
        let test = nlls_solvers::outlier_test(
            &edge_sigmas,
            &nlls_solvers::BlockSizes::Uniform(if self.is_3d() { 6 } else { 3 }),
            nlls_solvers::OUTLIER_FAMILY_RATE,
        );
        let flagged_edges: Vec<(usize, f64)> =
            test.rows.iter().map(|&i| (i, edge_sigmas[i])).collect();
        let mut warnings = Vec::new();
        warnings.extend(self.chi2_warning(chi2, settings.init));
        if !conditioning.is_full_rank() {
            warnings.push(self.free_directions_warning(
                &conditioning,
                &blocks,
                settings.gauge == GraphGauge::Free,
            ));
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
            init: settings.init,
            gauge: settings.gauge,
            start_seconds,
            free_directions: conditioning.null_directions.len(),
            solution,
        })
    }

    /// The problem: a block per vertex at its file pose, the gauge, and a residual block per
    /// edge (and the prior's) with its information and the loss.
    fn block_problem(
        &self,
        settings: &GraphSettings,
    ) -> Result<(BlockProblem, Vec<ParameterBlockId>), FitError> {
        let mut problem = BlockProblem::new();
        let blocks: Vec<ParameterBlockId> = self
            .vertices
            .iter()
            .map(|v| match v {
                Vertex::Se2(p) => problem.add_parameter_block(p, Euclidean::new(3)),
                Vertex::Se3(p) => problem.add_parameter_block(&pose_to_params(p), Se3::default()),
            })
            .collect::<Result<_, _>>()
            .map_err(build)?;
        let mut edges: Vec<(&Edge, [ParameterBlockId; 2])> = self
            .edges
            .iter()
            .map(|e| (e, [blocks[e.from], blocks[e.to]]))
            .collect();
        let prior;
        match settings.gauge {
            GraphGauge::HoldFirst if self.fixed.is_empty() => {
                problem.set_constant(blocks[0]).map_err(build)?
            }
            GraphGauge::HoldFirst => {
                for &v in &self.fixed {
                    problem.set_constant(blocks[v]).map_err(build)?;
                }
            }
            GraphGauge::Free => {}
            GraphGauge::Prior { sigma_t, sigma_r } => {
                let (edge, origin) = self.prior(&mut problem, sigma_t, sigma_r)?;
                prior = edge;
                edges.push((&prior, [origin, blocks[self.anchor()]]));
            }
        }
        for (k, (e, pair)) in edges.into_iter().enumerate() {
            let id = match e.measured {
                Vertex::Se2(m) => problem.add_residual_block(
                    AutoDiff::<_, 3, 6>::new(RelativePose2 { measured: m }),
                    &pair,
                ),
                Vertex::Se3(m) => {
                    let r_ab = init::row_major(&m.rotation.to_rotation_matrix().into_inner());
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
                // The prior's information is diagonal and positive: only the file's edges fail.
                .map_err(|err| self.edge_error(k.min(self.edges.len() - 1), &err))?;
            if settings.loss != Loss::Trivial {
                problem.set_loss(id, settings.loss).map_err(build)?;
            }
        }
        problem.set_dense_analysis(false);
        Ok((problem, blocks))
    }

    /// The prior on the anchor's start pose: an edge from a held origin (the identity), its
    /// information diagonal with these σ; returns the edge and the origin's block.
    fn prior(
        &self,
        problem: &mut BlockProblem,
        sigma_t: f64,
        sigma_r: f64,
    ) -> Result<(Edge, ParameterBlockId), FitError> {
        if !(sigma_t > 0.0 && sigma_r > 0.0 && sigma_t.is_finite() && sigma_r.is_finite()) {
            return Err(FitError::Solve(nlls_solvers::Error::InvalidOptions(
                format!(
                    "the first pose's prior needs positive, finite σ (got {sigma_t}, {sigma_r})"
                ),
            )));
        }
        let anchor = self.anchor();
        let (origin, dim, rotations) = match self.vertices[anchor] {
            Vertex::Se2(_) => (
                problem.add_parameter_block(&[0.0; 3], Euclidean::new(3)),
                3,
                1,
            ),
            Vertex::Se3(_) => (
                problem
                    .add_parameter_block(&pose_to_params(&Isometry3::identity()), Se3::default()),
                6,
                3,
            ),
        };
        let origin = origin.map_err(build)?;
        problem.set_constant(origin).map_err(build)?;
        let mut information = vec![0.0; dim * dim];
        for i in 0..dim {
            let sigma = if i < dim - rotations {
                sigma_t
            } else {
                sigma_r
            };
            information[i * dim + i] = 1.0 / (sigma * sigma);
        }
        let edge = Edge {
            from: anchor,
            to: anchor,
            measured: self.vertices[anchor],
            information,
            line: None,
        };
        Ok((edge, origin))
    }

    /// χ² against its degrees of freedom: with the information matrices right, χ² ~ χ²(dof);
    /// far above, the noise is larger than the file says, loop closures are wrong, or the fit
    /// ended in another minimum.
    fn chi2_warning(&self, chi2: f64, init: GraphInit) -> Option<String> {
        let dim = if self.is_3d() { 6 } else { 3 };
        let dof = (dim * self.edges.len()).saturating_sub(dim * (self.vertices.len() - 1));
        if dof == 0 {
            return None;
        }
        let ratio = chi2 / dof as f64;
        let p = nlls_solvers::chi2_tail(dof, chi2);
        if p >= 1e-3 {
            return None;
        }
        let start = if init == GraphInit::Chordal {
            ""
        } else {
            "; a start far from the optimum (drifting odometry) can also end here: try the \
             chordal start (--init chordal)"
        };
        Some(format!(
            "χ² = {chi2:.1} on {dof} degrees of freedom ({ratio:.2} per degree, p = {p:.1e}): the \
             edges disagree beyond their information matrices; look at the flagged edges, or \
             fit with a robust loss for loop closures{start}"
        ))
    }

    /// What the edges leave free, named by the vertices that lead each direction.
    fn free_directions_warning(
        &self,
        conditioning: &nlls_solvers::BlockConditioning,
        blocks: &[ParameterBlockId],
        gauge_free: bool,
    ) -> String {
        let dim = if self.is_3d() { 6 } else { 3 };
        let names: Vec<String> = conditioning
            .null_directions
            .iter()
            .take(dim)
            .map(|d| {
                let v = blocks.iter().position(|b| *b == d.leading.0).unwrap_or(0);
                format!(
                    "one led by vertex {} (coordinate {}) moving {} pose(s)",
                    self.ids[v],
                    d.leading.1,
                    d.blocks.len()
                )
            })
            .collect();
        let disconnected = self.connected_to_anchor().iter().filter(|c| !**c).count();
        let mut causes = Vec::new();
        if gauge_free {
            causes.push(
                "no pose is held and none has a prior, so the graph's pose as a whole is free \
                 (a gauge): hold the first pose or give it a prior"
                    .to_string(),
            );
        }
        if disconnected > 0 {
            causes.push(format!(
                "{disconnected} vertex(es) no path of edges joins to the held pose: each part \
                 of the graph needs its own anchor"
            ));
        }
        if causes.is_empty() {
            causes.push("the edges leave some poses undetermined".into());
        }
        let cause = causes.join("; ");
        format!(
            "{} direction(s) the edges do not determine (rank {} of {}): {cause}; {}",
            conditioning.null_directions.len(),
            conditioning.rank,
            conditioning.unknowns,
            names.join(", ")
        )
    }

    /// A fit error naming edge `k`, its vertices and its line.
    fn edge_error(&self, k: usize, err: &dyn std::fmt::Display) -> FitError {
        let e = &self.edges[k];
        let at = e.line.map_or(String::new(), |l| format!(" (line {l})"));
        let mut d = crate::io::DataError::new(format!(
            "edge {k}{at}, {} → {}: {err}",
            self.ids[e.from], self.ids[e.to]
        ));
        d.file = self.file.clone();
        d.line = e.line;
        FitError::Data(d)
    }
}
