//! What the data leave undetermined, at any size: the numerical rank of `JᵀJ` and a basis of
//! its null space from one sparse factorization (the dense analysis of a
//! [`Solution`](crate::Solution) stops at [`DENSE_ANALYSIS_MAX`](crate::DENSE_ANALYSIS_MAX)
//! unknowns). A gauge left free — a pose graph with no pose held, a scene with no scale — is
//! named by the blocks it moves, not solved silently.

use crate::blocks::layout::Layout;
use crate::blocks::problem::{BlockProblem, ParameterBlockId};
use crate::eval::block_evaluator::BlockPass;
use crate::linalg::schur::{SchurModel, Storage};
use crate::{Error, SparseOrdering};
use std::sync::Arc;

/// The rank of `JᵀJ` at the current values and the directions it leaves free.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockConditioning {
    /// Free tangent coordinates.
    pub unknowns: usize,
    /// Numerical rank: `unknowns` less the null directions.
    pub rank: usize,
    /// A basis of the null space, one direction per missing rank.
    pub null_directions: Vec<NullDirection>,
    /// `√(JᵀJ)ᵢᵢ` per free tangent coordinate (the order of [`NullDirection::vector`]): how
    /// much a unit move of each alone changes the residuals. A direction weighed by them says
    /// which unknowns trade whatever their units.
    pub column_norms: Vec<f64>,
}

impl BlockConditioning {
    /// Whether the data determine every free unknown.
    pub fn is_full_rank(&self) -> bool {
        self.null_directions.is_empty()
    }
}

/// One direction the data do not determine.
#[derive(Debug, Clone, PartialEq)]
pub struct NullDirection {
    /// Unit length, over the free tangent coordinates (the free blocks in the order they were
    /// added, each in its tangent coordinates).
    pub vector: Vec<f64>,
    /// The block and tangent coordinate that lead it: the basis is reduced, each direction
    /// has a leading coordinate at which the others are zero (to rounding).
    pub leading: (ParameterBlockId, usize),
    /// The share of `‖vector‖² = 1` in each block it moves (shares of at least 1e-9),
    /// largest first.
    pub blocks: Vec<(ParameterBlockId, f64)>,
}

