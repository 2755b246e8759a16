//! The results CSV: one row per instance, written in instance order and flushed per batch,
//! so that a long run never holds its rows in memory and an interrupted run keeps them. A
//! commit ([`CsvSink::commit`]) flushes and syncs the rows and says how long the file is, for
//! the run's record; [`CsvSink::reopen`] cuts a file back to such a length and appends.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use crate::backend::Precision;
use crate::error::{Error, Result};
use crate::metrics::{Cell, Metrics, LEVEL_COLUMN, METRIC_COLUMNS};

/// Writes `instance`, the swept columns, then every metric (and `level`, refined).
pub struct CsvSink {
    path: PathBuf,
    /// `run --refine`: the level of the rows being written ([`LEVEL_COLUMN`]).
    level: Option<u32>,
    writer: csv::Writer<BufWriter<File>>,
    line: String,
    ends: Vec<usize>,
    rows: u64,
    committed: u64,
}

/// A CSV writing error: an I/O cause as [`Error::Output`] (exit 2: the path or disk).
fn csv_error(path: &Path, cause: csv::Error) -> Error {
    if let csv::ErrorKind::Io(e) = cause.kind() {
        return Error::Output {
            path: path.to_path_buf(),
            cause: std::io::Error::new(e.kind(), e.to_string()),
        };
    }
    Error::Csv {
        path: path.to_path_buf(),
        cause,
    }
}

/// Refuse to overwrite an existing file unless forced; create missing parent folders.
pub fn prepare_output(path: &Path, force: bool) -> Result<()> {
    if path.exists() && !force {
        return Err(Error::Usage(format!(
            "{}: output file exists; pass --force to overwrite it (or --out another file)",
            path.display()
        )));
    }
    if let Some(dir) = path.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).map_err(|cause| Error::Output {
                path: dir.to_path_buf(),
                cause,
            })?;
        }
    }
    Ok(())
}

/// Format one metric cell of an f64 row (shortest round-trip floats, NaN).
pub fn cell_text(c: &Cell) -> String {
    cell_text_in(c, Precision::F64)
}

/// Format one metric cell the way every sink writes it: reals to the row's precision
/// ([`format_in`]), counts as integers, flags as 0/1, categories as words (NaN when absent).
pub fn cell_text_in(c: &Cell, precision: Precision) -> String {
    let mut out = String::new();
    push_cell(&mut out, c, precision);
    out
}

/// [`cell_text_in`], appended to `out` (the sink's hot path: no allocation per cell).
pub fn push_cell(out: &mut String, c: &Cell, precision: Precision) {
    use std::fmt::Write;
    match c {
        Cell::Real(v) => push_in(out, *v, precision),
        Cell::Int(v) => write!(out, "{v}").expect("writing to a String"),
        Cell::Flag(b) => out.push_str(if *b { "1" } else { "0" }),
        Cell::Text(Some(s)) => out.push_str(s),
        Cell::Text(None) => out.push_str("NaN"),
    }
}

/// A real number to the precision of its row: [`format_real`] for f64, [`format_f32`] of the
/// value rounded to f32 for f32.
pub fn format_in(v: f64, precision: Precision) -> String {
    let mut out = String::new();
    push_in(&mut out, v, precision);
    out
}

fn push_in(out: &mut String, v: f64, precision: Precision) {
    match precision {
        Precision::F64 => push_real(out, v),
        Precision::F32 => push_f32(out, v as f32),
    }
}

/// The shortest text that reads back to the same f64: the shortest round-trip digits, as a
/// plain decimal or in exponent form (`1e-20`, `1.2345e-7`, `4e6`), whichever is shorter
/// (plain on a tie); NaN and infinities spelled `NaN`, `inf`, `-inf`. Both forms parse in
/// Rust, Python/pandas, R and spreadsheets.
pub fn format_real(v: f64) -> String {
    let mut out = String::new();
    push_real(&mut out, v);
    out
}

/// [`format_real`] for an f32: the shortest text that reads back, as an f32, to `v`.
pub fn format_f32(v: f32) -> String {
    let mut out = String::new();
    push_f32(&mut out, v);
    out
}

