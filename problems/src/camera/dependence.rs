//! Camera parameters the views determine only in combination.
//!
//! A model can have more freedom than a set of views pins down: OpenCV's rational model
//! `(1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)` draws nearly the same curve
//! over a 45° field with its numerator and denominator scaled together or sharing a near-root,
//! so k1 and k4 (and k2 and k5) move together. The fit then reaches one of many near-equal
//! points, and the standard errors of the linearization there say little: on some files they
//! are large (k1 = −20.6 ± 24.9), on others small and the estimate a hundred of them from the
//! lens's k1 (−10.47 ± 0.06 against 0.26), because the valley of near-equal fits curves away
//! from the tangent the linearization sees. Neither the σ nor the cost shows it; the
//! correlation matrix of the parameters does: its smallest eigenvalue λ is the variance, in
//! units of each member's own variance, of the combination the data determine best, so
//! `1/√λ` is how many times better that combination is determined than its members.

use super::CameraModel;
use crate::observability::describe;
use nalgebra::{DMatrix, SymmetricEigen};

/// The smallest eigenvalue of the free camera parameters' correlation matrix below which they
/// are called nearly dependent (one combination determined more than `1/√λ ≈ 3 000` times
/// better than its members). Measured on 100 20-view files of each model's own lens
/// (`scripts/camera_dependence_figures.py`): the rational model gives 4e-16 to 3e-8 on every
/// file (7 more singular), where 41 % of the fits have a distortion term more than 3 standard
/// errors from the lens's; OpenCV's default model 2e-3 and above, fisheye 3e-5, the double
/// sphere 1e-6 (its ξ trades with the focal length), EUCM 8e-3; the rational model with k3, k5,
/// k6 held 6e-12 on 4 files, 1e-6 and above on the others.
pub const DEPENDENT_EIGENVALUE: f64 = 1e-7;

/// The combination of the camera's parameters the data determine best relative to its
/// members, when it is `DEPENDENT_EIGENVALUE` or less: its eigenvalue and its direction over
/// all `n` parameters (in units of each one's standard error; 0 for held ones).
#[derive(Debug, Clone, PartialEq)]
pub struct Dependence {
    /// The smallest eigenvalue of the correlation matrix.
    pub eigenvalue: f64,
    /// Its unit eigenvector, spread over every parameter (0 for the held ones).
    pub direction: Vec<f64>,
}

