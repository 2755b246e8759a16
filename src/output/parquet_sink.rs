//! The results as Parquet (`run --format parquet`): the CSV's columns in the CSV's order,
//! typed — `instance` and the counts INT64, reals DOUBLE, flags BOOLEAN, categories UTF8
//! strings, dictionary-encoded, null where absent — in row groups of a fixed number of rows
//! (`--row-group`, [`ROW_GROUP_ROWS`]), Snappy-compressed.
//!
//! A Parquet file is unreadable until its footer is written, so the file is made only at the
//! end; until then the run lives in `<out>.parts/`:
//! - `group-G.parquet`: row group G (rows `G R .. (G + 1) R` of the file), complete, written
//!   (temporary file, synced, renamed) as soon as its last row is in;
//! - `rows-G.bin`: the rows of the group still filling, appended raw (8 bytes a number, a
//!   byte a flag, a length and the bytes of a category) and synced at every commit; the
//!   run record keeps its committed length, as it keeps the CSV's.
//!
//! A resumed run keeps the groups below `completed / R`, cuts `rows-G.bin` back to its
//! committed length and reads its rows back; anything later (a group or log written after the
//! last commit) goes. At the end the last, short group is written and every group is spliced
//! into `<out>` unchanged (its encoded bytes copied, the footer written anew), then the parts
//! go. A group's bytes depend only on its rows and R, so the file is the same whatever the
//! batches, kills and resumes on the way, and `merge` of shards, which feeds the shards' rows
//! through the same groups, gives the file one run of the whole grid writes.
//!
//! Reals of an f32 row (the GPU's) are stored as DOUBLE holding the f32 value exactly: one
//! column type whatever the backend, also where a run falls back to the f64 reference midway.

use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use parquet::basic::{Compression, LogicalType, Repetition, Type as PhysicalType};
use parquet::column::writer::ColumnCloseResult;
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::errors::ParquetError;
use parquet::file::properties::{EnabledStatistics, WriterProperties, WriterPropertiesPtr};
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::{ColumnPath, Type, TypePtr};

use crate::backend::Precision;
use crate::error::{Error, Result};
use crate::metrics::{Cell, Metrics, METRIC_COLUMNS};
use crate::output::meta::sync_parent;

/// Rows per row group unless `--row-group` says otherwise: 2^16, about 25 MB of buffered
/// values at the 50 columns of a row (the group is held in memory until it is written),
/// readers' usual unit of parallel work, and 16 groups in a file of a million rows.
pub const ROW_GROUP_ROWS: u64 = 65_536;

/// The Parquet type of a column.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// INT64: the instance, a count.
    Int,
    /// DOUBLE: a real (NaN kept).
    Real,
    /// BOOLEAN: a flag.
    Flag,
    /// Optional UTF8, dictionary-encoded: a category, null where absent.
    Text,
}

impl Kind {
    fn of(c: &Cell) -> Kind {
        match c {
            Cell::Real(_) => Kind::Real,
            Cell::Int(_) => Kind::Int,
            Cell::Flag(_) => Kind::Flag,
            Cell::Text(_) => Kind::Text,
        }
    }
}

/// The columns of a results file: `instance`, the swept columns, every metric.
pub fn columns(swept: &[String]) -> Vec<(String, Kind)> {
    let mut cols = vec![("instance".to_string(), Kind::Int)];
    cols.extend(swept.iter().map(|s| (s.clone(), Kind::Real)));
    let kinds = Metrics::nan().cells();
    cols.extend(
        METRIC_COLUMNS
            .iter()
            .zip(&kinds)
            .map(|((name, _, _), c)| (name.to_string(), Kind::of(c))),
    );
    cols
}

/// One column's values of the rows buffered.
#[derive(Clone, Debug)]
pub enum Values {
    /// INT64.
    Int(Vec<i64>),
    /// DOUBLE.
    Real(Vec<f64>),
    /// BOOLEAN.
    Flag(Vec<bool>),
    /// Categories: the words seen, and each row's index into them (-1: null).
    Text(Vec<ByteArray>, Vec<i16>),
}