/// [`format_real`], appended to `out`.
pub fn push_real(out: &mut String, v: f64) {
    if v.is_nan() {
        out.push_str("NaN");
    } else if v.is_infinite() {
        out.push_str(if v > 0.0 { "inf" } else { "-inf" });
    } else {
        push_shortest(out, Scratch::exp_form(format_args!("{v:e}")));
    }
}

/// [`format_f32`], appended to `out`.
pub fn push_f32(out: &mut String, v: f32) {
    if v.is_nan() {
        out.push_str("NaN");
    } else if v.is_infinite() {
        out.push_str(if v > 0.0 { "inf" } else { "-inf" });
    } else {
        push_shortest(out, Scratch::exp_form(format_args!("{v:e}")));
    }
}

use std::fmt::Write as _;

/// A float's exponent form on the stack: the sink formats each float once (std's `{:e}`,
/// whose shortest digits are those of `{}`) and lays the digits out itself, where writing
/// both forms to compare them took a third of a GPU run's host time.
struct Scratch {
    bytes: [u8; 64],
    len: usize,
}

impl std::fmt::Write for Scratch {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        let end = self.len + s.len();
        self.bytes
            .get_mut(self.len..end)
            .ok_or(std::fmt::Error)?
            .copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

impl Scratch {
    fn exp_form(args: std::fmt::Arguments) -> Scratch {
        let mut s = Scratch {
            bytes: [0; 64],
            len: 0,
        };
        s.write_fmt(args)
            .expect("a float's exponent form fits 64 bytes");
        s
    }

    fn as_str(&self) -> &str {
        std::str::from_utf8(&self.bytes[..self.len]).expect("std writes UTF-8")
    }
}

/// Lays out the shortest round-trip digits of a float's exponent form (`exp`, std's
/// `{:e}`) as std's plain decimal `{}`, or keeps the exponent form where it is strictly
/// shorter.
fn push_shortest(out: &mut String, exp: Scratch) {
    let text = exp.as_str();
    let (negative, body) = match text.strip_prefix('-') {
        Some(b) => (true, b),
        None => (false, text),
    };
    let (mantissa, exp10) = match body.split_once(['e', 'E']) {
        Some((m, e)) => (m, e.parse::<i32>().expect("std writes an integer exponent")),
        None => (body, 0),
    };
    let (int_part, frac_part) = mantissa.split_once('.').unwrap_or((mantissa, ""));
    // The value is 0.DIGITS x 10^point.
    let mut point = int_part.len() as i32 + exp10;
    let mut digits = [0u8; 48];
    let mut n = 0;
    for &d in int_part.as_bytes().iter().chain(frac_part.as_bytes()) {
        if n == 0 && d == b'0' {
            point -= 1;
        } else {
            digits[n] = d;
            n += 1;
        }
    }
    while n > 0 && digits[n - 1] == b'0' {
        n -= 1;
    }
    if negative {
        out.push('-');
    }
    if n == 0 {
        out.push('0');
        return;
    }
    let digits = std::str::from_utf8(&digits[..n]).expect("ASCII digits");
    let plain_len = if point <= 0 {
        2 + (-point) as usize + n
    } else if point as usize >= n {
        point as usize
    } else {
        n + 1
    };
    let exponent = point - 1;
    let exp_digits = if exponent < 0 { 1 } else { 0 } + exponent.unsigned_abs().to_string().len();
    let exp_len = n + usize::from(n > 1) + 1 + exp_digits;
    if exp_len < plain_len {
        out.push_str(&digits[..1]);
        if n > 1 {
            out.push('.');
            out.push_str(&digits[1..]);
        }
        write!(out, "e{exponent}").expect("writing to a String");
    } else if point <= 0 {
        out.push_str("0.");
        out.extend(std::iter::repeat_n('0', (-point) as usize));
        out.push_str(digits);
    } else if point as usize >= n {
        out.push_str(digits);
        out.extend(std::iter::repeat_n('0', point as usize - n));
    } else {
        out.push_str(&digits[..point as usize]);
        out.push('.');
        out.push_str(&digits[point as usize..]);
    }
}

impl CsvSink {
    /// Create the file and write the header: `instance`, the swept columns, the metrics.
    pub fn create(path: &Path, swept: &[String]) -> Result<CsvSink> {
        CsvSink::create_with(path, swept, false)
    }

