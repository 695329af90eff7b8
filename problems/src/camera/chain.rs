//! The reprojection residual through a chain of poses: a target point carried into the camera
//! by up to four poses, each an unknown (or held) block taken as it is or inverted — a rig's
//! `rig_T_cam⁻¹ · rig_T_t`, an eye-in-hand's `h_T_c⁻¹ · arm_T_h⁻¹ · arm_T_t`, an
//! eye-to-hand's `c_T_arm · arm_T_h · h_T_t`, and either with a rig's camera in front
//! (`rig_T_cam⁻¹ · h_T_rig⁻¹ · …`).
//!
//! `c_p = F_1 · F_2 · … · F_K · t_p` with `F_f = X_f` or `X_f⁻¹` (block `f` after the
//! camera's), then the camera's pixel `uv(camera, c_p)` ([`Lens`]).

use super::lens::{CameraModel, Lens, project_px};
use super::model::{LinearizePerLens, PixelJacobian, linearize_per_lens, outside, sizes};
use nlls_solvers::{Cost, EvalError, PlusJacobians, Residual, Scalar};

/// The most poses a [`Chain`] holds.
pub const MAX_LINKS: usize = 4;

/// Which poses carry the target point into the camera, left to right, each as stored or
/// inverted: `c_p = F_1 · F_2 · … · t_p`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Chain {
    inverted: [bool; MAX_LINKS],
    len: usize,
}

impl Chain {
    /// A chain of `links.len()` poses (1 to [`MAX_LINKS`]), `true` for one taken inverted.
    ///
    /// # Panics
    /// No link or more than [`MAX_LINKS`].
    pub const fn new(links: &[bool]) -> Self {
        assert!(!links.is_empty() && links.len() <= MAX_LINKS);
        let mut inverted = [false; MAX_LINKS];
        let mut i = 0;
        while i < links.len() {
            inverted[i] = links[i];
            i += 1;
        }
        Self {
            inverted,
            len: links.len(),
        }
    }

    /// The number of poses.
    pub const fn len(&self) -> usize {
        self.len
    }

    /// Never: a chain has at least one pose.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// `R p + t` (`inverted`: `Rᵀ (p − t)`) for a pose stored as `[t, R row-major]`.
#[inline(always)]
fn apply<D: Scalar>(x: &[D], inverted: bool, p: [D; 3]) -> [D; 3] {
    let r = &x[3..12];
    if inverted {
        let d = [p[0] - x[0], p[1] - x[1], p[2] - x[2]];
        [
            r[0] * d[0] + r[3] * d[1] + r[6] * d[2],
            r[1] * d[0] + r[4] * d[1] + r[7] * d[2],
            r[2] * d[0] + r[5] * d[1] + r[8] * d[2],
        ]
    } else {
        [
            r[0] * p[0] + r[1] * p[1] + r[2] * p[2] + x[0],
            r[3] * p[0] + r[4] * p[1] + r[5] * p[2] + x[1],
            r[6] * p[0] + r[7] * p[1] + r[8] * p[2] + x[2],
        ]
    }
}

/// `uv(camera, F_1 · … · F_K · t_p) − uv_measured` (pixels) over the blocks `[camera (the
/// model's parameters), X_1, …, X_K (Se3, 12 stored)]`, generic for dual numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainReprojection {
    /// The point in the target frame, metres.
    pub t_p: [f64; 3],
    /// The pixel it was detected at.
    pub uv: [f64; 2],
    /// The lens model of the camera block.
    pub model: CameraModel,
    /// The poses after the camera block.
    pub chain: Chain,
}

impl Residual for ChainReprojection {
    #[inline(always)]
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let mut p = self.t_p.map(D::from);
        for f in (0..self.chain.len).rev() {
            p = apply(b[1 + f], self.chain.inverted[f], p);
        }
        let uv = project_px(self.model, b[0], None, p).ok_or_else(|| outside(self.model))?;
        r[0] = uv[0] - self.uv[0];
        r[1] = uv[1] - self.uv[1];
        Ok(())
    }
}

