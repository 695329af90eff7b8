//! Whether the data can determine the unknowns, said in the problem's terms.
//!
//! Two layers: cheap checks of the data before solving (each module's own: collinear points,
//! one hand orientation, rotations about one axis), and the scaled Jacobian's singular values
//! at the solution for everything else — its null directions, named by the tangent
//! coordinates they move, are the combinations the data leave free.

use crate::FitError;
use nalgebra::{DMatrix, Matrix3, SMatrix, SVector, Vector3};
use nlls_solvers::{Loss, OUTLIER_SIGMAS, Solution, outlier_threshold};

/// Scaled condition numbers above this give a warning that names the weakest direction: that
/// direction is determined 100 times worse than the best one, in unit-free terms. (Measured:
/// well-posed registration, plane and ver.2 data give 1 to 15; ver.2 with hand tilts of at most
/// 3° gives ~120, where h_p's standard error is three times the measurement noise.)
pub const WEAK_CONDITION: f64 = 100.0;

/// Tangent coordinates of a pose (the lecture's `q = (x, y, z, α, β, γ)`).
pub const POSE_NAMES: [&str; 6] = [
    "translation x",
    "translation y",
    "translation z",
    "rotation about x",
    "rotation about y",
    "rotation about z",
];

/// A unit tangent direction as a combination of named coordinates, largest first:
/// `"h_p z (0.98) + camera translation z (−0.20)"`.
pub fn describe(direction: &[f64], names: &[&str]) -> String {
    let mut idx: Vec<usize> = (0..direction.len())
        .filter(|&i| direction[i].abs() >= 0.1)
        .collect();
    idx.sort_by(|&a, &b| direction[b].abs().total_cmp(&direction[a].abs()));
    // Sign convention: the largest component positive.
    let sign = idx.first().map(|&i| direction[i].signum()).unwrap_or(1.0);
    idx.iter()
        .map(|&i| format!("{} ({:.2})", names[i], sign * direction[i]))
        .collect::<Vec<_>>()
        .join(" + ")
}

/// After a solve: an error naming the free directions if the scaled Jacobian is rank-deficient,
/// else warnings for weakly determined directions.
pub fn check_solution(solution: &Solution, names: &[&str]) -> Result<Vec<String>, FitError> {
    let Some(c) = &solution.conditioning else {
        return Ok(Vec::new());
    };
    if !c.is_full_rank() {
        if let Some(message) = zeroed_by_the_loss(solution, names.len()) {
            return Err(FitError::LossZeroedRows {
                message,
                solution: Box::new(solution.clone()),
            });
        }
        let free: Vec<String> = c
            .null_directions
            .iter()
            .map(|d| describe(d, names))
            .collect();
        return Err(FitError::Degenerate(format!(
            "the data determine only {} of {} unknowns; free: {}",
            c.rank,
            names.len(),
            free.join("; ")
        )));
    }
    let mut warnings = Vec::new();
    if solution.report.loss == Loss::Trivial {
        warnings.extend(dominating_outliers(solution));
    }
    if c.condition_number > WEAK_CONDITION {
        if let Some(d) = c.weakest_directions.first() {
            warnings.push(format!(
                "weakly determined (scaled condition number {:.1e}): {}",
                c.condition_number,
                describe(d, names)
            ));
        }
    }
    Ok(warnings)
}

/// Share of `Σ‖r_i‖²` in the outlier rows beyond which a plain least-squares fit is warned
/// about.
pub const DOMINANT_OUTLIER_SHARE: f64 = 0.25;

/// A warning when the outlier rows hold so much of the squared residual that they, not the
/// other rows, set the estimate (one row a metre off among a thousand of a millimetre turns
/// the rotation by degrees). It suggests a Huber loss at twice the median row residual.
fn dominating_outliers(solution: &Solution) -> Option<String> {
    if !may_be_dominated(&solution.block_norms, 2.0 * solution.report.final_cost) {
        return None;
    }
    let share = solution.outlier_share();
    if share.is_nan() || share <= DOMINANT_OUTLIER_SHARE {
        return None;
    }
    let mut norms = solution.block_norms.clone();
    let mid = norms.len() / 2;
    let scale = 2.0 * *norms.select_nth_unstable_by(mid, f64::total_cmp).1;
    let (rows, hold, pull) = match solution.outlier_rows().len() {
        1 => ("1 outlier row".to_string(), "holds", "pulls"),
        k => (format!("{k} outlier rows"), "hold", "pull"),
    };
    Some(format!(
        "{rows} {hold} {:.1} % of the squared residuals and {pull} the estimate: remove them \
         or use a robust loss, e.g. Huber at {scale:.2e} (twice the median row residual; \
         --loss huber:{scale:.2e})",
        100.0 * share
    ))
}

