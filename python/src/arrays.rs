//! NumPy arrays to the modules' measurements: shapes checked and named, poses checked for a
//! rotation, no copy beyond the module's own.

use nlls::nalgebra::{
    Isometry3, Matrix3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use nlls::problems::module::PointRows;
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArrayDyn,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// How far `RᵀR` may be from `I` (entry-wise) in a pose given as a 4 × 4 matrix: a rotation
/// stored in single precision or printed to 7 digits passes, a scaled or sheared one does not.
pub const ROTATION_TOLERANCE: f64 = 1e-5;

/// How far a quaternion's norm may be from 1, as the CSV readers allow (it is normalized).
pub const QUATERNION_TOLERANCE: f64 = 1e-3;

/// An `(n, 3)` array of points as rows.
pub fn points(name: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<[f64; 3]>> {
    let shape = a.shape();
    if shape[1] != 3 {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape (n, 3), got {shape:?}"
        )));
    }
    Ok(a.as_array()
        .rows()
        .into_iter()
        .map(|r| [r[0], r[1], r[2]])
        .collect())
}

/// An `(n, d)` array of points of any dimension `d` as rows, from an array of any shape.
pub fn points_dyn(name: &str, a: &PyReadonlyArrayDyn<'_, f64>) -> PyResult<PointRows> {
    let shape = a.shape();
    if shape.len() != 2 || shape[1] == 0 {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape (n, d), one row per point, got {shape:?}"
        )));
    }
    // The array's logical order is row by row, whatever its strides.
    let coords: Vec<f64> = a.as_array().iter().copied().collect();
    PointRows::try_from_flat(shape[1], coords)
        .map_err(|e| PyValueError::new_err(format!("{name}: {e}")))
}

/// A row-major matrix with `cols` columns as a NumPy array, without copying it again.
pub fn matrix(py: Python<'_>, values: Vec<f64>, cols: usize) -> PyResult<Bound<'_, PyArray2<f64>>> {
    let rows = values.len() / cols.max(1);
    PyArray1::from_vec(py, values).reshape([rows, cols])
}

/// An optional `(n,)` array of per-row σ.
pub fn sigmas(a: Option<&PyReadonlyArray1<'_, f64>>) -> Option<Vec<f64>> {
    a.map(|a| a.as_array().to_vec())
}

/// Poses as `(n, 4, 4)` homogeneous matrices or `(n, 7)` rows `tx, ty, tz, qw, qx, qy, qz`,
/// each checked (finite; a rotation matrix with the row `0 0 0 1`, or a quaternion of unit
/// norm, which is then normalized); returns them as an iterator over the array, so that the
/// module that takes them holds the only copy. The array must be C-contiguous (the Python
/// wrapper makes it so).
pub fn poses<'a>(
    name: &str,
    a: &'a PyReadonlyArrayDyn<'_, f64>,
) -> PyResult<Box<dyn Iterator<Item = Isometry3<f64>> + 'a>> {
    let shape = a.shape().to_vec();
    let values = a
        .as_slice()
        .map_err(|e| PyValueError::new_err(format!("{name}: {e}")))?;
    let bad = |i: usize, why: String| PyValueError::new_err(format!("{name}[{i}]: {why}"));
    match shape.as_slice() {
        [_, 4, 4] => {
            for (i, m) in values.chunks_exact(16).enumerate() {
                if m.iter().any(|v| !v.is_finite()) {
                    return Err(bad(i, "not finite".into()));
                }
                if m[12..] != [0.0, 0.0, 0.0, 1.0] {
                    return Err(bad(
                        i,
                        format!("the last row is {:?}, not [0, 0, 0, 1]", &m[12..]),
                    ));
                }
                let r = rotation(m);
                let off = (r.transpose() * r - Matrix3::identity()).abs().max();
                if off > ROTATION_TOLERANCE || r.determinant() < 0.0 {
                    return Err(bad(
                        i,
                        format!(
                            "the upper-left 3 × 3 block is not a rotation (|RᵀR − I| = {off:.1e}, det = {:.6})",
                            r.determinant()
                        ),
                    ));
                }
            }
            Ok(Box::new(values.chunks_exact(16).map(|m| {
                Isometry3::from_parts(
                    Translation3::new(m[3], m[7], m[11]),
                    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                        rotation(m),
                    )),
                )
            })))
        }
        [_, 7] => {
            for (i, row) in values.chunks_exact(7).enumerate() {
                if row.iter().any(|v| !v.is_finite()) {
                    return Err(bad(i, "not finite".into()));
                }
                let norm = Quaternion::new(row[3], row[4], row[5], row[6]).norm();
                if (norm - 1.0).abs() > QUATERNION_TOLERANCE {
                    return Err(bad(
                        i,
                        format!(
                            "quaternion norm {norm} is not 1 (q_wxyz = {}, {}, {}, {})",
                            row[3], row[4], row[5], row[6]
                        ),
                    ));
                }
            }
            Ok(Box::new(values.chunks_exact(7).map(|row| {
                Isometry3::from_parts(
                    Translation3::from(Vector3::new(row[0], row[1], row[2])),
                    UnitQuaternion::from_quaternion(Quaternion::new(
                        row[3], row[4], row[5], row[6],
                    )),
                )
            })))
        }
        _ => Err(PyValueError::new_err(format!(
            "{name} must have shape (n, 4, 4) (homogeneous matrices) or (n, 7) (tx, ty, tz, qw, qx, qy, qz), got {shape:?}"
        ))),
    }
}

/// The upper-left 3 × 3 block of a row-major 4 × 4 matrix.
fn rotation(m: &[f64]) -> Matrix3<f64> {
    Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10])
}