impl Values {
    fn new(kind: Kind) -> Values {
        match kind {
            Kind::Int => Values::Int(Vec::new()),
            Kind::Real => Values::Real(Vec::new()),
            Kind::Flag => Values::Flag(Vec::new()),
            Kind::Text => Values::Text(Vec::new(), Vec::new()),
        }
    }

    fn len(&self) -> usize {
        match self {
            Values::Int(v) => v.len(),
            Values::Real(v) => v.len(),
            Values::Flag(v) => v.len(),
            Values::Text(_, v) => v.len(),
        }
    }

    fn push_text(&mut self, word: Option<&[u8]>) {
        let Values::Text(words, codes) = self else {
            unreachable!("a category into a column of another kind")
        };
        let code = match word {
            None => -1,
            Some(w) => match words.iter().position(|x| x.data() == w) {
                Some(k) => k as i16,
                None => {
                    words.push(ByteArray::from(w.to_vec()));
                    words.len() as i16 - 1
                }
            },
        };
        codes.push(code);
    }

    fn clear(&mut self) {
        match self {
            Values::Int(v) => v.clear(),
            Values::Real(v) => v.clear(),
            Values::Flag(v) => v.clear(),
            Values::Text(_, v) => v.clear(),
        }
    }

    /// Copy rows `rows` of `other` (a column of the same kind) onto the end of this one.
    fn extend_from(&mut self, other: &Values, rows: std::ops::Range<usize>) {
        match (self, other) {
            (Values::Int(a), Values::Int(b)) => a.extend_from_slice(&b[rows]),
            (Values::Real(a), Values::Real(b)) => a.extend_from_slice(&b[rows]),
            (Values::Flag(a), Values::Flag(b)) => a.extend_from_slice(&b[rows]),
            (a @ Values::Text(..), Values::Text(words, codes)) => {
                for &c in &codes[rows] {
                    a.push_text((c >= 0).then(|| words[c as usize].data()));
                }
            }
            _ => unreachable!("columns of one schema"),
        }
    }

    /// Row `k` in the row log's layout, appended to `out`.
    fn log_row(&self, k: usize, out: &mut Vec<u8>) {
        match self {
            Values::Int(v) => out.extend_from_slice(&v[k].to_le_bytes()),
            Values::Real(v) => out.extend_from_slice(&v[k].to_bits().to_le_bytes()),
            Values::Flag(v) => out.push(u8::from(v[k])),
            Values::Text(words, codes) => match codes[k] {
                -1 => out.push(u8::MAX),
                c => {
                    let w = words[c as usize].data();
                    out.push(w.len() as u8);
                    out.extend_from_slice(w);
                }
            },
        }
    }

    /// Read one value in the row log's layout from `bytes` at `at`; None past the end.
    fn read_logged(&mut self, bytes: &[u8], at: &mut usize) -> Option<()> {
        let mut take = |n: usize| -> Option<&[u8]> {
            let s = bytes.get(*at..*at + n)?;
            *at += n;
            Some(s)
        };
        match self {
            Values::Int(v) => v.push(i64::from_le_bytes(take(8)?.try_into().ok()?)),
            Values::Real(v) => v.push(f64::from_bits(u64::from_le_bytes(
                take(8)?.try_into().ok()?,
            ))),
            Values::Flag(v) => v.push(take(1)?[0] != 0),
            t @ Values::Text(..) => {
                let n = take(1)?[0];
                if n == u8::MAX {
                    t.push_text(None);
                } else {
                    let w = take(n as usize)?.to_vec();
                    t.push_text(Some(&w));
                }
            }
        }
        Some(())
    }
}

/// A Parquet error as the tool's: an I/O cause as [`Error::Output`] (the path or the disk).
fn write_error(path: &Path, e: ParquetError) -> Error {
    let cause = match e {
        ParquetError::External(inner) => match inner.downcast::<std::io::Error>() {
            Ok(io) => *io,
            Err(other) => std::io::Error::other(other.to_string()),
        },
        other => std::io::Error::other(other.to_string()),
    };
    Error::Output {
        path: path.to_path_buf(),
        cause,
    }
}

fn io_error(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |cause| Error::Output {
        path: path.to_path_buf(),
        cause,
    }
}

