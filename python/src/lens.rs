//! Using a calibrated camera from Python: projection, unprojection and undistortion maps of
//! any lens model (`nlls.CameraResult.project`, `.unproject`, `.undistort_maps`).

use crate::arrays::{matrix, points};
use nlls::problems::camera::{Camera, CameraModel};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

fn camera(model: &str, params: Vec<f64>) -> PyResult<Camera> {
    let model = CameraModel::from_name(model).map_err(PyValueError::new_err)?;
    Camera::new(model, params).map_err(PyValueError::new_err)
}

/// Pixels `(n, 2)` of camera-frame points `(n, 3)`; NaN where a point is outside the model's
/// field of view.
#[pyfunction]
pub fn camera_project<'py>(
    py: Python<'py>,
    model: &str,
    params: Vec<f64>,
    c_p: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    let cam = camera(model, params)?;
    let pts = points("points", &c_p)?;
    let out: Vec<f64> = pts
        .iter()
        .flat_map(|p| cam.project(*p).unwrap_or([f64::NAN; 2]))
        .collect();
    matrix(py, out, 2)
}

/// Unit rays `(n, 3)` of pixels `(n, 2)`; NaN where no ray of the model maps there.
#[pyfunction]
pub fn camera_unproject<'py>(
    py: Python<'py>,
    model: &str,
    params: Vec<f64>,
    uv: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    let cam = camera(model, params)?;
    if uv.shape()[1] != 2 {
        return Err(PyValueError::new_err(format!(
            "pixels must have shape (n, 2), got {:?}",
            uv.shape()
        )));
    }
    let out: Vec<f64> = uv
        .as_array()
        .rows()
        .into_iter()
        .flat_map(|r| cam.unproject([r[0], r[1]]).unwrap_or([f64::NAN; 3]))
        .collect();
    matrix(py, out, 3)
}

/// Two `(h, w)` float32 arrays.
type Maps<'py> = (
    Bound<'py, numpy::PyArray2<f32>>,
    Bound<'py, numpy::PyArray2<f32>>,
);

/// `cv2.remap`'s `(map_x, map_y)`, each `(h, w)` float32: for every pixel of an undistorted
/// pinhole image of `size = (w, h)` and intrinsics `new_k = (fx, fy, cx, cy)`, the pixel of
/// the calibrated camera that sees the same ray (NaN outside its field of view).
#[pyfunction]
pub fn camera_undistort_maps<'py>(
    py: Python<'py>,
    model: &str,
    params: Vec<f64>,
    size: (u32, u32),
    new_k: (f64, f64, f64, f64),
) -> PyResult<Maps<'py>> {
    let cam = camera(model, params)?;
    let (w, h) = size;
    if w == 0 || h == 0 || (w as u64) * (h as u64) > 1 << 28 {
        return Err(PyValueError::new_err(format!(
            "size {w} x {h}: each side at least 1 and at most 2^28 pixels in all"
        )));
    }
    let (fx, fy, cx, cy) = new_k;
    if !(fx > 0.0 && fy > 0.0 && cx.is_finite() && cy.is_finite()) {
        return Err(PyValueError::new_err(
            "new_k: fx and fy must be positive, cx and cy finite",
        ));
    }
    let (mu, mv) = py.detach(|| cam.undistort_maps([w, h], [fx, fy, cx, cy]));
    let shape = [h as usize, w as usize];
    Ok((
        PyArray1::from_vec(py, mu).reshape(shape)?,
        PyArray1::from_vec(py, mv).reshape(shape)?,
    ))
}
