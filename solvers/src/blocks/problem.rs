//! The block problem: parameter blocks, residual blocks over subsets of them, and what the
//! user can set on each (Ceres' `Problem`).

use super::cost::Cost;
use super::dyn_manifold::{Boxed, DynManifold};
use crate::{BuildError, Loss, Manifold};
use std::sync::atomic::{AtomicU64, Ordering};

/// Handle of a parameter block, returned by [`BlockProblem::add_parameter_block`]; read the
/// block back with [`BlockProblem::values`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ParameterBlockId {
    problem: u64,
    index: usize,
}

impl ParameterBlockId {
    /// The block's position in the order of addition (0-based).
    pub fn index(&self) -> usize {
        self.index
    }
}

/// Handle of a residual block, returned by [`BlockProblem::add_residual_block`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ResidualBlockId {
    problem: u64,
    index: usize,
}

impl ResidualBlockId {
    /// The block's position in the order of addition (0-based).
    pub fn index(&self) -> usize {
        self.index
    }
}

/// How a residual block's residuals are weighted before the loss: `r ← W r`, `J ← W J`.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Weight {
    /// `W = I`.
    #[default]
    Unit,
    /// `W = I / σ`: every residual has standard deviation σ.
    Sigma(f64),
    /// `W` given row-major (`R × R`): the square root of the information matrix, `WᵀW = Σ⁻¹`
    /// (for a 6-D pose prior with correlated rotation and translation).
    SqrtInformation(Vec<f64>),
    /// The information matrix `Ω = Σ⁻¹` itself, row-major (`R × R`, symmetric positive
    /// definite), as g2o files and most SLAM front ends give it: `W = Lᵀ` from its Cholesky
    /// factor `Ω = L Lᵀ`, so that `‖W r‖² = rᵀ Ω r`. (Taking `L` instead of `Lᵀ` weighs the
    /// residuals by the wrong matrix whenever Ω is not diagonal.) A matrix that is not
    /// symmetric or not positive definite is refused.
    ///
    /// ```
    /// use nlls_solvers::{AutoDiff, BlockProblem, Euclidean, EvalError, Residual, Scalar, Weight};
    /// struct Offset;
    /// impl Residual for Offset {
    ///     fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
    ///         r[0] = b[0][0];
    ///         r[1] = b[0][1];
    ///         Ok(())
    ///     }
    /// }
    /// let mut p = BlockProblem::new();
    /// let x = p.add_parameter_block(&[1.0, 2.0], Euclidean::new(2)).unwrap();
    /// let id = p.add_residual_block(AutoDiff::<_, 2, 2>::new(Offset), &[x]).unwrap();
    /// p.set_weight(id, Weight::Information(vec![4.0, 1.0, 1.0, 2.0])).unwrap();
    /// // ‖W r‖² = rᵀΩr at r = (1, 2): 4 + 2·2 + 2·4.
    /// let (w_r, _) = p.linearize_residual_block(id).unwrap();
    /// assert!((w_r[0] * w_r[0] + w_r[1] * w_r[1] - 16.0).abs() < 1e-12);
    /// assert!(p.set_weight(id, Weight::Information(vec![1.0, 2.0, 2.0, 1.0])).is_err());
    /// ```
    Information(Vec<f64>),
}

pub(crate) struct ParameterBlock {
    pub(crate) values: Vec<f64>,
    pub(crate) manifold: Box<dyn DynManifold>,
    pub(crate) constant: bool,
    /// Whether `x ⊞ δ = x + δ` (bounds allowed).
    pub(crate) euclidean: bool,
    pub(crate) lower: Vec<f64>,
    pub(crate) upper: Vec<f64>,
    /// What messages call it and its tangent coordinates ([`BlockProblem::set_names`]).
    pub(crate) names: Option<(String, Vec<String>)>,
}

pub(crate) struct ResidualBlock {
    pub(crate) cost: Box<dyn Cost>,
    /// Its parameter blocks in the problem's `block_lists`.
    pub(crate) params: std::ops::Range<u32>,
    pub(crate) loss: Loss,
    /// Row-major `R × R`, or none for the identity.
    pub(crate) weight: Option<Box<[f64]>>,
}