/// The schema and writer settings of a results file with these columns.
fn schema_and_properties(
    cols: &[(String, Kind)],
    group_rows: u64,
) -> Result<(TypePtr, WriterPropertiesPtr)> {
    let mut fields = Vec::with_capacity(cols.len());
    // Dictionaries where values repeat: categories, counts, the grid's values; not for the
    // instance or the metrics' reals, nearly all distinct (a dictionary there is work lost).
    let mut props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_dictionary_enabled(false)
        .set_statistics_enabled(EnabledStatistics::Chunk)
        .set_offset_index_disabled(true)
        .set_max_row_group_row_count(Some(group_rows as usize))
        .set_created_by(format!(
            "vibrosweep {} (parquet-rs)",
            env!("CARGO_PKG_VERSION")
        ));
    for (k, (name, kind)) in cols.iter().enumerate() {
        let metric = METRIC_COLUMNS.iter().any(|c| c.0 == name);
        let (physical, logical, repetition) = match kind {
            Kind::Int => (PhysicalType::INT64, None, Repetition::REQUIRED),
            Kind::Real => (PhysicalType::DOUBLE, None, Repetition::REQUIRED),
            Kind::Flag => (PhysicalType::BOOLEAN, None, Repetition::REQUIRED),
            Kind::Text => (
                PhysicalType::BYTE_ARRAY,
                Some(LogicalType::String),
                Repetition::OPTIONAL,
            ),
        };
        let dictionary = match kind {
            Kind::Text => true,
            Kind::Int => k > 0,
            Kind::Real => !metric,
            Kind::Flag => false,
        };
        if dictionary {
            props = props.set_column_dictionary_enabled(ColumnPath::from(name.as_str()), true);
        }
        let field = Type::primitive_type_builder(name, physical)
            .with_repetition(repetition)
            .with_logical_type(logical)
            .build()
            .map_err(|e| Error::Run(format!("parquet schema: {e}")))?;
        fields.push(Arc::new(field));
    }
    let schema = Type::group_type_builder("vibrosweep")
        .with_fields(fields)
        .build()
        .map_err(|e| Error::Run(format!("parquet schema: {e}")))?;
    Ok((Arc::new(schema), Arc::new(props.build())))
}

/// Streams rows into `<out>.parts/` and makes `<out>` at [`ParquetSink::finish`].
pub struct ParquetSink {
    path: PathBuf,
    /// `run --refine`: the level of the rows being written (the last column).
    level: Option<u32>,
    parts: PathBuf,
    kinds: Vec<Kind>,
    schema: TypePtr,
    props: WriterPropertiesPtr,
    group_rows: usize,
    /// The rows of group `group` not yet in a part file, column by column.
    buffer: Vec<Values>,
    buffered: usize,
    /// Of them, those in the group's row log.
    logged: usize,
    group: u64,
    log: Option<File>,
    log_len: u64,
    rows: u64,
    committed: u64,
    /// Row logs of groups written since the last commit: kept until the record after the
    /// next commit no longer needs them.
    stale: Vec<PathBuf>,
    /// Row logs that the last commit's record no longer needs.
    deletable: Vec<PathBuf>,
}

/// `<out>.parts`: where a Parquet run keeps its committed rows until it ends.
pub fn parts_dir(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".parts");
    PathBuf::from(s)
}

impl ParquetSink {
    /// Start a file at `path` (its parts folder emptied) with these swept columns.
    pub fn create(path: &Path, swept: &[String], group_rows: u64) -> Result<ParquetSink> {
        ParquetSink::create_with(path, swept, group_rows, false)
    }

    /// [`Self::create`] with the level column (INT64) last when `levelled` (`run --refine`).
    pub fn create_with(
        path: &Path,
        swept: &[String],
        group_rows: u64,
        levelled: bool,
    ) -> Result<ParquetSink> {
        let parts = parts_dir(path);
        if parts.exists() {
            std::fs::remove_dir_all(&parts).map_err(io_error(&parts))?;
        }
        std::fs::create_dir_all(&parts).map_err(io_error(&parts))?;
        let mut cols = columns(swept);
        if levelled {
            cols.push((crate::metrics::LEVEL_COLUMN.0.to_string(), Kind::Int));
        }
        let mut sink = ParquetSink::over(path, cols, group_rows, 0)?;
        sink.level = levelled.then_some(0);
        Ok(sink)
    }