impl BlockProblem {
    /// The numerical rank of `JᵀJ` at the current values (usually right after a solve) and a
    /// basis of what it leaves free, at any size: `JᵀJ` scaled to a unit diagonal is factored
    /// by a sparse Cholesky whose pivots at rounding level (`16 ε n`) are replaced; each such
    /// pivot gives one null direction, its column's combination of the columns eliminated
    /// before it. Under a robust loss, `JᵀJ` is the one the solver uses.
    ///
    /// ```
    /// use nlls_solvers::{AutoDiff, BlockProblem, Euclidean, EvalError, Residual, Scalar};
    /// /// A measured difference `b − a`: it says nothing about where both are together.
    /// struct Difference(f64);
    /// impl Residual for Difference {
    ///     fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
    ///         r[0] = b[1][0] - b[0][0] - self.0;
    ///         Ok(())
    ///     }
    /// }
    /// let mut p = BlockProblem::new();
    /// let x: Vec<_> = (0..4).map(|_| p.add_parameter_block(&[0.0], Euclidean::new(1)).unwrap()).collect();
    /// for k in 0..3 {
    ///     p.add_residual_block(AutoDiff::<_, 1, 2>::new(Difference(1.0)), &[x[k], x[k + 1]]).unwrap();
    /// }
    /// let c = p.conditioning().unwrap();
    /// assert_eq!((c.unknowns, c.rank), (4, 3));
    /// // The free direction moves every block alike.
    /// assert!(c.null_directions[0].vector.iter().all(|v| (v.abs() - 0.5).abs() < 1e-12));
    /// // The end blocks are in one difference each, the inner ones in two.
    /// let s2 = 2f64.sqrt();
    /// assert!(c.column_norms.iter().zip([1.0, s2, s2, 1.0]).all(|(a, b)| (a - b).abs() < 1e-12));
    /// p.set_constant(x[0]).unwrap();
    /// assert!(p.conditioning().unwrap().is_full_rank());
    /// ```
    ///
    /// # Errors
    /// A residual that cannot be evaluated at the current values, or a factorization that
    /// fails even with its small pivots replaced.
    pub fn conditioning(&self) -> Result<BlockConditioning, Error> {
        let layout = Arc::new(Layout::new(self));
        let n = layout.n;
        if n == 0 {
            return Ok(BlockConditioning {
                unknowns: 0,
                rank: 0,
                null_directions: Vec::new(),
                column_norms: Vec::new(),
            });
        }
        let mut model =
            SchurModel::new(layout.clone(), &[], Storage::Sparse(SparseOrdering::Amd), 1)
                .map_err(Error::LinearAlgebra)?;
        let mut pass = BlockPass::new(self, layout.clone(), 1);
        let x: Vec<f64> = self
            .parameters
            .iter()
            .flat_map(|p| p.values.iter().copied())
            .collect();
        let mut norms = vec![0.0; self.residuals.len()];
        model
            .linearize(&mut pass, &x, &mut norms)
            .map_err(Error::InitialEvaluation)?;
        drop(pass);
        let mut diagonal = vec![0.0; n];
        model.diagonal(&mut diagonal);
        let directions = model.normal_null_space().map_err(Error::LinearAlgebra)?;
        let free: Vec<(ParameterBlockId, std::ops::Range<usize>)> = (0..self.parameters.len())
            .filter_map(|p| {
                let t = layout.tangent[p].clone()?;
                Some((self.parameter_block(p)?, t))
            })
            .collect();
        let null_directions = directions
            .into_iter()
            .map(|vector| {
                let lead = (0..n).fold(0, |b, i| {
                    if vector[i].abs() > vector[b].abs() {
                        i
                    } else {
                        b
                    }
                });
                let mut blocks: Vec<(ParameterBlockId, f64)> = free
                    .iter()
                    .map(|(id, t)| (*id, vector[t.clone()].iter().map(|v| v * v).sum::<f64>()))
                    .filter(|&(_, s)| s >= 1e-9)
                    .collect();
                blocks.sort_by(|a, b| b.1.total_cmp(&a.1));
                let (id, t) = free
                    .iter()
                    .find(|(_, t)| t.contains(&lead))
                    .expect("every free coordinate lies in a free block");
                NullDirection {
                    leading: (*id, lead - t.start),
                    vector,
                    blocks,
                }
            })
            .collect::<Vec<_>>();
        Ok(BlockConditioning {
            unknowns: n,
            rank: n - null_directions.len(),
            null_directions,
            column_norms: diagonal.iter().map(|d| d.max(0.0).sqrt()).collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{AutoDiff, Euclidean, EvalError, Residual, Scalar};

    /// A rotation-free 3-D "pose graph": measured differences `x_b − x_a`, weighted by `w`
    /// (blocks of 3: the supernodal factorization, whose dense kernels leave a null pivot at
    /// rounding level rather than replace it).
    struct Difference {
        measured: [f64; 3],
        w: f64,
    }
    impl Residual for Difference {
        fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
            for k in 0..3 {
                r[k] = (b[1][k] - b[0][k] - self.measured[k]) * self.w;
            }
            Ok(())
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(12))]
        /// Blocks in `parts` chains, joined at random within each part, none held: the null
        /// space is one 3-D translation per part. Each direction found has `vᵀ JᵀJ v ≈ 0`
        /// relative to `JᵀJ`'s scale, and the directions are independent.
        #[test]
        fn null_directions_are_null_and_one_per_free_translation(
            parts in 1usize..4,
            size in 20usize..120,
            seed in 0u64..1000,
        ) {
            let mut p = BlockProblem::new();
            let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            let mut next = || {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (state >> 11) as f64 / (1u64 << 53) as f64
            };
            let mut blocks = Vec::new();
            for part in 0..parts {
                let first = blocks.len();
                for k in 0..size {
                    blocks.push(p.add_parameter_block(&[k as f64, part as f64, 0.0], Euclidean::new(3)).unwrap());
                    if k > 0 {
                        let (a, b) = (blocks[first + k - 1], blocks[first + k]);
                        let w = 0.1 + 10.0 * next();
                        p.add_residual_block(AutoDiff::<_, 3, 6>::new(Difference { measured: [1.0, 0.0, 0.0], w }), &[a, b]).unwrap();
                    }
                }
                for _ in 0..size / 4 {
                    let a = first + (next() * size as f64) as usize % size;
                    let b = first + (next() * size as f64) as usize % size;
                    if a != b {
                        p.add_residual_block(AutoDiff::<_, 3, 6>::new(Difference { measured: [0.3, 0.1, -0.2], w: 1.0 + next() }), &[blocks[a], blocks[b]]).unwrap();
                    }
                }
            }
            let c = p.conditioning().unwrap();
            proptest::prop_assert_eq!(c.null_directions.len(), 3 * parts);
            proptest::prop_assert_eq!(c.rank, c.unknowns - 3 * parts);
            // vᵀ H v from the dense normal matrix.
            let layout = Arc::new(Layout::new(&p));
            let mut model = SchurModel::new(layout.clone(), &[], Storage::Dense, 1).unwrap();
            let mut pass = BlockPass::new(&p, layout.clone(), 1);
            let x: Vec<f64> = p.parameters.iter().flat_map(|q| q.values.iter().copied()).collect();
            let mut norms = vec![0.0; p.residuals.len()];
            model.linearize(&mut pass, &x, &mut norms).unwrap();
            drop(pass);
            let n = layout.n;
            let h = model.dense_normal_matrix();
            let scale = (0..n).map(|i| h[i * n + i]).fold(0.0, f64::max);
            for d in &c.null_directions {
                let v = &d.vector;
                let mut q = 0.0;
                for i in 0..n {
                    for j in 0..n {
                        q += v[i] * h[i * n + j] * v[j];
                    }
                }
                proptest::prop_assert!(q.abs() < 1e-10 * scale, "vᵀHv {q} against {scale}");
                // Each moves one part only, every block of it.
                proptest::prop_assert_eq!(d.blocks.len(), size);
            }
            // Independent: the Gram matrix is well conditioned (a reduced basis).
            let k = c.null_directions.len();
            let gram = nalgebra::DMatrix::from_fn(k, k, |a, b| {
                c.null_directions[a].vector.iter().zip(&c.null_directions[b].vector).map(|(x, y)| x * y).sum::<f64>()
            });
            let s = gram.singular_values();
            proptest::prop_assert!(s.min() > 1e-3 * s.max(), "{s}");
        }
    }
}