/// [`ChainReprojection`] with its Jacobian in closed form: the lens' rows `∂uv/∂camera` and
/// `∂uv/∂c_p` (shared with [`AnalyticReprojection`](super::AnalyticReprojection)) chained
/// through the lecture's columns of each pose's update `X_f · T(q)`. With `L_f` the rotation
/// of `F_1 ⋯ F_{f−1}` and `p_f = F_f ⋯ F_K · t_p`:
/// - `F_f = X_f`: `∂c_p/∂(x, y, z) = L_f R_f e_i`, `∂c_p/∂(α, β, γ) = L_f R_f (e_i × p_{f+1})`;
/// - `F_f = X_f⁻¹`: `(X_f T(q))⁻¹ = T(q)⁻¹ X_f⁻¹`, so `∂c_p/∂(x, y, z) = −L_f e_i` and
///   `∂c_p/∂(α, β, γ) = L_f (p_f × e_i)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalyticChainReprojection(pub ChainReprojection);

/// `a · b` of row-major 3 × 3 matrices.
#[inline(always)]
fn mul(a: &[f64; 9], b: &[f64; 9]) -> [f64; 9] {
    let mut m = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            m[3 * i + j] = a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j];
        }
    }
    m
}

#[inline(always)]
fn transpose(a: &[f64; 9]) -> [f64; 9] {
    [a[0], a[3], a[6], a[1], a[4], a[7], a[2], a[5], a[8]]
}

#[inline(always)]
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `m v`, row-major.
#[inline(always)]
fn times(m: &[f64; 9], v: [f64; 3]) -> [f64; 3] {
    [
        m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
        m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
        m[6] * v[0] + m[7] * v[1] + m[8] * v[2],
    ]
}

impl Cost for AnalyticChainReprojection {
    fn num_residuals(&self) -> usize {
        2
    }
    fn evaluate(&self, params: &[&[f64]], residuals: &mut [f64]) -> Result<(), EvalError> {
        self.0.residual(params, residuals)
    }
    fn linearize(
        &self,
        b: &[&[f64]],
        plus: &PlusJacobians<'_>,
        r: &mut [f64],
        j: &mut [f64],
    ) -> Result<(), EvalError> {
        linearize_per_lens(self, self.0.model, b, plus, r, j)
    }
}

