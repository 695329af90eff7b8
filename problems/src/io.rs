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
    let (file, name) = open(path)?;
    read_rows_from(file, &name, columns)
}

/// Opens a measurement file; returns it with the name its errors use.
pub fn open(path: &Path) -> Result<(std::fs::File, String), DataError> {
    let name = path.display().to_string();
    match std::fs::File::open(path) {
        Ok(file) => Ok((file, name)),
        Err(e) => Err(DataError::at(&name, None, format!("cannot open: {e}"))),
    }
}

/// The largest magnitude a measurement may have. Least squares squares the residuals, and
/// beyond about 1.3e154 a square overflows `f64`: such a value can only be a broken record
/// (no calibration measures 10¹⁵⁰ metres), so it is refused where it is read, with its line,
/// rather than surfacing as a non-finite start or cost.
pub const MAX_MAGNITUDE: f64 = 1e150;

/// Finite and within [`MAX_MAGNITUDE`].
pub(crate) fn is_usable(v: f64) -> bool {
    v.is_finite() && v.abs() <= MAX_MAGNITUDE
}

/// Bytes per chunk of lines handed to a parser thread. 1 MB rather than 4 (`cargo bench --bench
/// load`, back to back at 16:08 UTC): 10⁵ hand-eye rows 50.7 → 40.1 ms; 10⁴ rows (2 MB, now two
/// chunks on two threads instead of one on this one) 4.8 → 7.0 ms, a few ms either way.
const CHUNK: usize = 1 << 20;

/// [`read_rows`] from any reader; `name` names the source in errors.
pub fn read_rows_from<R: std::io::Read, const N: usize>(
    reader: R,
    name: &str,
    columns: [&str; N],
) -> Result<Vec<[f64; N]>, DataError> {
    let mut rows = Vec::new();
    for_each_part(
        reader,
        name,
        columns,
        |r, _| Ok(r),
        |part| rows.extend(part),
    )?;
    Ok(rows)
}

/// Reads the rows of a CSV source, converts each with `convert` (given the row's values in the
/// order of `columns` and its 1-based line) and hands the results to `sink`
/// a run at a time, in file order, as soon as they are ready, so the caller can store them as
/// it likes without a second copy. An `Err(message)` from `convert` becomes a [`DataError`] at
/// that row's line.
///
/// The source is read in chunks of about 1 MB cut at line ends, which parser threads (one
/// per core) parse and convert while this thread reads on: a 10⁶-row file is never held as
/// text, and memory is the result plus a few chunks. The first error in file order is
/// reported, and reading stops soon after it.
pub fn for_each_part<R, T, F, S, const N: usize>(
    reader: R,
    name: &str,
    columns: [&str; N],
    convert: F,
    sink: S,
) -> Result<(), DataError>
where
    R: std::io::Read,
    T: Send,
    F: Fn([f64; N], usize) -> Result<T, String> + Sync,
    S: FnMut(Vec<T>),
{
    for_each_part_with_optional(reader, name, columns, N, convert, sink)
}

