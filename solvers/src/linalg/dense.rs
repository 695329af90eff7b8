//! The linearized model at the current point and its (damped) step, on faer.
//!
//! Two ways to the same model `½‖J δ + r‖²`:
//! - QR: factor `J P = Q R` with column pivoting once per linearization (P moves the column of
//!   largest remaining norm forward, so `R`'s diagonal falls and a dependent column lands last,
//!   as in MINPACK's `qrfac`), then `Qᵀr`; a damped step solves
//!   `min ‖[R; √μ (PᵀDP)^½] z + [Qᵀr; 0]‖`, `δ = P z`, with a second, `2n × (n+1)` QR
//!   (MINPACK's way), so the conditioning of `J` is never squared.
//! - Cholesky: `JᵀJ` and `Jᵀr` accumulated block by block; `(JᵀJ + μ D) δ = −Jᵀr`.
//!
//! Buffers are allocated once per solve; nothing is allocated per iteration. `JᵀJ` is never
//! inverted to solve.

use crate::eval::pass::Pass;
use crate::{EvalError, LinearSolver};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt;
use faer::linalg::householder;
use faer::linalg::qr::col_pivoting::factor as col_piv_qr;
use faer::linalg::qr::no_pivoting::factor as qr;
use faer::{Conj, MatMut, MatRef, Par};

/// The step could not be solved: the damped system is singular to working precision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Singular;

pub(crate) struct LinearModel {
    pub(crate) kind: LinearSolver,
    m: usize,
    n: usize,
    /// `JᵀJ`, row-major, full.
    pub(crate) h: Vec<f64>,
    /// `Jᵀr`.
    pub(crate) g: Vec<f64>,
    /// QR path: `[J | r]` column-major; `J` is factored in place, `r` becomes `Qᵀr`.
    jr: Vec<f64>,
    /// QR path: a copy of `J` (column-major) for `J v`, kept only for geodesic acceleration.
    j_copy: Option<Vec<f64>>,
    /// QR path: `R` (n×n, column-major, upper) and `Qᵀr`, in pivoted order: column `a` of
    /// `R` belongs to the unknown `perm[a]`.
    pub(crate) r: Vec<f64>,
    pub(crate) qtr: Vec<f64>,
    /// QR path: the column permutation `P` and its inverse.
    pub(crate) perm: Vec<usize>,
    perm_inv: Vec<usize>,
    /// QR path: the step in pivoted order.
    z: Vec<f64>,
    q_coeff: Vec<f64>,
    work: Vec<f64>,
    work_q: Vec<f64>,
    chol: Vec<f64>,
    mem: MemBuffer,
}

impl LinearModel {
    pub(crate) fn new(kind: LinearSolver, m: usize, n: usize, keep_jacobian: bool) -> Self {
        let (jr, q_coeff, bs) = if kind == LinearSolver::DenseQr {
            // Unblocked Householder for the tall, narrow `[J | r]` of a calibration problem:
            // faster than faer's recommended block size there (ver.2 with dual numbers, 1000
            // poses, `--linear-solver qr`: 4.6 → 4.2 ms for the whole solve).
            let bs = if n < 32 {
                1
            } else {
                qr::recommended_block_size::<f64>(m, n)
            };
            (vec![0.0; m * (n + 1)], vec![0.0; bs * m.min(n).max(1)], bs)
        } else {
            (Vec::new(), Vec::new(), 1)
        };
        let bs2 = qr::recommended_block_size::<f64>(2 * n, n + 1);
        let req = StackReq::any_of(&[
            col_piv_qr::qr_in_place_scratch::<usize, f64>(m, n, bs, Par::Seq, Default::default()),
            householder::apply_block_householder_sequence_transpose_on_the_left_in_place_scratch::<
                f64,
            >(m, bs, 1),
            qr::qr_in_place_scratch::<f64>(2 * n, n + 1, bs2, Par::Seq, Default::default()),
            llt::factor::cholesky_in_place_scratch::<f64>(n, Par::Seq, Default::default()),
            llt::solve::solve_in_place_scratch::<f64>(n, 1, Par::Seq),
        ]);
        Self {
            kind,
            m,
            n,
            h: vec![0.0; n * n],
            g: vec![0.0; n],
            jr,
            j_copy: (keep_jacobian && kind == LinearSolver::DenseQr).then(|| vec![0.0; m * n]),
            r: vec![0.0; n * n],
            qtr: vec![0.0; n],
            perm: (0..n).collect(),
            perm_inv: (0..n).collect(),
            z: vec![0.0; n],
            q_coeff,
            work: vec![0.0; 2 * n * (n + 1)],
            work_q: vec![0.0; bs2 * (2 * n).min(n + 1)],
            chol: vec![0.0; n * n],
            mem: MemBuffer::new(req),
        }
    }