    /// [`Self::create`] with the [`LEVEL_COLUMN`] last when `levelled` (`run --refine`).
    pub fn create_with(path: &Path, swept: &[String], levelled: bool) -> Result<CsvSink> {
        let file = File::create(path).map_err(|cause| Error::Output {
            path: path.to_path_buf(),
            cause,
        })?;
        let mut sink = CsvSink::over(path, file, 0);
        let mut header = vec!["instance".to_string()];
        header.extend(swept.iter().cloned());
        header.extend(METRIC_COLUMNS.iter().map(|c| c.0.to_string()));
        if levelled {
            header.push(LEVEL_COLUMN.0.to_string());
            sink.level = Some(0);
        }
        sink.writer
            .write_record(&header)
            .map_err(|cause| csv_error(path, cause))?;
        Ok(sink)
    }

    /// Open a CSV written before, cut it to its committed length `bytes` (a partial batch
    /// after it goes) and append after it; `rows` is how many rows that length holds.
    pub fn reopen(path: &Path, bytes: u64, rows: u64) -> Result<CsvSink> {
        let io = |cause| Error::Output {
            path: path.to_path_buf(),
            cause,
        };
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        if len < bytes {
            return Err(Error::Usage(format!(
                "{}: {len} bytes, shorter than the {bytes} its record says were committed: the \
                 file was cut or replaced; cannot resume it (start afresh with --force)",
                path.display()
            )));
        }
        file.set_len(bytes).map_err(io)?;
        file.seek(SeekFrom::Start(bytes)).map_err(io)?;
        let mut sink = CsvSink::over(path, file, rows);
        sink.committed = bytes;
        Ok(sink)
    }

    fn over(path: &Path, file: File, rows: u64) -> CsvSink {
        CsvSink {
            path: path.to_path_buf(),
            level: None,
            writer: csv::Writer::from_writer(BufWriter::with_capacity(1 << 16, file)),
            line: String::with_capacity(1024),
            ends: Vec::with_capacity(64),
            rows,
            committed: 0,
        }
    }

    /// Append one instance's row. `precision` is what the row's metrics carry (the backend's
    /// [`crate::backend::Backend::precision`]); the swept values are inputs and always f64.
    pub fn write(
        &mut self,
        instance: u64,
        swept: &[f64],
        m: &Metrics,
        precision: Precision,
    ) -> Result<()> {
        // One line buffer and the end of each field in it: no allocation per cell.
        self.line.clear();
        self.ends.clear();
        write!(self.line, "{instance}").expect("writing to a String");
        self.ends.push(self.line.len());
        for v in swept {
            push_real(&mut self.line, *v);
            self.ends.push(self.line.len());
        }
        for c in m.cells() {
            push_cell(&mut self.line, &c, precision);
            self.ends.push(self.line.len());
        }
        if let Some(level) = self.level {
            write!(self.line, "{level}").expect("writing to a String");
            self.ends.push(self.line.len());
        }
        let line = self.line.as_bytes();
        let fields = self.ends.iter().scan(0, |from, &end| {
            let field = &line[*from..end];
            *from = end;
            Some(field)
        });
        self.writer
            .write_record(fields)
            .map_err(|cause| csv_error(&self.path, cause))?;
        self.rows += 1;
        Ok(())
    }

    /// The level of the rows written from now on, in a file made with the level column.
    pub fn set_level(&mut self, level: u32) {
        if self.level.is_some() {
            self.level = Some(level);
        }
    }

    /// Push everything written so far to the file.
    pub fn flush(&mut self) -> Result<()> {
        self.writer.flush().map_err(|cause| Error::Output {
            path: self.path.clone(),
            cause,
        })
    }

    /// Make every row written so far durable (flushed and synced to the disk) and return the
    /// file's length, which a run's record keeps as its committed length.
    pub fn commit(&mut self) -> Result<u64> {
        self.flush()?;
        let io = |cause| Error::Output {
            path: self.path.clone(),
            cause,
        };
        let mut file: &File = self.writer.get_ref().get_ref();
        file.sync_data().map_err(io)?;
        let len = file.stream_position().map_err(io)?;
        self.committed = len;
        Ok(len)
    }

