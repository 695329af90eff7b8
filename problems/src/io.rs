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

/// Bytes per chunk; two chunks are parsed at a time, one per core.
const CHUNK: usize = 8 << 20;

/// [`read_rows`] from any reader; `name` names the source in errors.
///
/// The rows are read in chunks of about 8 MB cut at line ends and parsed two at a time on
/// separate threads, so a 10⁶-row file streams through bounded memory at the speed of both
/// cores. (A quoted field spanning lines is not numeric anyway and is reported as an error.)
pub fn read_rows_from<R: std::io::Read, const N: usize>(
    reader: R,
    name: &str,
    columns: [&str; N],
) -> Result<Vec<[f64; N]>, DataError> {
    let mut rows = Vec::new();
    for_each_row(reader, name, columns, |_, row| {
        rows.push(row);
        Ok(())
    })?;
    Ok(rows)
}

/// Streams the rows of a CSV source to `consumer` (with their 1-based line) without collecting
/// them: memory stays at two chunks whatever the file's size. An `Err(message)` from the
/// consumer becomes a [`DataError`] at that line.
pub fn for_each_row<R: std::io::Read, const N: usize>(
    reader: R,
    name: &str,
    columns: [&str; N],
    mut consumer: impl FnMut(usize, [f64; N]) -> Result<(), String>,
) -> Result<(), DataError> {
    use std::io::BufRead;
    let mut reader = std::io::BufReader::with_capacity(1 << 16, reader);
    let io_err = |e: std::io::Error| DataError::at(name, None, format!("unreadable: {e}"));
    let mut header_line = Vec::new();
    reader.read_until(b'\n', &mut header_line).map_err(io_err)?;
    let header = parse_header(&header_line, name)?;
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
    let layout = Layout {
        name,
        columns: &columns,
        order,
        fields: header.len(),
    };
    let mut count = 0usize;
    let mut feed = |rows: Vec<(usize, [f64; N])>| -> Result<(), DataError> {
        count += rows.len();
        for (line, row) in rows {
            consumer(line, row).map_err(|m| DataError::at(name, Some(line), m))?;
        }
        Ok(())
    };
    let mut next_line = 2;
    loop {
        let a = read_chunk(&mut reader, next_line).map_err(io_err)?;
        let Some(a) = a else { break };
        next_line = a.end_line;
        let b = read_chunk(&mut reader, next_line).map_err(io_err)?;
        if let Some(b) = &b {
            next_line = b.end_line;
        }
        let (ra, rb) = std::thread::scope(|s| {
            let other = b.as_ref().map(|b| s.spawn(|| parse_chunk(b, &layout)));
            let ra = parse_chunk(&a, &layout);
            (
                ra,
                other.map(|h| h.join().expect("the parser thread does not panic")),
            )
        });
        feed(ra?)?;
        match rb {
            Some(rb) => feed(rb?)?,
            None => break,
        }
    }
    if count == 0 {
        return Err(DataError::at(name, None, "no data rows after the header"));
    }
    Ok(())
}

/// What a chunk parser needs to know about the columns.
struct Layout<'a, const N: usize> {
    name: &'a str,
    columns: &'a [&'a str; N],
    order: [usize; N],
    fields: usize,
}

/// A field as `f64`, accepting exactly what `f64::from_str` accepts. Plain decimal fields
/// (digits, sign, point, exponent) go through lexical-core, about 1.5× faster than the standard
/// parser on this format and bit-identical; anything else (`inf`, `NaN`, malformed text) and
/// anything lexical-core refuses is left to `f64::from_str`.
pub(crate) fn parse_number(field: &[u8]) -> Option<f64> {
    let plain = !field.is_empty()
        && field
            .iter()
            .all(|b| matches!(b, b'0'..=b'9' | b'.' | b'e' | b'E' | b'+' | b'-'));
    if plain {
        if let Ok(v) = lexical_core::parse::<f64>(field) {
            return Some(v);
        }
    }
    std::str::from_utf8(field).ok()?.parse().ok()
}

/// A run of whole lines, starting at 1-based line `first_line`.
struct Chunk {
    bytes: Vec<u8>,
    first_line: usize,
    end_line: usize,
}