/// When a robust loss gives zero weight (ρ' = 0: Tukey beyond its scale) to so many rows that
/// the others cannot determine the unknowns, the loss's fault, said so with the scale to try,
/// instead of blaming the data.
fn zeroed_by_the_loss(solution: &Solution, unknowns: usize) -> Option<String> {
    let loss = solution.report.loss;
    let scale = loss.scale()?;
    let rows = solution.block_norms.len();
    let zero = solution
        .block_norms
        .iter()
        .filter(|n| loss.evaluate(*n * *n)[1] <= 1e-12 || n.is_nan())
        .count();
    let per_row = (solution.report.num_residuals / rows.max(1)).max(1);
    if zero == 0 || (rows - zero) * per_row >= unknowns {
        return None;
    }
    let mut norms = solution.block_norms.clone();
    let mid = norms.len() / 2;
    let median = *norms.select_nth_unstable_by(mid, f64::total_cmp).1;
    Some(format!(
        "the loss {loss} gives zero weight to {zero} of {rows} rows (their residuals exceed its \
         scale {scale:e}), too many for the rest to determine the {unknowns} unknowns: the data \
         are not at fault; use a larger scale (the median row residual is {median:.3e}) or \
         start closer"
    ))
}

/// A cheap screen before the exact [`Solution::outlier_share`], which selects medians in a copy
/// of all the row norms (`nlls fit plane plane_n1000000_s1.csv --json`, solve_seconds: 33–40 ms
/// at commit ed3362b, without the screen, 20 ms with it): the outlier threshold of a fixed
/// pseudo-random sample of 4096 rows, then one pass for the share of `Σ‖r_i‖²` beyond it. Only a share above [`SCREEN_SHARE`] goes on to the exact test; the sample's threshold
/// is within a few percent of σ of the exact one, far less than the gap between the two
/// shares needs. A single gross row is always seen: the pass covers every row.
///
/// `total` is `Σ‖r_i‖²` (twice the final cost of a plain least-squares fit).
fn may_be_dominated(norms: &[f64], total: f64) -> bool {
    const SAMPLE: usize = 4096;
    if norms.len() <= 8 * SAMPLE {
        return true;
    }
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let sample: Vec<f64> = (0..SAMPLE)
        .map(|_| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            norms[((state >> 32) as usize) % norms.len()]
        })
        .collect();
    let threshold = outlier_threshold(&sample, OUTLIER_SIGMAS);
    // The sum of the rows beyond the threshold in four lanes: one running sum makes every row
    // wait for the add before it (the filter compiles to a select into it).
    let mut lanes = [0.0; 4];
    for chunk in norms.chunks(4) {
        for (lane, &v) in lanes.iter_mut().zip(chunk) {
            *lane += if v > threshold { v * v } else { 0.0 };
        }
    }
    let beyond: f64 = lanes.iter().sum();
    total.is_nan() || total <= 0.0 || beyond > SCREEN_SHARE * total
}

/// The share the screen passes on to the exact test: well below [`DOMINANT_OUTLIER_SHARE`],
/// and above what Gaussian noise alone gives (the rows beyond the threshold hold about 11 % of
/// `Σ‖r_i‖²` with one residual per row, less with three).
const SCREEN_SHARE: f64 = 0.15;

/// Centroid and scatter `Σ (p − p̄)(p − p̄)ᵀ` of points of any dimension in one pass (sums
/// taken relative to the first point, so that sets far from the origin keep their digits),
/// with the largest coordinate magnitude.
pub(crate) fn centroid_scatter<const N: usize>(
    points: &[[f64; N]],
) -> (SVector<f64, N>, SMatrix<f64, N, N>, f64) {
    let p0 = SVector::from(points[0]);
    let (mut s1, mut s2, mut size) = (SVector::zeros(), SMatrix::zeros(), 0.0f64);
    for p in points {
        let d = SVector::from(*p) - p0;
        s1 += d;
        s2 += d * d.transpose();
        size = p.iter().fold(size, |a, v| a.max(v.abs()));
    }
    let n = points.len() as f64;
    let m = s1 / n;
    (p0 + m, s2 - m * m.transpose() * n, size)
}

/// How many independent directions a scatter of points of any dimension spans (0: all points
/// coincide, 1: on a line, 2: in a plane, …), with its eigenvalues ascending and their unit
/// eigenvectors. `size` is the largest coordinate magnitude of the `n` points: the scale for
/// "zero".
pub(crate) fn scatter_rank<const N: usize>(
    s: &SMatrix<f64, N, N>,
    size: f64,
    n: usize,
) -> (usize, [f64; N], [SVector<f64, N>; N]) {
    // The eigen-decomposition at run-time size: the same algorithm for any N without the
    // dimension bounds nalgebra's static form needs.
    let e = DMatrix::from_column_slice(N, N, s.as_slice()).symmetric_eigen();
    let mut idx: [usize; N] = std::array::from_fn(|i| i);
    idx.sort_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]));
    let l = idx.map(|i| e.eigenvalues[i]);
    let v = idx.map(|i| SVector::from_fn(|r, _| e.eigenvectors[(r, i)]));
    // A spread of 1e-10 of the data's size per point, or the rounding of the eigenvalues
    // themselves (ε‖S‖): exactly collinear points leave rounding-level eigenvalues behind.
    let tol = ((1e-10 * size).powi(2) * n as f64).max(64.0 * f64::EPSILON * l[N - 1].abs())
        + f64::MIN_POSITIVE;
    (l.iter().filter(|&&x| x > tol).count(), l, v)
}

