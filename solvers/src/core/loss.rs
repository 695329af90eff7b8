//! Robust loss functions ρ(s) of a block's squared residual norm s = ‖r‖².
//!
//! Definitions as in Ceres, with the scale `a` in the residual's units (b = a²): inside the
//! scale every loss is ≈ s, beyond it grows slower (Huber, soft-L1: linearly in ‖r‖; Cauchy:
//! logarithmically; Tukey: not at all).

use crate::Error;

/// A robust loss applied per residual block.
///
/// ```
/// use nlls_solvers::Loss;
/// let [rho, d1, _] = Loss::Huber(1.0).evaluate(4.0); // ‖r‖ = 2, beyond the scale
/// assert_eq!(rho, 2.0 * (4.0f64).sqrt() - 1.0);
/// assert_eq!(d1, 0.5);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Loss {
    /// Plain least squares, ρ(s) = s.
    #[default]
    Trivial,
    /// ρ(s) = s for s ≤ a², 2a√s − a² beyond.
    Huber(f64),
    /// ρ(s) = a² ln(1 + s/a²).
    Cauchy(f64),
    /// ρ(s) = 2a² (√(1 + s/a²) − 1).
    SoftL1(f64),
    /// ρ(s) = a²/3 (1 − (1 − s/a²)³) for s ≤ a², a²/3 beyond.
    Tukey(f64),
}

/// `none`, `huber:A`, `cauchy:A`, `soft-l1:A` or `tukey:A`: the command line's spelling.
impl std::fmt::Display for Loss {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Loss::Trivial => f.write_str("none"),
            Loss::Huber(a) => write!(f, "huber:{a}"),
            Loss::Cauchy(a) => write!(f, "cauchy:{a}"),
            Loss::SoftL1(a) => write!(f, "soft-l1:{a}"),
            Loss::Tukey(a) => write!(f, "tukey:{a}"),
        }
    }
}

impl Loss {
    /// The scale `a`, if the loss has one.
    pub fn scale(&self) -> Option<f64> {
        match *self {
            Loss::Trivial => None,
            Loss::Huber(a) | Loss::Cauchy(a) | Loss::SoftL1(a) | Loss::Tukey(a) => Some(a),
        }
    }

    /// Checks that the scale is positive and finite.
    pub fn validate(&self) -> Result<(), Error> {
        match self.scale() {
            Some(a) if !(a.is_finite() && a > 0.0) => Err(Error::InvalidOptions(format!(
                "loss scale must be positive and finite, got {a}"
            ))),
            _ => Ok(()),
        }
    }

    /// `[ρ(s), ρ'(s), ρ''(s)]`.
    pub fn evaluate(&self, s: f64) -> [f64; 3] {
        match *self {
            Loss::Trivial => [s, 1.0, 0.0],
            Loss::Huber(a) => {
                let b = a * a;
                if s <= b {
                    [s, 1.0, 0.0]
                } else {
                    let r = s.sqrt();
                    [2.0 * a * r - b, a / r, -0.5 * a / (s * r)]
                }
            }
            Loss::Cauchy(a) => {
                let b = a * a;
                let sum = 1.0 + s / b;
                let inv = 1.0 / sum;
                [b * sum.ln(), inv, -inv * inv / b]
            }
            Loss::SoftL1(a) => {
                let b = a * a;
                let sum = 1.0 + s / b;
                let tmp = sum.sqrt();
                [2.0 * b * (tmp - 1.0), 1.0 / tmp, -0.5 / (b * sum * tmp)]
            }
            Loss::Tukey(a) => {
                let b = a * a;
                if s <= b {
                    let v = 1.0 - s / b;
                    [b / 3.0 * (1.0 - v * v * v), v * v, -2.0 * v / b]
                } else {
                    [b / 3.0, 0.0, 0.0]
                }
            }
        }
    }

    /// Triggs' correction for the covariance: scales `J` (row-major, `n` columns) in place so
    /// that `J̃ᵀJ̃ = ρ' JᵀJ + 2ρ'' Jᵀr rᵀJ`, the Hessian of `½ρ(‖r‖²)` without the residuals'
    /// second derivatives, also where `ρ'' < 0` (where the solver's [`Loss::correct`] keeps
    /// `ρ' JᵀJ`, a positive-definite model); the curvature along `r` is clamped at zero where
    /// it turns negative (a redescending loss beyond its inflection). `r` becomes `√ρ' r`.
    /// Returns `½ρ(s)`.
    pub(crate) fn correct_hessian(&self, r: &mut [f64], j: &mut [f64], n: usize) -> f64 {
        let s: f64 = r.iter().map(|v| v * v).sum();
        let [rho, d1, d2] = self.evaluate(s);
        let sqrt_d1 = d1.max(0.0).sqrt();
        // J̃ = √ρ' (I − α r rᵀ/s) J with (1 − α)² = 1 + 2sρ''/ρ'.
        let alpha = if s > 0.0 && d1 > 0.0 {
            1.0 - (1.0 + 2.0 * s * d2 / d1).max(0.0).sqrt()
        } else {
            0.0
        };
        for c in 0..n {
            let rtj: f64 = r.iter().enumerate().map(|(k, rk)| rk * j[k * n + c]).sum();
            for (k, rk) in r.iter().enumerate() {
                let shrink = if alpha != 0.0 {
                    alpha / s * rk * rtj
                } else {
                    0.0
                };
                j[k * n + c] = sqrt_d1 * (j[k * n + c] - shrink);
            }
        }
        r.iter_mut().for_each(|v| *v *= sqrt_d1);
        0.5 * rho
    }