fn read_chunk<R: std::io::BufRead>(
    reader: &mut R,
    first_line: usize,
) -> std::io::Result<Option<Chunk>> {
    let mut bytes = Vec::with_capacity(CHUNK + 4096);
    while bytes.len() < CHUNK {
        let buf = reader.fill_buf()?;
        if buf.is_empty() {
            break;
        }
        let take = buf.len().min(CHUNK - bytes.len());
        bytes.extend_from_slice(&buf[..take]);
        reader.consume(take);
    }
    if bytes.is_empty() {
        return Ok(None);
    }
    // Complete the last line.
    if bytes.last() != Some(&b'\n') {
        reader.read_until(b'\n', &mut bytes)?;
    }
    let lines =
        memchr::memchr_iter(b'\n', &bytes).count() + usize::from(bytes.last() != Some(&b'\n'));
    Ok(Some(Chunk {
        bytes,
        first_line,
        end_line: first_line + lines,
    }))
}

fn parse_header(line: &[u8], name: &str) -> Result<Vec<String>, DataError> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(line);
    let mut record = csv::ByteRecord::new();
    let got = rdr
        .read_byte_record(&mut record)
        .map_err(|e| DataError::at(name, Some(1), format!("unreadable: {e}")))?;
    if !got || (record.len() == 1 && record[0].is_empty()) {
        return Err(DataError::at(name, None, "the file is empty"));
    }
    Ok(record
        .iter()
        .map(|f| {
            String::from_utf8_lossy(f)
                .trim_start_matches('\u{feff}')
                .trim()
                .to_string()
        })
        .collect())
}

fn parse_chunk<const N: usize>(
    chunk: &Chunk,
    l: &Layout<'_, N>,
) -> Result<Vec<(usize, [f64; N])>, DataError> {
    // Fields are trimmed as slices below: csv's own trimming rewrites every record.
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(chunk.bytes.as_slice());
    let mut record = csv::ByteRecord::new();
    let mut rows = Vec::with_capacity(chunk.bytes.len() / (12 * N).max(1));
    loop {
        let line = chunk.first_line + rdr.position().line() as usize - 1;
        let got = rdr
            .read_byte_record(&mut record)
            .map_err(|e| DataError::at(l.name, Some(line), format!("unreadable: {e}")))?;
        if !got {
            break;
        }
        if record.len() == 1 && record[0].trim_ascii().is_empty() {
            continue; // a blank line
        }
        if record.len() != l.fields {
            return Err(DataError::at(
                l.name,
                Some(line),
                format!("{} fields, expected {}", record.len(), l.fields),
            ));
        }
        let mut row = [0.0; N];
        for (k, &i) in l.order.iter().enumerate() {
            let field = record[i].trim_ascii();
            let bad = |what: &str| {
                DataError::at(
                    l.name,
                    Some(line),
                    format!(
                        "column {}: {what}: {:?}",
                        l.columns[k],
                        String::from_utf8_lossy(field)
                    ),
                )
            };
            let v = parse_number(field).ok_or_else(|| bad("not a number"))?;
            if !v.is_finite() {
                return Err(DataError::at(
                    l.name,
                    Some(line),
                    format!(
                        "column {}: not finite: {}",
                        l.columns[k],
                        String::from_utf8_lossy(field)
                    ),
                ));
            }
            row[k] = v;
        }
        rows.push((line, row));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Vec<[f64; 2]>, DataError> {
        read_rows_from(text.as_bytes(), "t.csv", ["x", "y"])
    }

    /// The fast path accepts and rejects exactly what `f64::from_str` does, with equal values.
    #[test]
    fn number_parsing_matches_the_standard_library() {
        let cases = [
            "1",
            "-1",
            "+1",
            ".5",
            "5.",
            "-.5",
            "+.5",
            "1e5",
            "1E-5",
            "1.5e+10",
            "0.1",
            "00.1",
            "1e",
            "e5",
            ".",
            "+",
            "-",
            "",
            "1..2",
            "1e5.5",
            "1e+",
            "--1",
            "+-1",
            "1-",
            "0.30000000000000004",
            "2.2250738585072014e-308",
            "1e400",
            "-1e-400",
            "123456789012345678901234567890",
            "0.000000000000000000000000001",
            "1_0",
            "0x10",
            "inf",
            "-inf",
            "NaN",
            "infinity",
            " 1",
            "1 ",
            "1e0001",
        ];
        for c in cases {
            let std: Option<f64> = c.parse().ok();
            let ours = parse_number(c.as_bytes());
            assert_eq!(
                std.map(f64::to_bits),
                ours.map(f64::to_bits),
                "{c:?}: {std:?} vs {ours:?}"
            );
        }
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
