//! Small dense block products of the Schur complement, with loops of constant bounds for
//! the common block sizes (2-row residuals; 3, 4, 6 and 9 columns: points, intrinsics, poses,
//! BAL cameras).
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
    for k in 0..R {
        let a: [f64; T1] = std::array::from_fn(|p| j[k * cols + c1 + p]);
        let b: [f64; T2] = std::array::from_fn(|q| j[k * cols + c2 + q]);
        for p in 0..T1 {
            for q in 0..T2 {
                out[p * T2 + q] = madd::<F>(out[p * T2 + q], a[p], b[q]);
            }
        }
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
                    for k in 0..rows {
                        for p in 0..t1 {
                            let a = j[k * cols + c1 + p];
                            for q in 0..t2 {
                                out[p * t2 + q] += a * j[k * cols + c2 + q];
                            }
                        }
                    }
                }
            }
        };
    }
    sizes!((3, 3)(3, 4)(3, 6)(3, 9)(4, 4)(4, 6)(6, 4)(6, 6)(6, 9)(9, 3)(9, 9)(4, 3)(6, 3));
}

#[inline(always)]
fn wty_fixed<const F: bool, const TE: usize, const TR: usize, const TC: usize>(
    wi: &[f64],
    yj: &[f64],
    v: &mut [f64],
) {
    let (wi, yj, v) = (&wi[..TE * TR], &yj[..TE * TC], &mut v[..TR * TC]);
    let y: [[f64; TC]; TE] = std::array::from_fn(|p| std::array::from_fn(|c| yj[p * TC + c]));
    // Each row of v is loaded and stored once, the sum over p kept in registers.
    for r in 0..TR {
        let row = &mut v[r * TC..(r + 1) * TC];
        let mut acc: [f64; TC] = std::array::from_fn(|c| row[c]);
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
                    for p in 0..te {
                        for r in 0..tr {
                            let w = wi[p * tr + r];
                            for c in 0..tc {
                                v[r * tc + c] -= w * yj[p * tc + c];
                            }
                        }
                    }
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
                    for p in 0..te {
                        for c in 0..tf {
                            y[p * tf + c] = (0..te).map(|q| a[p * te + q] * w[q * tf + c]).sum();
                        }
                    }
                }
            }
        };
    }
    sizes!((3, 9)(3, 6)(3, 4)(6, 4)(6, 6)(3, 3));
}
