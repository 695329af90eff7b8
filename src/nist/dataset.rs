//! Reading NIST StRD nonlinear-regression `.dat` files.

use std::fmt;
use std::path::Path;

/// One NIST StRD problem: data, starting values and certified results.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Dataset name, e.g. `Misra1a`.
    pub name: String,
    /// `Lower`, `Average` or `Higher`.
    pub difficulty: String,
    /// Start 1 (far) and start 2 (near).
    pub starts: [Vec<f64>; 2],
    /// Certified parameter values.
    pub certified: Vec<f64>,
    /// Certified standard deviations of the parameters.
    pub certified_std: Vec<f64>,
    /// Certified residual sum of squares.
    pub certified_rss: f64,
    /// Responses y.
    pub y: Vec<f64>,
    /// Predictors, one row per observation (one or two columns).
    pub x: Vec<Vec<f64>>,
}

/// A `.dat` file that could not be read.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetError {
    /// The file.
    pub file: String,
    /// The 1-based line, where one is to blame.
    pub line: Option<usize>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for DatasetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{}: {}", self.file, l, self.message),
            None => write!(f, "{}: {}", self.file, self.message),
        }
    }
}

impl std::error::Error for DatasetError {}

impl Dataset {
    /// Reads a `.dat` file (CRLF or LF line endings).
    pub fn from_file(path: &Path) -> Result<Self, DatasetError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| DatasetError {
            file: file.clone(),
            line: None,
            message: e.to_string(),
        })?;
        Self::from_text(&text, &file)
    }

    /// Parses the text of a `.dat` file; `file` names it in errors.
    pub fn from_text(text: &str, file: &str) -> Result<Self, DatasetError> {
        let err = |line: Option<usize>, message: String| DatasetError {
            file: file.to_string(),
            line,
            message,
        };
        let lines: Vec<&str> = text.lines().map(|l| l.trim_end_matches('\r')).collect();
        let name = lines
            .iter()
            .find_map(|l| l.strip_prefix("Dataset Name:"))
            .and_then(|s| s.split_whitespace().next())
            .ok_or_else(|| err(None, "no 'Dataset Name:' line".into()))?
            .to_string();
        let difficulty = lines
            .iter()
            .find_map(|l| {
                let t = l.trim();
                t.strip_suffix("Level of Difficulty")
                    .map(|d| d.trim().to_string())
            })
            .ok_or_else(|| err(None, "no 'Level of Difficulty' line".into()))?;
        let (data_first, data_last) = lines
            .iter()
            .find_map(|l| {
                let t = l.trim();
                let rest = t.strip_prefix("Data")?.trim().strip_prefix("(lines")?;
                let rest = rest.trim().strip_suffix(')')?;
                let mut it = rest.split("to").map(|s| s.trim().parse::<usize>());
                match (it.next(), it.next()) {
                    (Some(Ok(a)), Some(Ok(b))) => Some((a, b)),
                    _ => None,
                }
            })
            .ok_or_else(|| {
                err(
                    None,
                    "no 'Data (lines A to B)' in the file format block".into(),
                )
            })?;
        let number = |s: &str, line: usize| {
            s.parse::<f64>()
                .map_err(|_| err(Some(line), format!("not a number: {s:?}")))
        };
        let (mut s1, mut s2, mut cert, mut sd) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut certified_rss = None;
        for (i, l) in lines.iter().enumerate() {
            let t = l.trim();
            if let Some(rest) = t.strip_prefix('b') {
                if let Some((idx, vals)) = rest.split_once('=') {
                    if idx.trim().parse::<usize>().is_ok() {
                        let v: Vec<&str> = vals.split_whitespace().collect();
                        if v.len() != 4 {
                            return Err(err(
                                Some(i + 1),
                                format!("parameter line needs 4 numbers, has {}", v.len()),
                            ));
                        }
                        s1.push(number(v[0], i + 1)?);
                        s2.push(number(v[1], i + 1)?);
                        cert.push(number(v[2], i + 1)?);
                        sd.push(number(v[3], i + 1)?);
                    }
                }
            }
            if let Some(rest) = t.strip_prefix("Residual Sum of Squares:") {
                certified_rss = Some(number(rest.trim(), i + 1)?);
            }
        }
        if cert.is_empty() {
            return Err(err(None, "no parameter lines 'bK = ...'".into()));
        }
        let certified_rss =
            certified_rss.ok_or_else(|| err(None, "no 'Residual Sum of Squares:'".into()))?;
        if data_first == 0 || data_last < data_first || data_last > lines.len() {
            return Err(err(
                None,
                format!("data lines {data_first} to {data_last} are not in the file"),
            ));
        }
        let (mut y, mut x) = (Vec::new(), Vec::new());
        for line in data_first..=data_last {
            let v: Vec<&str> = lines[line - 1].split_whitespace().collect();
            if v.len() < 2 {
                return Err(err(
                    Some(line),
                    "a data row needs y and at least one x".into(),
                ));
            }
            y.push(number(v[0], line)?);
            x.push(
                v[1..]
                    .iter()
                    .map(|s| number(s, line))
                    .collect::<Result<Vec<_>, _>>()?,
            );
        }
        Ok(Self {
            name,
            difficulty,
            starts: [s1, s2],
            certified: cert,
            certified_std: sd,
            certified_rss,
            y,
            x,
        })
    }
}

/// Log relative error of `b` against the certified values: min over parameters of
/// `−log10(|b − c| / |c|)`, in [0, 11].
pub fn lre(b: &[f64], certified: &[f64]) -> f64 {
    b.iter()
        .zip(certified)
        .map(|(&b, &c)| {
            let rel = (b - c).abs() / c.abs();
            if !rel.is_finite() {
                0.0
            } else if rel == 0.0 {
                11.0
            } else {
                (-rel.log10()).clamp(0.0, 11.0)
            }
        })
        .fold(11.0, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lre_counts_digits() {
        assert_eq!(lre(&[1.0], &[1.0]), 11.0);
        assert!((lre(&[1.0001], &[1.0]) - 4.0).abs() < 1e-6);
        assert_eq!(lre(&[f64::NAN], &[1.0]), 0.0);
        assert_eq!(lre(&[5.0, 1.0], &[1.0, 1.0]), 0.0);
    }

    #[test]
    fn parses_a_minimal_file_with_crlf() {
        let text = "NIST/ITL StRD\r\nDataset Name:  Tiny  (Tiny.dat)\r\n\r\nFile Format:   ASCII\r\n  Data (lines 9 to 10)\r\n  Lower Level of Difficulty\r\n  b1 = 1 2 3.0E+00 1.0E-01\r\nResidual Sum of Squares:   4.0E-01\r\n 1.0 2.0\r\n 3.0 4.0\r\n";
        let d = Dataset::from_text(text, "Tiny.dat").unwrap();
        assert_eq!(d.name, "Tiny");
        assert_eq!(d.difficulty, "Lower");
        assert_eq!(d.starts, [vec![1.0], vec![2.0]]);
        assert_eq!(d.certified_rss, 0.4);
        assert_eq!(d.y, vec![1.0, 3.0]);
        assert_eq!(d.x, vec![vec![2.0], vec![4.0]]);
    }

    #[test]
    fn bad_number_names_the_line() {
        let text = "Dataset Name: T\nData (lines 6 to 6)\nLower Level of Difficulty\nb1 = 1 2 3 4\nResidual Sum of Squares: 1\n 1.0 abc\n";
        let e = Dataset::from_text(text, "T.dat").unwrap_err();
        assert_eq!(e.line, Some(6));
        assert!(e.to_string().starts_with("T.dat:6:"), "{e}");
    }
}