    /// Continue the file at `path` from its record: `rows` committed, `bytes` of them in the
    /// row log of the group still filling. Groups and logs after the commit are removed.
    pub fn reopen(
        path: &Path,
        swept: &[String],
        group_rows: u64,
        bytes: u64,
        rows: u64,
    ) -> Result<ParquetSink> {
        let mut sink = ParquetSink::over(path, columns(swept), group_rows, rows)?;
        let parts = sink.parts.clone();
        let refuse = |why: String| {
            Error::Usage(format!(
                "{}: {why}; cannot resume it (start afresh with --force)",
                parts.display()
            ))
        };
        let entries = std::fs::read_dir(&parts)
            .map_err(|e| refuse(format!("its committed rows are not readable: {e}")))?;
        for entry in entries {
            let entry = entry.map_err(io_error(&parts))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let keep = match name
                .strip_suffix(".parquet")
                .and_then(|n| n.strip_prefix("group-"))
            {
                Some(g) => g.parse::<u64>().is_ok_and(|g| g < sink.group),
                None => name == sink.log_name(sink.group),
            };
            if !keep {
                std::fs::remove_file(entry.path()).map_err(io_error(&entry.path()))?;
            }
        }
        for g in 0..sink.group {
            if !sink.part_path(g).exists() {
                return Err(refuse(format!(
                    "row group {g} of the {rows} committed rows is missing"
                )));
            }
        }
        let tail = rows - sink.group * group_rows;
        if tail > 0 {
            let log = sink.log_path(sink.group);
            let f = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .open(&log)
                .map_err(|e| refuse(format!("{}: {e}", log.display())))?;
            let len = f.metadata().map_err(io_error(&log))?.len();
            if len < bytes {
                return Err(refuse(format!(
                    "{}: {len} bytes, shorter than the {bytes} its record says were committed",
                    log.display()
                )));
            }
            f.set_len(bytes).map_err(io_error(&log))?;
            let mut logged = Vec::with_capacity(bytes as usize);
            (&f).read_to_end(&mut logged).map_err(io_error(&log))?;
            let mut at = 0;
            while at < logged.len() {
                for col in &mut sink.buffer {
                    col.read_logged(&logged, &mut at)
                        .ok_or_else(|| refuse(format!("{}: a row cut short", log.display())))?;
                }
                sink.buffered += 1;
            }
            if sink.buffered as u64 != tail {
                return Err(refuse(format!(
                    "{}: {} rows, its record says {tail}",
                    log.display(),
                    sink.buffered
                )));
            }
            sink.logged = sink.buffered;
            sink.log_len = bytes;
            sink.log = Some(f);
        }
        sink.committed = bytes;
        Ok(sink)
    }

    fn over(
        path: &Path,
        cols: Vec<(String, Kind)>,
        group_rows: u64,
        rows: u64,
    ) -> Result<ParquetSink> {
        let group_rows = group_rows.max(1);
        let (schema, props) = schema_and_properties(&cols, group_rows)?;
        let kinds: Vec<Kind> = cols.iter().map(|c| c.1).collect();
        Ok(ParquetSink {
            path: path.to_path_buf(),
            level: None,
            parts: parts_dir(path),
            buffer: kinds.iter().map(|&k| Values::new(k)).collect(),
            kinds,
            schema,
            props,
            group_rows: group_rows as usize,
            buffered: 0,
            logged: 0,
            group: rows / group_rows,
            log: None,
            log_len: 0,
            rows,
            committed: 0,
            stale: Vec::new(),
            deletable: Vec::new(),
        })
    }

    fn part_path(&self, g: u64) -> PathBuf {
        self.parts.join(format!("group-{g:06}.parquet"))
    }

    fn log_name(&self, g: u64) -> String {
        format!("rows-{g:06}.bin")
    }

    fn log_path(&self, g: u64) -> PathBuf {
        self.parts.join(self.log_name(g))
    }

