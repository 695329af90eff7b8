//! The lens models a camera can be calibrated with, one type each behind one trait ([`Lens`]),
//! and a calibrated camera ([`Camera`]: a model and its parameters) that projects and
//! unprojects.
//!
//! Every model shares the pinhole part: a point `c_p` in the camera frame maps to normalized
//! image coordinates `m = map(d, c_p)` by the model's own function of its parameters `d`, then
//! to the pixel `(u, v) = (fx m_x + cx, fy m_y + cy)`. The parameters are stored as
//! `fx, fy, cx, cy` followed by `d` in the model's order ([`CameraModel::param_names`]):
//!
//! | `--model` | type | `d` | reference |
//! |---|---|---|---|
//! | `opencv` | [`OpenCv`] | `k1 k2 p1 p2 k3` | `cv2.calibrateCamera`, flags 0 |
//! | `rational` | [`Rational`] | `k1 k2 p1 p2 k3 k4 k5 k6` | `CALIB_RATIONAL_MODEL` |
//! | `rational-thin-prism` | [`RationalThinPrism`] | the same, then `s1 s2 s3 s4` | `+ CALIB_THIN_PRISM_MODEL` |
//! | `fisheye` | [`Fisheye`] | `k1 k2 k3 k4` | `cv2.fisheye` (Kannala–Brandt) |
//! | `double-sphere` | [`DoubleSphere`] | `xi alpha` | Usenko et al. 2018 (Basalt, Kalibr `ds`) |
//! | `eucm` | [`Eucm`] | `alpha beta` | Khomutenko et al. 2016 (Basalt, Kalibr `eucm`) |
//!
//! ```
//! use nlls_problems::camera::{Camera, CameraModel};
//! let cam = Camera::new(CameraModel::Fisheye, vec![400.0, 400.0, 640.0, 512.0, 0.0, 0.0, 0.0, 0.0])
//!     .unwrap();
//! // 100° from the optical axis, behind the image plane: a pinhole cannot see it.
//! let a = 100f64.to_radians();
//! let ray = [a.sin(), 0.0, a.cos()];
//! let uv = cam.project(ray).unwrap();
//! let back = cam.unproject(uv).unwrap();
//! assert!((back[0] - ray[0]).abs() < 1e-12 && (back[2] - ray[2]).abs() < 1e-12);
//! ```

mod brown;
mod double_sphere;
mod eucm;
mod fisheye;

pub use brown::{OpenCv, Rational, RationalThinPrism};
pub use double_sphere::DoubleSphere;
pub use eucm::Eucm;
pub use fisheye::Fisheye;

use nlls_solvers::Scalar;

/// The most distortion parameters any model has (`rational-thin-prism`: 12).
pub const MAX_DISTORTION: usize = 12;

/// A lens model: how a point in the camera frame maps to normalized image coordinates.
///
/// A new model is one type implementing this trait and one variant of [`CameraModel`].
pub trait Lens {
    /// Its name on the command line (`--model`) and in the JSON.
    const NAME: &'static str;
    /// The names of its parameters after `fx, fy, cx, cy`, in their stored order.
    const DISTORTION: &'static [&'static str];
    /// The distortion of the closed-form start: the linear start fits what it can and the
    /// rest start here.
    const ZERO: &'static [f64];

    /// The normalized coordinates `m` of `c_p`; `None` outside the model's field of view (or
    /// parameters outside their domain, e.g. a negative `beta`), NaN included.
    fn map<D: Scalar>(d: &[D], c_p: [D; 3]) -> Option<[D; 2]>;

    /// [`map`](Self::map) with its Jacobians in closed form: `dd` receives `∂m/∂d` (2 rows of
    /// `DISTORTION.len()`, row-major) and `dp` receives `∂m/∂c_p` (2 × 3, row-major).
    fn map_jacobian(
        d: &[f64],
        c_p: [f64; 3],
        dd: &mut [f64],
        dp: &mut [f64; 6],
    ) -> Option<[f64; 2]>;

    /// The unit ray whose image is `m`; `None` where no ray of the model's field of view maps
    /// there.
    fn unmap(d: &[f64], m: [f64; 2]) -> Option<[f64; 3]>;
}