    /// The length of the file at the last commit (0 before the first).
    pub fn committed(&self) -> u64 {
        self.committed
    }

    /// Rows written.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Both forms of the shortest digits; the chosen text must be the shorter one.
    fn check_shortest(text: &str, plain: String, exp: String) {
        assert!(
            text.len() <= plain.len() && text.len() <= exp.len(),
            "{text}"
        );
        assert!(
            text == plain || text == exp,
            "{text} is neither {plain} nor {exp}"
        );
        assert!(
            text.len() < plain.len() || text == plain,
            "tie goes to plain: {text}"
        );
    }

    #[test]
    fn every_f64_reads_back_bit_identically_in_its_shortest_form() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let special = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            1e-20,
            1.2345e-7,
            62.0,
            100.0,
            1000.0,
            1e300,
            5e-324,
            f64::MAX,
            f64::MIN_POSITIVE,
            0.0014999999999999974,
            123456789.0,
        ];
        let random = (0..200_000).map(|k| {
            if k % 2 == 0 {
                f64::from_bits(rng.gen::<u64>())
            } else {
                // Values of the scales a row holds, 1e-12..1e6, with few and many digits.
                let v = 10f64.powf(rng.gen_range(-12.0..6.0)) * rng.gen_range(-1.0..1.0);
                if k % 4 == 1 {
                    format!("{v:.3e}").parse().unwrap()
                } else {
                    v
                }
            }
        });
        for v in special.into_iter().chain(random) {
            let t = format_real(v);
            if v.is_nan() {
                assert_eq!(t, "NaN");
                continue;
            }
            let back: f64 = t.parse().unwrap_or_else(|_| panic!("{t} does not parse"));
            assert_eq!(back.to_bits(), v.to_bits(), "{v:e} -> {t}");
            if v.is_finite() {
                check_shortest(&t, format!("{v}"), format!("{v:e}"));
            }
        }
    }

    #[test]
    fn every_f32_reads_back_as_the_same_f32() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        for k in 0..200_000u32 {
            let v = if k % 2 == 0 {
                f32::from_bits(rng.gen::<u32>())
            } else {
                (10f64.powf(rng.gen_range(-12.0..6.0)) * rng.gen_range(-1.0..1.0)) as f32
            };
            let t = format_in(v as f64, Precision::F32);
            if v.is_nan() {
                assert_eq!(t, "NaN");
                continue;
            }
            let back: f32 = t.parse().unwrap_or_else(|_| panic!("{t} does not parse"));
            assert_eq!(back.to_bits(), v.to_bits(), "{v:e} -> {t}");
            if v.is_finite() {
                check_shortest(&t, format!("{v}"), format!("{v:e}"));
                assert!(
                    t.len() <= 15,
                    "{t}: at most 9 digits, sign, point, exponent"
                );
            }
        }
        // An f64 written at f32 precision is its f32 rounding, not 17 digits of it.
        assert_eq!(format_in(0.1, Precision::F32), "0.1");
        assert_eq!(format_in(0.0015f32 as f64, Precision::F32), "0.0015");
        assert_eq!(format_in(0.0015, Precision::F32), "0.0015");
        assert_eq!(format_in(f64::NAN, Precision::F32), "NaN");
        assert_eq!(format_in(1e300, Precision::F32), "inf");
    }

    #[test]
    fn exponent_form_where_it_is_shorter() {
        for (v, t) in [
            (1e-20, "1e-20"),
            (1.2345e-7, "1.2345e-7"),
            (0.00098, "9.8e-4"),
            (0.0015, "0.0015"),
            (0.5, "0.5"),
            (62.0, "62"),
            (100.0, "100"),
            (1000.0, "1e3"),
            (39478417.60435743, "39478417.60435743"),
            (2.5e6, "2.5e6"),
            (-0.0, "-0"),
            (f64::INFINITY, "inf"),
            (f64::NEG_INFINITY, "-inf"),
            (f64::NAN, "NaN"),
        ] {
            assert_eq!(format_real(v), t, "{v:e}");
        }
    }
}