/// The unit axes every rotation of a set leaves alone, from the sum of the `n` rotations:
/// none when they turn about at least two axes, one when all turn about one axis, three when
/// they are all the same. Such an axis `a` has `R_i a` the same for every i, so an offset
/// along it in the rotated frame moves every row as a translation does (hand-eye ver.2's
/// h_p, a pivot's tip offset).
pub(crate) fn common_axes(sum: &Matrix3<f64>, n: usize) -> Vec<Vector3<f64>> {
    let mean = sum / n.max(1) as f64;
    // Σ (R_i − M)ᵀ(R_i − M) = Σ R_iᵀR_i − n MᵀM = n (I − MᵀM) for rotations.
    let spread = (Matrix3::identity() - mean.transpose() * mean) * n as f64;
    let e = spread.symmetric_eigen();
    let tol = 1e-12 * n as f64;
    (0..3)
        .filter(|&i| e.eigenvalues[i] <= tol)
        .map(|i| e.eigenvectors.column(i).into_owned())
        .collect()
}

/// Formats a vector compactly.
pub(crate) fn fmt_axis(v: &Vector3<f64>) -> String {
    let v = if v
        .iter()
        .copied()
        .fold(0.0, |a: f64, x| if x.abs() > a.abs() { x } else { a })
        < 0.0
    {
        -v
    } else {
        *v
    };
    // Rounding noise prints as 0.000, not −0.000.
    let c = |x: f64| if x.abs() < 5e-4 { 0.0 } else { x };
    format!("[{:.3}, {:.3}, {:.3}]", c(v.x), c(v.y), c(v.z))
}

/// The centroid of `points` and the direction they spread most along (the scatter's largest
/// eigenvector).
pub(crate) fn centroid_and_line(points: &[[f64; 3]]) -> (Vector3<f64>, Vector3<f64>) {
    let (c, scatter, size) = centroid_scatter(points);
    let (_, _, v) = scatter_rank(&scatter, size, points.len());
    (c, v[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rank check in two dimensions, as a 2-D module (a circle fit) uses it: points on a
    /// line span one direction, along the line; a spread set spans two.
    #[test]
    fn the_rank_check_works_in_two_dimensions() {
        let line: Vec<[f64; 2]> = (0..10)
            .map(|i| [1.0 + i as f64, 2.0 + 2.0 * i as f64])
            .collect();
        let (c, s, size) = centroid_scatter(&line);
        assert!((c[0] - 5.5).abs() < 1e-12 && (c[1] - 11.0).abs() < 1e-12);
        let (rank, _, v) = scatter_rank(&s, size, line.len());
        assert_eq!(rank, 1);
        assert!((v[1][1] / v[1][0] - 2.0).abs() < 1e-9, "{:?}", v[1]);
        let spread: Vec<[f64; 2]> = (0..10)
            .map(|i| [(i as f64).cos(), (i as f64).sin()])
            .collect();
        let (_, s, size) = centroid_scatter(&spread);
        assert_eq!(scatter_rank(&s, size, spread.len()).0, 2);
    }

    #[test]
    fn describes_the_largest_components() {
        let d = [0.0, 0.0, -0.2, 0.0, 0.0, 0.0, 0.0, 0.0, -0.98];
        assert_eq!(
            describe(&d, &crate::hand_eye::HAND_EYE_V2_NAMES),
            "h_p z (0.98) + camera translation z (0.20)"
        );
    }

    fn spread_rank(points: &[[f64; 3]]) -> usize {
        let (_, s, size) = centroid_scatter(points);
        scatter_rank(&s, size, points.len()).0
    }

    #[test]
    fn spread_rank_sees_lines_and_points() {
        assert_eq!(spread_rank(&[[1.0, 2.0, 3.0]; 4]), 0);
        assert_eq!(
            spread_rank(&[[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0]]),
            1
        );
        assert_eq!(
            spread_rank(&[[0.0, 0.0, 5.0], [1.0, 0.0, 5.0], [0.0, 1.0, 5.0]]),
            2
        );
    }

    /// The screen lets Gaussian noise through as "not dominated" and passes on a single gross
    /// row and periodic outliers, which the pseudo-random sample cannot line up with.
    #[test]
    fn the_outlier_screen_sees_gross_rows_and_not_noise() {
        let mut rng = crate::sampling::Rng::new(5);
        let total = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>();
        for dims in [1usize, 3] {
            let noise: Vec<f64> = (0..100_000)
                .map(|_| (0..dims).map(|_| rng.gauss().powi(2)).sum::<f64>().sqrt())
                .collect();
            assert!(
                !may_be_dominated(&noise, total(&noise)),
                "Gaussian noise in {dims} dimensions"
            );
            let mut one = noise.clone();
            one[4321] = 1000.0;
            assert!(may_be_dominated(&one, total(&one)));
            let mut periodic = noise.clone();
            for v in periodic.iter_mut().step_by(100) {
                *v = 30.0;
            }
            assert!(may_be_dominated(&periodic, total(&periodic)));
        }
    }
}
