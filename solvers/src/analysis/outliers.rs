//! Which rows are outliers: a test with a stated false-positive rate.
//!
//! A row's squared residual `‖r_i‖²` over the noise variance is χ²-distributed with as many
//! degrees of freedom as the row has residuals, when the row is clean. The test estimates the
//! variance robustly (`σ̂² = median_i(‖r_i‖² / m_b)`, `m_b` the median of χ²_b, so outliers do
//! not inflate it), and flags a row when `‖r_i‖² / σ̂²` exceeds the χ²_b quantile at level
//! `α / m` for `m` rows (Bonferroni): a clean data set of any size flags no row with
//! probability at least `1 − α`, `α` = [`OUTLIER_FAMILY_RATE`]. A fitted row's residual is
//! smaller than its noise by `I − H_ii` (the hat matrix's diagonal block), most at the rows of
//! high leverage, where a gross error then hides: after
//! [`Solution::studentize`](crate::Solution::studentize),
//! [`Solution::outlier_test`](crate::Solution::outlier_test) tests the studentized norms
//! `r_iᵀ(I − H_ii)⁻¹r_i`, which are χ²_b-distributed again. Given raw norms, the test is
//! conservative.

use crate::{chi2_quantile, chi2_tail};

/// The test's family-wise false-positive rate: a clean data set, of any size, has one or more
/// rows flagged with this probability.
pub const OUTLIER_FAMILY_RATE: f64 = 0.01;

/// Robust standard deviations beyond the median of the row norms that the cheap screen
/// ([`outlier_threshold`]) uses.
pub const OUTLIER_SIGMAS: f64 = 3.0;

/// Residuals per row (block), the degrees of freedom of a clean row's `‖r_i‖²/σ²`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BlockSizes {
    /// Every row has this many residuals.
    Uniform(usize),
    /// Each row's count.
    Each(Vec<usize>),
}

impl BlockSizes {
    /// Residuals of row `i`.
    pub fn get(&self, i: usize) -> usize {
        match self {
            BlockSizes::Uniform(b) => *b,
            BlockSizes::Each(v) => v[i],
        }
    }
}

/// The outcome of the outlier test on the rows of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct OutlierTest {
    /// The flagged rows, largest `‖r_i‖²/σ̂²` first (rows with a non-finite norm too).
    pub rows: Vec<usize>,
    /// Each flagged row's size, `√(‖r_i‖²/σ̂²)` ("so many σ").
    pub sigmas: Vec<f64>,
    /// Each flagged row's p-value, Bonferroni-adjusted (`m · P(χ²_b > ‖r_i‖²/σ̂²)`, at most 1).
    pub p_values: Vec<f64>,
    /// The robust noise estimate σ̂ (per residual).
    pub sigma: f64,
    /// The family-wise false-positive rate the test was run at.
    pub family_rate: f64,
}

/// The outlier test of rows with squared norms `‖r_i‖ = norms[i]` at the family-wise rate
/// `family_rate`.
///
/// ```
/// use nlls_solvers::{BlockSizes, outlier_test};
/// // Ten clean 1-D rows of about unit size and one 50 σ off.
/// let mut norms = vec![0.3, 1.2, 0.8, 0.5, 1.6, 0.1, 0.9, 0.7, 1.1, 0.4];
/// norms.push(50.0);
/// let t = outlier_test(&norms, &BlockSizes::Uniform(1), 0.01);
/// assert_eq!(t.rows, vec![10]);
/// assert!(t.p_values[0] < 1e-10);
/// ```
pub fn outlier_test(norms: &[f64], sizes: &BlockSizes, family_rate: f64) -> OutlierTest {
    let m = norms.len();
    let empty = |sigma| OutlierTest {
        rows: Vec::new(),
        sigmas: Vec::new(),
        p_values: Vec::new(),
        sigma,
        family_rate,
    };
    if m < 3 {
        return empty(f64::NAN);
    }
    // The median of χ²_b per block size, computed once per distinct size.
    let mut medians: Vec<(usize, f64)> = Vec::new();
    let mut median_of = |b: usize| match medians.iter().find(|(k, _)| *k == b) {
        Some(&(_, v)) => v,
        None => {
            let v = chi2_quantile(b.max(1), 0.5);
            medians.push((b, v));
            v
        }
    };
    let mut scaled: Vec<f64> = (0..m)
        .map(|i| norms[i] * norms[i] / median_of(sizes.get(i)))
        .collect();
    let mid = m / 2;
    let largest = norms
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let median = *scaled.select_nth_unstable_by(mid, f64::total_cmp).1;
    // Noise-free rows have σ̂ = 0: keep it above rounding noise.
    let floor = (1e-18 * largest * largest).max(f64::MIN_POSITIVE);
    let level = family_rate / m as f64;
    let mut thresholds: Vec<(usize, f64)> = Vec::new();
    let mut threshold_of = |b: usize| match thresholds.iter().find(|(k, _)| *k == b) {
        Some(&(_, v)) => v,
        None => {
            let v = chi2_quantile(b.max(1), level);
            thresholds.push((b, v));
            v
        }
    };
    // The median is robust but noisy (with 100 one-residual rows it is off by 15 % or more
    // often enough to double the false positives): refine it by the mean over the rows it
    // does not flag, which outliers no longer reach and whose spread is √(2 / Σb).
    let sigma0 = median.max(floor);
    let (mut sum, mut dof) = (0.0, 0usize);
    for i in 0..m {
        let s = norms[i] * norms[i];
        if s / sigma0 <= threshold_of(sizes.get(i)) {
            sum += s;
            dof += sizes.get(i).max(1);
        }
    }
    let sigma2 = if dof > 0 {
        (sum / dof as f64).max(floor)
    } else {
        sigma0
    };
    let mut rows: Vec<(usize, f64)> = (0..m)
        .filter_map(|i| {
            let z = norms[i] * norms[i] / sigma2;
            (z.is_nan() || z > threshold_of(sizes.get(i))).then_some((i, z))
        })
        .collect();
    rows.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut t = empty(sigma2.sqrt());
    for (i, z) in rows {
        t.rows.push(i);
        t.sigmas.push(z.sqrt());
        t.p_values
            .push((m as f64 * chi2_tail(sizes.get(i).max(1), z)).min(1.0));
    }
    t
}