/// The unified models' last step (double sphere, EUCM): `m = (x, y) / den` with its
/// Jacobians from the denominator's, `∂m/∂· = −m ∂den/∂· / den` (plus `1/den` on x, y):
/// `den_d` is `∂den/∂d` (the model's two parameters), `den_p` is `∂den/∂c_p`. `None` unless
/// `den > 0`.
#[inline(always)]
fn over_denominator(
    [x, y]: [f64; 2],
    den: f64,
    den_d: [f64; 2],
    den_p: [f64; 3],
    dd: &mut [f64],
    dp: &mut [f64; 6],
) -> Option<[f64; 2]> {
    if !(den > 0.0) {
        return None;
    }
    let inv = 1.0 / den;
    let (mx, my) = (x * inv, y * inv);
    dd[..4].copy_from_slice(&[
        -mx * den_d[0] * inv,
        -mx * den_d[1] * inv,
        -my * den_d[0] * inv,
        -my * den_d[1] * inv,
    ]);
    *dp = [
        inv - mx * den_p[0] * inv,
        -mx * den_p[1] * inv,
        -mx * den_p[2] * inv,
        -my * den_p[0] * inv,
        inv - my * den_p[1] * inv,
        -my * den_p[2] * inv,
    ];
    Some([mx, my])
}

/// `ray` if the model maps it back to `m` (to 1e-9 of `1 + |m|`): the closed-form inverses'
/// check, which also drops the root outside the view.
fn maps_back<L: Lens>(d: &[f64], m: [f64; 2], ray: [f64; 3]) -> Option<[f64; 3]> {
    let back = L::map(d, ray)?;
    let r = (m[0] * m[0] + m[1] * m[1]).sqrt();
    ((back[0] - m[0]).hypot(back[1] - m[1]) < 1e-9 * (1.0 + r)).then_some(ray)
}

/// One of the lens models, chosen at run time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum CameraModel {
    /// OpenCV's pinhole model with `k1, k2, p1, p2, k3` ([`OpenCv`]).
    #[default]
    OpenCv,
    /// OpenCV's rational model ([`Rational`]).
    Rational,
    /// OpenCV's rational model with the thin-prism terms ([`RationalThinPrism`]).
    RationalThinPrism,
    /// OpenCV's fisheye model, Kannala–Brandt ([`Fisheye`]).
    Fisheye,
    /// The double-sphere model ([`DoubleSphere`]).
    DoubleSphere,
    /// The extended unified camera model ([`Eucm`]).
    Eucm,
}

/// Calls `$body` with `$L` the [`Lens`] type of `$model`.
macro_rules! with_lens {
    ($model:expr, $L:ident => $body:expr) => {
        match $model {
            CameraModel::OpenCv => {
                type $L = OpenCv;
                $body
            }
            CameraModel::Rational => {
                type $L = Rational;
                $body
            }
            CameraModel::RationalThinPrism => {
                type $L = RationalThinPrism;
                $body
            }
            CameraModel::Fisheye => {
                type $L = Fisheye;
                $body
            }
            CameraModel::DoubleSphere => {
                type $L = DoubleSphere;
                $body
            }
            CameraModel::Eucm => {
                type $L = Eucm;
                $body
            }
        }
    };
}

/// Work generic over the lens, run for a model's lens by [`CameraModel::dispatch`]: a cost's
/// hot path then dispatches once and is compiled for each lens with its sizes known.
pub(crate) trait LensFn {
    /// What the work returns.
    type Output;
    /// The work for the lens `L`.
    fn call<L: Lens>(self) -> Self::Output;
}

impl CameraModel {
    /// Every model, in the order of the table above.
    pub const ALL: [CameraModel; 6] = [
        CameraModel::OpenCv,
        CameraModel::Rational,
        CameraModel::RationalThinPrism,
        CameraModel::Fisheye,
        CameraModel::DoubleSphere,
        CameraModel::Eucm,
    ];