    /// Linearizes at `x`: fills `JᵀJ`, `Jᵀr` (and the QR factors) and every block's raw
    /// `‖r_i‖²`; returns the cost.
    pub(crate) fn linearize(
        &mut self,
        pass: &mut dyn Pass,
        x: &[f64],
        squared_norms: &mut [f64],
    ) -> Result<f64, EvalError> {
        let (m, n) = (self.m, self.n);
        match self.kind {
            LinearSolver::DenseQr => {
                let cost = pass.stacked(x, &mut self.jr, squared_norms)?;
                if let Some(copy) = &mut self.j_copy {
                    copy.copy_from_slice(&self.jr[..m * n]);
                }
                let k = m.min(n);
                let bs = self.q_coeff.len() / k.max(1);
                let (j, r) = self.jr.split_at_mut(m * n);
                if k > 0 {
                    let a = MatMut::from_column_major_slice_mut(j, m, n);
                    let q = MatMut::from_column_major_slice_mut(&mut self.q_coeff, bs, k);
                    col_piv_qr::qr_in_place(
                        a,
                        q,
                        &mut self.perm,
                        &mut self.perm_inv,
                        Par::Seq,
                        MemStack::new(&mut self.mem),
                        Default::default(),
                    );
                    // r ← Qᵀr with the Householder reflectors below R's diagonal.
                    householder::apply_block_householder_sequence_transpose_on_the_left_in_place_with_conj(
                        MatRef::from_column_major_slice(j, m, n).subcols(0, k),
                        MatRef::from_column_major_slice(&self.q_coeff, bs, k),
                        Conj::No,
                        MatMut::from_column_major_slice_mut(r, m, 1),
                        Par::Seq,
                        MemStack::new(&mut self.mem),
                    );
                }
                // R is the top n×n of the factored J, Qᵀr the top of the transformed r.
                for c in 0..n {
                    for row in 0..n {
                        self.r[c * n + row] = if row <= c && row < m {
                            j[c * m + row]
                        } else {
                            0.0
                        };
                    }
                    self.qtr[c] = if c < m { r[c] } else { 0.0 };
                }
                // JᵀJ = P RᵀR Pᵀ, Jᵀr = P RᵀQᵀr, in the unknowns' own order.
                let p = &self.perm;
                for a in 0..n {
                    for b in 0..n {
                        let k = a.min(b);
                        self.h[p[a] * n + p[b]] =
                            (0..=k).map(|i| self.r[a * n + i] * self.r[b * n + i]).sum();
                    }
                    self.g[p[a]] = (0..=a).map(|i| self.r[a * n + i] * self.qtr[i]).sum();
                }
                Ok(cost)
            }
            _ => pass.normal_equations(x, &mut self.h, &mut self.g, squared_norms),
        }
    }