    /// Append one instance's row (the reals of an f32 row rounded to f32).
    pub fn write(
        &mut self,
        instance: u64,
        swept: &[f64],
        m: &Metrics,
        precision: Precision,
    ) -> Result<()> {
        let mut cols = self.buffer.iter_mut();
        if let Some(Values::Int(v)) = cols.next() {
            v.push(instance as i64);
        }
        // The swept values first in the zip: it stops on them without taking a column more.
        for (&x, col) in swept.iter().zip(&mut cols) {
            if let Values::Real(v) = col {
                v.push(x);
            }
        }
        for (col, cell) in (&mut cols).take(METRIC_COLUMNS.len()).zip(m.cells()) {
            match (col, cell) {
                (Values::Real(v), Cell::Real(x)) => v.push(match precision {
                    Precision::F64 => x,
                    Precision::F32 => x as f32 as f64,
                }),
                (Values::Int(v), Cell::Int(x)) => v.push(i64::from(x)),
                (Values::Flag(v), Cell::Flag(b)) => v.push(b),
                (col @ Values::Text(..), Cell::Text(t)) => col.push_text(t.map(str::as_bytes)),
                _ => unreachable!("the metrics' cells in METRIC_COLUMNS order"),
            }
        }
        if let (Some(level), Some(Values::Int(v))) = (self.level, cols.next()) {
            v.push(i64::from(level));
        }
        self.buffered += 1;
        self.rows += 1;
        if self.buffered == self.group_rows {
            self.seal_group()?;
        }
        Ok(())
    }

    /// The level of the rows written from now on, in a file made with the level column.
    pub fn set_level(&mut self, level: u32) {
        if self.level.is_some() {
            self.level = Some(level);
        }
    }

    /// Append whole columns of `n` rows (a shard's row group, in this file's column order and
    /// kinds), writing each group as it fills.
    pub fn append(&mut self, cols: &[Values], n: usize) -> Result<()> {
        let mut from = 0;
        while from < n {
            let take = (self.group_rows - self.buffered).min(n - from);
            for (mine, theirs) in self.buffer.iter_mut().zip(cols) {
                mine.extend_from(theirs, from..from + take);
            }
            self.buffered += take;
            self.rows += take as u64;
            from += take;
            if self.buffered == self.group_rows {
                self.seal_group()?;
            }
        }
        Ok(())
    }

    /// The group in the buffer as its part file (temporary, synced, renamed), and a fresh
    /// buffer for the next group.
    fn seal_group(&mut self) -> Result<()> {
        let part = self.part_path(self.group);
        let bytes = self.encode_group().map_err(|e| write_error(&part, e))?;
        crate::output::meta::write_atomically(&part, &bytes)?;
        for col in &mut self.buffer {
            col.clear();
        }
        self.buffered = 0;
        self.logged = 0;
        if self.log.take().is_some() {
            self.stale.push(self.log_path(self.group));
        }
        self.log_len = 0;
        self.group += 1;
        Ok(())
    }

    fn encode_group(&self) -> std::result::Result<Vec<u8>, ParquetError> {
        let mut w = SerializedFileWriter::new(Vec::new(), self.schema.clone(), self.props.clone())?;
        let mut rg = w.next_row_group()?;
        for col in &self.buffer {
            let mut c = rg
                .next_column()?
                .ok_or_else(|| ParquetError::General("more values than columns".into()))?;
            match col {
                Values::Int(v) => {
                    c.typed::<Int64Type>().write_batch(v, None, None)?;
                }
                Values::Real(v) => {
                    c.typed::<DoubleType>().write_batch(v, None, None)?;
                }
                Values::Flag(v) => {
                    c.typed::<BoolType>().write_batch(v, None, None)?;
                }
                Values::Text(words, codes) => {
                    let present: Vec<ByteArray> = codes
                        .iter()
                        .filter(|&&k| k >= 0)
                        .map(|&k| words[k as usize].clone())
                        .collect();
                    let def: Vec<i16> = codes.iter().map(|&k| i16::from(k >= 0)).collect();
                    c.typed::<ByteArrayType>()
                        .write_batch(&present, Some(&def), None)?;
                }
            }
            c.close()?;
        }
        rg.close()?;
        w.into_inner()
    }

