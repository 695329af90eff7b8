//! Reading and writing the BAL text format (Agarwal et al. 2010; `shared/bench/BAL.md`).
//!
//! A header `num_cameras num_points num_observations`; one line `camera point x y` per
//! observation (0-based indices); then the 9 parameters of every camera and the 3 coordinates of
//! every point, whitespace-separated (one per line in the published files). The file is read
//! line by line, never held whole; every error names the file and the 1-based line.

use super::{BalObservation, BalProblem, CAMERA_SIZE, POINT_SIZE};
use crate::io::DataError;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;

/// Reads lines, counting them, and reports errors at the current line.
struct Lines<R> {
    reader: R,
    line: String,
    number: usize,
    file: String,
}

impl<R: BufRead> Lines<R> {
    /// Reads the next line; `false` at the end of the file.
    fn advance(&mut self) -> Result<bool, DataError> {
        self.line.clear();
        let read = self
            .reader
            .read_line(&mut self.line)
            .map_err(|e| self.error(format!("cannot read: {e}")))?;
        if read == 0 {
            return Ok(false);
        }
        self.number += 1;
        Ok(true)
    }

    /// The line last read, without its end.
    fn current(&self) -> &str {
        self.line.trim_end_matches(['\n', '\r'])
    }

    /// The next line, or `None` at the end of the file.
    fn next(&mut self) -> Result<Option<&str>, DataError> {
        Ok(if self.advance()? {
            Some(self.current())
        } else {
            None
        })
    }

    fn error(&self, message: impl Into<String>) -> DataError {
        DataError {
            file: Some(self.file.clone()),
            line: (self.number > 0).then_some(self.number),
            message: message.into(),
        }
    }
}

fn number(token: &str, what: &str) -> Result<f64, String> {
    let v: f64 = token
        .parse()
        .map_err(|_| format!("{what}: {token:?} is not a number"))?;
    if !v.is_finite() {
        return Err(format!("{what}: {token:?} is not finite"));
    }
    Ok(v)
}

fn index(token: &str, what: &str, count: usize) -> Result<usize, String> {
    let i: usize = token
        .parse()
        .map_err(|_| format!("{what} {token:?} is not a non-negative integer"))?;
    if i >= count {
        return Err(format!(
            "{what} {i} is out of range (the header declares {count})"
        ));
    }
    Ok(i)
}