    /// Its name (`opencv`, `fisheye`, …).
    pub fn name(self) -> &'static str {
        with_lens!(self, L => L::NAME)
    }

    /// The model of a name; the error lists the names.
    ///
    /// ```
    /// use nlls_problems::camera::CameraModel;
    /// assert_eq!(CameraModel::from_name("double-sphere"), Ok(CameraModel::DoubleSphere));
    /// assert!(CameraModel::from_name("kb4").unwrap_err().contains("fisheye"));
    /// ```
    pub fn from_name(name: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| {
                let names: Vec<&str> = Self::ALL.iter().map(|m| m.name()).collect();
                format!("unknown camera model {name:?}: one of {}", names.join(", "))
            })
    }

    /// The distortion parameters' names.
    pub fn distortion_names(self) -> &'static [&'static str] {
        with_lens!(self, L => L::DISTORTION)
    }

    /// All parameter names in stored order: `fx, fy, cx, cy`, then the distortion's.
    pub fn param_names(self) -> Vec<&'static str> {
        let mut v = vec!["fx", "fy", "cx", "cy"];
        v.extend_from_slice(self.distortion_names());
        v
    }

    /// The number of parameters (4 + the distortion's).
    pub fn num_params(self) -> usize {
        4 + self.distortion_names().len()
    }

    /// The index of a parameter by name.
    pub fn param_index(self, name: &str) -> Option<usize> {
        self.param_names().iter().position(|n| *n == name)
    }

    /// Whether the model starts from the wide-angle closed form (any field of view) instead of
    /// Zhang's (a pinhole's, below 180°).
    pub fn is_wide_angle(self) -> bool {
        matches!(
            self,
            CameraModel::Fisheye | CameraModel::DoubleSphere | CameraModel::Eucm
        )
    }

    /// The distortion the start gives terms the linear start does not fit.
    pub(crate) fn zero_distortion(self) -> &'static [f64] {
        with_lens!(self, L => L::ZERO)
    }

    /// `f` for this model's lens.
    #[inline(always)]
    pub(crate) fn dispatch<F: LensFn>(self, f: F) -> F::Output {
        with_lens!(self, L => f.call::<L>())
    }

    /// [`Lens::map`] of this model.
    #[inline(always)]
    pub fn map<D: Scalar>(self, d: &[D], c_p: [D; 3]) -> Option<[D; 2]> {
        with_lens!(self, L => L::map(d, c_p))
    }

    /// [`Lens::map_jacobian`] of this model.
    #[inline]
    pub fn map_jacobian(
        self,
        d: &[f64],
        c_p: [f64; 3],
        dd: &mut [f64],
        dp: &mut [f64; 6],
    ) -> Option<[f64; 2]> {
        with_lens!(self, L => L::map_jacobian(d, c_p, dd, dp))
    }

    /// [`Lens::unmap`] of this model.
    pub fn unmap(self, d: &[f64], m: [f64; 2]) -> Option<[f64; 3]> {
        with_lens!(self, L => L::unmap(d, m))
    }
}

impl std::fmt::Display for CameraModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for CameraModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::from_name(s)
    }
}

/// The pixel of `c_p` under `model` with parameters `k` (stored order); with `aspect`,
/// `fx = aspect · fy` (`k[0]` unused).
#[inline(always)]
pub(crate) fn project_px<D: Scalar>(
    model: CameraModel,
    k: &[D],
    aspect: Option<f64>,
    c_p: [D; 3],
) -> Option<[D; 2]> {
    let m = model.map(&k[4..], c_p)?;
    let fx = match aspect {
        Some(a) => k[1] * a,
        None => k[0],
    };
    Some([fx * m[0] + k[2], k[1] * m[1] + k[3]])
}

/// A calibrated camera: its model and parameters (`fx, fy, cx, cy`, then the model's
/// distortion).
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// The lens model.
    pub model: CameraModel,
    /// The parameters in [`CameraModel::param_names`] order.
    pub params: Vec<f64>,
}

impl Camera {
    /// A camera of `model` with `params`; the error says how many the model takes, or which is
    /// not finite.
    pub fn new(model: CameraModel, params: Vec<f64>) -> Result<Self, String> {
        if params.len() != model.num_params() {
            return Err(format!(
                "the {model} model takes {} parameters ({}), not {}",
                model.num_params(),
                model.param_names().join(", "),
                params.len()
            ));
        }
        if let Some(i) = params.iter().position(|v| !v.is_finite()) {
            return Err(format!(
                "{} of the {model} model is not finite",
                model.param_names()[i]
            ));
        }
        Ok(Self { model, params })
    }

    /// A distortion-free camera of `model` (its start's distortion).
    pub fn pinhole(model: CameraModel, fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        let mut params = vec![fx, fy, cx, cy];
        params.extend_from_slice(model.zero_distortion());
        Self { model, params }
    }