    /// Make the rows written so far durable (the group's row log appended and synced; full
    /// groups are in their part files already) and return the log's length, for the record.
    pub fn commit(&mut self) -> Result<u64> {
        for old in std::mem::take(&mut self.deletable) {
            let _ = std::fs::remove_file(old);
        }
        self.deletable = std::mem::take(&mut self.stale);
        if self.buffered > self.logged {
            let log = self.log_path(self.group);
            if self.log.is_none() {
                let f = std::fs::OpenOptions::new()
                    .create(true)
                    .write(true)
                    .truncate(true)
                    .open(&log)
                    .map_err(io_error(&log))?;
                sync_parent(&log);
                self.log = Some(f);
            }
            let mut raw = Vec::with_capacity((self.buffered - self.logged) * 8 * self.kinds.len());
            for k in self.logged..self.buffered {
                for col in &self.buffer {
                    col.log_row(k, &mut raw);
                }
            }
            let f = self.log.as_mut().expect("opened above");
            f.write_all(&raw)
                .and_then(|_| f.sync_data())
                .map_err(io_error(&log))?;
            self.log_len += raw.len() as u64;
            self.logged = self.buffered;
        }
        self.committed = self.log_len;
        Ok(self.log_len)
    }

    /// After the last row: write the last group and splice every group into the file (beside
    /// it, synced, renamed into place). Returns the file's length. The parts stay until
    /// [`ParquetSink::clean_up`], so that a crash before the record says `complete` resumes.
    pub fn finish(&mut self) -> Result<u64> {
        self.commit()?;
        if self.buffered > 0 {
            self.seal_group()?;
        }
        let mut tmp = self.path.as_os_str().to_owned();
        tmp.push(".joining");
        let tmp = PathBuf::from(tmp);
        let joined = self.join(&tmp);
        let len = match joined {
            Ok(len) => len,
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                return Err(e);
            }
        };
        std::fs::rename(&tmp, &self.path).map_err(io_error(&self.path))?;
        sync_parent(&self.path);
        Ok(len)
    }

    fn join(&self, tmp: &Path) -> Result<u64> {
        let file = File::create(tmp).map_err(io_error(tmp))?;
        let werr = |e| write_error(tmp, e);
        let mut w = SerializedFileWriter::new(
            BufWriter::with_capacity(1 << 20, file),
            self.schema.clone(),
            self.props.clone(),
        )
        .map_err(werr)?;
        for g in 0..self.group {
            let path = self.part_path(g);
            let part = File::open(&path).map_err(io_error(&path))?;
            let reader = SerializedFileReader::new(part.try_clone().map_err(io_error(&path))?)
                .map_err(|e| write_error(&path, e))?;
            let meta = reader.metadata();
            let rg = meta.row_group(0);
            let mut out = w.next_row_group().map_err(werr)?;
            for col in rg.columns() {
                let close = ColumnCloseResult {
                    bytes_written: col.compressed_size() as u64,
                    rows_written: rg.num_rows() as u64,
                    metadata: col.clone(),
                    bloom_filter: None,
                    column_index: None,
                    offset_index: None,
                };
                out.append_column(&part, close).map_err(werr)?;
            }
            out.close().map_err(werr)?;
        }
        let buf = w.into_inner().map_err(werr)?;
        let file = buf
            .into_inner()
            .map_err(|e| io_error(tmp)(e.into_error()))?;
        file.sync_data().map_err(io_error(tmp))?;
        Ok(file.metadata().map_err(io_error(tmp))?.len())
    }

    /// Remove the parts once the record says the file is complete.
    pub fn clean_up(&mut self) -> Result<()> {
        self.log = None;
        match std::fs::remove_dir_all(&self.parts) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io_error(&self.parts)(e)),
            _ => Ok(()),
        }
    }

    /// The row log's length at the last commit.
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

    /// The file's schema.
    pub fn schema(&self) -> &TypePtr {
        &self.schema
    }

    /// The swept columns of a results file's schema (between `instance` and the metrics).
    pub fn swept_of(path: &Path) -> Result<Vec<String>> {
        let file = File::open(path).map_err(|cause| Error::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        let reader = SerializedFileReader::new(file).map_err(|e| {
            Error::Usage(format!(
                "{}: not a readable Parquet file: {e}",
                path.display()
            ))
        })?;
        let fields = reader.metadata().file_metadata().schema().get_fields();
        let n = fields.len().saturating_sub(METRIC_COLUMNS.len());
        Ok(fields
            .get(1..n)
            .unwrap_or_default()
            .iter()
            .map(|f| f.name().to_string())
            .collect())
    }
}