/// `W = Lᵀ` (row-major `r × r`) of the information matrix `Ω = L Lᵀ`, so that `WᵀW = Ω`.
fn information_sqrt(omega: &[f64], r: usize) -> Result<Vec<f64>, BuildError> {
    if omega.len() != r * r {
        return Err(BuildError::WrongSize {
            what: "information matrix",
            expected: r * r,
            found: omega.len(),
        });
    }
    if omega.iter().any(|v| !v.is_finite()) {
        return Err(BuildError::NonFinite("the information matrix"));
    }
    let scale = omega.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for i in 0..r {
        for j in 0..i {
            let (a, b) = (omega[i * r + j], omega[j * r + i]);
            if (a - b).abs() > 1e-12 * scale {
                return Err(BuildError::Weight(format!(
                    "the information matrix is not symmetric: entry ({i}, {j}) is {a}, ({j}, {i}) is {b}"
                )));
            }
        }
    }
    let m = nalgebra::DMatrix::from_row_slice(r, r, omega);
    let l = m
        .cholesky()
        .ok_or_else(|| {
            BuildError::Weight("the information matrix is not positive definite".into())
        })?
        .unpack();
    let diag = (0..r).map(|i| l[(i, i)]);
    let (lo, hi) = diag.fold((f64::INFINITY, 0.0f64), |(lo, hi), d| {
        (lo.min(d), hi.max(d))
    });
    if !(lo > 1e-8 * hi) {
        return Err(BuildError::Weight(
            "the information matrix is singular to working precision".into(),
        ));
    }
    // Row-major Lᵀ: entry (i, j) is L(j, i).
    Ok((0..r * r).map(|k| l[(k % r, k / r)]).collect())
}

/// A least-squares problem of many parameter blocks, each residual block a cost over an
/// ordered few of them (Ceres' `Problem`): a camera's intrinsics and one of many view poses, a
/// bundle adjustment's cameras and points.
///
/// Parameter blocks live on any [`Manifold`] (a plain vector, a pose, a unit vector, a
/// [`Subset`](crate::Subset)); residual blocks mix sizes and costs, each with its own
/// [`Loss`] and [`Weight`]. Solve with [`Solver::solve_blocks`](crate::Solver::solve_blocks):
/// the solution is written back into the blocks.
///
/// ```
/// use nlls_solvers::{AutoDiff, BlockProblem, Euclidean, EvalError, LevenbergMarquardt, Residual, Scalar, Solver};
///
/// /// y = a · exp(b · t): the shared (a, b) block and one offset block per series.
/// struct Sample { t: f64, y: f64 }
/// impl Residual for Sample {
///     fn residual<D: Scalar>(&self, p: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
///         r[0] = p[0][0] * (p[0][1] * self.t).exp() + p[1][0] - self.y;
///         Ok(())
///     }
/// }
/// let mut problem = BlockProblem::new();
/// let shape = problem.add_parameter_block(&[1.0, -0.5], Euclidean::new(2)).unwrap();
/// for series in 0..3 {
///     let offset = problem.add_parameter_block(&[0.0], Euclidean::new(1)).unwrap();
///     for i in 0..20 {
///         let t = i as f64 * 0.1;
///         let y = 2.0 * (-1.5 * t).exp() + series as f64;
///         problem.add_residual_block(AutoDiff::<_, 1, 3>::new(Sample { t, y }), &[shape, offset]).unwrap();
///     }
/// }
/// let solution = LevenbergMarquardt::default().solve_blocks(&mut problem).unwrap();
/// assert!(solution.report.is_usable());
/// let ab = problem.values(shape).unwrap();
/// assert!((ab[0] - 2.0).abs() < 1e-8 && (ab[1] + 1.5).abs() < 1e-8);
/// ```
pub struct BlockProblem {
    id: u64,
    pub(crate) parameters: Vec<ParameterBlock>,
    pub(crate) residuals: Vec<ResidualBlock>,
    /// The parameter blocks of every residual block, one list after the other (no allocation
    /// per residual block).
    pub(crate) block_lists: Vec<u32>,
    /// The user's Schur elimination group, if any.
    pub(crate) elimination: Option<Vec<usize>>,
    /// Whether a solve analyses the whole `JᵀJ` densely at the solution (when small enough).
    pub(crate) dense_analysis: bool,
    /// The last solve's inverse normal matrix by its Schur parts (see
    /// [`BlockProblem::covariance`]); dropped by every change to the problem.
    pub(crate) reduced: Option<super::reduced_covariance::ReducedCovariance>,
}

impl Default for BlockProblem {
    fn default() -> Self {
        Self::new()
    }
}

impl std::fmt::Debug for BlockProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BlockProblem")
            .field("parameter_blocks", &self.parameters.len())
            .field("residual_blocks", &self.residuals.len())
            .field("unknowns", &self.num_unknowns())
            .finish()
    }
}

