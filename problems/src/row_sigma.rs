//! Per-row noise: a measurement's standard deviation σ_i, known for each row.
//!
//! Rows measured with different precision (a laser tracker near and far, two sensors in one
//! file) are weighted by `1/σ_i`: the residual of row i becomes `r_i/σ_i`, the least-squares
//! estimate the maximum-likelihood one, and the covariance right. In a CSV file σ_i is the
//! optional column `sigma` (the residual's units: metres for points); in the library, a
//! module's `with_sigmas`. By default the covariance scales `(JᵀJ)⁻¹` by the σ̂² the fit
//! estimates, so the σ_i need be right only up to a common factor (SciPy's `curve_fit`
//! default); [`Covariance::with_known_sigma`](nlls_solvers::Covariance::with_known_sigma)
//! takes them as the true noise (`absolute_sigma=True`).

use crate::io::{DataError, for_each_part_with_optional};

/// The name of the optional per-row σ column in a CSV file.
pub const SIGMA_COLUMN: &str = "sigma";

/// `1/σ_i` of `rows` rows, or the error naming the first σ that is not a positive finite
/// number (0-based row) or a count that does not match.
pub(crate) fn inverse_sigmas(sigmas: &[f64], rows: usize) -> Result<Vec<f64>, DataError> {
    if sigmas.len() != rows {
        return Err(DataError::new(format!(
            "{} σ values for {rows} rows",
            sigmas.len()
        )));
    }
    if let Some(i) = sigmas
        .iter()
        .position(|&s| !(s > 0.0 && s.is_finite() && (1.0 / s).is_finite()))
    {
        return Err(DataError::new(format!(
            "row {i}: σ = {} is not a positive finite number",
            sigmas[i]
        )));
    }
    Ok(sigmas.iter().map(|s| 1.0 / s).collect())
}

/// A file's σ column value as read (NaN where the file has no `sigma` column): `Ok(None)`
/// without the column, the value when it is positive, the line's error otherwise.
pub(crate) fn read_sigma(value: f64) -> Result<Option<f64>, String> {
    if value.is_nan() {
        Ok(None)
    } else if value > 0.0 && (1.0 / value).is_finite() {
        Ok(Some(value))
    } else {
        Err(format!(
            "column {SIGMA_COLUMN}: {value} is not a positive standard deviation"
        ))
    }
}

/// The weight `1/σ_i²` of row `i` (1 without per-row σ).
#[inline]
pub(crate) fn weight(inverse: Option<&[f64]>, i: usize) -> f64 {
    inverse.map_or(1.0, |s| s[i] * s[i])
}

/// The factor `1/σ_i` of row `i` (1 without per-row σ).
#[inline]
pub(crate) fn scale(inverse: Option<&[f64]>, i: usize) -> f64 {
    inverse.map_or(1.0, |s| s[i])
}

/// Reads `x,y,z[,sigma]` rows: the points, and their σ (empty when the file has no `sigma`
/// column; a bad σ is refused with its line).
pub(crate) fn read_points<R: std::io::Read>(
    reader: R,
    name: &str,
) -> Result<(Vec<[f64; 3]>, Vec<f64>), DataError> {
    read_point_rows(reader, name, ["x", "y", "z", SIGMA_COLUMN])
}

/// Reads rows of points of any dimension `N` under `columns` (the coordinates' names, then
/// [`SIGMA_COLUMN`], optional; `M = N + 1`): the points and their σ, as [`read_points`].
pub(crate) fn read_point_rows<const N: usize, const M: usize, R: std::io::Read>(
    reader: R,
    name: &str,
    columns: [&'static str; M],
) -> Result<(Vec<[f64; N]>, Vec<f64>), DataError> {
    const { assert!(M == N + 1, "the coordinates, then sigma") };
    let (mut points, mut sigmas) = (Vec::new(), Vec::new());
    for_each_part_with_optional(
        reader,
        name,
        columns,
        N,
        |r, _| Ok((std::array::from_fn(|k| r[k]), read_sigma(r[N])?)),
        |part: Vec<([f64; N], Option<f64>)>| {
            points.reserve(part.len());
            for (p, sigma) in part {
                points.push(p);
                sigmas.extend(sigma);
            }
        },
    )?;
    Ok((points, sigmas))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points of any dimension: `x,y[,sigma]` rows for a 2-D module, a bad row named by line.
    #[test]
    fn points_of_two_dimensions_are_read_with_their_sigma() {
        let text = "x,y,sigma\n1,2,0.5\n3,4,0.25\n";
        let (p, s) = read_point_rows(text.as_bytes(), "c.csv", ["x", "y", SIGMA_COLUMN]).unwrap();
        assert_eq!(p, vec![[1.0, 2.0], [3.0, 4.0]]);
        assert_eq!(s, vec![0.5, 0.25]);
        let (p, s) =
            read_point_rows::<2, 3, _>("x,y\n1,2\n".as_bytes(), "c.csv", ["x", "y", SIGMA_COLUMN])
                .unwrap();
        assert_eq!((p, s.len()), (vec![[1.0, 2.0]], 0));
        let e = read_point_rows::<2, 3, _>(
            "x,y\n1,2\n3,oops\n".as_bytes(),
            "c.csv",
            ["x", "y", SIGMA_COLUMN],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("c.csv") && e.contains('3'), "{e}");
        assert!(crate::io::check_points(&[[0.0, f64::NAN]]).is_err());
    }

    #[test]
    fn sigmas_must_be_positive_finite_and_one_per_row() {
        assert_eq!(inverse_sigmas(&[0.5, 2.0], 2).unwrap(), vec![2.0, 0.5]);
        assert_eq!(
            inverse_sigmas(&[0.5], 2).unwrap_err().to_string(),
            "1 σ values for 2 rows"
        );
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e-320] {
            let e = inverse_sigmas(&[1.0, bad], 2).unwrap_err().to_string();
            assert!(e.starts_with("row 1: σ = "), "{e}");
        }
        assert_eq!(read_sigma(f64::NAN), Ok(None));
        assert_eq!(read_sigma(0.25), Ok(Some(0.25)));
        assert!(read_sigma(0.0).unwrap_err().contains("column sigma"));
    }
}
