//! The χ² distribution's tail and quantiles: the reference an outlier test compares each row's
//! squared residual against.

/// `Q(a, x) = Γ(a, x) / Γ(a)`, the regularized upper incomplete gamma function (series below
/// `a + 1`, Lentz's continued fraction above, as in Numerical Recipes' `gammq`).
fn upper_gamma(a: f64, x: f64) -> f64 {
    if !(x > 0.0) {
        return 1.0;
    }
    let ln_front = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        let (mut sum, mut term, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..10_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (1.0 - sum * ln_front.exp()).max(0.0)
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (ln_front.exp() * h).clamp(0.0, 1.0)
    }
}

/// `ln Γ(a)` for `a > 0` (Lanczos, g = 7, 9 terms: 1e-15 relative).
fn ln_gamma(a: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if a < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * a).sin()).ln() - ln_gamma(1.0 - a);
    }
    let a = a - 1.0;
    let t = a + 7.5;
    let mut s = G[0];
    for (i, g) in G.iter().enumerate().skip(1) {
        s += g / (a + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (a + 0.5) * t.ln() - t + s.ln()
}

/// `P(χ²_k > x)`: the probability that a sum of `k` squared standard normals exceeds `x`.
///
/// ```
/// use nlls_solvers::chi2_tail;
/// assert!((chi2_tail(2, 2.0 * 3.0) - (-3.0f64).exp()).abs() < 1e-14);
/// ```
pub fn chi2_tail(k: usize, x: f64) -> f64 {
    upper_gamma(0.5 * k as f64, 0.5 * x)
}

/// The `x` with `P(χ²_k > x) = p`, for `0 < p < 1` (bisection on the tail, to 1e-12 relative).
///
/// ```
/// use nlls_solvers::chi2_quantile;
/// assert!((chi2_quantile(1, 0.05) - 3.841458820694124).abs() < 1e-9);
/// assert!((chi2_quantile(3, 0.5) - 2.365973884375338).abs() < 1e-9);
/// ```
pub fn chi2_quantile(k: usize, p: f64) -> f64 {
    if !(p > 0.0) {
        return f64::INFINITY;
    }
    if !(p < 1.0) {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0, k as f64 + 10.0);
    while chi2_tail(k, hi) > p {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_tail(k, mid) > p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-12 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tails_match_closed_forms() {
        // k = 2: e^{−x/2}; k = 4: (1 + x/2) e^{−x/2}.
        for x in [0.1f64, 1.0, 5.0, 30.0, 80.0] {
            let e = (-0.5 * x).exp();
            assert!((chi2_tail(2, x) / e - 1.0).abs() < 1e-12, "{x}");
            assert!(
                (chi2_tail(4, x) / ((1.0 + 0.5 * x) * e) - 1.0).abs() < 1e-12,
                "{x}"
            );
        }
        // k = 1: erfc(√(x/2)); P(|z| > 3) = 0.0026997960632601866.
        assert!((chi2_tail(1, 9.0) / 0.002_699_796_063_260_186_6 - 1.0).abs() < 1e-10);
    }

    #[test]
    fn quantiles_invert_the_tail_far_out() {
        for k in [1, 2, 3, 6, 12] {
            for p in [0.5, 1e-3, 1e-8, 1e-12] {
                let x = chi2_quantile(k, p);
                assert!((chi2_tail(k, x) / p - 1.0).abs() < 1e-8, "k {k} p {p}");
            }
        }
    }
}
