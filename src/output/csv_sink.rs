//! The results CSV: one row per instance, written in instance order and flushed per batch,
//! so that a long run never holds its rows in memory and an interrupted run keeps them. A
//! commit ([`CsvSink::commit`]) flushes and syncs the rows and says how long the file is, for
//! the run's record; [`CsvSink::reopen`] cuts a file back to such a length and appends.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::backend::Precision;
use crate::error::{Error, Result};
use crate::metrics::{Cell, Metrics, LEVEL_COLUMN, METRIC_COLUMNS};

/// Writes `instance`, the swept columns, then every metric (and `level`, refined).
pub struct CsvSink {
    path: PathBuf,
    /// `run --refine`: the level of the rows being written ([`LEVEL_COLUMN`]).
    level: Option<u32>,
    writer: BufWriter<File>,
    line: Vec<u8>,
    /// Per task of [`Self::write_rows`]: the text of its rows.
    texts: Vec<Vec<u8>>,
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

/// [`cell_text_in`], appended to `out`.
pub fn push_cell(out: &mut String, c: &Cell, precision: Precision) {
    let mut bytes = Vec::with_capacity(32);
    put_cell(&mut bytes, c, precision);
    out.push_str(&text(bytes));
}

/// The text of bytes this module wrote (ASCII, or a category's own word).
fn text(bytes: Vec<u8>) -> String {
    String::from_utf8(bytes).expect("the sink writes UTF-8")
}

/// [`push_cell`] on the bytes of a line (the sink's hot path: no allocation, no UTF-8 check).
fn put_cell(out: &mut Vec<u8>, c: &Cell, precision: Precision) {
    match c {
        Cell::Real(v) => match precision {
            Precision::F64 => put_real(out, *v),
            Precision::F32 => put_f32(out, *v as f32),
        },
        Cell::Int(v) => out.extend_from_slice(itoa::Buffer::new().format(*v).as_bytes()),
        Cell::Flag(b) => out.push(if *b { b'1' } else { b'0' }),
        Cell::Text(Some(s)) => out.extend_from_slice(s.as_bytes()),
        Cell::Text(None) => out.extend_from_slice(b"NaN"),
    }
}

/// A real number to the precision of its row: [`format_real`] for f64, [`format_f32`] of the
/// value rounded to f32 for f32.
pub fn format_in(v: f64, precision: Precision) -> String {
    cell_text_in(&Cell::Real(v), precision)
}

/// The shortest text that reads back to the same f64: the shortest round-trip digits, as a
/// plain decimal or in exponent form (`1e-20`, `1.2345e-7`, `4e6`), whichever is shorter
/// (plain on a tie); NaN and infinities spelled `NaN`, `inf`, `-inf`. Both forms parse in
/// Rust, Python/pandas, R and spreadsheets.
pub fn format_real(v: f64) -> String {
    let mut out = Vec::with_capacity(24);
    put_real(&mut out, v);
    text(out)
}

/// [`format_real`] for an f32: the shortest text that reads back, as an f32, to `v`.
pub fn format_f32(v: f32) -> String {
    let mut out = Vec::with_capacity(16);
    put_f32(&mut out, v);
    text(out)
}

/// [`format_real`], appended to `out`.
pub fn push_real(out: &mut String, v: f64) {
    out.push_str(&format_real(v));
}

/// [`format_real`], appended to the bytes of a line.
fn put_real(out: &mut Vec<u8>, v: f64) {
    if v.is_nan() {
        out.extend_from_slice(b"NaN");
    } else if v.is_infinite() {
        out.extend_from_slice(if v > 0.0 { b"inf" } else { b"-inf" });
    } else {
        let (m, e) = (
            v.to_bits() & ((1 << 52) - 1),
            ((v.to_bits() >> 52) & 0x7ff) as i32,
        );
        let (m, e) = if e == 0 {
            (m, -1074)
        } else {
            (m | 1 << 52, e - 1075)
        };
        if exact_digits_at_most(m, e, 18) {
            put_shortest(out, Scratch::exp_form(format_args!("{v:e}")).as_bytes());
        } else {
            put_shortest(out, ryu::Buffer::new().format_finite(v).as_bytes());
        }
    }
}

/// [`format_f32`], appended to `out`.
fn put_f32(out: &mut Vec<u8>, v: f32) {
    if v.is_nan() {
        out.extend_from_slice(b"NaN");
    } else if v.is_infinite() {
        out.extend_from_slice(if v > 0.0 { b"inf" } else { b"-inf" });
    } else {
        let bits = u64::from(v.to_bits());
        let (m, e) = (bits & ((1 << 23) - 1), ((bits >> 23) & 0xff) as i32);
        let (m, e) = if e == 0 {
            (m, -149)
        } else {
            (m | 1 << 23, e - 150)
        };
        if exact_digits_at_most(m, e, 10) {
            put_shortest(out, Scratch::exp_form(format_args!("{v:e}")).as_bytes());
        } else {
            put_shortest(out, ryu::Buffer::new().format_finite(v).as_bytes());
        }
    }
}

/// Whether the float `m` x 2^`e` is exactly a decimal of at most `digits` significant digits.
/// Only such a value can lie halfway between two shortest candidates (one digit more than
/// the shortest, the last a 5): there ryu rounds to even and std up, so those go to std
/// (`{:e}`, slower) and every other to ryu, whose digits are then std's. `digits` is one
/// more than the type's longest shortest form (f64 17, f32 9).
fn exact_digits_at_most(m: u64, e: i32, digits: u32) -> bool {
    if m == 0 {
        return true;
    }
    let limit = 10u128.pow(digits);
    let (mut m, mut e) = (m, e);
    let tz = m.trailing_zeros();
    m >>= tz;
    e += tz as i32;
    if e < 0 {
        // m / 2^k = m 5^k / 10^k: m 5^k (odd, so without trailing zeros) holds the digits.
        let mut x = u128::from(m);
        for _ in 0..-e {
            x *= 5;
            if x >= limit {
                return false;
            }
        }
        true
    } else {
        // m 2^e: its trailing decimal zeros pair the 5s of m with the 2s of the power.
        let mut z = 0;
        while z < e && m % 5 == 0 {
            m /= 5;
            z += 1;
        }
        let shift = (e - z) as u32;
        shift < 64 && (u128::from(m) << shift) < limit
    }
}

/// A float's exponent form on the stack, std's `{:e}` (whose shortest digits are those of
/// `{}`), for the few values ryu would write otherwise ([`exact_digits_at_most`]).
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
        use std::fmt::Write as _;
        let mut s = Scratch {
            bytes: [0; 64],
            len: 0,
        };
        s.write_fmt(args)
            .expect("a float's exponent form fits 64 bytes");
        s
    }

    fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }
}