/// [`for_each_part`] where the columns from index `required` on are optional: a file may
/// leave them out, and `convert` then receives NaN in their place (a value a file cannot
/// hold: non-finite fields are refused).
pub fn for_each_part_with_optional<R, T, F, S, const N: usize>(
    reader: R,
    name: &str,
    columns: [&str; N],
    required: usize,
    convert: F,
    mut sink: S,
) -> Result<(), DataError>
where
    R: std::io::Read,
    T: Send,
    F: Fn([f64; N], usize) -> Result<T, String> + Sync,
    S: FnMut(Vec<T>),
{
    use std::io::BufRead;
    let mut reader = std::io::BufReader::with_capacity(1 << 16, reader);
    let io_err = |e: std::io::Error| DataError::at(name, None, format!("unreadable: {e}"));
    let mut header_line = Vec::new();
    reader.read_until(b'\n', &mut header_line).map_err(io_err)?;
    let header = parse_header(&header_line, name)?;
    let expected = if required < N {
        format!(
            "{}, optionally {}",
            columns[..required].join(","),
            columns[required..].join(",")
        )
    } else {
        columns.join(",")
    };
    // An absent optional column reads the NaN kept one past the file's fields.
    let mut order = [header.len(); N];
    for (k, col) in columns.iter().enumerate() {
        let found = header.iter().position(|h| h == col);
        if k >= required && found.is_none() {
            continue;
        }
        order[k] = found.ok_or_else(|| {
            DataError::at(
                name,
                Some(1),
                format!("missing column {col:?}; expected columns {expected}"),
            )
        })?;
    }
    if let Some(extra) = header.iter().find(|h| !columns.contains(&h.as_str())) {
        return Err(DataError::at(
            name,
            Some(1),
            format!("unexpected column {extra:?}; expected columns {expected}"),
        ));
    }
    let layout = Layout {
        name,
        columns: &columns,
        order,
        fields: header.len(),
        convert,
    };
    let mut count = 0;
    let mut counted_sink = |part: Vec<T>| {
        count += part.len();
        sink(part)
    };
    match read_chunk(&mut reader, 2, Vec::new()).map_err(io_err)? {
        None => {}
        // A small file: no threads.
        Some(chunk) if chunk.last => counted_sink(parse_chunk(&chunk, &layout)?),
        Some(chunk) => parse_in_parallel(chunk, &mut reader, &layout, &mut counted_sink).map_err(
            |e| match e {
                Failure::Io(e) => io_err(e),
                Failure::Data(e) => e,
            },
        )?,
    }
    if count == 0 {
        return Err(DataError::at(name, None, "no data rows after the header"));
    }
    Ok(())
}

enum Failure {
    Io(std::io::Error),
    Data(DataError),
}

/// Parses `first` and the rest of `reader` on one thread per core while this thread reads,
/// handing the parsed runs to `sink` in file order. Chunk buffers go back to the reader for
/// reuse, which saves faulting in fresh pages for every chunk.
fn parse_in_parallel<R, T, F, const N: usize>(
    first: Chunk,
    reader: &mut R,
    layout: &Layout<'_, N, F>,
    sink: &mut dyn FnMut(Vec<T>),
) -> Result<(), Failure>
where
    R: std::io::BufRead,
    T: Send,
    F: Fn([f64; N], usize) -> Result<T, String> + Sync,
{
    use std::collections::BTreeMap;
    use std::sync::{Mutex, mpsc};
    let workers = std::thread::available_parallelism().map_or(2, |n| n.get().clamp(1, 8));
    let (work_tx, work_rx) = mpsc::sync_channel::<(usize, Chunk)>(workers);
    let (done_tx, done_rx) = mpsc::channel::<(usize, Result<Vec<T>, DataError>)>();
    let (free_tx, free_rx) = mpsc::channel::<Vec<u8>>();
    let work_rx = Mutex::new(work_rx);
    std::thread::scope(|s| {
        for _ in 0..workers {
            let (done_tx, free_tx, work_rx) = (done_tx.clone(), free_tx.clone(), &work_rx);
            s.spawn(move || {
                loop {
                    // The lock is held only while waiting for the next chunk.
                    let next = work_rx.lock().map(|rx| rx.recv());
                    let Ok(Ok((index, chunk))) = next else { break };
                    let rows = parse_chunk(&chunk, layout);
                    let _ = free_tx.send(chunk.bytes);
                    if done_tx.send((index, rows)).is_err() {
                        break;
                    }
                }
            });
        }
        drop((done_tx, free_tx));
        // Runs that arrived out of order wait in `pending` until their turn.
        let mut pending = BTreeMap::new();
        let mut next_out = 0;
        let mut error = None;
        let mut flush = |pending: &mut BTreeMap<usize, Result<Vec<T>, DataError>>,
                         error: &mut Option<DataError>| {
            while let Some(r) = pending.remove(&next_out) {
                next_out += 1;
                match r {
                    Ok(rows) if error.is_none() => sink(rows),
                    Ok(_) => {}
                    Err(e) => {
                        error.get_or_insert(e);
                    }
                }
            }
        };
        let mut sent = 0;
        let mut chunk = Some(first);
        let mut read_error = None;
        while let Some(c) = chunk.take() {
            let (next_line, last) = (c.end_line, c.last);
            if work_tx.send((sent, c)).is_err() {
                break;
            }
            sent += 1;
            pending.extend(done_rx.try_iter());
            flush(&mut pending, &mut error);
            if last || error.is_some() {
                break;
            }
            let buffer = free_rx.try_recv().unwrap_or_default();
            match read_chunk(reader, next_line, buffer) {
                Ok(c) => chunk = c,
                Err(e) => read_error = Some(e),
            }
        }
        drop(work_tx);
        pending.extend(done_rx.iter());
        flush(&mut pending, &mut error);
        match (error, read_error) {
            (Some(e), _) => Err(Failure::Data(e)),
            (None, Some(e)) => Err(Failure::Io(e)),
            (None, None) => Ok(()),
        }
    })
}