    /// `diag(JᵀJ)`.
    pub(crate) fn diagonal(&self, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.h[i * self.n + i];
        }
    }

    /// Solves `(JᵀJ + μ diag(d)) δ = −Jᵀr` (least-squares form on the QR path).
    pub(crate) fn solve(&mut self, mu: f64, d: &[f64], step: &mut [f64]) -> Result<(), Singular> {
        let n = self.n;
        match self.kind {
            LinearSolver::DenseQr => {
                let z = &mut self.z;
                if mu == 0.0 {
                    for (s, q) in z.iter_mut().zip(&self.qtr) {
                        *s = -q;
                    }
                    back_substitute(&self.r, n, n, z)?;
                } else {
                    // [R  Qᵀr; √(μ PᵀDP) 0], 2n × (n+1) column-major.
                    let rows = 2 * n;
                    self.work.fill(0.0);
                    for c in 0..n {
                        for row in 0..=c {
                            self.work[c * rows + row] = self.r[c * n + row];
                        }
                        self.work[c * rows + n + c] = (mu * d[self.perm[c]]).sqrt();
                        self.work[n * rows + c] = self.qtr[c];
                    }
                    let bs = self.work_q.len() / rows.min(n + 1);
                    let a = MatMut::from_column_major_slice_mut(&mut self.work, rows, n + 1);
                    let q =
                        MatMut::from_column_major_slice_mut(&mut self.work_q, bs, rows.min(n + 1));
                    qr::qr_in_place(
                        a,
                        q,
                        Par::Seq,
                        MemStack::new(&mut self.mem),
                        Default::default(),
                    );
                    for (i, s) in z.iter_mut().enumerate() {
                        *s = -self.work[n * rows + i];
                    }
                    back_substitute(&self.work, rows, n, z)?;
                }
                for (a, &za) in z.iter().enumerate() {
                    step[self.perm[a]] = za;
                }
            }
            _ => {
                let g = std::mem::take(&mut self.g);
                let r = self.solve_normal(mu, d, &g, step);
                self.g = g;
                r?;
            }
        }
        if step.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(Singular)
        }
    }

    /// Solves `(JᵀJ + μ diag(d)) out = −rhs` by Cholesky of the normal equations.
    pub(crate) fn solve_normal(
        &mut self,
        mu: f64,
        d: &[f64],
        rhs: &[f64],
        out: &mut [f64],
    ) -> Result<(), Singular> {
        let n = self.n;
        for a in 0..n {
            for b in 0..n {
                self.chol[b * n + a] = self.h[a * n + b];
            }
            self.chol[a * n + a] += mu * d[a];
        }
        let l = MatMut::from_column_major_slice_mut(&mut self.chol, n, n);
        llt::factor::cholesky_in_place(
            l,
            Default::default(),
            Par::Seq,
            MemStack::new(&mut self.mem),
            Default::default(),
        )
        .map_err(|_| Singular)?;
        // A pivot L_ii² that is rounding noise next to the diagonal A_ii it came from means a
        // singular matrix that happened to factor: the step would be noise.
        for a in 0..n {
            let diag = self.h[a * n + a] + mu * d[a];
            let pivot = self.chol[a * n + a] * self.chol[a * n + a];
            if !(pivot > 16.0 * n as f64 * f64::EPSILON * diag) {
                return Err(Singular);
            }
        }
        for (o, g) in out.iter_mut().zip(rhs) {
            *o = -g;
        }
        let l = MatRef::from_column_major_slice(&self.chol, n, n);
        let x = MatMut::from_column_major_slice_mut(out, n, 1);
        llt::solve::solve_in_place(l, x, Par::Seq, MemStack::new(&mut self.mem));
        if out.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(Singular)
        }
    }

    /// Decrease of the model cost for step δ: `½‖r‖² − ½‖r + Jδ‖²`. On the QR path it is
    /// `½‖Qᵀr‖² − ½‖Qᵀr + Rδ‖² = −(Rδ)ᵀ(Qᵀr + ½Rδ)`, from the factor itself (as MINPACK
    /// does), not from `JᵀJ = RᵀR`, whose rounding squares the condition number; otherwise
    /// `−gᵀδ − ½ δᵀJᵀJδ`.
    pub(crate) fn predicted_reduction(&self, step: &[f64]) -> f64 {
        let n = self.n;
        if self.kind == LinearSolver::DenseQr {
            // R is column-major upper triangular in pivoted order: z = Pᵀδ, z_c = δ_perm[c],
            // (Rz)_i = Σ_{c ≥ i} R[i, c] z_c.
            let mut reduction = 0.0;
            for i in 0..n {
                let w: f64 = (i..n).map(|c| self.r[c * n + i] * step[self.perm[c]]).sum();
                reduction -= w * (self.qtr[i] + 0.5 * w);
            }
            return reduction;
        }
        let mut quad = 0.0;
        for a in 0..n {
            let row: f64 = (0..n).map(|b| self.h[a * n + b] * step[b]).sum();
            quad += step[a] * row;
        }
        let lin: f64 = self.g.iter().zip(step).map(|(g, s)| g * s).sum();
        -lin - 0.5 * quad
    }

    /// `J v` into `out` (QR path with a kept Jacobian only).
    pub(crate) fn jacobian_times(&self, v: &[f64], out: &mut [f64]) -> bool {
        let Some(j) = &self.j_copy else { return false };
        out.fill(0.0);
        for (c, vc) in v.iter().enumerate() {
            for (o, jc) in out.iter_mut().zip(&j[c * self.m..(c + 1) * self.m]) {
                *o += jc * vc;
            }
        }
        true
    }

    /// `Jᵀ w` into `out` (QR path with a kept Jacobian only).
    pub(crate) fn jacobian_transpose_times(&self, w: &[f64], out: &mut [f64]) -> bool {
        let Some(j) = &self.j_copy else { return false };
        for (c, o) in out.iter_mut().enumerate() {
            *o = j[c * self.m..(c + 1) * self.m]
                .iter()
                .zip(w)
                .map(|(a, b)| a * b)
                .sum();
        }
        true
    }

    /// Whether `J v` products are available.
    pub(crate) fn has_jacobian(&self) -> bool {
        self.j_copy.is_some()
    }
}

/// Solves `U x = b` in place for the upper-triangular top n×n of a column-major matrix with
/// leading dimension `ld`; a zero or negligible pivot is [`Singular`].
fn back_substitute(u: &[f64], ld: usize, n: usize, x: &mut [f64]) -> Result<(), Singular> {
    let max_pivot = (0..n).map(|i| u[i * ld + i].abs()).fold(0.0, f64::max);
    let tiny = max_pivot * f64::EPSILON * n as f64;
    for i in (0..n).rev() {
        let pivot = u[i * ld + i];
        if !(pivot.abs() > tiny) {
            return Err(Singular);
        }
        let mut s = x[i];
        for c in i + 1..n {
            s -= u[c * ld + i] * x[c];
        }
        x[i] = s / pivot;
    }
    Ok(())
}