impl BlockProblem {
    /// An empty problem.
    pub fn new() -> Self {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        Self {
            id: NEXT.fetch_add(1, Ordering::Relaxed),
            parameters: Vec::new(),
            residuals: Vec::new(),
            block_lists: Vec::new(),
            elimination: None,
            dense_analysis: true,
            reduced: None,
        }
    }

    /// Whether a solve ends with the dense analysis of the whole `JᵀJ` (rank, conditioning,
    /// the covariance of every unknown) up to [`DENSE_ANALYSIS_MAX`](crate::DENSE_ANALYSIS_MAX)
    /// unknowns: on by default. A caller that asks [`BlockProblem::covariance`] for the blocks
    /// it needs turns it off and saves an eigendecomposition cubic in the unknowns (a third of
    /// the solve time of a 20-view camera calibration, 129 unknowns).
    pub fn set_dense_analysis(&mut self, on: bool) {
        self.dense_analysis = on;
    }

    /// Adds a parameter block with its starting (ambient) values on `manifold`.
    ///
    /// # Errors
    /// [`BuildError::WrongSize`] when `values` is not the manifold's ambient size,
    /// [`BuildError::NonFinite`] for NaN or infinite values.
    pub fn add_parameter_block<M: Manifold + Send + Sync + 'static>(
        &mut self,
        values: &[f64],
        manifold: M,
    ) -> Result<ParameterBlockId, BuildError> {
        self.reduced = None;
        if values.len() != manifold.ambient_size() {
            return Err(BuildError::WrongSize {
                what: "parameter block values",
                expected: manifold.ambient_size(),
                found: values.len(),
            });
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Err(BuildError::NonFinite("a parameter block's value"));
        }
        let manifold: Box<dyn DynManifold> = Box::new(Boxed(manifold));
        let (a, t) = (manifold.ambient_size(), manifold.tangent_size());
        let mut p = vec![0.0; a * t];
        let euclidean = !manifold.plus_jacobian(values, &mut p);
        self.parameters.push(ParameterBlock {
            values: values.to_vec(),
            manifold,
            constant: false,
            euclidean,
            lower: vec![f64::NEG_INFINITY; if euclidean { a } else { 0 }],
            upper: vec![f64::INFINITY; if euclidean { a } else { 0 }],
            names: None,
        });
        Ok(ParameterBlockId {
            problem: self.id,
            index: self.parameters.len() - 1,
        })
    }

    /// Adds a residual block: `cost` over the parameter blocks `params`, in that order, with
    /// the trivial loss and unit weight (change them with [`BlockProblem::set_loss`] and
    /// [`BlockProblem::set_weight`]).
    ///
    /// # Errors
    /// A handle of another problem, an empty or repeated block list, or a cost built for
    /// another tangent size ([`BuildError::CostSize`]).
    pub fn add_residual_block<C: Cost + 'static>(
        &mut self,
        cost: C,
        params: &[ParameterBlockId],
    ) -> Result<ResidualBlockId, BuildError> {
        self.reduced = None;
        if params.is_empty() {
            return Err(BuildError::ParameterList("the list is empty"));
        }
        // The list is checked in place at the end of `block_lists` (no allocation per
        // residual block: a bundle adjustment adds millions) and taken back on an error.
        let start = self.block_lists.len();
        let checked = self.append_block_list(params, cost.tangent_size());
        let range = checked.and_then(|()| {
            u32::try_from(start)
                .ok()
                .zip(u32::try_from(self.block_lists.len()).ok())
                .ok_or(BuildError::ParameterList(
                    "more than 2³² parameter references in all",
                ))
        });
        let range = match range {
            Ok(range) => range,
            Err(e) => {
                self.block_lists.truncate(start);
                return Err(e);
            }
        };
        self.residuals.push(ResidualBlock {
            cost: Box::new(cost),
            params: range.0..range.1,
            loss: Loss::Trivial,
            weight: None,
        });
        Ok(ResidualBlockId {
            problem: self.id,
            index: self.residuals.len() - 1,
        })
    }

    /// Appends the indices of `params` to `block_lists`, checking that each belongs to this
    /// problem, appears once, and that their tangent sizes add up to `expected` (if given).
    fn append_block_list(
        &mut self,
        params: &[ParameterBlockId],
        expected: Option<usize>,
    ) -> Result<(), BuildError> {
        let start = self.block_lists.len();
        let mut found = 0;
        for p in params {
            let i = self.parameter_index(*p)?;
            let stored = u32::try_from(i)
                .map_err(|_| BuildError::ParameterList("more than 2³² parameter blocks"))?;
            if self.block_lists[start..].contains(&stored) {
                return Err(BuildError::ParameterList("a block appears twice"));
            }
            self.block_lists.push(stored);
            found += self.parameters[i].manifold.tangent_size();
        }
        match expected {
            Some(expected) if expected != found => Err(BuildError::CostSize { expected, found }),
            _ => Ok(()),
        }
    }

    /// The robust loss of one residual block.
    pub fn set_loss(&mut self, block: ResidualBlockId, loss: Loss) -> Result<(), BuildError> {
        self.reduced = None;
        loss.validate()
            .map_err(|e| BuildError::Weight(format!("loss: {e}")))?;
        let i = self.residual_index(block)?;
        self.residuals[i].loss = loss;
        Ok(())
    }

    /// The weight of one residual block.
    ///
    /// # Errors
    /// σ not positive and finite, a square-root information matrix of the wrong size, not
    /// finite or singular.
    pub fn set_weight(&mut self, block: ResidualBlockId, weight: Weight) -> Result<(), BuildError> {
        self.reduced = None;
        let i = self.residual_index(block)?;
        let r = self.residuals[i].cost.num_residuals();
        self.residuals[i].weight = match weight {
            Weight::Unit => None,
            Weight::Sigma(s) => {
                if !(s.is_finite() && s > 0.0) {
                    return Err(BuildError::Weight(format!(
                        "σ must be positive and finite, got {s}"
                    )));
                }
                let mut w = vec![0.0; r * r];
                (0..r).for_each(|k| w[k * r + k] = 1.0 / s);
                Some(w.into_boxed_slice())
            }
            Weight::SqrtInformation(w) => {
                if w.len() != r * r {
                    return Err(BuildError::WrongSize {
                        what: "square-root information matrix",
                        expected: r * r,
                        found: w.len(),
                    });
                }
                if w.iter().any(|v| !v.is_finite()) {
                    return Err(BuildError::NonFinite("the square-root information matrix"));
                }
                let m = nalgebra::DMatrix::from_row_slice(r, r, &w);
                let sv = m.singular_values();
                let (max, min) = (sv.max(), sv.min());
                if !(min > 1e-12 * max) {
                    return Err(BuildError::Weight(
                        "the square-root information matrix is singular".into(),
                    ));
                }
                Some(w.into_boxed_slice())
            }
            Weight::Information(omega) => Some(information_sqrt(&omega, r)?.into_boxed_slice()),
        };
        Ok(())
    }

    /// Names a parameter block and its tangent coordinates for the messages that point at
    /// unknowns (a singular `JᵀJ`'s free directions): `"camera 1"` with `["fx", "fy", …]`
    /// reads "camera 1 fx" where an unnamed block reads "parameter block 3, coordinate 0".
    /// `coordinates` is empty (then coordinates are numbered) or one name per tangent
    /// coordinate (the free ones of a [`Subset`](crate::Subset)).
    ///
    /// ```
    /// use nlls_solvers::{BlockProblem, Euclidean};
    /// let mut problem = BlockProblem::new();
    /// let b = problem.add_parameter_block(&[1.0, 2.0], Euclidean::new(2)).unwrap();
    /// problem.set_names(b, "line", &["slope", "offset"]).unwrap();
    /// assert_eq!(problem.coordinate_name(b, 1).as_deref(), Some("line offset"));
    /// assert_eq!(problem.coordinate_name(b, 2), None);
    /// assert!(problem.set_names(b, "line", &["slope"]).is_err());
    /// ```
    ///
    /// # Errors
    /// A handle of another problem, or `coordinates` neither empty nor of the tangent size
    /// ([`BuildError::WrongSize`]).
    pub fn set_names(
        &mut self,
        block: ParameterBlockId,
        name: &str,
        coordinates: &[&str],
    ) -> Result<(), BuildError> {
        let i = self.parameter_index(block)?;
        let t = self.parameters[i].manifold.tangent_size();
        if !coordinates.is_empty() && coordinates.len() != t {
            return Err(BuildError::WrongSize {
                what: "coordinate names",
                expected: t,
                found: coordinates.len(),
            });
        }
        let coordinates = coordinates.iter().map(|c| c.to_string()).collect();
        self.parameters[i].names = Some((name.to_string(), coordinates));
        Ok(())
    }

    /// A tangent coordinate of a block as messages name it ([`BlockProblem::set_names`]);
    /// `None` for a handle of another problem or a coordinate beyond the tangent size.
    pub fn coordinate_name(&self, block: ParameterBlockId, coordinate: usize) -> Option<String> {
        let i = self.parameter_index(block).ok()?;
        (coordinate < self.parameters[i].manifold.tangent_size())
            .then(|| self.name_of(i, coordinate))
    }

    /// [`coordinate_name`](Self::coordinate_name) by block index.
    pub(crate) fn name_of(&self, block: usize, coordinate: usize) -> String {
        match &self.parameters[block].names {
            Some((name, coords)) if coordinate < coords.len() => {
                format!("{name} {}", coords[coordinate])
            }
            Some((name, _)) => format!("{name}, coordinate {coordinate}"),
            None => format!("parameter block {block}, coordinate {coordinate}"),
        }
    }

    /// Holds a parameter block at its current values.
    pub fn set_constant(&mut self, block: ParameterBlockId) -> Result<(), BuildError> {
        self.reduced = None;
        let i = self.parameter_index(block)?;
        self.parameters[i].constant = true;
        Ok(())
    }

    /// Releases a block held by [`BlockProblem::set_constant`].
    pub fn set_variable(&mut self, block: ParameterBlockId) -> Result<(), BuildError> {
        self.reduced = None;
        let i = self.parameter_index(block)?;
        self.parameters[i].constant = false;
        Ok(())
    }

    /// Whether the block is held constant.
    pub fn is_constant(&self, block: ParameterBlockId) -> Result<bool, BuildError> {
        Ok(self.parameters[self.parameter_index(block)?].constant)
    }

    /// Bounds `lower ≤ x[coordinate] ≤ upper` on a plain-vector block (±∞ for none), honoured
    /// by projecting every step onto the box, as Ceres does.
    ///
    /// # Errors
    /// A block on a manifold ([`BuildError::BoundOnManifold`]), a coordinate out of range,
    /// `lower > upper`, NaN, or a current value outside the bounds.
    pub fn set_bounds(
        &mut self,
        block: ParameterBlockId,
        coordinate: usize,
        lower: f64,
        upper: f64,
    ) -> Result<(), BuildError> {
        self.reduced = None;
        let i = self.parameter_index(block)?;
        let p = &mut self.parameters[i];
        if !p.euclidean {
            return Err(BuildError::BoundOnManifold(i));
        }
        let bad = |reason: String| BuildError::Bound {
            block: i,
            coordinate,
            reason,
        };
        if coordinate >= p.values.len() {
            return Err(bad(format!("the block has {} coordinates", p.values.len())));
        }
        if lower.is_nan() || upper.is_nan() || lower > upper {
            return Err(bad(format!(
                "bounds [{lower}, {upper}] are not an interval"
            )));
        }
        let v = p.values[coordinate];
        if !(lower <= v && v <= upper) {
            return Err(bad(format!(
                "the value {v} is outside the bounds [{lower}, {upper}]"
            )));
        }
        p.lower[coordinate] = lower;
        p.upper[coordinate] = upper;
        Ok(())
    }

    /// The current values of a parameter block (the solution after a solve).
    pub fn values(&self, block: ParameterBlockId) -> Result<&[f64], BuildError> {
        Ok(&self.parameters[self.parameter_index(block)?].values)
    }

    /// Sets a parameter block's values (a new start).
    pub fn set_values(
        &mut self,
        block: ParameterBlockId,
        values: &[f64],
    ) -> Result<(), BuildError> {
        self.reduced = None;
        let i = self.parameter_index(block)?;
        let p = &mut self.parameters[i];
        if values.len() != p.values.len() {
            return Err(BuildError::WrongSize {
                what: "parameter block values",
                expected: p.values.len(),
                found: values.len(),
            });
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Err(BuildError::NonFinite("a parameter block's value"));
        }
        p.values.copy_from_slice(values);
        Ok(())
    }

    /// The parameter blocks to eliminate by the Schur complement (Ceres' first elimination
    /// group: points, landmarks, view poses); `None` lets the solver find an independent set.
    ///
    /// # Errors
    /// [`BuildError::NotIndependent`] when two of the blocks share a residual block.
    pub fn set_elimination_group(
        &mut self,
        group: Option<&[ParameterBlockId]>,
    ) -> Result<(), BuildError> {
        self.reduced = None;
        let Some(group) = group else {
            self.elimination = None;
            return Ok(());
        };
        let mut member = vec![false; self.parameters.len()];
        let mut indices = Vec::with_capacity(group.len());
        for p in group {
            let i = self.parameter_index(*p)?;
            member[i] = true;
            indices.push(i);
        }
        for r in &self.residuals {
            let mut first = None;
            for p in self.params_of(r) {
                if member[p] {
                    if let Some(q) = first {
                        return Err(BuildError::NotIndependent(q, p));
                    }
                    first = Some(p);
                }
            }
        }
        self.elimination = Some(indices);
        Ok(())
    }

    /// Number of parameter blocks.
    pub fn num_parameter_blocks(&self) -> usize {
        self.parameters.len()
    }

    /// Number of residual blocks.
    pub fn num_residual_blocks(&self) -> usize {
        self.residuals.len()
    }

    /// Number of residuals (all blocks).
    pub fn num_residuals(&self) -> usize {
        self.residuals.iter().map(|r| r.cost.num_residuals()).sum()
    }

    /// Number of unknowns: the tangent sizes of the blocks not held constant.
    pub fn num_unknowns(&self) -> usize {
        self.parameters
            .iter()
            .filter(|p| !p.constant)
            .map(|p| p.manifold.tangent_size())
            .sum()
    }

    /// Tangent size of a parameter block.
    pub fn tangent_size(&self, block: ParameterBlockId) -> Result<usize, BuildError> {
        Ok(self.parameters[self.parameter_index(block)?]
            .manifold
            .tangent_size())
    }

    /// The handle of the `index`-th parameter block.
    pub fn parameter_block(&self, index: usize) -> Option<ParameterBlockId> {
        (index < self.parameters.len()).then_some(ParameterBlockId {
            problem: self.id,
            index,
        })
    }

    /// The handle of the `index`-th residual block.
    pub fn residual_block(&self, index: usize) -> Option<ResidualBlockId> {
        (index < self.residuals.len()).then_some(ResidualBlockId {
            problem: self.id,
            index,
        })
    }

    /// The parameter blocks of residual block `r`.
    pub(crate) fn params_of(
        &self,
        r: &ResidualBlock,
    ) -> impl ExactSizeIterator<Item = usize> + Clone + '_ {
        self.block_lists[r.params.start as usize..r.params.end as usize]
            .iter()
            .map(|&p| p as usize)
    }

    pub(crate) fn parameter_index(&self, p: ParameterBlockId) -> Result<usize, BuildError> {
        if p.problem != self.id || p.index >= self.parameters.len() {
            return Err(BuildError::UnknownParameterBlock(p.index));
        }
        Ok(p.index)
    }

    pub(crate) fn residual_index(&self, r: ResidualBlockId) -> Result<usize, BuildError> {
        if r.problem != self.id || r.index >= self.residuals.len() {
            return Err(BuildError::UnknownResidualBlock(r.index));
        }
        Ok(r.index)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{AutoDiff, Euclidean, EvalError, Residual, Scalar};

    struct Sum;
    impl Residual for Sum {
        fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
            r[0] = b
                .iter()
                .flat_map(|p| p.iter())
                .fold(D::from(0.0), |s, &v| s + v);
            Ok(())
        }
    }

    #[test]
    fn a_refused_residual_block_leaves_no_parameter_references_behind() {
        let mut p = BlockProblem::new();
        let a = p.add_parameter_block(&[1.0], Euclidean::new(1)).unwrap();
        let b = p
            .add_parameter_block(&[2.0, 3.0], Euclidean::new(2))
            .unwrap();
        let foreign = BlockProblem::new()
            .add_parameter_block(&[1.0], Euclidean::new(1))
            .unwrap();
        p.add_residual_block(AutoDiff::<_, 1, 3>::new(Sum), &[a, b])
            .unwrap();
        // Refused after some of each list was appended: a repeat, a foreign block, a size.
        for list in [&[b, a, b][..], &[b, foreign], &[a, b, a], &[b]] {
            assert!(
                p.add_residual_block(AutoDiff::<_, 1, 3>::new(Sum), list)
                    .is_err()
            );
        }
        p.add_residual_block(AutoDiff::<_, 1, 3>::new(Sum), &[b, a])
            .unwrap();
        assert_eq!(p.block_lists, [0, 1, 1, 0]);
        assert_eq!(p.residuals.len(), 2);
        assert_eq!(p.residuals[1].params, 2..4);
    }
}