/// What a chunk parser needs to know about the columns, and the row conversion.
struct Layout<'a, const N: usize, F> {
    name: &'a str,
    columns: &'a [&'a str; N],
    order: [usize; N],
    fields: usize,
    convert: F,
}

/// A field as `f64`, accepting exactly what `f64::from_str` accepts, with the same bits.
///
/// lexical-core parses plain decimals about 1.7× faster than the standard parser. Its grammar
/// differs only outside finite decimals (its spellings of infinity and NaN), so a finite
/// result is taken as is and everything else is left to `f64::from_str`; the tests compare
/// the two over every short string of the characters that matter.
pub(crate) fn parse_number(field: &[u8]) -> Option<f64> {
    match lexical_core::parse::<f64>(field) {
        Ok(v) if v.is_finite() => Some(v),
        _ => std::str::from_utf8(field).ok()?.parse().ok(),
    }
}

/// A run of whole lines, starting at 1-based line `first_line`.
struct Chunk {
    bytes: Vec<u8>,
    first_line: usize,
    end_line: usize,
    /// The source ends with this chunk.
    last: bool,
}

/// Reads the next chunk into `bytes` (a recycled buffer or a new one).
fn read_chunk<R: std::io::BufRead>(
    reader: &mut R,
    first_line: usize,
    mut bytes: Vec<u8>,
) -> std::io::Result<Option<Chunk>> {
    bytes.clear();
    bytes.reserve(CHUNK + 4096);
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
    let last = reader.fill_buf()?.is_empty();
    Ok(Some(Chunk {
        bytes,
        first_line,
        end_line: first_line + lines,
        last,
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
    let names: Vec<String> = record
        .iter()
        .map(|f| {
            String::from_utf8_lossy(f)
                .trim_start_matches('\u{feff}')
                .trim()
                .to_string()
        })
        .collect();
    // A repeated name would leave one of its columns unread: refuse it.
    if let Some((k, dup)) = names
        .iter()
        .enumerate()
        .find(|(k, h)| names[..*k].contains(h))
    {
        return Err(DataError::at(
            name,
            Some(1),
            format!(
                "column {dup:?} appears twice (fields {} and {})",
                names.iter().position(|h| h == dup).unwrap_or(0) + 1,
                k + 1
            ),
        ));
    }
    Ok(names)
}

/// Parses a chunk's rows. A line without quotes or stray carriage returns (every line of the
/// format) is split at its commas directly, which is 4× faster than csv's state machine and
/// gives the same fields; any other line goes through the csv reader, which handles quoting.
fn parse_chunk<T, F, const N: usize>(
    chunk: &Chunk,
    l: &Layout<'_, N, F>,
) -> Result<Vec<T>, DataError>
where
    F: Fn([f64; N], usize) -> Result<T, String>,
{
    let bytes = chunk.bytes.as_slice();
    let mut rows = Vec::with_capacity(bytes.len() / (12 * N).max(1));
    let mut fields: Vec<&[u8]> = Vec::with_capacity(l.fields + 1);
    let mut values = vec![f64::NAN; l.fields + 1];
    let mut record = csv::ByteRecord::new();
    let mut start = 0;
    let mut line = chunk.first_line;
    while start < bytes.len() {
        let end = memchr::memchr(b'\n', &bytes[start..]).map_or(bytes.len(), |i| start + i);
        let mut text = &bytes[start..end];
        if let Some(rest) = text.strip_suffix(b"\r") {
            text = rest;
        }
        let is_blank =
            |f: &[&[u8]]| f.len() <= 1 && f.first().is_none_or(|f| f.trim_ascii().is_empty());
        if parse_plain_line(text, &mut values[..l.fields]) {
            let row = std::array::from_fn(|k| values[l.order[k]]);
            rows.push((l.convert)(row, line).map_err(|m| DataError::at(l.name, Some(line), m))?);
        } else if memchr::memchr2(b'"', b'\r', text).is_none() {
            fields.clear();
            let mut from = 0;
            for comma in memchr::memchr_iter(b',', text) {
                fields.push(&text[from..comma]);
                from = comma + 1;
            }
            fields.push(&text[from..]);
            if !is_blank(&fields) {
                rows.push(parse_fields(&fields, l, line)?);
            }
        } else {
            let unreadable =
                |m: String| DataError::at(l.name, Some(line), format!("unreadable: {m}"));
            let mut rdr = csv::ReaderBuilder::new()
                .has_headers(false)
                .flexible(true)
                .from_reader(text);
            if rdr
                .read_byte_record(&mut record)
                .map_err(|e| unreadable(e.to_string()))?
            {
                if (rdr.position().byte() as usize) < text.len() {
                    return Err(unreadable(
                        "a carriage return inside the line (only \\n and \\r\\n end lines)".into(),
                    ));
                }
                let quoted: Vec<&[u8]> = record.iter().collect();
                if !is_blank(&quoted) {
                    rows.push(parse_fields(&quoted, l, line)?);
                }
            }
        }
        start = end + 1;
        line += 1;
    }
    Ok(rows)
}

/// The common case, in one sweep: `values.len()` finite numbers separated by single commas and
/// nothing else (no spaces, quotes or empty fields). lexical-core parses each number from where
/// the last one ended and must stop exactly at a comma or the line's end, so the fields need
/// not be found first. Anything else returns false and takes the general path, which gives the
/// same values (tested) and the error messages.
fn parse_plain_line(text: &[u8], values: &mut [f64]) -> bool {
    let mut pos = 0;
    let last = values.len().wrapping_sub(1);
    for (k, v) in values.iter_mut().enumerate() {
        let Ok((x, used)) = lexical_core::parse_partial::<f64>(&text[pos..]) else {
            return false;
        };
        let end = pos + used;
        let delimited = if k == last {
            end == text.len()
        } else {
            text.get(end) == Some(&b',')
        };
        if used == 0 || !delimited || !is_usable(x) {
            return false;
        }
        *v = x;
        pos = end + 1;
    }
    !values.is_empty()
}

/// One row's fields as numbers in the order of the layout's columns.
fn parse_fields<T, F, const N: usize>(
    fields: &[&[u8]],
    l: &Layout<'_, N, F>,
    line: usize,
) -> Result<T, DataError>
where
    F: Fn([f64; N], usize) -> Result<T, String>,
{
    if fields.len() != l.fields {
        return Err(DataError::at(
            l.name,
            Some(line),
            format!("{} fields, expected {}", fields.len(), l.fields),
        ));
    }
    let mut row = [f64::NAN; N];
    for (k, &i) in l.order.iter().enumerate() {
        let Some(field) = fields.get(i) else {
            continue; // an optional column the file does not have
        };
        let field = field.trim_ascii();
        let text = || String::from_utf8_lossy(field);
        let v = parse_number(field).ok_or_else(|| {
            DataError::at(
                l.name,
                Some(line),
                format!("column {}: not a number: {:?}", l.columns[k], text()),
            )
        })?;
        if !v.is_finite() {
            return Err(DataError::at(
                l.name,
                Some(line),
                format!("column {}: not finite: {}", l.columns[k], text()),
            ));
        }
        if !is_usable(v) {
            return Err(DataError::at(
                l.name,
                Some(line),
                format!(
                    "column {}: {} is too large (beyond ±{MAX_MAGNITUDE:e} its square overflows)",
                    l.columns[k],
                    text()
                ),
            ));
        }
        row[k] = v;
    }
    (l.convert)(row, line).map_err(|m| DataError::at(l.name, Some(line), m))
}

/// Measured points of any dimension, at least one, all finite and within ±[`MAX_MAGNITUDE`]
/// (the check of every point-set module's constructor).
pub(crate) fn check_points<const N: usize>(points: &[[f64; N]]) -> Result<(), DataError> {
    if points.is_empty() {
        return Err(DataError::new("no points"));
    }
    if let Some(i) = points.iter().position(|p| p.iter().any(|&v| !is_usable(v))) {
        return Err(DataError::new(format!(
            "point {i} is not finite or beyond ±{MAX_MAGNITUDE:e}"
        )));
    }
    Ok(())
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

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(20_000))]
        /// Every short string over the characters that decide the grammar parses as the
        /// standard library parses it, bit for bit.
        #[test]
        fn number_parsing_matches_the_standard_library_on_any_string(
            text in "[0-9.eE+\\-infatyINFATY_x ]{0,10}"
        ) {
            let std: Option<f64> = text.parse().ok();
            let ours = parse_number(text.as_bytes());
            proptest::prop_assert_eq!(
                std.map(|v| if v.is_nan() { u64::MAX } else { v.to_bits() }),
                ours.map(|v| if v.is_nan() { u64::MAX } else { v.to_bits() }),
                "{:?}", text
            );
        }

        /// Decimal numbers of any length and exponent parse to the standard library's bits.
        #[test]
        fn decimal_numbers_parse_to_the_standard_bits(
            text in "[+-]?[0-9]{0,20}(\\.[0-9]{0,20})?([eE][+-]?[0-9]{1,3})?"
        ) {
            let std: Option<f64> = text.parse().ok();
            proptest::prop_assert_eq!(std.map(f64::to_bits), parse_number(text.as_bytes()).map(f64::to_bits));
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(20_000))]
        /// A line the one-sweep path accepts holds exactly the fields `f64::from_str` reads,
        /// with the same bits; lines it refuses go the general way.
        #[test]
        fn plain_lines_parse_as_their_fields(
            fields in proptest::collection::vec("[0-9.eE+\\-inf ]{0,8}|[+-]?[0-9]{1,19}(\\.[0-9]{0,19})?([eE][+-]?[0-9]{1,3})?", 1..4)
        ) {
            let line = fields.join(",");
            let mut values = vec![0.0; fields.len()];
            if parse_plain_line(line.as_bytes(), &mut values) {
                for (f, v) in fields.iter().zip(&values) {
                    let std: f64 = f.parse().expect("accepted fields are numbers");
                    proptest::prop_assert_eq!(std.to_bits(), v.to_bits(), "{:?}", f);
                }
            } else {
                let all_plain = fields.iter().all(|f| f.parse::<f64>().is_ok_and(is_usable) && f.trim() == f);
                proptest::prop_assert!(!all_plain || fields.iter().any(|f| f.is_empty()), "refused {:?}", line);
            }
        }
    }

    #[test]
    fn quoted_fields_and_line_ends_read_as_csv() {
        assert_eq!(
            parse("x,y\n\"1\", 2 \r\n\n  \n3,\"4e0\"").unwrap(),
            vec![[1.0, 2.0], [3.0, 4.0]]
        );
        let e = parse("x,y\n1,2\r3,4\n").unwrap_err().to_string();
        assert!(
            e.starts_with("t.csv:2: unreadable: a carriage return"),
            "{e}"
        );
        assert_eq!(
            parse("x,y\n1,\"2,3\"\n").unwrap_err().to_string(),
            "t.csv:2: column y: not a number: \"2,3\""
        );
    }

    /// A source of several chunks is parsed in parallel: rows come back in file order, and the
    /// first bad line in file order is the one reported.
    #[test]
    fn many_chunks_keep_their_order_and_lines() {
        let rows = 3 * CHUNK / 10;
        let mut text = String::from("x,y\n");
        for i in 0..rows {
            text.push_str(&format!("{i},{}.25\n", i % 7));
        }
        assert!(text.len() > 2 * CHUNK);
        let parsed = parse(&text).unwrap();
        assert_eq!(parsed.len(), rows);
        assert!(
            parsed
                .iter()
                .enumerate()
                .all(|(i, r)| *r == [i as f64, (i % 7) as f64 + 0.25])
        );
        // Line of row i is i + 2; spoil one row in the last chunk, then one in the first too.
        let spoil =
            |text: &str, row: usize| text.replacen(&format!("\n{row},"), &format!("\n{row}x,"), 1);
        let late = spoil(&text, rows - 10);
        assert_eq!(
            parse(&late).unwrap_err().to_string(),
            format!(
                "t.csv:{}: column x: not a number: \"{}x\"",
                rows - 8,
                rows - 10
            )
        );
        let both = spoil(&late, 5);
        assert_eq!(
            parse(&both).unwrap_err().to_string(),
            "t.csv:7: column x: not a number: \"5x\""
        );
    }

    /// A source that hands out a few bytes per read, as a pipe may: chunks still end at line
    /// ends, and a line longer than a chunk grows the buffer.
    #[test]
    fn short_reads_and_long_lines_keep_the_rows() {
        struct Trickle<'a>(&'a [u8], usize);
        impl std::io::Read for Trickle<'_> {
            fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
                self.1 = self.1 % 7 + 1;
                let n = self.1.min(buf.len()).min(self.0.len());
                buf[..n].copy_from_slice(&self.0[..n]);
                self.0 = &self.0[n..];
                Ok(n)
            }
        }
        let rows = CHUNK / 5;
        let mut text = String::from("x,y\n");
        for i in 0..rows {
            text.push_str(&format!("{i},-{i}\n"));
        }
        // One line of more than a chunk: leading blanks, which the fields are trimmed of.
        text.push_str(&" ".repeat(CHUNK + 10));
        text.push_str("7,8");
        let parsed = read_rows_from(Trickle(text.as_bytes(), 0), "t.csv", ["x", "y"]).unwrap();
        assert_eq!(parsed.len(), rows + 1);
        assert!(
            parsed[..rows]
                .iter()
                .enumerate()
                .all(|(i, r)| *r == [i as f64, -(i as f64)])
        );
        assert_eq!(parsed[rows], [7.0, 8.0]);
        let bad = text.replace("7,8", "7,8,9");
        assert_eq!(
            read_rows_from(Trickle(bad.as_bytes(), 0), "t.csv", ["x", "y"])
                .unwrap_err()
                .to_string(),
            format!("t.csv:{}: 3 fields, expected 2", rows + 2)
        );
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
        assert_eq!(
            e("x,y,x\n1,2,3\n"),
            "t.csv:1: column \"x\" appears twice (fields 1 and 3)"
        );
        // An optional column: absent it reads NaN, present it is checked like any other.
        let opt = |t: &str| {
            let mut rows = Vec::new();
            for_each_part_with_optional(
                t.as_bytes(),
                "t.csv",
                ["x", "s"],
                1,
                |r, _| Ok(r),
                |p| rows.extend(p),
            )
            .map(|()| rows)
        };
        let absent = opt("x\n1\n2\n").unwrap();
        assert_eq!(absent.len(), 2);
        assert!(absent[1][0] == 2.0 && absent[1][1].is_nan());
        assert_eq!(opt("s,x\n0.5,1\n").unwrap(), vec![[1.0, 0.5]]);
        assert_eq!(
            opt("x,s\n1,\n").unwrap_err().to_string(),
            "t.csv:2: column s: not a number: \"\""
        );
        assert!(
            opt("x,t\n1,2\n")
                .unwrap_err()
                .to_string()
                .ends_with("unexpected column \"t\"; expected columns x, optionally s")
        );
        assert_eq!(e("x,y\n1,2\n3\n"), "t.csv:3: 1 fields, expected 2");
        assert_eq!(
            e("x,y\n1,abc\n"),
            "t.csv:2: column y: not a number: \"abc\""
        );
        assert_eq!(e("x,y\n1,NaN\n"), "t.csv:2: column y: not finite: NaN");
        assert_eq!(e("x,y\n1,inf\n"), "t.csv:2: column y: not finite: inf");
        assert_eq!(
            e("x,y\n1,2\n-1e151,2\n"),
            "t.csv:3: column x: -1e151 is too large (beyond ±1e150 its square overflows)"
        );
        assert_eq!(parse("x,y\n1e150,-1e150\n").unwrap(), vec![[1e150, -1e150]]);
        assert!(parse("x,y\n\u{0}\u{1}\u{2},\u{ff}\n").is_err());
    }
}
