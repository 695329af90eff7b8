//! The 27 NIST StRD models, written once generically (for dual numbers) and, for four of the
//! model forms, with analytic Jacobians as well.

use super::Dataset;
use nlls_solvers::{Euclidean, EvalError, Problem, Scalar};
use std::f64::consts::PI;

/// The model of a NIST StRD problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Model {
    /// b1 (1 − exp(−b2 x)): Misra1a, BoxBOD.
    Misra1a,
    /// exp(−b1 x) / (b2 + b3 x): Chwirut1, Chwirut2.
    Chwirut,
    /// b1 exp(−b2 x) + b3 exp(−b4 x) + b5 exp(−b6 x): Lanczos1–3.
    Lanczos,
    /// b1 exp(−b2 x) + b3 exp(−(x − b4)²/b5²) + b6 exp(−(x − b7)²/b8²): Gauss1–3.
    Gauss,
    /// b1 x^b2.
    DanWood,
    /// b1 (1 − (1 + b2 x/2)^−2).
    Misra1b,
    /// (b1 + b2 x + b3 x²) / (1 + b4 x + b5 x²).
    Kirby2,
    /// (b1 + b2 x + b3 x² + b4 x³) / (1 + b5 x + b6 x² + b7 x³): Hahn1, Thurber.
    Rational33,
    /// log y = b1 − b2 x1 exp(−b3 x2).
    Nelson,
    /// b1 + b2 exp(−x b4) + b3 exp(−x b5).
    Mgh17,
    /// b1 (1 − (1 + 2 b2 x)^−½).
    Misra1c,
    /// b1 b2 x / (1 + b2 x).
    Misra1d,
    /// b1 − b2 x − arctan(b3 / (x − b4)) / π.
    Roszman1,
    /// Three harmonic terms, periods 12, b4 and b7.
    Enso,
    /// b1 (x² + b2 x) / (x² + b3 x + b4).
    Mgh09,
    /// b1 / (1 + exp(b2 − b3 x)).
    Rat42,
    /// b1 exp(b2 / (x + b3)).
    Mgh10,
    /// (b1/b2) exp(−½ ((x − b3)/b2)²).
    Eckerle4,
    /// b1 / (1 + exp(b2 − b3 x))^(1/b4).
    Rat43,
    /// b1 (b2 + x)^(−1/b3).
    Bennett5,
}

