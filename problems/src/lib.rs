//! # nlls-problems
//!
//! The lecture's calibration problems as nlls problem modules, one file each, all of the same
//! shape: a data type with constructors and a CSV loader, a generic residual (for dual numbers)
//! and the lecture's analytic Jacobian, a closed-form or linear start, and a `fit` entry point
//! taking any [`Solver`](nlls_solvers::Solver).
//!
//! - [`geometry`]: SE(3) with the lecture's update `T(k+1) = T(k) · T(q)` (and the exponential
//!   map), the unit sphere S².
//! - [`registration`]: `a_p = aTb · b_p`.
//! - [`hand_eye`]: `c_p = cTarm · armTh · h_p`, ver.1 (h_p known) and ver.2 (unknown).
//! - [`hand_eye_poses`]: hand-eye from measured target poses `cTt`, eye-to-hand
//!   (`cTt = cTarm · armTh · hTt`) and eye-in-hand (`armTh · hTc · cTt = armTt`): closed forms
//!   (AX = ZB, AX = XB) and the weighted fit of both poses.
//! - [`plane`]: `n · p = d`.
//! - [`sphere`]: `‖p − c‖ = r`, a calibration sphere's centre and radius.
//! - [`pivot`]: `armTh · h_p = arm_p`, a tool's tip and the point it pivots about.
//! - [`camera`]: OpenCV's camera model from a target seen in several views (Zhang's start,
//!   refinement on parameter blocks).
//! - [`pinhole`]: a pinhole camera seen through many views, on parameter blocks.
//! - [`bundle_adjustment`]: cameras and points of BAL files, on parameter blocks with a
//!   Schur complement.
//! - [`plan`]: which measurements to make next (candidates ranked by the information they add).
//! - [`row_sigma`]: a known σ per measurement row (the `sigma` column), for registration,
//!   hand-eye and plane fits.
//!
//! To add a module: write the data type, implement [`Problem`](nlls_solvers::Problem) with the
//! residual generic over [`Scalar`](nlls_solvers::Scalar) (and `jacobian` if you have a closed
//! form), and a `fit` that builds the start and calls the solver; `docs/adding-a-module.md`
//! walks through every step on [`sphere`].

// Every public item carries rustdoc; CI denies warnings.
#![warn(missing_docs)]
// Index loops mirror the matrix formulas they implement.
#![allow(clippy::needless_range_loop)]
// `!(a > b)` is written on purpose: it is also true when a or b is NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod bundle_adjustment;
pub mod camera;
pub mod error;
pub mod geometry;
pub mod hand_eye;
pub mod hand_eye_corners;
pub mod hand_eye_poses;
pub mod io;
pub mod module;
pub mod modules;
pub mod observability;
pub mod pinhole;
pub mod pivot;
pub mod plan;
pub mod plane;
pub mod pose_graph;
pub mod registration;
pub mod rig;
pub mod row_sigma;
mod sampling;
pub mod sphere;
mod sums;
pub mod synth;

pub use error::FitError;

use nlls_solvers::Solution;

/// The result of a module's `fit`: the estimate in the module's own types, the start it came
/// from, and the solver's full solution (report, covariance, residual norms).
#[derive(Debug, Clone, PartialEq)]
pub struct Fit<E> {
    /// The estimate.
    pub estimate: E,
    /// The starting point used.
    pub start: E,
    /// The solver's solution (parameters in stored form).
    pub solution: Solution,
    /// Weakly determined directions, in the problem's terms.
    pub warnings: Vec<String>,
}

impl<E> Fit<E> {
    /// Root mean square of the residual-block norms, √(Σ‖r_i‖²/n).
    pub fn rms_residual(&self) -> f64 {
        self.solution.rms_block_norm()
    }
}