impl Dependence {
    /// From the parameters' `n × n` covariance (row-major; held parameters have zero rows):
    /// `None` when the free ones are not nearly dependent, when fewer than two are free, or
    /// when the covariance is not finite.
    pub fn from_covariance(covariance: &[f64], n: usize) -> Option<Self> {
        if covariance.len() != n * n || covariance.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let free: Vec<usize> = (0..n).filter(|&i| covariance[i * n + i] > 0.0).collect();
        if free.len() < 2 {
            return None;
        }
        let sd: Vec<f64> = free.iter().map(|&i| covariance[i * n + i].sqrt()).collect();
        let k = free.len();
        let corr = DMatrix::from_fn(k, k, |a, b| {
            covariance[free[a] * n + free[b]] / (sd[a] * sd[b])
        });
        let eigen = SymmetricEigen::new(corr);
        let (at, &eigenvalue) = eigen
            .eigenvalues
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))?;
        if eigenvalue > DEPENDENT_EIGENVALUE {
            return None;
        }
        let mut direction = vec![0.0; n];
        for (a, &i) in free.iter().enumerate() {
            direction[i] = eigen.eigenvectors[(a, at)];
        }
        Some(Self {
            eigenvalue,
            direction,
        })
    }

    /// A combination the views leave free to working precision (`JᵀJ` singular): `direction`
    /// over all `n` parameters (0 for held ones), normalized here; `None` if it does not move
    /// the camera's parameters.
    pub fn exact(mut direction: Vec<f64>) -> Option<Self> {
        let norm = direction.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm > 0.0) {
            return None;
        }
        direction.iter_mut().for_each(|v| *v /= norm);
        Some(Self {
            eigenvalue: 0.0,
            direction,
        })
    }

    /// The warning in the model's terms: which parameters move together, how much better
    /// their combination is known than each, what that means for their values and standard
    /// errors, and what to hold.
    pub fn warning(&self, model: CameraModel) -> String {
        let names = model.param_names();
        // A direction of another model's length is read over the parameters both have.
        let direction = &self.direction[..self.direction.len().min(names.len())];
        // The members in the model's order; the combination below lists them by weight.
        let mut listed: Vec<&str> = direction
            .iter()
            .zip(&names)
            .filter(|(v, _)| v.abs() >= 0.1)
            .map(|(_, &name)| name)
            .collect();
        if listed.is_empty() {
            listed.push("the camera's parameters");
        }
        let times = 1.0 / self.eigenvalue.max(f64::MIN_POSITIVE).sqrt();
        let remedy = match model {
            CameraModel::Rational | CameraModel::RationalThinPrism => {
                "the rational model has more terms than these views determine: hold the \
                 highest of numerator and denominator (--fix k3,k5,k6, which keeps k1, k2 and \
                 k4), or use --model opencv"
            }
            _ => "hold one of them (--fix) or use a model with fewer terms",
        };
        if self.eigenvalue == 0.0 {
            let free = match listed.as_slice() {
                [one] => {
                    format!("the views leave {one} free to working precision (with the poses)")
                }
                many => format!(
                    "{} are dependent to working precision (the views leave a combination of \
                     them free)",
                    many.join(", ")
                ),
            };
            return format!(
                "no standard errors: {free}, so their values are not the lens's own (other \
                 values draw the same image); {remedy}"
            );
        }
        format!(
            "{} are nearly dependent: the views determine the combination {} (each in units \
             of its standard error) {:.0e} times better than any one of them, so their values \
             are not the lens's own (other values draw nearly the same image) and their \
             standard errors come from a linearization that does not hold along that \
             combination; {remedy}",
            listed.join(", "),
            describe(direction, &names),
            times
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The covariance `S C S` of standard errors `s` and correlations `c` (row-major).
    fn covariance(s: &[f64], c: &[f64]) -> Vec<f64> {
        let n = s.len();
        (0..n * n).map(|k| s[k / n] * s[k % n] * c[k]).collect()
    }

    #[test]
    fn two_parameters_that_move_together_are_named_with_their_ratio() {
        // Correlation 1 − 5e-9 between parameters 1 and 2: λ = 5e-9, 1/√λ ≈ 14 000.
        let rho = 1.0 - 5e-9;
        let c = [1.0, 0.0, 0.0, 0.0, 1.0, rho, 0.0, rho, 1.0];
        let d = Dependence::from_covariance(&covariance(&[1.0, 30.0, 0.02], &c), 3).unwrap();
        assert!((d.eigenvalue - 5e-9).abs() < 1e-12, "{}", d.eigenvalue);
        let half = 0.5f64.sqrt();
        assert!(d.direction[0].abs() < 1e-9);
        assert!((d.direction[1].abs() - half).abs() < 1e-6);
        assert!((d.direction[1] + d.direction[2]).abs() < 1e-6);
        let names = ["fx", "fy", "cx", "cy", "xi", "alpha"];
        let mut cov = vec![0.0; 36];
        let c3 = covariance(&[1.0, 30.0, 0.02], &c);
        // Spread onto parameters 4 and 5 of the double sphere, the rest held.
        for (a, &i) in [0usize, 4, 5].iter().enumerate() {
            for (b, &j) in [0usize, 4, 5].iter().enumerate() {
                cov[i * 6 + j] = c3[a * 3 + b];
            }
        }
        let d = Dependence::from_covariance(&cov, 6).unwrap();
        let w = d.warning(CameraModel::DoubleSphere);
        assert!(w.starts_with("xi, alpha are nearly dependent"), "{w}");
        assert!(w.contains("1e4 times better"), "{w}");
        assert!(!w.contains(names[0]), "{w}");
    }

    #[test]
    fn correlated_but_determined_parameters_are_not_flagged() {
        // Correlation 0.999 (λ = 1e-3: the best combination known 32 times better than its
        // members), as strong as OpenCV's k1 and k2 often are: not a dependence.
        let rho = 0.999;
        let c = [1.0, rho, rho, 1.0];
        assert_eq!(
            Dependence::from_covariance(&covariance(&[2.0, 5.0], &c), 2),
            None
        );
        // Held parameters (zero rows) and a single free one: nothing to compare.
        let mut one = vec![0.0; 9];
        one[4] = 3.0;
        assert_eq!(Dependence::from_covariance(&one, 3), None);
        // Not finite, or not n × n: no claim.
        let mut bad = covariance(&[1.0, 1.0], &[1.0, 1.0, 1.0, 1.0]);
        bad[1] = f64::NAN;
        assert_eq!(Dependence::from_covariance(&bad, 2), None);
        assert_eq!(Dependence::from_covariance(&[1.0; 3], 2), None);
    }

    #[test]
    fn the_rational_models_warning_says_what_to_hold() {
        let n = CameraModel::Rational.num_params();
        // k1 (index 4) and k4 (index 9) move together.
        let mut cov = vec![0.0; n * n];
        for i in 0..n {
            cov[i * n + i] = 1.0;
        }
        let rho = 1.0 - 1e-10;
        cov[4 * n + 9] = rho;
        cov[9 * n + 4] = rho;
        let w = Dependence::from_covariance(&cov, n)
            .unwrap()
            .warning(CameraModel::Rational);
        assert!(w.starts_with("k1, k4 are nearly dependent"), "{w}");
        assert!(w.contains("--fix k3,k5,k6"), "{w}");
        // Exactly dependent: no standard errors, the same members named.
        let mut d = vec![0.0; n];
        (d[4], d[9]) = (3.0, -3.0);
        let w = Dependence::exact(d).unwrap().warning(CameraModel::Rational);
        assert!(
            w.starts_with("no standard errors: k1, k4 are dependent"),
            "{w}"
        );
        assert_eq!(Dependence::exact(vec![0.0; n]), None);
        let mut d = vec![0.0; n];
        d[9] = 1.0;
        let w = Dependence::exact(d.clone())
            .unwrap()
            .warning(CameraModel::Rational);
        assert!(
            w.starts_with("no standard errors: the views leave k4 free"),
            "{w}"
        );
        // A direction of another model's length is read over the parameters both have, not
        // indexed past: the 9-parameter opencv model has no index 9.
        let w = Dependence::exact(d).unwrap().warning(CameraModel::OpenCv);
        assert!(
            w.starts_with("no standard errors: the views leave the camera's parameters free"),
            "{w}"
        );
    }
}