impl Model {
    /// The model of the dataset called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "Misra1a" | "BoxBOD" => Model::Misra1a,
            "Chwirut1" | "Chwirut2" => Model::Chwirut,
            "Lanczos1" | "Lanczos2" | "Lanczos3" => Model::Lanczos,
            "Gauss1" | "Gauss2" | "Gauss3" => Model::Gauss,
            "DanWood" => Model::DanWood,
            "Misra1b" => Model::Misra1b,
            "Kirby2" => Model::Kirby2,
            "Hahn1" | "Thurber" => Model::Rational33,
            "Nelson" => Model::Nelson,
            "MGH17" => Model::Mgh17,
            "Misra1c" => Model::Misra1c,
            "Misra1d" => Model::Misra1d,
            "Roszman1" => Model::Roszman1,
            "ENSO" => Model::Enso,
            "MGH09" => Model::Mgh09,
            "Rat42" => Model::Rat42,
            "MGH10" => Model::Mgh10,
            "Eckerle4" => Model::Eckerle4,
            "Rat43" => Model::Rat43,
            "Bennett5" => Model::Bennett5,
            _ => return None,
        })
    }

    /// Number of parameters.
    pub fn num_params(&self) -> usize {
        match self {
            Model::Misra1a | Model::DanWood | Model::Misra1b | Model::Misra1c | Model::Misra1d => 2,
            Model::Chwirut
            | Model::Nelson
            | Model::Rat42
            | Model::Mgh10
            | Model::Eckerle4
            | Model::Bennett5 => 3,
            Model::Roszman1 | Model::Mgh09 | Model::Rat43 => 4,
            Model::Kirby2 | Model::Mgh17 => 5,
            Model::Lanczos => 6,
            Model::Rational33 => 7,
            Model::Gauss => 8,
            Model::Enso => 9,
        }
    }

    /// Whether [`Model::jacobian`] has a closed form for this model.
    pub fn has_analytic(&self) -> bool {
        matches!(
            self,
            Model::Misra1a | Model::Chwirut | Model::Rat42 | Model::Eckerle4
        )
    }

    /// The model value f(x; b) (for Nelson: of log y).
    pub fn value<D: Scalar>(&self, b: &[D], x: &[f64]) -> Result<D, String> {
        let x0 = x[0];
        let one = D::from(1.0);
        Ok(match self {
            Model::Misra1a => b[0] * (one - (-(b[1] * x0)).exp()),
            Model::Chwirut => (-(b[0] * x0)).exp() / (b[1] + b[2] * x0),
            Model::Lanczos => {
                b[0] * (-(b[1] * x0)).exp()
                    + b[2] * (-(b[3] * x0)).exp()
                    + b[4] * (-(b[5] * x0)).exp()
            }
            Model::Gauss => {
                let g1 = (-b[1] * x0).exp() * b[0];
                let u = (-b[3] + x0) / b[4];
                let v = (-b[6] + x0) / b[7];
                g1 + b[2] * (-(u * u)).exp() + b[5] * (-(v * v)).exp()
            }
            Model::DanWood => {
                if x0 <= 0.0 {
                    return Err(format!("x = {x0} must be positive"));
                }
                b[0] * (b[1] * x0.ln()).exp()
            }
            Model::Misra1b => {
                let t = one + b[1] * (x0 / 2.0);
                b[0] * (one - t.powi(-2))
            }
            Model::Kirby2 => {
                (b[0] + b[1] * x0 + b[2] * (x0 * x0)) / (one + b[3] * x0 + b[4] * (x0 * x0))
            }
            Model::Rational33 => {
                let (x2, x3) = (x0 * x0, x0 * x0 * x0);
                (b[0] + b[1] * x0 + b[2] * x2 + b[3] * x3)
                    / (one + b[4] * x0 + b[5] * x2 + b[6] * x3)
            }
            Model::Nelson => b[0] - b[1] * x0 * (-(b[2] * x[1])).exp(),
            Model::Mgh17 => b[0] + b[1] * (-(b[3] * x0)).exp() + b[2] * (-(b[4] * x0)).exp(),
            Model::Misra1c => {
                let t = one + b[1] * (2.0 * x0);
                if t.re() <= 0.0 {
                    return Err("1 + 2 b2 x must be positive".into());
                }
                b[0] * (one - t.sqrt().recip())
            }
            Model::Misra1d => b[0] * b[1] * x0 / (one + b[1] * x0),
            Model::Roszman1 => b[0] - b[1] * x0 - (b[2] / (-b[3] + x0)).atan() / PI,
            Model::Enso => {
                let w = 2.0 * PI * x0;
                let (s12, c12) = (w / 12.0).sin_cos();
                let (s4, c4) = (b[3].recip() * w).sin_cos();
                let (s7, c7) = (b[6].recip() * w).sin_cos();
                b[0] + b[1] * c12 + b[2] * s12 + b[4] * c4 + b[5] * s4 + b[7] * c7 + b[8] * s7
            }
            Model::Mgh09 => b[0] * (b[1] * x0 + x0 * x0) / (b[2] * x0 + b[3] + x0 * x0),
            Model::Rat42 => b[0] / (one + (b[1] - b[2] * x0).exp()),
            Model::Mgh10 => b[0] * (b[1] / (b[2] + x0)).exp(),
            Model::Eckerle4 => {
                let u = (-b[2] + x0) / b[1];
                b[0] / b[1] * (u * u * (-0.5)).exp()
            }
            Model::Rat43 => {
                let base = one + (b[1] - b[2] * x0).exp();
                b[0] / (base.ln() / b[3]).exp()
            }
            Model::Bennett5 => {
                let base = b[1] + x0;
                if base.re() <= 0.0 {
                    return Err("b2 + x must be positive".into());
                }
                b[0] * (base.ln() * (-b[2].recip())).exp()
            }
        })
    }

    /// Residual `y − f` and its gradient `−∂f/∂b` for the models with a closed form.
    pub fn jacobian(&self, b: &[f64], x: &[f64], y: f64, jac: &mut [f64]) -> Option<f64> {
        let x = x[0];
        Some(match self {
            Model::Misra1a => {
                let e = (-b[1] * x).exp();
                jac[0] = -(1.0 - e);
                jac[1] = -b[0] * x * e;
                y - b[0] * (1.0 - e)
            }
            Model::Chwirut => {
                let e = (-b[0] * x).exp();
                let d = b[1] + b[2] * x;
                let f = e / d;
                jac[0] = x * f;
                jac[1] = f / d;
                jac[2] = x * f / d;
                y - f
            }
            Model::Rat42 => {
                let e = (b[1] - b[2] * x).exp();
                let d = 1.0 + e;
                jac[0] = -1.0 / d;
                jac[1] = b[0] * e / (d * d);
                jac[2] = -b[0] * x * e / (d * d);
                y - b[0] / d
            }
            Model::Eckerle4 => {
                let u = (x - b[2]) / b[1];
                let e = (-0.5 * u * u).exp();
                let f = b[0] / b[1] * e;
                jac[0] = -e / b[1];
                // ∂f/∂b2 = f (u² − 1) / b2, ∂f/∂b3 = f u / b2.
                jac[1] = -f * (u * u - 1.0) / b[1];
                jac[2] = -f * u / b[1];
                y - f
            }
            _ => return None,
        })
    }
}

