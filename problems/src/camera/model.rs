//! OpenCV's camera model (pinhole with five distortion terms) and its reprojection residual.
//!
//! For a target point `t_p` seen in a view whose target pose in the camera is `cTt`:
//! `c_p = cTt · t_p`, `x' = c_p.x / c_p.z`, `y' = c_p.y / c_p.z`, `r² = x'² + y'²`,
//!
//! `x'' = x' (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x' y' + p2 (r² + 2 x'²)`,
//! `y'' = y' (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y'²) + 2 p2 x' y'`,
//!
//! `u = fx x'' + cx`, `v = fy y'' + cy` (`shared/bench/FORMAT.md`, kind `camera`).

use super::lens::{Camera, CameraModel, Lens, LensFn, MAX_DISTORTION, OpenCv, project_px};
use crate::geometry::rotate;
use nlls_solvers::{Cost, EvalError, PlusJacobians, Residual, Scalar};

/// The names of the nine intrinsics, in their stored order (the truth file's keys).
pub const INTRINSIC_NAMES: [&str; 9] = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"];

/// A camera's intrinsics: focal lengths and principal point in pixels, OpenCV's radial
/// (`k1, k2, k3`) and tangential (`p1, p2`) distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along u, px.
    pub fx: f64,
    /// Focal length along v, px.
    pub fy: f64,
    /// Principal point u, px.
    pub cx: f64,
    /// Principal point v, px.
    pub cy: f64,
    /// Radial distortion, r² term.
    pub k1: f64,
    /// Radial distortion, r⁴ term.
    pub k2: f64,
    /// Tangential distortion.
    pub p1: f64,
    /// Tangential distortion.
    pub p2: f64,
    /// Radial distortion, r⁶ term.
    pub k3: f64,
}

impl Intrinsics {
    /// A distortion-free camera.
    pub fn pinhole(fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self::from_array([fx, fy, cx, cy, 0.0, 0.0, 0.0, 0.0, 0.0])
    }

    /// From the stored order `[fx, fy, cx, cy, k1, k2, p1, p2, k3]`.
    pub fn from_array(v: [f64; 9]) -> Self {
        let [fx, fy, cx, cy, k1, k2, p1, p2, k3] = v;
        Self {
            fx,
            fy,
            cx,
            cy,
            k1,
            k2,
            p1,
            p2,
            k3,
        }
    }

    /// The stored order `[fx, fy, cx, cy, k1, k2, p1, p2, k3]`.
    pub fn to_array(&self) -> [f64; 9] {
        [
            self.fx, self.fy, self.cx, self.cy, self.k1, self.k2, self.p1, self.p2, self.k3,
        ]
    }

    /// The pixel of a point `c_p` in the camera frame; `None` unless it is in front (z > 0).
    ///
    /// ```
    /// use nlls_problems::camera::Intrinsics;
    /// let k = Intrinsics::pinhole(1000.0, 1000.0, 640.0, 512.0);
    /// assert_eq!(k.project([0.1, 0.0, 1.0]), Some([740.0, 512.0]));
    /// assert_eq!(k.project([0.0, 0.0, -1.0]), None);
    /// ```
    pub fn project(&self, c_p: [f64; 3]) -> Option<[f64; 2]> {
        project(&self.to_array(), None, c_p)
    }

