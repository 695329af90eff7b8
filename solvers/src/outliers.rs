//! Rows whose residual is far from the rest.

/// Robust standard deviations beyond the median that make a row an outlier.
pub const OUTLIER_SIGMAS: f64 = 3.0;

/// The rows whose residual norm exceeds [`outlier_threshold`], largest norm first (and rows
/// whose norm is NaN).
///
/// ```
/// use nlls_solvers::outlier_rows;
/// let mut norms = vec![1.0, 1.1, 0.9, 1.05, 0.95, 1.02, 0.98];
/// norms.push(9.0);
/// norms.push(5.0);
/// assert_eq!(outlier_rows(&norms, 3.0), vec![7, 8]);
/// ```
pub fn outlier_rows(norms: &[f64], k: f64) -> Vec<usize> {
    if norms.len() < 3 {
        return Vec::new();
    }
    let threshold = outlier_threshold(norms, k);
    let mut rows: Vec<usize> = (0..norms.len())
        .filter(|&i| norms[i] > threshold || norms[i].is_nan())
        .collect();
    rows.sort_by(|&a, &b| norms[b].total_cmp(&norms[a]));
    rows
}

/// `median + k · σ_r` of the residual norms, where `σ_r = 1.4826 · MAD` is the standard
/// deviation estimated from the median absolute deviation (robust: the outliers themselves do
/// not inflate it). Beyond it a row is an outlier.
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

    #[test]
    fn noise_free_inliers_flag_nothing_but_the_outlier() {
        let mut norms = vec![0.0; 100];
        assert!(outlier_rows(&norms, 3.0).is_empty());
        norms[17] = 0.5;
        assert_eq!(outlier_rows(&norms, 3.0), vec![17]);
    }

    #[test]
    fn few_rows_flag_nothing() {
        assert!(outlier_rows(&[1.0, 100.0], 3.0).is_empty());
    }
}