/// A NIST StRD problem as an nlls [`Problem`]: one residual `y − f(x; b)` per observation.
#[derive(Debug, Clone)]
pub struct NistProblem {
    /// The model.
    pub model: Model,
    y: Vec<f64>,
    x: Vec<Vec<f64>>,
    space: Euclidean,
}

impl NistProblem {
    /// The problem of a dataset; `None` if its name is not one of the 27.
    pub fn from_dataset(d: &Dataset) -> Option<Self> {
        let model = Model::from_name(&d.name)?;
        if model.num_params() != d.certified.len() {
            return None;
        }
        // Nelson fits log y.
        let y = if model == Model::Nelson {
            d.y.iter().map(|v| v.ln()).collect()
        } else {
            d.y.clone()
        };
        Some(Self {
            model,
            y,
            x: d.x.clone(),
            space: Euclidean::new(model.num_params()),
        })
    }
}

impl Problem for NistProblem {
    type Manifold = Euclidean;
    fn manifold(&self) -> &Euclidean {
        &self.space
    }
    fn num_blocks(&self) -> usize {
        self.y.len()
    }
    fn block_size(&self) -> usize {
        1
    }
    fn residual<D: Scalar>(&self, b: &[D], i: usize, out: &mut [D]) -> Result<(), EvalError> {
        let f = self
            .model
            .value(b, &self.x[i])
            .map_err(|reason| EvalError::OutOfDomain { block: i, reason })?;
        out[0] = -f + self.y[i];
        Ok(())
    }
    fn has_analytic_jacobian(&self) -> bool {
        self.model.has_analytic()
    }
    fn jacobian(&self, b: &[f64], i: usize, r: &mut [f64], j: &mut [f64]) -> Result<(), EvalError> {
        r[0] = self
            .model
            .jacobian(b, &self.x[i], self.y[i], j)
            .ok_or(EvalError::NotProvided)?;
        Ok(())
    }
}