/// Read every row group of a results file written by [`ParquetSink`], column by column, in
/// this file's column kinds; `each(columns, rows)` hears each group. Refuses a file whose
/// schema is not `schema` (another sweep's columns).
pub fn read_groups(
    path: &Path,
    schema: &TypePtr,
    mut each: impl FnMut(&[Values], usize) -> Result<()>,
) -> Result<u64> {
    let bad = |why: String| Error::Usage(format!("{}: {why}", path.display()));
    let file = File::open(path).map_err(|cause| Error::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    let reader = SerializedFileReader::new(file)
        .map_err(|e| bad(format!("not a readable Parquet file: {e}")))?;
    let meta = reader.metadata();
    let names = |t: &Type| -> Vec<(String, PhysicalType)> {
        t.get_fields()
            .iter()
            .map(|f| (f.name().to_string(), f.get_physical_type()))
            .collect()
    };
    if names(meta.file_metadata().schema()) != names(schema) {
        return Err(bad("its columns differ from the first shard's".into()));
    }
    let kinds: Vec<Kind> = schema
        .get_fields()
        .iter()
        .map(|f| match f.get_physical_type() {
            PhysicalType::INT64 => Kind::Int,
            PhysicalType::DOUBLE => Kind::Real,
            PhysicalType::BOOLEAN => Kind::Flag,
            _ => Kind::Text,
        })
        .collect();
    let mut rows = 0;
    for g in 0..meta.num_row_groups() {
        let n = meta.row_group(g).num_rows() as usize;
        let group = reader
            .get_row_group(g)
            .map_err(|e| bad(format!("row group {g}: {e}")))?;
        let mut cols = Vec::with_capacity(kinds.len());
        for (j, &kind) in kinds.iter().enumerate() {
            let col = group
                .get_column_reader(j)
                .map_err(|e| bad(format!("row group {g}: {e}")))?;
            let values =
                read_column(col, kind, n).map_err(|e| bad(format!("row group {g}: {e}")))?;
            if values.len() != n {
                return Err(bad(format!(
                    "row group {g}: column {j} holds {} values of {n}",
                    values.len()
                )));
            }
            cols.push(values);
        }
        each(&cols, n)?;
        rows += n as u64;
    }
    Ok(rows)
}

fn read_column(
    col: parquet::column::reader::ColumnReader,
    kind: Kind,
    n: usize,
) -> std::result::Result<Values, ParquetError> {
    use parquet::column::reader::get_typed_column_reader;
    fn all<T: parquet::data_type::DataType>(
        col: parquet::column::reader::ColumnReader,
        n: usize,
        def: Option<&mut Vec<i16>>,
    ) -> std::result::Result<Vec<T::T>, ParquetError> {
        let mut r = get_typed_column_reader::<T>(col);
        let mut values = Vec::with_capacity(n);
        let mut def = def;
        loop {
            let (records, _, _) = r.read_records(n, def.as_deref_mut(), None, &mut values)?;
            if records == 0 {
                return Ok(values);
            }
        }
    }
    Ok(match kind {
        Kind::Int => Values::Int(all::<Int64Type>(col, n, None)?),
        Kind::Real => Values::Real(all::<DoubleType>(col, n, None)?),
        Kind::Flag => Values::Flag(all::<BoolType>(col, n, None)?),
        Kind::Text => {
            let mut def = Vec::with_capacity(n);
            let present = all::<ByteArrayType>(col, n, Some(&mut def))?;
            let mut out = Values::new(Kind::Text);
            let mut words = present.iter();
            for d in def {
                out.push_text(if d > 0 {
                    words.next().map(|w| w.data())
                } else {
                    None
                });
            }
            out
        }
    })
}
