//! The results CSV: one row per instance, written in instance order and flushed per batch,
//! so that a long run never holds its rows in memory and an interrupted run keeps them.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::metrics::{Cell, Metrics, METRIC_COLUMNS};

/// Writes `instance`, the swept columns, then every metric.
pub struct CsvSink {
    path: PathBuf,
    writer: csv::Writer<BufWriter<File>>,
    record: Vec<String>,
    rows: u64,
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
            std::fs::create_dir_all(dir).map_err(|cause| Error::Io {
                path: dir.to_path_buf(),
                cause,
            })?;
        }
    }
    Ok(())
}

/// Format one metric cell the way every sink writes it (shortest round-trip floats, NaN).
pub fn cell_text(c: &Cell) -> String {
    match c {
        Cell::Real(v) => format_real(*v),
        Cell::Int(v) => v.to_string(),
        Cell::Flag(b) => (if *b { "1" } else { "0" }).to_string(),
        Cell::Text(Some(s)) => (*s).to_string(),
        Cell::Text(None) => "NaN".to_string(),
    }
}

/// Shortest text that reads back to the same f64; NaN and infinities spelled out.
pub fn format_real(v: f64) -> String {
    if v.is_nan() {
        "NaN".to_string()
    } else if v.is_infinite() {
        (if v > 0.0 { "inf" } else { "-inf" }).to_string()
    } else {
        format!("{v}")
    }
}

impl CsvSink {
    /// Create the file and write the header: `instance`, the swept columns, the metrics.
    pub fn create(path: &Path, swept: &[String]) -> Result<CsvSink> {
        let file = File::create(path).map_err(|cause| Error::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        let mut writer = csv::Writer::from_writer(BufWriter::new(file));
        let mut header = vec!["instance".to_string()];
        header.extend(swept.iter().cloned());
        header.extend(METRIC_COLUMNS.iter().map(|c| c.0.to_string()));
        writer.write_record(&header).map_err(|cause| Error::Csv {
            path: path.to_path_buf(),
            cause,
        })?;
        Ok(CsvSink {
            path: path.to_path_buf(),
            writer,
            record: Vec::with_capacity(header.len()),
            rows: 0,
        })
    }

    /// Append one instance's row.
    pub fn write(&mut self, instance: u64, swept: &[f64], m: &Metrics) -> Result<()> {
        self.record.clear();
        self.record.push(instance.to_string());
        self.record.extend(swept.iter().map(|v| format_real(*v)));
        self.record.extend(m.cells().iter().map(cell_text));
        self.writer
            .write_record(&self.record)
            .map_err(|cause| Error::Csv {
                path: self.path.clone(),
                cause,
            })?;
        self.rows += 1;
        Ok(())
    }

    /// Push everything written so far to the file.
    pub fn flush(&mut self) -> Result<()> {
        self.writer.flush().map_err(|cause| Error::Io {
            path: self.path.clone(),
            cause,
        })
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