    /// A parameter by name.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.model.param_index(name).map(|i| self.params[i])
    }

    /// The pixel of `c_p` (camera frame); `None` outside the model's field of view.
    pub fn project(&self, c_p: [f64; 3]) -> Option<[f64; 2]> {
        project_px(self.model, &self.params, None, c_p)
    }

    /// The unit ray of pixel `uv`; `None` where no ray the model represents maps there.
    pub fn unproject(&self, uv: [f64; 2]) -> Option<[f64; 3]> {
        let k = &self.params;
        let m = [(uv[0] - k[2]) / k[0], (uv[1] - k[3]) / k[1]];
        self.model.unmap(&k[4..], m)
    }

    /// Undistortion maps for OpenCV's `remap`: for each pixel `(u, v)` of a `size` image
    /// through the pinhole `new_k = [fx, fy, cx, cy]` (no distortion), the pixel of this
    /// camera that sees the same ray, row-major (`map_u[v * width + u]`), NaN where the ray is
    /// outside this camera's field of view (`remap` then leaves the border value).
    pub fn undistort_maps(&self, size: [u32; 2], new_k: [f64; 4]) -> (Vec<f32>, Vec<f32>) {
        let [w, h] = size;
        let n = w as usize * h as usize;
        let (mut mu, mut mv) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for v in 0..h {
            for u in 0..w {
                let ray = [
                    (u as f64 - new_k[2]) / new_k[0],
                    (v as f64 - new_k[3]) / new_k[1],
                    1.0,
                ];
                match self.project(ray) {
                    Some(p) => {
                        mu.push(p[0] as f32);
                        mv.push(p[1] as f32);
                    }
                    None => {
                        mu.push(f32::NAN);
                        mv.push(f32::NAN);
                    }
                }
            }
        }
        (mu, mv)
    }
}