    /// The normalized, undistorted coordinates `(x', y')` of pixel `uv`: the distortion
    /// inverted by fixed-point iteration (as OpenCV's `undistortPoints`), `None` where it does
    /// not converge (far outside the image, where the polynomial folds over).
    pub fn undistort(&self, uv: [f64; 2]) -> Option<[f64; 2]> {
        let xd = (uv[0] - self.cx) / self.fx;
        let yd = (uv[1] - self.cy) / self.fy;
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
            let dx = 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
            let dy = self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
            let (nx, ny) = ((xd - dx) / radial, (yd - dy) / radial);
            let step = (nx - x).abs() + (ny - y).abs();
            (x, y) = (nx, ny);
            if !(x.is_finite() && y.is_finite()) {
                return None;
            }
            if step < 1e-15 * (1.0 + x.abs() + y.abs()) {
                break;
            }
        }
        let back = self.distort([x, y]);
        let err = ((back[0] - xd) * self.fx).hypot((back[1] - yd) * self.fy);
        (err < 1e-6).then_some([x, y])
    }

    /// `K⁻¹` of the pinhole part (`K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`): pixels to
    /// normalized coordinates.
    pub(crate) fn pinhole_inverse(&self) -> nalgebra::Matrix3<f64> {
        nalgebra::Matrix3::new(
            1.0 / self.fx,
            0.0,
            -self.cx / self.fx,
            0.0,
            1.0 / self.fy,
            -self.cy / self.fy,
            0.0,
            0.0,
            1.0,
        )
    }

    /// `(x'', y'')` of normalized coordinates `(x', y')`.
    pub fn distort(&self, xy: [f64; 2]) -> [f64; 2] {
        // z = 1: the map of the point on the normalized plane.
        OpenCv::map(&self.to_array()[4..], [xy[0], xy[1], 1.0]).unwrap_or([f64::NAN; 2])
    }
}

// The conversions live beside `Intrinsics`, so that `lens` does not import this file back.
impl Camera {
    /// The OpenCV-model camera of `k`.
    pub fn from_intrinsics(k: &Intrinsics) -> Self {
        Self {
            model: CameraModel::OpenCv,
            params: k.to_array().to_vec(),
        }
    }

    /// The intrinsics of an OpenCV-model camera; `None` for other models.
    pub fn to_intrinsics(&self) -> Option<Intrinsics> {
        if self.model != CameraModel::OpenCv {
            return None;
        }
        let k: [f64; 9] = self.params.clone().try_into().ok()?;
        Some(Intrinsics::from_array(k))
    }
}

/// The pixel of `c_p` for OpenCV-model intrinsics `k` (stored order).
fn project(k: &[f64], aspect: Option<f64>, c_p: [f64; 3]) -> Option<[f64; 2]> {
    project_px(CameraModel::OpenCv, k, aspect, c_p)
}

pub(crate) fn outside(model: CameraModel) -> EvalError {
    EvalError::OutOfDomain {
        block: 0,
        reason: format!(
            "the target point is outside the {model} model's field of view (behind the camera)"
        ),
    }
}

/// The reprojection residual `uv(camera, cTt, t_p) − uv_measured` (pixels) of one target
/// point, over the parameter blocks `[camera (the model's parameters), cTt (Se3, 12 stored)]`,
/// generic for dual numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reprojection {
    /// The point in the target frame, metres.
    pub t_p: [f64; 3],
    /// The pixel it was detected at.
    pub uv: [f64; 2],
    /// With `Some(a)`, `fx = a · fy` (OpenCV's `CALIB_FIX_ASPECT_RATIO`).
    pub aspect: Option<f64>,
    /// The lens model of the first block.
    pub model: CameraModel,
}

impl Residual for Reprojection {
    #[inline(always)]
    fn residual<D: Scalar>(&self, b: &[&[D]], r: &mut [D]) -> Result<(), EvalError> {
        let pose = b[1];
        let rp = rotate(&pose[3..12], &self.t_p);
        let c_p = [rp[0] + pose[0], rp[1] + pose[1], rp[2] + pose[2]];
        let uv =
            project_px(self.model, b[0], self.aspect, c_p).ok_or_else(|| outside(self.model))?;
        r[0] = uv[0] - self.uv[0];
        r[1] = uv[1] - self.uv[1];
        Ok(())
    }
}