/// Lays out the shortest round-trip digits of a float (`text`: ryu's or std's, plain or in
/// exponent form) as std's plain decimal `{}`, or in exponent form where that is strictly
/// shorter. ryu and this layout on bytes: std's formatting machinery took a third of a
/// short GPU run's host time.
fn put_shortest(out: &mut Vec<u8>, text: &[u8]) {
    let (negative, body) = match text.split_first() {
        Some((b'-', b)) => (true, b),
        _ => (false, text),
    };
    // The value is 0.DIGITS x 10^point: leading zeros move the point, trailing ones go.
    let mut digits = [0u8; 48];
    let (mut n, mut point, mut seen_point) = (0usize, 0i32, false);
    let mut rest = body.iter();
    for &c in rest.by_ref() {
        match c {
            b'.' => seen_point = true,
            b'e' | b'E' => break,
            b'0' if n == 0 => point -= i32::from(seen_point),
            _ => {
                digits[n] = c;
                n += 1;
                point += i32::from(!seen_point);
            }
        }
    }
    let mut exp10 = 0i32;
    let mut exp_negative = false;
    for &c in rest {
        match c {
            b'-' => exp_negative = true,
            b'+' => {}
            d => exp10 = 10 * exp10 + i32::from(d - b'0'),
        }
    }
    point += if exp_negative { -exp10 } else { exp10 };
    while n > 0 && digits[n - 1] == b'0' {
        n -= 1;
    }
    if negative {
        out.push(b'-');
    }
    if n == 0 {
        out.push(b'0');
        return;
    }
    let digits = &digits[..n];
    let plain_len = if point <= 0 {
        2 + (-point) as usize + n
    } else if point as usize >= n {
        point as usize
    } else {
        n + 1
    };
    let exponent = point - 1;
    let mut exp_text = itoa::Buffer::new();
    let exp_text = exp_text.format(exponent).as_bytes();
    let exp_len = n + usize::from(n > 1) + 1 + exp_text.len();
    if exp_len < plain_len {
        out.push(digits[0]);
        if n > 1 {
            out.push(b'.');
            out.extend_from_slice(&digits[1..]);
        }
        out.push(b'e');
        out.extend_from_slice(exp_text);
    } else if point <= 0 {
        out.extend_from_slice(b"0.");
        out.extend(std::iter::repeat_n(b'0', (-point) as usize));
        out.extend_from_slice(digits);
    } else if point as usize >= n {
        out.extend_from_slice(digits);
        out.extend(std::iter::repeat_n(b'0', point as usize - n));
    } else {
        out.extend_from_slice(&digits[..point as usize]);
        out.push(b'.');
        out.extend_from_slice(&digits[point as usize..]);
    }
}

