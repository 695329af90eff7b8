//! Sparse Cholesky `A = LLᵀ` of a symmetric positive definite matrix on faer: the pattern and
//! its fill-reducing (AMD) symbolic factorization found once, the numeric factorization redone
//! for new values on the same pattern.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering,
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
    /// The pattern of the lower triangle (`col_ptr`, sorted `row_idx`, every diagonal present).
    pub(crate) fn new(n: usize, col_ptr: Vec<usize>, row_idx: Vec<usize>) -> Result<Self, String> {
        let pattern = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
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
