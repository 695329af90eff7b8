//! The small dense block products of the normal equations, one family for both problem kinds:
//! a dense problem's `JᵀJ` and `Jᵀr` (each residual block's whole Jacobian is one diagonal
//! block) and the Schur complement's blocks. Loops have constant bounds for the common sizes
//! (1 to 3 residual rows over up to 12 unknowns; 2-row residuals over 3, 4, 6, 8, 9, 12 and 16
//! columns: points, poses, BAL cameras, and the intrinsics of the lens models), and run over
//! contiguous rows for any other size (a custom model's blocks, a pose-graph edge's rows).
//!
//! On x86-64 processors with AVX2 and FMA (detected at run time) the same loops are compiled
//! for those instructions: fused multiply-adds round once instead of twice, so results differ
//! in the last bits from a machine without them, and stay the same for any thread count on a
//! given machine.

/// Whether the fused-multiply-add versions run here.
#[inline]
fn fused() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `R` rows of `T` values `stride` apart from `start` (a block Jacobian's columns), by plain
/// copies: `std::array::from_fn` is not always inlined into the kernels compiled for AVX2,
/// and a call per row costs more than the row's products.
#[inline(always)]
fn rows_of<const R: usize, const T: usize>(
    v: &[f64],
    stride: usize,
    start: usize,
) -> [[f64; T]; R] {
    let mut out = [[0.0; T]; R];
    for (k, row) in out.iter_mut().enumerate() {
        row.copy_from_slice(&v[k * stride + start..k * stride + start + T]);
    }
    out
}

/// The first `T` values of `v`.
#[inline(always)]
fn array_of<const T: usize>(v: &[f64]) -> [f64; T] {
    let mut out = [0.0; T];
    out.copy_from_slice(&v[..T]);
    out
}

/// `acc + a·b`, fused or not.
#[inline(always)]
fn madd<const F: bool>(acc: f64, a: f64, b: f64) -> f64 {
    if F { a.mul_add(b, acc) } else { acc + a * b }
}

#[inline(always)]
fn outer_fixed<const F: bool, const R: usize, const T1: usize, const T2: usize>(
    j: &[f64],
    cols: usize,
    c1: usize,
    c2: usize,
    out: &mut [f64],
) {
    let out = &mut out[..T1 * T2];
    let a: [[f64; T1]; R] = rows_of(j, cols, c1);
    let b: [[f64; T2]; R] = rows_of(j, cols, c2);
    // Each row of `out` is loaded and stored once, the sum over the rows of J in registers.
    for p in 0..T1 {
        let row = &mut out[p * T2..(p + 1) * T2];
        let mut acc: [f64; T2] = array_of(row);
        for k in 0..R {
            for q in 0..T2 {
                acc[q] = madd::<F>(acc[q], a[k][p], b[k][q]);
            }
        }
        row.copy_from_slice(&acc);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn outer_fused<const R: usize, const T1: usize, const T2: usize>(
    j: &[f64],
    cols: usize,
    c1: usize,
    c2: usize,
    out: &mut [f64],
) {
    outer_fixed::<true, R, T1, T2>(j, cols, c1, c2, out)
}

/// [`outer_fixed`] for sizes known only at run time (a custom model's blocks, the rows of a
/// pose-graph edge): each row of `out` is updated a row of `J` at a time, so the inner loop
/// runs over contiguous slices the compiler vectorizes; every entry is summed in the same
/// order (`out`, then row 0, row 1, …) as the fixed sizes sum it.
#[inline(always)]
fn outer_any<const F: bool>(
    j: &[f64],
    rows: usize,
    cols: usize,
    (c1, t1): (usize, usize),
    (c2, t2): (usize, usize),
    out: &mut [f64],
) {
    for (p, row) in out[..t1 * t2].chunks_exact_mut(t2).enumerate() {
        for k in 0..rows {
            let a = j[k * cols + c1 + p];
            let b = &j[k * cols + c2..k * cols + c2 + t2];
            for (o, &y) in row.iter_mut().zip(b) {
                *o = madd::<F>(*o, a, y);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn outer_any_fused(
    j: &[f64],
    rows: usize,
    cols: usize,
    a: (usize, usize),
    b: (usize, usize),
    out: &mut [f64],
) {
    outer_any::<true>(j, rows, cols, a, b, out)
}

/// [`upper_fixed`] for sizes known only at run time, summed as [`outer_any`] sums.
#[inline(always)]
fn upper_any<const F: bool>(
    j: &[f64],
    rows: usize,
    cols: usize,
    (c, t): (usize, usize),
    out: &mut [f64],
) {
    for (p, row) in out[..t * t].chunks_exact_mut(t).enumerate() {
        for k in 0..rows {
            let a = j[k * cols + c + p];
            let b = &j[k * cols + c + p..k * cols + c + t];
            for (o, &y) in row[p..].iter_mut().zip(b) {
                *o = madd::<F>(*o, a, y);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn upper_any_fused(j: &[f64], rows: usize, cols: usize, block: (usize, usize), out: &mut [f64]) {
    upper_any::<true>(j, rows, cols, block, out)
}

/// `out += J₁ᵀ J₂` over the rows of one block Jacobian (row-major, `cols` wide), `J₁` the
/// `t₁` columns from `c₁`, `J₂` the `t₂` from `c₂`; `out` is `t₁ × t₂`, row-major.
#[inline]
pub(crate) fn add_outer(
    j: &[f64],
    rows: usize,
    cols: usize,
    (c1, t1): (usize, usize),
    (c2, t2): (usize, usize),
    out: &mut [f64],
) {
    macro_rules! sizes {
        ($(($t1:literal, $t2:literal))+) => {
            match (rows, t1, t2) {
                $((2, $t1, $t2) => {
                    #[cfg(target_arch = "x86_64")]
                    if fused() {
                        // SAFETY: the processor has AVX2 and FMA (checked just above).
                        return unsafe { outer_fused::<2, $t1, $t2>(j, cols, c1, c2, out) };
                    }
                    outer_fixed::<false, 2, $t1, $t2>(j, cols, c1, c2, out)
                })+
                _ => {
                    #[cfg(target_arch = "x86_64")]
                    if fused() {
                        // SAFETY: the processor has AVX2 and FMA (checked just above).
                        return unsafe { outer_any_fused(j, rows, cols, (c1, t1), (c2, t2), out) };
                    }
                    outer_any::<false>(j, rows, cols, (c1, t1), (c2, t2), out)
                }
            }
        };
    }
    sizes!(
        (3, 3)(3, 4)(3, 6)(3, 9)(4, 4)(4, 6)(6, 4)(6, 6)(6, 9)(9, 3)(9, 9)(4, 3)(6, 3)(8, 6)(6, 8)(
            12, 6
        )(6, 12)(16, 6)(6, 16)
    );
}

/// The upper triangle of `out += J₁ᵀ J₁`, `J₁` the `T` columns from `c` of `R` rows `cols`
/// wide. `F`: fused multiply-adds. `S`: each entry's products summed first and then added
/// (the dense pass's order), instead of added into the entry row by row.
#[inline(always)]
fn upper_fixed<const F: bool, const S: bool, const R: usize, const T: usize>(
    j: &[f64],
    cols: usize,
    c: usize,
    out: &mut [f64],
) {
    let out = &mut out[..T * T];
    let a: [[f64; T]; R] = rows_of(j, cols, c);
    for p in 0..T {
        for q in p..T {
            let mut acc = if S { 0.0 } else { out[p * T + q] };
            for row in &a {
                acc = madd::<F>(acc, row[p], row[q]);
            }
            out[p * T + q] = if S { out[p * T + q] + acc } else { acc };
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn upper_fused<const R: usize, const T: usize>(j: &[f64], cols: usize, c: usize, out: &mut [f64]) {
    upper_fixed::<true, false, R, T>(j, cols, c, out)
}

/// The upper triangle (row ≤ column) of `out += J₁ᵀ J₁` over the rows of one block Jacobian
/// (row-major, `cols` wide), `J₁` the `t` columns from `c`; `out` is `t × t`, row-major, and
/// its lower triangle is not touched ([`mirror_upper`] completes
/// it once every term is in).
/// Each upper entry is summed exactly as [`add_outer`] sums it.
#[inline]
pub(crate) fn add_outer_upper(
    j: &[f64],
    rows: usize,
    cols: usize,
    (c, t): (usize, usize),
    out: &mut [f64],
) {
    macro_rules! sizes {
        ($($t:literal)+) => {
            match (rows, t) {
                $((2, $t) => {
                    #[cfg(target_arch = "x86_64")]
                    if fused() {
                        // SAFETY: the processor has AVX2 and FMA (checked just above).
                        return unsafe { upper_fused::<2, $t>(j, cols, c, out) };
                    }
                    upper_fixed::<false, false, 2, $t>(j, cols, c, out)
                })+
                _ => {
                    #[cfg(target_arch = "x86_64")]
                    if fused() {
                        // SAFETY: the processor has AVX2 and FMA (checked just above).
                        return unsafe { upper_any_fused(j, rows, cols, (c, t), out) };
                    }
                    upper_any::<false>(j, rows, cols, (c, t), out)
                }
            }
        };
    }
    sizes!(3 4 6 8 9 12 16);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn upper_gradient_fused<const R: usize, const T: usize>(
    j: &[f64],
    cols: usize,
    c: usize,
    r: &[f64],
    out: &mut [f64],
    g: &mut [f64],
) {
    upper_fixed::<true, false, R, T>(j, cols, c, out);
    jtr_fixed::<false, R, T>(j, cols, c, r, g);
}

/// [`add_outer_upper`] and [`add_transposed_product`] of the same columns in one call (a
/// diagonal block of the normal matrix and its part of the gradient, the Jacobian read once):
/// `out += J₁ᵀ J₁` (upper triangle), `g += J₁ᵀ r`, `J₁` the `t` columns from `c`, `r` the
/// block's residuals (one per row). Every entry is summed exactly as those two sum it (the
/// gradient's products never fused).
#[inline]
pub(crate) fn add_outer_upper_and_gradient(
    j: &[f64],
    cols: usize,
    (c, t): (usize, usize),
    r: &[f64],
    out: &mut [f64],
    g: &mut [f64],
) {
    macro_rules! sizes {
        ($($t:literal)+) => {
            match (r.len(), t) {
                $((2, $t) => {
                    #[cfg(target_arch = "x86_64")]
                    if fused() {
                        // SAFETY: the processor has AVX2 and FMA (checked just above).
                        return unsafe { upper_gradient_fused::<2, $t>(j, cols, c, r, out, g) };
                    }
                    upper_fixed::<false, false, 2, $t>(j, cols, c, out);
                    jtr_fixed::<false, 2, $t>(j, cols, c, r, g);
                })+
                _ => {
                    add_outer_upper(j, r.len(), cols, (c, t), out);
                    add_transposed_product(j, cols, c, r, &mut g[..t]);
                }
            }
        };
    }
    sizes!(3 4 6 8 9 12 16);
}

/// A dense problem's residual block into its normal equations: `h += JᵀJ` (upper triangle)
/// and `g += Jᵀr`, `j` the block's `r.len() × n` Jacobian (row-major), `h` the `n × n` sums.
///
/// The same loops as [`add_outer_upper_and_gradient`], summed as the dense pass always has:
/// each entry's products over the block's rows first, then added to the sum, never fused.
/// The Schur complement adds each row's product into the entry instead (and fuses where the
/// processor can); keeping both orders keeps every fit's results the same bit for bit.
#[inline]
pub(crate) fn add_block_normal_equations(
    j: &[f64],
    r: &[f64],
    n: usize,
    h: &mut [f64],
    g: &mut [f64],
) {
    // One arm per (rows, unknowns) up to 3 × 12, so that the loops have constant bounds and
    // unroll: the accumulation is a third of an autodiff pass otherwise.
    macro_rules! sizes {
        ($($t:literal)+) => {
            match (r.len(), n) {
                $(
                    (1, $t) => block_fixed::<1, $t>(j, r, h, g),
                    (2, $t) => block_fixed::<2, $t>(j, r, h, g),
                    (3, $t) => block_fixed::<3, $t>(j, r, h, g),
                )+
                (rows, _) => block_any(j, r, rows, n, h, g),
            }
        };
    }
    sizes!(1 2 3 4 5 6 7 8 9 10 11 12);
}

#[inline(always)]
fn block_fixed<const R: usize, const T: usize>(j: &[f64], r: &[f64], h: &mut [f64], g: &mut [f64]) {
    upper_fixed::<false, true, R, T>(j, T, 0, h);
    jtr_fixed::<true, R, T>(j, T, 0, r, g);
}

/// [`block_fixed`] for sizes known only at run time, each entry summed in the same order.
fn block_any(j: &[f64], r: &[f64], rows: usize, n: usize, h: &mut [f64], g: &mut [f64]) {
    for a in 0..n {
        if rows <= 3 {
            g[a] += (0..rows).map(|k| j[k * n + a] * r[k]).sum::<f64>();
        } else {
            // Blocks of more rows have always added each row's product in turn.
            for k in 0..rows {
                g[a] += j[k * n + a] * r[k];
            }
        }
        for c in a..n {
            let s: f64 = (0..rows).map(|k| j[k * n + a] * j[k * n + c]).sum();
            h[a * n + c] += s;
        }
    }
}

/// `g += J₁ᵀ r`, `J₁` the `T` columns from `c` of `R` rows `cols` wide; `S` as
/// [`upper_fixed`]'s.
#[inline(always)]
fn jtr_fixed<const S: bool, const R: usize, const T: usize>(
    j: &[f64],
    cols: usize,
    c: usize,
    r: &[f64],
    g: &mut [f64],
) {
    let g = &mut g[..T];
    if S {
        for (q, gq) in g.iter_mut().enumerate() {
            *gq += (0..R).map(|k| j[k * cols + c + q] * r[k]).sum::<f64>();
        }
        return;
    }
    let mut acc: [f64; T] = array_of(g);
    for k in 0..R {
        let row = &j[k * cols + c..k * cols + c + T];
        for q in 0..T {
            acc[q] += row[q] * r[k];
        }
    }
    g.copy_from_slice(&acc);
}

/// `g += Jᵀ r` over the `g.len()` columns from `c` of one block Jacobian (row-major, `cols`
/// wide) with `r.len()` rows.
#[inline]
pub(crate) fn add_transposed_product(j: &[f64], cols: usize, c: usize, r: &[f64], g: &mut [f64]) {
    macro_rules! sizes {
        ($($t:literal)+) => {
            match (r.len(), g.len()) {
                $((2, $t) => jtr_fixed::<false, 2, $t>(j, cols, c, r, g),)+
                _ => {
                    for (k, rk) in r.iter().enumerate() {
                        let row = &j[k * cols + c..k * cols + c + g.len()];
                        for (ga, v) in g.iter_mut().zip(row) {
                            *ga += v * rk;
                        }
                    }
                }
            }
        };
    }
    sizes!(3 4 6 8 9 12 16);
}

#[inline(always)]
fn wty_fixed<const F: bool, const TE: usize, const TR: usize, const TC: usize>(
    wi: &[f64],
    yj: &[f64],
    v: &mut [f64],
) {
    let (wi, yj, v) = (&wi[..TE * TR], &yj[..TE * TC], &mut v[..TR * TC]);
    let y: [[f64; TC]; TE] = rows_of(yj, TC, 0);
    // Each row of v is loaded and stored once, the sum over p kept in registers.
    for r in 0..TR {
        let row = &mut v[r * TC..(r + 1) * TC];
        let mut acc: [f64; TC] = array_of(row);
        for p in 0..TE {
            let w = -wi[p * TR + r];
            for c in 0..TC {
                acc[c] = madd::<F>(acc[c], w, y[p][c]);
            }
        }
        row.copy_from_slice(&acc);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn wty_fused<const TE: usize, const TR: usize, const TC: usize>(
    wi: &[f64],
    yj: &[f64],
    v: &mut [f64],
) {
    wty_fixed::<true, TE, TR, TC>(wi, yj, v)
}

/// [`wty_fixed`] for sizes known only at run time, a row of `v` at a time (vectorized over
/// its columns), each entry summed in the same order as the fixed sizes sum it.
#[inline(always)]
fn wty_any<const F: bool>(
    wi: &[f64],
    yj: &[f64],
    (te, tr, tc): (usize, usize, usize),
    v: &mut [f64],
) {
    for (r, row) in v[..tr * tc].chunks_exact_mut(tc).enumerate() {
        for p in 0..te {
            let w = -wi[p * tr + r];
            for (o, &y) in row.iter_mut().zip(&yj[p * tc..(p + 1) * tc]) {
                *o = madd::<F>(*o, w, y);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn wty_any_fused(wi: &[f64], yj: &[f64], sizes: (usize, usize, usize), v: &mut [f64]) {
    wty_any::<true>(wi, yj, sizes, v)
}

/// `v −= W_iᵀ Y_j` for one pair of slots of an eliminated block: `W_i` is `te × tr`, `Y_j`
/// `te × tc`, `v` `tr × tc`, all row-major.
#[inline]
pub(crate) fn sub_wt_y(wi: &[f64], yj: &[f64], (te, tr, tc): (usize, usize, usize), v: &mut [f64]) {
    macro_rules! sizes {
        ($(($te:literal, $tr:literal, $tc:literal))+) => {
            match (te, tr, tc) {
                $(($te, $tr, $tc) => {
                    #[cfg(target_arch = "x86_64")]
                    if fused() {
                        // SAFETY: the processor has AVX2 and FMA (checked just above).
                        return unsafe { wty_fused::<$te, $tr, $tc>(wi, yj, v) };
                    }
                    wty_fixed::<false, $te, $tr, $tc>(wi, yj, v)
                })+
                _ => {
                    #[cfg(target_arch = "x86_64")]
                    if fused() {
                        // SAFETY: the processor has AVX2 and FMA (checked just above).
                        return unsafe { wty_any_fused(wi, yj, (te, tr, tc), v) };
                    }
                    wty_any::<false>(wi, yj, (te, tr, tc), v)
                }
            }
        };
    }
    sizes!((3, 9, 9)(3, 6, 6)(3, 4, 4)(3, 4, 6)(3, 6, 4)(6, 4, 4)(
        6, 6, 6
    )(3, 3, 3));
}

#[inline(always)]
fn left_fixed<const F: bool, const TE: usize, const TF: usize>(
    a: &[f64],
    w: &[f64],
    y: &mut [f64],
) {
    let (a, w, y) = (&a[..TE * TE], &w[..TE * TF], &mut y[..TE * TF]);
    for p in 0..TE {
        let mut acc = [0.0; TF];
        for q in 0..TE {
            let apq = a[p * TE + q];
            for c in 0..TF {
                acc[c] = madd::<F>(acc[c], apq, w[q * TF + c]);
            }
        }
        y[p * TF..(p + 1) * TF].copy_from_slice(&acc);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn left_fused<const TE: usize, const TF: usize>(a: &[f64], w: &[f64], y: &mut [f64]) {
    left_fixed::<true, TE, TF>(a, w, y)
}

/// [`left_fixed`] for sizes known only at run time, a row of `Y` at a time.
#[inline(always)]
fn left_any<const F: bool>(a: &[f64], w: &[f64], (te, tf): (usize, usize), y: &mut [f64]) {
    for (p, row) in y[..te * tf].chunks_exact_mut(tf).enumerate() {
        row.fill(0.0);
        for q in 0..te {
            let apq = a[p * te + q];
            for (o, &x) in row.iter_mut().zip(&w[q * tf..(q + 1) * tf]) {
                *o = madd::<F>(*o, apq, x);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn left_any_fused(a: &[f64], w: &[f64], sizes: (usize, usize), y: &mut [f64]) {
    left_any::<true>(a, w, sizes, y)
}

/// `Y = A W` for a `te × te` matrix `A` and a `te × tf` matrix `W` (row-major; `Y` is
/// overwritten).
#[inline]
pub(crate) fn left_multiply(a: &[f64], w: &[f64], (te, tf): (usize, usize), y: &mut [f64]) {
    macro_rules! sizes {
        ($(($te:literal, $tf:literal))+) => {
            match (te, tf) {
                $(($te, $tf) => {
                    #[cfg(target_arch = "x86_64")]
                    if fused() {
                        // SAFETY: the processor has AVX2 and FMA (checked just above).
                        return unsafe { left_fused::<$te, $tf>(a, w, y) };
                    }
                    left_fixed::<false, $te, $tf>(a, w, y)
                })+
                _ => {
                    #[cfg(target_arch = "x86_64")]
                    if fused() {
                        // SAFETY: the processor has AVX2 and FMA (checked just above).
                        return unsafe { left_any_fused(a, w, (te, tf), y) };
                    }
                    left_any::<false>(a, w, (te, tf), y)
                }
            }
        };
    }
    sizes!((3, 9)(3, 6)(3, 4)(6, 4)(6, 6)(3, 3));
}

/// Copies the upper triangle of the row-major `n × n` matrix `m` onto its lower one (sums
/// of symmetric products are made on one triangle).
pub(crate) fn mirror_upper(m: &mut [f64], n: usize) {
    for p in 1..n {
        for q in 0..p {
            m[p * n + q] = m[q * n + p];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A block Jacobian of `rows × cols` with values that round differently in every order.
    fn jacobian(rows: usize, cols: usize) -> Vec<f64> {
        (0..rows * cols)
            .map(|i| ((i * 7919 % 104_729) as f64 / 1000.0 - 50.0) * (1.0 + i as f64).sqrt())
            .collect()
    }

    #[test]
    fn the_upper_triangle_mirrored_equals_the_full_product_bit_for_bit() {
        for rows in 1..=3 {
            for t in [1, 3, 4, 5, 6, 9, 12] {
                let (c, cols) = (2, t + 3);
                let j = jacobian(rows, cols);
                let start: Vec<f64> = (0..t * t).map(|i| (i % t * (i / t)) as f64 * 0.1).collect();
                let (mut full, mut upper) = (start.clone(), start.clone());
                // The start is symmetric, as the partial sums of a diagonal block are.
                add_outer(&j, rows, cols, (c, t), (c, t), &mut full);
                add_outer_upper(&j, rows, cols, (c, t), &mut upper);
                mirror_upper(&mut upper, t);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&full), bits(&upper), "rows {rows}, t {t}");
                // And the full product is JᵀJ.
                for p in 0..t {
                    for q in 0..t {
                        let want: f64 = start[p * t + q]
                            + (0..rows)
                                .map(|k| j[k * cols + c + p] * j[k * cols + c + q])
                                .sum::<f64>();
                        assert!((full[p * t + q] - want).abs() <= 1e-12 * want.abs().max(1.0));
                    }
                }
            }
        }
    }

    #[test]
    fn the_diagonal_block_with_its_gradient_equals_the_two_products_bit_for_bit() {
        // The Schur entry's arms (2 rows × 3, 4, 6, 8, 9, 12, 16 columns), its run-time
        // loops for every other size, from the first column and from inside a wider row.
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for rows in 1..=4 {
            for t in (1..=17).chain([24]) {
                for (c, cols) in [(0, t), (3, t + 5)] {
                    let j = jacobian(rows, cols);
                    let r: Vec<f64> = (0..rows).map(|k| 0.7 - 1.3 * k as f64).collect();
                    let h0: Vec<f64> = (0..t * t).map(|i| (i % t * (i / t)) as f64 * 0.1).collect();
                    let g0: Vec<f64> = (0..t).map(|q| q as f64 * 0.5).collect();
                    let (mut h1, mut g1) = (h0.clone(), g0.clone());
                    add_outer_upper_and_gradient(&j, cols, (c, t), &r, &mut h1, &mut g1);
                    let (mut h2, mut g2) = (h0.clone(), g0.clone());
                    add_outer_upper(&j, rows, cols, (c, t), &mut h2);
                    add_transposed_product(&j, cols, c, &r, &mut g2);
                    let at = format!("rows {rows}, t {t}, from column {c}");
                    assert_eq!(bits(&h1), bits(&h2), "{at}");
                    assert_eq!(bits(&g1), bits(&g2), "{at}");
                    // The lower triangle is left as it was.
                    for p in 0..t {
                        for q in 0..p {
                            assert_eq!(h1[p * t + q].to_bits(), h0[p * t + q].to_bits(), "{at}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn a_dense_block_is_summed_rows_first_for_every_size() {
        // The dense pass's order, written out: each entry's products over the block's rows
        // summed from zero, then added (the gradient row by row past three rows).
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for rows in 1..=5 {
            for n in (1..=14).chain([20]) {
                let j = jacobian(rows, n);
                let r: Vec<f64> = (0..rows).map(|k| 0.7 - 1.3 * k as f64).collect();
                let h0: Vec<f64> = (0..n * n).map(|i| (i % n * (i / n)) as f64 * 0.1).collect();
                let g0: Vec<f64> = (0..n).map(|q| q as f64 * 0.5).collect();
                let (mut h, mut g) = (h0.clone(), g0.clone());
                add_block_normal_equations(&j, &r, n, &mut h, &mut g);
                let (mut hw, mut gw) = (h0.clone(), g0.clone());
                for a in 0..n {
                    if rows <= 3 {
                        let mut s = 0.0;
                        for k in 0..rows {
                            s += j[k * n + a] * r[k];
                        }
                        gw[a] += s;
                    } else {
                        for k in 0..rows {
                            gw[a] += j[k * n + a] * r[k];
                        }
                    }
                    for c in a..n {
                        let mut s = 0.0;
                        for k in 0..rows {
                            s += j[k * n + a] * j[k * n + c];
                        }
                        hw[a * n + c] += s;
                    }
                }
                assert_eq!(bits(&h), bits(&hw), "rows {rows}, n {n}");
                assert_eq!(bits(&g), bits(&gw), "rows {rows}, n {n}");
            }
        }
    }

    #[test]
    fn the_transposed_product_is_jt_r_for_every_size() {
        for rows in 1..=3 {
            for t in [1, 3, 4, 6, 9, 11] {
                let (c, cols) = (1, t + 2);
                let j = jacobian(rows, cols);
                let r: Vec<f64> = (0..rows).map(|k| 0.3 - k as f64).collect();
                let mut g: Vec<f64> = (0..t).map(|q| q as f64).collect();
                add_transposed_product(&j, cols, c, &r, &mut g);
                for (q, gq) in g.iter().enumerate() {
                    let want =
                        q as f64 + (0..rows).map(|k| j[k * cols + c + q] * r[k]).sum::<f64>();
                    assert!(
                        (gq - want).abs() <= 1e-12 * want.abs().max(1.0),
                        "{rows} {t} {q}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_off_diagonal_and_elimination_products_match_naive_ones_for_every_size() {
        let close = |got: f64, want: f64| (got - want).abs() <= 1e-12 * want.abs().max(1.0);
        for (t1, t2) in [(3, 6), (6, 3), (5, 7), (12, 6), (6, 12), (2, 11)] {
            for rows in 1..=3 {
                let cols = t1 + t2 + 1;
                let j = jacobian(rows, cols);
                let mut out: Vec<f64> = (0..t1 * t2).map(|i| i as f64 * 0.25).collect();
                add_outer(&j, rows, cols, (1, t1), (1 + t1, t2), &mut out);
                for p in 0..t1 {
                    for q in 0..t2 {
                        let want = (p * t2 + q) as f64 * 0.25
                            + (0..rows)
                                .map(|k| j[k * cols + 1 + p] * j[k * cols + 1 + t1 + q])
                                .sum::<f64>();
                        assert!(close(out[p * t2 + q], want), "outer {t1}x{t2}, rows {rows}");
                    }
                }
            }
        }
        for (te, tr, tc) in [(3, 6, 6), (3, 9, 3), (5, 4, 7), (12, 6, 6), (2, 13, 1)] {
            let wi = jacobian(te, tr);
            let yj: Vec<f64> = jacobian(te, tc).iter().map(|x| x * 0.5 + 1.0).collect();
            let mut v: Vec<f64> = (0..tr * tc).map(|i| 3.0 - i as f64).collect();
            sub_wt_y(&wi, &yj, (te, tr, tc), &mut v);
            for r in 0..tr {
                for c in 0..tc {
                    let want = 3.0
                        - (r * tc + c) as f64
                        - (0..te)
                            .map(|p| wi[p * tr + r] * yj[p * tc + c])
                            .sum::<f64>();
                    assert!(close(v[r * tc + c], want), "W^T Y {te} {tr} {tc}");
                }
            }
        }
        for (te, tf) in [(3, 6), (3, 9), (5, 7), (12, 6), (1, 4)] {
            let a = jacobian(te, te);
            let w = jacobian(te, tf);
            let mut y = vec![f64::NAN; te * tf];
            left_multiply(&a, &w, (te, tf), &mut y);
            for p in 0..te {
                for c in 0..tf {
                    let want: f64 = (0..te).map(|q| a[p * te + q] * w[q * tf + c]).sum();
                    assert!(close(y[p * tf + c], want), "A W {te} {tf}");
                }
            }
        }
    }
}