    /// Applies Ceres' corrector to one block: scales `r` and `J` (row-major, `n` columns) in
    /// place so that `½‖r‖²` and `JᵀJ`, `Jᵀr` of the corrected block are the robustified cost's
    /// Gauss-Newton model. Returns `½ρ(s)`.
    pub(crate) fn correct(&self, r: &mut [f64], j: Option<&mut [f64]>, n: usize) -> f64 {
        let s: f64 = r.iter().map(|v| v * v).sum();
        if let Loss::Trivial = self {
            return 0.5 * s;
        }
        let [rho, d1, d2] = self.evaluate(s);
        let sqrt_d1 = d1.max(0.0).sqrt();
        let (scaling, alpha_sq_norm) = if s == 0.0 || d2 <= 0.0 || d1 <= 0.0 {
            (sqrt_d1, 0.0)
        } else {
            // Triggs' correction: r̃ = √ρ'/(1−α) r, J̃ = √ρ' (I − α r rᵀ/‖r‖²) J.
            let d = 1.0 + 2.0 * s * d2 / d1;
            let alpha = 1.0 - d.max(0.0).sqrt();
            (sqrt_d1 / (1.0 - alpha), alpha / s)
        };
        if let Some(j) = j {
            if alpha_sq_norm != 0.0 {
                for c in 0..n {
                    let rtj: f64 = r.iter().enumerate().map(|(k, rk)| rk * j[k * n + c]).sum();
                    for (k, rk) in r.iter().enumerate() {
                        j[k * n + c] = sqrt_d1 * (j[k * n + c] - alpha_sq_norm * rk * rtj);
                    }
                }
            } else {
                j.iter_mut().for_each(|v| *v *= sqrt_d1);
            }
        }
        r.iter_mut().for_each(|v| *v *= scaling);
        0.5 * rho
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn losses_print_as_the_command_line_spells_them() {
        let printed: Vec<String> = [
            Loss::Trivial,
            Loss::Huber(0.01),
            Loss::Cauchy(2.5e-3),
            Loss::SoftL1(1.0),
            Loss::Tukey(0.3),
        ]
        .iter()
        .map(Loss::to_string)
        .collect();
        assert_eq!(
            printed,
            [
                "none",
                "huber:0.01",
                "cauchy:0.0025",
                "soft-l1:1",
                "tukey:0.3"
            ]
        );
    }

    /// ρ' and ρ'' against central differences of ρ, inside and beyond the scale.
    #[test]
    fn derivatives_match_finite_differences() {
        for loss in [
            Loss::Huber(0.7),
            Loss::Cauchy(0.7),
            Loss::SoftL1(0.7),
            Loss::Tukey(0.7),
        ] {
            for s in [0.01, 0.2, 0.45, 1.3, 7.0] {
                let h = 1e-6 * s;
                let [_, d1, d2] = loss.evaluate(s);
                let [p, q, _] = loss.evaluate(s + h);
                let [m, n, _] = loss.evaluate(s - h);
                let fd1 = (p - m) / (2.0 * h);
                let fd2 = (q - n) / (2.0 * h);
                assert!((d1 - fd1).abs() < 1e-6, "{loss:?} s={s}: {d1} vs {fd1}");
                assert!(
                    (d2 - fd2).abs() < 1e-4 * (1.0 + fd2.abs()),
                    "{loss:?} s={s}: {d2} vs {fd2}"
                );
            }
        }
    }

    #[test]
    fn small_residuals_are_plain_least_squares() {
        for loss in [
            Loss::Huber(1.0),
            Loss::Cauchy(1.0),
            Loss::SoftL1(1.0),
            Loss::Tukey(1.0),
        ] {
            let [rho, d1, _] = loss.evaluate(1e-8);
            assert!(
                (rho - 1e-8).abs() < 1e-15 && (d1 - 1.0).abs() < 1e-7,
                "{loss:?}"
            );
        }
    }

    #[test]
    fn bad_scale_is_rejected() {
        assert!(Loss::Cauchy(0.0).validate().is_err());
        assert!(Loss::Huber(f64::NAN).validate().is_err());
        assert!(Loss::Tukey(0.1).validate().is_ok());
    }
}
