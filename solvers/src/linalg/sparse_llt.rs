//! Sparse Cholesky `A = LLᵀ` of a symmetric positive definite matrix on faer: the pattern and
//! its fill-reducing (AMD) symbolic factorization found once, the numeric factorization redone
//! for new values on the same pattern.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};

/// A lower-triangular CSC pattern with its symbolic factorization and buffers.
pub(crate) struct SparseLlt {
    pattern: SymbolicSparseColMat<usize>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    mem: MemBuffer,
    /// The last numeric factorization succeeded.
    factored: bool,
}

impl SparseLlt {
    /// The pattern of the lower triangle (`col_ptr`, sorted `row_idx`, every diagonal
    /// present), ordered by `order` (`order[k]`: the coordinate eliminated `k`-th) or, without
    /// one, by AMD. `supernodal` forces the supernodal factorization: a pattern of dense
    /// blocks has supernodes at least as wide as its blocks, and faer's flop-ratio test, made
    /// for scalar patterns, picks the simplicial one for block patterns it factors three
    /// times slower (a garage-shaped pose graph of 6 × 6 blocks).
    pub(crate) fn new(
        n: usize,
        col_ptr: Vec<usize>,
        row_idx: Vec<usize>,
        order: Option<Vec<usize>>,
        supernodal: bool,
    ) -> Result<Self, String> {
        let pattern = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        let inverse = order.as_ref().map(|o| {
            let mut inv = vec![0usize; n];
            for (k, &i) in o.iter().enumerate() {
                inv[i] = k;
            }
            inv
        });
        let ordering = match (&order, &inverse) {
            (Some(o), Some(inv)) => {
                SymmetricOrdering::Custom(faer::perm::PermRef::new_checked(o, inv, n))
            }
            _ => SymmetricOrdering::Amd,
        };
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Lower,
            ordering,
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: if supernodal {
                    SupernodalThreshold::FORCE_SUPERNODAL
                } else {
                    SupernodalThreshold::AUTO
                },
                ..Default::default()
            },
        )
        .map_err(|e| format!("sparse symbolic Cholesky: {e:?}"))?;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        Ok(Self {
            l_values: vec![0.0; symbolic.len_val()],
            pattern,
            symbolic,
            mem: MemBuffer::new(req),
            factored: false,
        })
    }

    /// The floating-point operations of one numeric factorization (per supernode of `c`
    /// columns and `b` rows below them: `c³/3 + c²b + cb²`; per simplicial column of `b`
    /// entries below the diagonal, `b² + b`).
    pub(crate) fn factor_flops(&self) -> f64 {
        match self.symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => {
                let col_ptr = s.col_ptr();
                (0..col_ptr.len() - 1)
                    .map(|j| {
                        let below = (col_ptr[j + 1] - col_ptr[j]) as f64 - 1.0;
                        below * below + below
                    })
                    .sum()
            }
            SymbolicCholeskyRaw::Supernodal(s) => (0..s.n_supernodes())
                .map(|k| {
                    let c = (s.supernode_end()[k] - s.supernode_begin()[k]) as f64;
                    let b = (s.col_ptr_for_row_idx()[k + 1] - s.col_ptr_for_row_idx()[k]) as f64;
                    c * c * c / 3.0 + c * c * b + c * b * b
                })
                .sum(),
        }
    }

    /// Factors the matrix with these values on the pattern; `false` when not positive definite.
    pub(crate) fn factor(&mut self, values: &[f64]) -> bool {
        let a = SparseColMatRef::new(self.pattern.as_ref(), values);
        self.factored = self
            .symbolic
            .factorize_numeric_llt(
                &mut self.l_values,
                a,
                Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            )
            .is_ok();
        self.factored
    }

    /// Whether every pivot `L_ii²` of the last factorization exceeds `tol · scale_i`, `scale`
    /// in the matrix's own (unpermuted) order. The factorization succeeds on any positive
    /// pivot; a pivot at rounding level of the values the matrix was formed from (a Schur
    /// complement `H − WᵀA⁻¹W` that cancels) means it is singular to working precision.
    pub(crate) fn pivots_exceed(&self, scale: &[f64], tol: f64) -> bool {
        debug_assert!(self.factored);
        let (mut above, mut seen) = (true, 0);
        self.for_each_pivot(|i, l| {
            seen += 1;
            above &= l * l > tol * scale[i];
        });
        above && seen == scale.len()
    }

    /// The null space of the positive semidefinite matrix with these values on the pattern
    /// (`values` are scaled in place): its Jacobi scaling `D A D` (`D = diag(1/√A_ii)`, unit
    /// diagonal) factored with every pivot at most `tol` replaced by a large value (faer's
    /// dynamic regularization). A pivot that small means the column is a combination of the
    /// columns eliminated before it: the regularized factor solves `e_k` at such a pivot `k`
    /// into that combination, `[L₁₁⁻ᵀ l; −1]`, a null vector with its own leading coordinate.
    /// Returned unscaled and of unit length, one per replaced pivot; `Err` when the
    /// factorization fails even so.
    pub(crate) fn null_space(
        &mut self,
        values: &mut [f64],
        diagonal: &[f64],
        tol: f64,
    ) -> Result<Vec<Vec<f64>>, String> {
        // A replaced pivot stands out from the others, which a unit diagonal bounds by 1.
        const REPLACED: f64 = 1e12;
        let scale: Vec<f64> = diagonal
            .iter()
            .map(|&d| if d > 0.0 { 1.0 / d.sqrt() } else { 1.0 })
            .collect();
        let (col_ptr, row_idx) = (self.pattern.col_ptr(), self.pattern.row_idx());
        for j in 0..scale.len() {
            for k in col_ptr[j]..col_ptr[j + 1] {
                values[k] *= scale[row_idx[k]] * scale[j];
            }
        }
        let a = SparseColMatRef::new(self.pattern.as_ref(), values);
        self.symbolic
            .factorize_numeric_llt(
                &mut self.l_values,
                a,
                Side::Lower,
                LltRegularization {
                    dynamic_regularization_delta: REPLACED,
                    dynamic_regularization_epsilon: tol,
                },
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            )
            .map_err(|e| format!("sparse Cholesky of JᵀJ: {e:?}"))?;
        self.factored = true;
        let mut leading = Vec::new();
        // The simplicial factorization replaces such a pivot; the supernodal one's dense
        // kernels may leave it at rounding level instead: either marks a null direction.
        self.for_each_pivot(|i, l| {
            if l * l > 0.5 * REPLACED || !(l * l > tol) {
                leading.push(i);
            }
        });
        let mut directions = Vec::with_capacity(leading.len());
        for i in leading {
            let mut x = vec![0.0; scale.len()];
            x[i] = 1.0;
            self.solve(&mut x);
            for (v, s) in x.iter_mut().zip(&scale) {
                *v *= s;
            }
            let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !(norm > 0.0 && norm.is_finite()) {
                return Err("sparse Cholesky of JᵀJ: a null direction is not finite".into());
            }
            x.iter_mut().for_each(|v| *v /= norm);
            directions.push(x);
        }
        Ok(directions)
    }

    /// Calls `f(i, L_ii)` for every pivot of the last factorization, `i` in the matrix's own
    /// (unpermuted) order.
    fn for_each_pivot(&self, mut f: impl FnMut(usize, f64)) {
        let old = |i: usize| match self.symbolic.perm() {
            Some(p) => p.arrays().0[i],
            None => i,
        };
        match self.symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => {
                let (col_ptr, row_idx) = (s.col_ptr(), s.row_idx());
                for j in 0..self.pattern.ncols() {
                    let column = col_ptr[j]..col_ptr[j + 1];
                    if let Some(k) = row_idx[column.clone()].iter().position(|&r| r == j) {
                        f(old(j), self.l_values[column.start + k]);
                    }
                }
            }
            SymbolicCholeskyRaw::Supernodal(s) => {
                for k in 0..s.n_supernodes() {
                    let (begin, end) = (s.supernode_begin()[k], s.supernode_end()[k]);
                    let ncols = end - begin;
                    let below = s.col_ptr_for_row_idx()[k + 1] - s.col_ptr_for_row_idx()[k];
                    let nrows = ncols + below;
                    let values = &self.l_values[s.col_ptr_for_val()[k]..s.col_ptr_for_val()[k + 1]];
                    for j in 0..ncols {
                        f(old(begin + j), values[j * nrows + j]);
                    }
                }
            }
        }
    }

    /// Solves `A x = b` in place with the last factorization.
    pub(crate) fn solve(&mut self, b: &mut [f64]) {
        debug_assert!(self.factored);
        let llt = LltRef::new(&self.symbolic, &self.l_values);
        let n = b.len();
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(b, n, 1),
            Par::Seq,
            MemStack::new(&mut self.mem),
        );
    }
}
