//! The running sums of the modules' fused normal-equation passes.
//!
//! A fused pass (`Problem::normal_equations`) sums a dozen or more products over the rows. Kept
//! as that many scalar variables they do not fit in the registers, and the compiler spills them
//! to the stack and reloads them on every row; one array added to row by row stays in vector
//! registers. Each sum is still taken in row order, so the results are those of the scalars.

/// Adds `row` to `sums`, element by element (`sums` may be longer: the rest is left).
#[inline]
pub(crate) fn add_row<const N: usize>(sums: &mut [f64], row: [f64; N]) {
    for (s, v) in sums.iter_mut().zip(row) {
        *s += v;
    }
}

/// The upper triangle of `a bᵀ` for 3-vectors (xx xy xz yy yz zz): a row's weighted outer
/// product `(w v) vᵀ` in the sums' layout.
#[inline]
pub(crate) fn upper_outer(a: [f64; 3], b: [f64; 3]) -> [f64; 6] {
    [
        a[0] * b[0],
        a[0] * b[1],
        a[0] * b[2],
        a[1] * b[1],
        a[1] * b[2],
        a[2] * b[2],
    ]
}