/// [`Reprojection`] with its Jacobian in closed form: the model's own `∂m/∂d` and `∂m/∂c_p`
/// ([`Lens::map_jacobian`]), the pinhole's columns, and for the pose update `cTt · T(q)` the
/// lecture's columns `∂c_p/∂(x, y, z) = cRt e_i`, `∂c_p/∂(α, β, γ) = cRt (e_i × t_p)`, chained
/// through `∂uv/∂c_p`. The camera block may be a [`Subset`](nlls_solvers::Subset) (fixed
/// coordinates): its columns go through the block's [`PlusJacobians`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalyticReprojection(pub Reprojection);

impl Cost for AnalyticReprojection {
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

/// A reprojection cost whose linearization is written once, generic over the lens, and run
/// for its model's lens by [`linearize_per_lens`]: the hot path dispatches on the model once
/// per residual block and is compiled for each lens with its sizes known.
pub(crate) trait LinearizePerLens {
    /// [`Cost::linearize`] for the lens `L` (the cost's model's).
    fn linearize_lens<L: Lens>(
        &self,
        b: &[&[f64]],
        plus: &PlusJacobians<'_>,
        r: &mut [f64],
        j: &mut [f64],
    ) -> Result<(), EvalError>;
}

/// `cost`'s [`LinearizePerLens::linearize_lens`] for `model`'s lens.
#[inline(always)]
pub(crate) fn linearize_per_lens<C: LinearizePerLens>(
    cost: &C,
    model: CameraModel,
    b: &[&[f64]],
    plus: &PlusJacobians<'_>,
    r: &mut [f64],
    j: &mut [f64],
) -> Result<(), EvalError> {
    /// The arguments, for [`CameraModel::dispatch`].
    struct Linearize<'a, 'p, C> {
        cost: &'a C,
        b: &'a [&'a [f64]],
        plus: &'a PlusJacobians<'p>,
        r: &'a mut [f64],
        j: &'a mut [f64],
    }
    impl<C: LinearizePerLens> LensFn for Linearize<'_, '_, C> {
        type Output = Result<(), EvalError>;
        #[inline(always)]
        fn call<L: Lens>(self) -> Self::Output {
            self.cost
                .linearize_lens::<L>(self.b, self.plus, self.r, self.j)
        }
    }
    model.dispatch(Linearize {
        cost,
        b,
        plus,
        r,
        j,
    })
}

impl LinearizePerLens for AnalyticReprojection {
    #[inline(always)]
    fn linearize_lens<L: Lens>(
        &self,
        b: &[&[f64]],
        plus: &PlusJacobians<'_>,
        r: &mut [f64],
        j: &mut [f64],
    ) -> Result<(), EvalError> {
        let model = self.0.model;
        let (k, pose, p) = (b[0], b[1], &self.0.t_p);
        // Blocks of other sizes (a misuse of the public cost) are refused, not indexed past.
        let Ok(pose) = <&[f64; 12]>::try_from(pose) else {
            return Err(sizes(model, 1));
        };
        let rot = &pose[3..12];
        let rp = rotate(rot, p);
        let c = [rp[0] + pose[0], rp[1] + pose[1], rp[2] + pose[2]];
        let t0 = plus.tangent_size(0);
        let stride = t0 + 6;
        let px = PixelJacobian::new::<L>(model, self.0.aspect, k, c, self.0.uv, plus, j, stride)?;
        r.copy_from_slice(&px.r);
        let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        // The pose's columns of both rows: [x, y, z, α, β, γ].
        let mut pu = [0.0; 6];
        let mut pv = [0.0; 6];
        for i in 0..3 {
            let col_t = [rot[i], rot[3 + i], rot[6 + i]];
            // cRt (e_i × t_p) = (cRt e_i) × (cRt t_p).
            let col_r = [
                col_t[1] * rp[2] - col_t[2] * rp[1],
                col_t[2] * rp[0] - col_t[0] * rp[2],
                col_t[0] * rp[1] - col_t[1] * rp[0],
            ];
            pu[i] = dot(&px.du, &col_t);
            pv[i] = dot(&px.dv, &col_t);
            pu[3 + i] = dot(&px.du, &col_r);
            pv[3 + i] = dot(&px.dv, &col_r);
        }
        j[t0..t0 + 6].copy_from_slice(&pu);
        j[stride + t0..stride + t0 + 6].copy_from_slice(&pv);
        Ok(())
    }
}