/// `median + k · σ_r` of the residual norms, where `σ_r = 1.4826 · MAD` is the standard
/// deviation estimated from the median absolute deviation: a cheap, low threshold (below the
/// [`outlier_test`]'s) for screening many rows from a sample.
///
/// ```
/// use nlls_solvers::outlier_threshold;
/// let t = outlier_threshold(&[1.0, 2.0, 3.0, 4.0, 100.0], 3.0);
/// assert!((t - (3.0 + 3.0 * 1.4826)).abs() < 1e-12);
/// ```
pub fn outlier_threshold(norms: &[f64], k: f64) -> f64 {
    if norms.is_empty() {
        return f64::INFINITY;
    }
    let median = |v: &mut Vec<f64>| {
        let mid = v.len() / 2;
        *v.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    let mut work: Vec<f64> = norms.to_vec();
    let med = median(&mut work);
    for (w, n) in work.iter_mut().zip(norms) {
        *w = (n - med).abs();
    }
    let mad = median(&mut work);
    let largest = norms.iter().copied().fold(0.0, f64::max);
    // Noise-free inliers have MAD = 0: keep the threshold above rounding noise.
    let sigma = 1.4826 * mad.max(1e-9 * largest);
    med + k * sigma
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic normal generator (SplitMix64, Box-Muller).
    struct Normal(u64);
    impl Normal {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn next(&mut self) -> f64 {
            let u = self.uniform().max(1e-300);
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * self.uniform()).cos()
        }
        /// Norms of `m` clean rows of `b` residuals with σ = 0.7.
        fn rows(&mut self, m: usize, b: usize) -> Vec<f64> {
            (0..m)
                .map(|_| {
                    (0..b)
                        .map(|_| (0.7 * self.next()).powi(2))
                        .sum::<f64>()
                        .sqrt()
                })
                .collect()
        }
    }

    #[test]
    fn clean_data_of_any_size_flags_rows_at_the_stated_rate() {
        let mut g = Normal(1);
        // (rows, block size, data sets): the family-wise rate is 1 %; a test at 1 % per row
        // (the old 3-MAD rule flags 0.5–1.4 % of rows) would flag nearly every set.
        for (m, b, sets, allowed) in [
            (100, 1, 400, 10),
            (100, 3, 400, 10),
            (10_000, 2, 60, 3),
            (1_000_000, 3, 3, 1),
        ] {
            let flagged = (0..sets)
                .filter(|_| {
                    !outlier_test(&g.rows(m, b), &BlockSizes::Uniform(b), 0.01)
                        .rows
                        .is_empty()
                })
                .count();
            eprintln!("{m} rows of {b}: {flagged} of {sets} clean sets flagged");
            assert!(
                flagged <= allowed,
                "{m} rows of {b}: {flagged} of {sets} clean sets flagged"
            );
        }
    }

    #[test]
    fn gross_rows_are_found_with_their_size_and_the_noise_is_estimated() {
        let mut g = Normal(2);
        let mut norms = g.rows(10_000, 3);
        for i in (0..10_000).step_by(500) {
            norms[i] = 20.0 * 0.7;
        }
        let t = outlier_test(&norms, &BlockSizes::Uniform(3), 0.01);
        let mut rows = t.rows.clone();
        rows.sort();
        assert_eq!(rows, (0..10_000).step_by(500).collect::<Vec<_>>());
        assert!((t.sigma / 0.7 - 1.0).abs() < 0.05, "σ̂ = {}", t.sigma);
        assert!(t.sigmas.iter().all(|s| (s / 20.0 - 1.0).abs() < 0.1));
        assert!(t.p_values.iter().all(|&p| p < 1e-20));
    }

    #[test]
    fn noise_free_rows_flag_only_the_outlier_and_few_rows_nothing() {
        let mut norms = vec![0.0; 100];
        assert!(
            outlier_test(&norms, &BlockSizes::Uniform(1), 0.01)
                .rows
                .is_empty()
        );
        norms[17] = 0.5;
        assert_eq!(
            outlier_test(&norms, &BlockSizes::Uniform(1), 0.01).rows,
            vec![17]
        );
        assert!(
            outlier_test(&[1.0, 100.0], &BlockSizes::Uniform(1), 0.01)
                .rows
                .is_empty()
        );
    }

    #[test]
    fn mixed_block_sizes_use_their_own_quantiles() {
        let mut g = Normal(3);
        let mut norms = g.rows(500, 1);
        norms.extend(g.rows(500, 6));
        let sizes = BlockSizes::Each((0..1000).map(|i| if i < 500 { 1 } else { 6 }).collect());
        let flagged = (0..50)
            .filter(|_| {
                let mut n = g.rows(500, 1);
                n.extend(g.rows(500, 6));
                !outlier_test(&n, &sizes, 0.01).rows.is_empty()
            })
            .count();
        assert!(flagged <= 3, "{flagged} of 50 clean mixed sets flagged");
        norms[700] = 15.0;
        assert_eq!(outlier_test(&norms, &sizes, 0.01).rows, vec![700]);
    }
}