impl BalProblem {
    /// Reads a BAL file.
    ///
    /// # Errors
    /// A [`DataError`] with the file and line for a missing or unreadable file, a bad header,
    /// an observation line without exactly `camera point x y`, an index out of range, a
    /// non-number or non-finite value, a file that ends early, or data after the last point.
    pub fn read(path: &Path) -> Result<Self, DataError> {
        let name = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|e| DataError {
            file: Some(name.clone()),
            line: None,
            message: format!("cannot open: {e}"),
        })?;
        Self::from_reader(BufReader::with_capacity(1 << 16, file), &name)
    }

    /// Reads BAL text from `reader`; `name` is the file name its errors carry.
    ///
    /// ```
    /// use nlls_problems::bundle_adjustment::BalProblem;
    /// let text = "1 1 1\n0 0 -10.5 3.25\n0\n0\n0\n0\n0\n0\n500\n0\n0\n0.1\n0.2\n-5\n";
    /// let bal = BalProblem::from_reader(text.as_bytes(), "tiny.txt").unwrap();
    /// assert_eq!((bal.cameras.len(), bal.points.len(), bal.observations.len()), (1, 1, 1));
    /// assert_eq!(bal.observations[0].xy, [-10.5, 3.25]);
    /// let bad = BalProblem::from_reader("1 1 2\n0 0 1 2\n0 0 1\n".as_bytes(), "bad.txt");
    /// assert_eq!(bad.unwrap_err().to_string(),
    ///     "bad.txt:3: observation 2 of 2: expected `camera point x y`, found 3 fields");
    /// ```
    pub fn from_reader(reader: impl BufRead, name: &str) -> Result<Self, DataError> {
        let mut lines = Lines {
            reader,
            line: String::new(),
            number: 0,
            file: name.to_string(),
        };
        let header = loop {
            match lines.next()? {
                None => return Err(lines.error("empty file: no BAL header")),
                Some(l) if l.trim().is_empty() => continue,
                Some(l) => break l.split_whitespace().map(str::to_string).collect::<Vec<_>>(),
            }
        };
        let counts: Vec<usize> = header.iter().filter_map(|t| t.parse().ok()).collect();
        let (cameras, points, observations) = match counts.as_slice() {
            [c, p, o] if header.len() == 3 && *c > 0 && *p > 0 && *o > 0 => (*c, *p, *o),
            _ => {
                return Err(lines.error(format!(
                    "expected the header `num_cameras num_points num_observations` (three \
                     positive integers), found {:?}",
                    header.join(" ")
                )));
            }
        };
        // Refuse a header whose counts the file cannot hold before reserving memory for them:
        // an observation line has at least 8 bytes, a parameter at least 2.
        let mut bal = BalProblem {
            cameras: Vec::with_capacity(cameras.min(1 << 20)),
            points: Vec::with_capacity(points.min(1 << 24)),
            observations: Vec::with_capacity(observations.min(1 << 26)),
        };
        for k in 0..observations {
            let Some(line) = lines.next()? else {
                return Err(lines.error(format!(
                    "the file ends after {k} of {observations} observations"
                )));
            };
            let fields: Vec<&str> = line.split_whitespace().collect();
            let parsed = if fields.len() != 4 {
                Err(format!(
                    "observation {} of {observations}: expected `camera point x y`, found {} \
                     field{}{}",
                    k + 1,
                    fields.len(),
                    if fields.len() == 1 { "" } else { "s" },
                    if fields.len() == 1 {
                        " (are there fewer observation lines than the header declares?)"
                    } else {
                        ""
                    }
                ))
            } else {
                (|| {
                    Ok(BalObservation {
                        camera: index(fields[0], "camera index", cameras)?,
                        point: index(fields[1], "point index", points)?,
                        xy: [number(fields[2], "x")?, number(fields[3], "y")?],
                    })
                })()
            };
            bal.observations
                .push(parsed.map_err(|m: String| lines.error(m))?);
        }
        // The parameters, whitespace-separated however they are laid out on lines.
        let needed = CAMERA_SIZE * cameras + POINT_SIZE * points;
        let mut values: Vec<f64> = Vec::with_capacity(CAMERA_SIZE + POINT_SIZE);
        let mut read = 0;
        let what = |read: usize| {
            if read < CAMERA_SIZE * cameras {
                format!(
                    "camera {} parameter {}",
                    read / CAMERA_SIZE,
                    read % CAMERA_SIZE
                )
            } else {
                let r = read - CAMERA_SIZE * cameras;
                format!("point {} coordinate {}", r / POINT_SIZE, r % POINT_SIZE)
            }
        };
        while read < needed {
            if !lines.advance()? {
                return Err(lines.error(format!(
                    "the file ends after {read} of the {needed} parameter values ({} cameras × \
                     {CAMERA_SIZE} + {} points × {POINT_SIZE}); next was {}",
                    cameras,
                    points,
                    what(read)
                )));
            }
            let line = lines.current();
            let mut tokens = line.split_whitespace();
            if read < CAMERA_SIZE * cameras && read == 0 && line.split_whitespace().count() == 4 {
                return Err(lines.error(format!(
                    "expected camera parameters, found an observation line: the file has more \
                     observations than the header's {observations}"
                )));
            }
            for token in tokens.by_ref() {
                if read == needed {
                    return Err(lines.error("data after the last point"));
                }
                let v = number(token, &what(read)).map_err(|m| lines.error(m))?;
                values.push(v);
                read += 1;
                if read <= CAMERA_SIZE * cameras && values.len() == CAMERA_SIZE {
                    bal.cameras.push(std::array::from_fn(|i| values[i]));
                    values.clear();
                } else if read > CAMERA_SIZE * cameras && values.len() == POINT_SIZE {
                    bal.points.push(std::array::from_fn(|i| values[i]));
                    values.clear();
                }
            }
        }
        while let Some(line) = lines.next()? {
            if !line.trim().is_empty() {
                return Err(lines.error(format!(
                    "data after the last point (the header declares {cameras} cameras and \
                     {points} points)"
                )));
            }
        }
        Ok(bal)
    }

    /// Writes the problem in BAL format: the observations as read, the parameters with every
    /// digit (the shortest text that reads back to the same `f64`).
    ///
    /// # Errors
    /// The writer's I/O errors.
    pub fn write_to(&self, mut out: impl Write) -> std::io::Result<()> {
        writeln!(
            out,
            "{} {} {}",
            self.cameras.len(),
            self.points.len(),
            self.observations.len()
        )?;
        for o in &self.observations {
            writeln!(
                out,
                "{} {} {} {}",
                o.camera,
                o.point,
                exact(o.xy[0]),
                exact(o.xy[1])
            )?;
        }
        for v in self
            .cameras
            .iter()
            .flatten()
            .chain(self.points.iter().flatten())
        {
            writeln!(out, "{}", exact(*v))?;
        }
        out.flush()
    }

    /// Writes the problem to a BAL file ([`BalProblem::write_to`]).
    ///
    /// # Errors
    /// The file's I/O errors.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        self.write_to(std::io::BufWriter::new(std::fs::File::create(path)?))
    }
}

/// The shortest text that reads back to `v`, in plain notation where that is short.
struct Exact(f64);

fn exact(v: f64) -> Exact {
    Exact(v)
}

impl std::fmt::Display for Exact {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a == 0.0 || (1e-4..1e16).contains(&a) {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}