/// A pixel `uv(camera, c_p)` linearized: its residual against the measured pixel and its rows
/// over the camera-frame point (`∂uv/∂c_p = diag(fx, fy) · ∂m/∂c_p`), its rows over the
/// camera's parameters written straight into the block Jacobian — the part every reprojection
/// cost shares, whatever poses put the point in the camera.
pub(crate) struct PixelJacobian {
    /// `uv(camera, c_p) − uv_measured`.
    pub r: [f64; 2],
    /// `∂u/∂c_p`.
    pub du: [f64; 3],
    /// `∂v/∂c_p`.
    pub dv: [f64; 3],
}

impl PixelJacobian {
    /// At camera parameters `k` (of `model`, whose lens is `L`: a cost dispatches on the model
    /// once, [`linearize_per_lens`]; `fx = aspect · fy` when held so) and point `c`; writes the
    /// camera block's columns (block 0, through its plus Jacobian when it has one: a
    /// [`Subset`](nlls_solvers::Subset)) into both rows of `j` (row length `stride`).
    ///
    /// # Errors
    /// `k` not of the model's size, or `c` outside the model's field of view.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn new<L: Lens>(
        model: CameraModel,
        aspect: Option<f64>,
        k: &[f64],
        c: [f64; 3],
        uv: [f64; 2],
        plus: &PlusJacobians<'_>,
        j: &mut [f64],
        stride: usize,
    ) -> Result<Self, EvalError> {
        let nd = L::DISTORTION.len();
        let n = 4 + nd;
        if k.len() != n {
            return Err(sizes(model, 0));
        }
        let (mut dd, mut dm) = ([0.0; 2 * MAX_DISTORTION], [0.0; 6]);
        let m = L::map_jacobian(&k[4..], c, &mut dd[..2 * nd], &mut dm)
            .ok_or_else(|| outside(model))?;
        let fy = k[1];
        let fx = aspect.map_or(k[0], |a| a * fy);
        let r = [fx * m[0] + k[2] - uv[0], fy * m[1] + k[3] - uv[1]];
        // ∂uv/∂camera (ambient, 2 × n): into `j` itself when the block is whole, else into a
        // scratch copy that the plus Jacobian maps.
        let mut scratch = [0.0; 2 * (4 + MAX_DISTORTION)];
        let subset = plus.matrix(0).is_some();
        {
            let (row0, row1) = if subset {
                let (a, b) = scratch.split_at_mut(n);
                (a, &mut b[..n])
            } else {
                let (a, b) = j.split_at_mut(stride);
                (&mut a[..n], &mut b[..n])
            };
            let (ufx, ufy) = match aspect {
                Some(a) => (0.0, a * m[0]),
                None => (m[0], 0.0),
            };
            row0[..4].copy_from_slice(&[ufx, ufy, 1.0, 0.0]);
            row1[..4].copy_from_slice(&[0.0, m[1], 0.0, 1.0]);
            for i in 0..nd {
                row0[4 + i] = fx * dd[i];
                row1[4 + i] = fy * dd[nd + i];
            }
        }
        if subset {
            plus.chain(0, &scratch[..2 * n], 2, j, stride);
        }
        Ok(Self {
            r,
            du: [fx * dm[0], fx * dm[1], fx * dm[2]],
            dv: [fy * dm[3], fy * dm[4], fy * dm[5]],
        })
    }
}

/// A block of the wrong size for the cost (block 0 the camera's, the others poses).
pub(crate) fn sizes(model: CameraModel, block: usize) -> EvalError {
    EvalError::OutOfDomain {
        block,
        reason: format!(
            "the {model} camera takes {} values and the pose 12",
            model.num_params()
        ),
    }
}