impl LinearizePerLens for AnalyticChainReprojection {
    #[inline(always)]
    fn linearize_lens<L: Lens>(
        &self,
        b: &[&[f64]],
        plus: &PlusJacobians<'_>,
        r: &mut [f64],
        j: &mut [f64],
    ) -> Result<(), EvalError> {
        let (model, chain) = (self.0.model, self.0.chain);
        let k = chain.len;
        let mut poses = [&[0.0; 12]; MAX_LINKS];
        for f in 0..k {
            poses[f] = <&[f64; 12]>::try_from(b[1 + f]).map_err(|_| sizes(model, 1 + f))?;
        }
        // Right to left: p[f] = F_f ⋯ F_K · t_p, p[k] = t_p.
        let mut p = [[0.0; 3]; MAX_LINKS + 1];
        p[k] = self.0.t_p;
        for f in (0..k).rev() {
            p[f] = apply(&poses[f][..], chain.inverted[f], p[f + 1]);
        }
        let t0 = plus.tangent_size(0);
        let stride = t0 + 6 * k;
        let px = PixelJacobian::new::<L>(model, None, b[0], p[0], self.0.uv, plus, j, stride)?;
        r.copy_from_slice(&px.r);
        let dot = |a: &[f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        // L_f, left to right.
        let mut left = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        for f in 0..k {
            let rot: &[f64; 9] = poses[f][3..12].try_into().expect("12 stored values");
            let col = t0 + 6 * f;
            let (lt, lr) = if chain.inverted[f] {
                // Translation columns −L e_i, rotation columns L (p_f × e_i).
                let mut lt = [[0.0; 3]; 3];
                let mut lr = [[0.0; 3]; 3];
                for i in 0..3 {
                    let mut e = [0.0; 3];
                    e[i] = 1.0;
                    lt[i] = times(&left, e).map(|v| -v);
                    lr[i] = times(&left, cross(p[f], e));
                }
                (lt, lr)
            } else {
                let lf = mul(&left, rot);
                let q = times(&lf, p[f + 1]);
                let mut lt = [[0.0; 3]; 3];
                let mut lr = [[0.0; 3]; 3];
                for i in 0..3 {
                    lt[i] = [lf[i], lf[3 + i], lf[6 + i]];
                    // L R (e_i × p) = (L R e_i) × (L R p).
                    lr[i] = cross(lt[i], q);
                }
                (lt, lr)
            };
            for i in 0..3 {
                j[col + i] = dot(&px.du, lt[i]);
                j[stride + col + i] = dot(&px.dv, lt[i]);
                j[col + 3 + i] = dot(&px.du, lr[i]);
                j[stride + col + 3 + i] = dot(&px.dv, lr[i]);
            }
            left = if chain.inverted[f] {
                mul(&left, &transpose(rot))
            } else {
                mul(&left, rot)
            };
        }
        Ok(())
    }
}

/// [`ChainReprojection`] under dual numbers of `n` coordinates (the camera's free parameters
/// and 6 per pose), boxed so that the size is chosen at run time.
pub(crate) fn chain_autodiff(r: ChainReprojection, n: usize) -> Box<dyn Cost> {
    fn boxed<const N: usize>(r: ChainReprojection) -> Box<dyn Cost> {
        Box::new(nlls_solvers::AutoDiff::<_, 2, N>::new(r))
    }
    match n {
        ..=10 => boxed::<10>(r),
        11 => boxed::<11>(r),
        12 => boxed::<12>(r),
        13 => boxed::<13>(r),
        14 => boxed::<14>(r),
        15 => boxed::<15>(r),
        16 => boxed::<16>(r),
        17 => boxed::<17>(r),
        18 => boxed::<18>(r),
        19 => boxed::<19>(r),
        20 => boxed::<20>(r),
        21 => boxed::<21>(r),
        22 => boxed::<22>(r),
        23 => boxed::<23>(r),
        24 => boxed::<24>(r),
        25 => boxed::<25>(r),
        26 => boxed::<26>(r),
        27 => boxed::<27>(r),
        28 => boxed::<28>(r),
        29 => boxed::<29>(r),
        30 => boxed::<30>(r),
        31 => boxed::<31>(r),
        32 => boxed::<32>(r),
        33 => boxed::<33>(r),
        34 => boxed::<34>(r),
        35 => boxed::<35>(r),
        36 => boxed::<36>(r),
        37 => boxed::<37>(r),
        38 => boxed::<38>(r),
        39 => boxed::<39>(r),
        40 => boxed::<40>(r),
        41 => boxed::<41>(r),
        _ => boxed::<42>(r),
    }
}

/// Adds `r` over `blocks` (`[camera, X_1, …]`) with its Jacobian from `source` (the closed
/// form for `Auto`), the camera block estimating `free` parameters (0: held, its columns
/// still counted), and `loss` unless trivial.
pub(crate) fn add_chain_residual(
    problem: &mut nlls_solvers::BlockProblem,
    r: ChainReprojection,
    blocks: &[nlls_solvers::ParameterBlockId],
    source: nlls_solvers::JacobianSource,
    free: usize,
    loss: nlls_solvers::Loss,
) -> Result<nlls_solvers::ResidualBlockId, nlls_solvers::BuildError> {
    use nlls_solvers::JacobianSource;
    let id = match source {
        JacobianSource::Auto | JacobianSource::Analytic => {
            problem.add_residual_block(AnalyticChainReprojection(r), blocks)
        }
        JacobianSource::AutoDiff => {
            let t0 = if free == 0 {
                r.model.num_params()
            } else {
                free
            };
            let n = t0 + 6 * r.chain.len();
            problem.add_residual_block(super::BoxedCost(chain_autodiff(r, n)), blocks)
        }
        JacobianSource::Numeric => {
            problem.add_residual_block(nlls_solvers::Numeric::<_, 2>::new(r), blocks)
        }
    }?;
    if loss != nlls_solvers::Loss::Trivial {
        problem.set_loss(id, loss)?;
    }
    Ok(id)
}