/// One row's line: `instance`, the swept values, the metric cells, comma-separated and ended
/// by a newline. No field needs quoting: numbers, and categories of the model's own words
/// (checked in debug builds), so the line is what the `csv` crate would write.
/// `level`: `run --refine`'s last column.
fn put_row(
    line: &mut Vec<u8>,
    instance: u64,
    swept: &[f64],
    m: &Metrics,
    precision: Precision,
    level: Option<u32>,
) {
    line.extend_from_slice(itoa::Buffer::new().format(instance).as_bytes());
    for v in swept {
        line.push(b',');
        put_real(line, *v);
    }
    m.each_cell(|c| {
        line.push(b',');
        debug_assert!(
            !matches!(c, Cell::Text(Some(s)) if s.contains([',', '"', '\r', '\n'])),
            "a category that needs quoting"
        );
        put_cell(line, &c, precision);
    });
    if let Some(level) = level {
        line.push(b',');
        line.extend_from_slice(itoa::Buffer::new().format(level).as_bytes());
    }
    line.push(b'\n');
}

/// Rows formatted per task of a batch: large enough that a task outweighs its scheduling.
const ROWS_PER_TASK: usize = 2048;

impl CsvSink {
    /// Create the file and write the header: `instance`, the swept columns, the metrics
    /// (through the `csv` crate, which quotes a name where it must).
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
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(&header)
            .map_err(|cause| csv_error(path, cause))?;
        let bytes = w
            .into_inner()
            .map_err(|e| csv_error(path, e.into_error().into()))?;
        sink.put(&bytes)?;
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
            writer: BufWriter::with_capacity(1 << 16, file),
            line: Vec::with_capacity(1024),
            texts: Vec::new(),
            rows,
            committed: 0,
        }
    }

    fn put(&mut self, bytes: &[u8]) -> Result<()> {
        self.writer.write_all(bytes).map_err(|cause| Error::Output {
            path: self.path.clone(),
            cause,
        })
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
        let mut line = std::mem::take(&mut self.line);
        line.clear();
        put_row(&mut line, instance, swept, m, precision, self.level);
        let written = self.put(&line);
        self.line = line;
        written?;
        self.rows += 1;
        Ok(())
    }

    /// Append the rows of instances `first`, `first + 1`, ... (`swept`: each one's swept
    /// values): the same bytes as [`Self::write`] row by row, formatted on every core (a short
    /// run's rows cost the host more than its kernel).
    pub fn write_rows(
        &mut self,
        first: u64,
        rows: &[Metrics],
        swept: &[Vec<f64>],
        precision: Precision,
    ) -> Result<()> {
        use rayon::prelude::*;
        // The texts of one batch are kept for the next (fresh pages cost more than the
        // formatting).
        let tasks = rows.len().div_ceil(ROWS_PER_TASK);
        let mut texts = std::mem::take(&mut self.texts);
        texts.resize_with(texts.len().max(tasks), Vec::new);
        let level = self.level;
        texts[..tasks]
            .par_iter_mut()
            .zip(rows.par_chunks(ROWS_PER_TASK))
            .enumerate()
            .for_each(|(t, (text, chunk))| {
                text.clear();
                for (k, m) in chunk.iter().enumerate() {
                    let j = t * ROWS_PER_TASK + k;
                    put_row(text, first + j as u64, &swept[j], m, precision, level);
                }
            });
        let written = texts[..tasks].iter().try_for_each(|t| self.put(t));
        self.texts = texts;
        written?;
        self.rows += rows.len() as u64;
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
        let mut file: &File = self.writer.get_ref();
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

    /// Values halfway between two shortest candidates (exact decimals one digit longer than
    /// their shortest form, the last a 5), where ryu rounds to even and std up, and their
    /// neighbours: every one written as std writes it (byte-identical rows across the
    /// change to ryu).
    #[test]
    fn ties_are_written_as_std_writes_them() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        // The tie that showed it: 1.64453125 as an f32 is 1.6445313 in std, 1.6445312 in ryu.
        assert_eq!(format_f32(1.644_531_25), "1.6445313");
        for _ in 0..200_000 {
            // m / 2^k and m 2^k with m of every size: exact decimals of few digits and
            // of just too many, on both sides of exact_digits_at_most's limit.
            let k = rng.gen_range(0..60);
            let m32 = rng.gen_range(1u32..1 << 24) >> rng.gen_range(0..24);
            let m64 = rng.gen_range(1u64..1 << 53) >> rng.gen_range(0..53);
            for v in [
                m32 as f32 / 2f32.powi(k),
                m32 as f32 * 2f32.powi(k.min(100)),
                (m32 as f32 * 5f32.powi(k % 8)) / 2f32.powi(k),
            ] {
                if v.is_finite() {
                    let t = format_f32(v);
                    check_shortest(&t, format!("{v}"), format!("{v:e}"));
                }
            }
            for v in [
                m64 as f64 / 2f64.powi(k),
                m64 as f64 * 2f64.powi(k),
                (m64 as f64 * 5f64.powi(k % 20)) / 2f64.powi(k),
            ] {
                let t = format_real(v);
                check_shortest(&t, format!("{v}"), format!("{v:e}"));
            }
        }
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