/// The largest angle from the optical axis (radians) at which a model with distortion `d`
/// still represents a point: for models with a boundary (double sphere, EUCM), the cone
/// outside which `map` refuses points; π for the fisheye (any direction but straight back),
/// just under π/2 for the pinhole models.
pub fn max_angle(model: CameraModel, d: &[f64]) -> f64 {
    match model {
        CameraModel::DoubleSphere => double_sphere::max_angle(d),
        CameraModel::Eucm => eucm::max_angle(d),
        CameraModel::Fisheye => std::f64::consts::PI,
        _ => std::f64::consts::FRAC_PI_2,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::Dual64;

    /// Each model's closed-form Jacobian against dual numbers and central differences, at
    /// angles from the axis up to 0.98 of its limit (beyond 90° where it reaches there; the
    /// pinhole models to 69°, past which `tan θ` leaves differences too few digits).
    fn check(model: CameraModel, d: &[f64]) {
        let limit = if model.is_wide_angle() {
            max_angle(model, d).min(3.0)
        } else {
            1.2
        };
        let n = d.len();
        for step in 0..=12 {
            let theta = 0.98 * limit * step as f64 / 12.0;
            for phi in [0.3f64, 2.0, 4.1] {
                let c_p = [
                    1.7 * theta.sin() * phi.cos(),
                    1.7 * theta.sin() * phi.sin(),
                    1.7 * theta.cos(),
                ];
                let (mut dd, mut dp) = (vec![0.0; 2 * n], [0.0; 6]);
                let m = model
                    .map_jacobian(d, c_p, &mut dd, &mut dp)
                    .unwrap_or_else(|| panic!("{model} at θ = {theta}"));
                let plain = model.map(d, c_p).unwrap();
                assert!((m[0] - plain[0]).abs() < 1e-12 && (m[1] - plain[1]).abs() < 1e-12);
                // Dual numbers, one variable at a time: the distortion, then c_p.
                for j in 0..n + 3 {
                    let mut dv: Vec<Dual64> = d.iter().map(|&v| Dual64::from_re(v)).collect();
                    let mut pv = c_p.map(Dual64::from_re);
                    if j < n {
                        dv[j].eps = 1.0;
                    } else {
                        pv[j - n].eps = 1.0;
                    }
                    let md = model.map(&dv, pv).unwrap();
                    let h = 1e-6;
                    let (mut dplus, mut pplus) = (d.to_vec(), c_p);
                    let (mut dminus, mut pminus) = (d.to_vec(), c_p);
                    if j < n {
                        dplus[j] += h;
                        dminus[j] -= h;
                    } else {
                        pplus[j - n] += h;
                        pminus[j - n] -= h;
                    }
                    let fd_plus = model.map(&dplus, pplus).unwrap();
                    let fd_minus = model.map(&dminus, pminus).unwrap();
                    for row in 0..2 {
                        let analytic = if j < n {
                            dd[row * n + j]
                        } else {
                            dp[row * 3 + j - n]
                        };
                        let dual = md[row].eps;
                        let fd = (fd_plus[row] - fd_minus[row]) / (2.0 * h);
                        let scale = 1.0 + analytic.abs();
                        assert!(
                            (analytic - dual).abs() < 1e-9 * scale,
                            "{model} θ = {theta:.3} row {row} column {j}: {analytic} vs dual {dual}"
                        );
                        assert!(
                            (analytic - fd).abs() < 1e-5 * scale,
                            "{model} θ = {theta:.3} row {row} column {j}: {analytic} vs fd {fd}"
                        );
                    }
                }
            }
        }
    }

    /// Each model's parameters at a typical lens.
    fn typical(model: CameraModel) -> Vec<f64> {
        match model {
            CameraModel::OpenCv => vec![-0.2, 0.08, 0.001, -0.0005, -0.01],
            CameraModel::Rational => vec![0.3, -0.05, 0.001, -0.0005, 0.01, 0.55, -0.02, 0.004],
            CameraModel::RationalThinPrism => vec![
                0.3, -0.05, 0.001, -0.0005, 0.01, 0.55, -0.02, 0.004, 0.002, -0.001, 0.0015, 0.0005,
            ],
            CameraModel::Fisheye => vec![0.05, -0.01, 0.003, -0.0007],
            CameraModel::DoubleSphere => vec![-0.2, 0.6],
            CameraModel::Eucm => vec![0.6, 1.1],
        }
    }

    #[test]
    fn every_model_s_jacobian_matches_dual_numbers_and_differences() {
        for model in CameraModel::ALL {
            let d = typical(model);
            assert_eq!(d.len(), model.distortion_names().len());
            check(model, &d);
        }
        // Near the unified models' special cases: α → 0 is a pinhole, α > 0.5 bounds the view.
        check(CameraModel::DoubleSphere, &[0.0, 0.01]);
        check(CameraModel::DoubleSphere, &[0.9, 0.4]);
        check(CameraModel::Eucm, &[0.01, 1.0]);
        check(CameraModel::Eucm, &[0.9, 0.7]);
    }

    #[test]
    fn unproject_inverts_project_over_the_whole_field_of_view() {
        for model in CameraModel::ALL {
            let d = typical(model);
            let mut params = vec![410.0, 405.0, 641.0, 509.0];
            params.extend(&d);
            let cam = Camera::new(model, params).unwrap();
            // The pinhole models within the angle their distortion stays monotonic at.
            let limit = match model {
                CameraModel::OpenCv | CameraModel::Rational | CameraModel::RationalThinPrism => 0.6,
                _ => 0.99 * max_angle(model, &d).min(std::f64::consts::PI * 0.53),
            };
            for step in 0..=40 {
                let theta = limit * step as f64 / 40.0;
                for phi in [0.0f64, 0.7, 1.9, 3.3, 5.0] {
                    let ray = [
                        theta.sin() * phi.cos(),
                        theta.sin() * phi.sin(),
                        theta.cos(),
                    ];
                    let uv = cam
                        .project(ray)
                        .unwrap_or_else(|| panic!("{model} θ {theta}"));
                    let back = cam
                        .unproject(uv)
                        .unwrap_or_else(|| panic!("{model} θ {theta} uv {uv:?}"));
                    let err = (0..3)
                        .map(|i| (back[i] - ray[i]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    assert!(
                        err < 1e-9,
                        "{model} θ = {theta:.3}, φ = {phi}: error {err:e}"
                    );
                }
            }
        }
    }

    #[test]
    fn points_beyond_the_model_s_field_of_view_are_refused() {
        // Straight back along the axis, no model sees.
        for model in CameraModel::ALL {
            assert_eq!(
                model.map(&typical(model), [0.0, 0.0, -1.0]),
                None,
                "{model}"
            );
        }
        // Double sphere and EUCM with α > 0.5 stop at their cone.
        for model in [CameraModel::DoubleSphere, CameraModel::Eucm] {
            let d = typical(model);
            let a = max_angle(model, &d);
            assert!(a > std::f64::consts::FRAC_PI_2 && a < std::f64::consts::PI);
            let inside = a - 1e-3;
            let outside = a + 1e-3;
            assert!(model.map(&d, [inside.sin(), 0.0, inside.cos()]).is_some());
            assert!(model.map(&d, [outside.sin(), 0.0, outside.cos()]).is_none());
        }
        // Pinhole models stop at the image plane.
        assert!(
            CameraModel::OpenCv
                .map(&typical(CameraModel::OpenCv), [1.0, 0.0, 0.0])
                .is_none()
        );
    }

    #[test]
    fn names_and_parameter_counts_agree() {
        for model in CameraModel::ALL {
            assert_eq!(CameraModel::from_name(model.name()), Ok(model));
            assert_eq!(
                model.zero_distortion().len(),
                model.distortion_names().len()
            );
            assert_eq!(model.param_names().len(), model.num_params());
        }
        assert!(Camera::new(CameraModel::Eucm, vec![1.0; 5]).is_err());
        assert!(Camera::new(CameraModel::Eucm, vec![1.0, 1.0, 1.0, f64::NAN, 0.5, 1.0]).is_err());
    }
}
