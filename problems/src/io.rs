//! Reading measurement CSV files (the format of `shared/bench/FORMAT.md`).
//!
//! The file is streamed row by row (a 10⁶-row file is never held as text); every error names
//! the file and, where there is one, the 1-based line (the header is line 1).

use std::fmt;
use std::path::Path;

/// A measurement file or measurement set that cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub struct DataError {
    /// The file, if the data came from one.
    pub file: Option<String>,
    /// The 1-based line (header = 1), where one is to blame.
    pub line: Option<usize>,
    /// What is wrong.
    pub message: String,
}

impl DataError {
    /// An error about in-memory data.
    pub fn new(message: impl Into<String>) -> Self {
        Self {
            file: None,
            line: None,
            message: message.into(),
        }
    }

    fn at(file: &str, line: Option<usize>, message: impl Into<String>) -> Self {
        Self {
            file: Some(file.to_string()),
            line,
            message: message.into(),
        }
    }
}

impl fmt::Display for DataError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.file, self.line) {
            (Some(file), Some(line)) => write!(f, "{file}:{line}: {}", self.message),
            (Some(file), None) => write!(f, "{file}: {}", self.message),
            (None, Some(line)) => write!(f, "row {line}: {}", self.message),
            (None, None) => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for DataError {}

/// Reads a CSV file whose header names exactly `columns` (in any order) and returns the rows
/// with their values in the order of `columns`. Rejects missing files, empty files, a header
/// without rows, missing or unknown columns, short or long rows, non-numeric and non-finite
/// values.
pub fn read_rows<const N: usize>(
    path: &Path,
    columns: [&str; N],
) -> Result<Vec<[f64; N]>, DataError> {
    let name = path.display().to_string();
    let file = std::fs::File::open(path)
        .map_err(|e| DataError::at(&name, None, format!("cannot open: {e}")))?;
    read_rows_from(std::io::BufReader::new(file), &name, columns)
}

/// [`read_rows`] from any reader; `name` names the source in errors.
pub fn read_rows_from<R: std::io::Read, const N: usize>(
    reader: R,
    name: &str,
    columns: [&str; N],
) -> Result<Vec<[f64; N]>, DataError> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(reader);
    let mut record = csv::ByteRecord::new();
    let read = |rdr: &mut csv::Reader<R>, record: &mut csv::ByteRecord, line: usize| {
        rdr.read_byte_record(record)
            .map_err(|e| DataError::at(name, Some(line), format!("unreadable: {e}")))
    };
    if !read(&mut rdr, &mut record, 1)? {
        return Err(DataError::at(name, None, "the file is empty"));
    }
    let header: Vec<String> = record
        .iter()
        .map(|f| {
            String::from_utf8_lossy(f)
                .trim_start_matches('\u{feff}')
                .trim()
                .to_string()
        })
        .collect();
    let mut order = [0usize; N];
    for (k, col) in columns.iter().enumerate() {
        order[k] = header.iter().position(|h| h == col).ok_or_else(|| {
            DataError::at(
                name,
                Some(1),
                format!(
                    "missing column {col:?}; expected columns {}",
                    columns.join(",")
                ),
            )
        })?;
    }
    if let Some(extra) = header.iter().find(|h| !columns.contains(&h.as_str())) {
        return Err(DataError::at(
            name,
            Some(1),
            format!(
                "unexpected column {extra:?}; expected columns {}",
                columns.join(",")
            ),
        ));
    }
    let mut rows = Vec::new();
    let mut line = 1;
    loop {
        line += 1;
        if !read(&mut rdr, &mut record, line)? {
            break;
        }
        if record.len() == 1 && record[0].is_empty() {
            continue; // a blank line
        }
        if record.len() != header.len() {
            return Err(DataError::at(
                name,
                Some(line),
                format!("{} fields, expected {}", record.len(), header.len()),
            ));
        }
        let mut row = [0.0; N];
        for (k, &i) in order.iter().enumerate() {
            let field = &record[i];
            let text = std::str::from_utf8(field).map_err(|_| {
                DataError::at(name, Some(line), format!("column {}: not text", columns[k]))
            })?;
            let v: f64 = text.parse().map_err(|_| {
                DataError::at(
                    name,
                    Some(line),
                    format!("column {}: not a number: {text:?}", columns[k]),
                )
            })?;
            if !v.is_finite() {
                return Err(DataError::at(
                    name,
                    Some(line),
                    format!("column {}: not finite: {text}", columns[k]),
                ));
            }
            row[k] = v;
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(DataError::at(name, None, "no data rows after the header"));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Vec<[f64; 2]>, DataError> {
        read_rows_from(text.as_bytes(), "t.csv", ["x", "y"])
    }

    #[test]
    fn reads_columns_in_any_order() {
        assert_eq!(
            parse("y,x\n1,2\n3,4e0\n").unwrap(),
            vec![[2.0, 1.0], [4.0, 3.0]]
        );
        assert_eq!(parse("x,y\r\n1,2\r\n").unwrap(), vec![[1.0, 2.0]]);
    }

    #[test]
    fn errors_name_the_file_and_line() {
        let e = |t: &str| parse(t).unwrap_err().to_string();
        assert_eq!(e(""), "t.csv: the file is empty");
        assert_eq!(e("x,y\n"), "t.csv: no data rows after the header");
        assert!(e("x,z\n1,2\n").starts_with("t.csv:1: missing column \"y\""));
        assert!(e("x,y,z\n1,2,3\n").starts_with("t.csv:1: unexpected column \"z\""));
        assert_eq!(e("x,y\n1,2\n3\n"), "t.csv:3: 1 fields, expected 2");
        assert_eq!(
            e("x,y\n1,abc\n"),
            "t.csv:2: column y: not a number: \"abc\""
        );
        assert_eq!(e("x,y\n1,NaN\n"), "t.csv:2: column y: not finite: NaN");
        assert_eq!(e("x,y\n1,inf\n"), "t.csv:2: column y: not finite: inf");
        assert!(parse("x,y\n\u{0}\u{1}\u{2},\u{ff}\n").is_err());
    }
}
