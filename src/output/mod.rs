//! Where results go: the streamed CSV or Parquet file of metrics, its metadata file, and
//! instance traces.

pub mod csv_sink;
pub mod human;
pub mod meta;
pub mod parquet_sink;
pub mod trace;

pub use csv_sink::CsvSink;
pub use meta::RunMeta;
pub use parquet_sink::ParquetSink;
pub mod side;

use std::path::Path;

use crate::backend::Precision;
use crate::error::Result;
use crate::metrics::Metrics;

/// The format of a run's results file (`--format`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Format {
    /// Text, one line per instance ([`CsvSink`]).
    #[default]
    Csv,
    /// Typed columns in row groups ([`ParquetSink`]).
    Parquet,
}

impl Format {
    /// Every format, as `--format` and the run record spell them.
    pub const ALL: [Format; 2] = [Format::Csv, Format::Parquet];

    /// `csv` or `parquet` (also the default file extension).
    pub fn as_str(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Parquet => "parquet",
        }
    }

    /// The format a run record names (None: not one of [`Format::ALL`]).
    pub fn parse(s: &str) -> Option<Format> {
        Format::ALL.into_iter().find(|f| f.as_str() == s)
    }
}

/// Where a run's rows go, in instance order, committed batch by batch.
pub trait RowSink {
    /// Append one instance's row; `precision` is what the row's metrics carry.
    fn write(
        &mut self,
        instance: u64,
        swept: &[f64],
        m: &Metrics,
        precision: Precision,
    ) -> Result<()>;
    /// Append the rows of instances `first`, `first + 1`, ... as [`Self::write`] would, one
    /// by one; `swept`: each one's swept values.
    fn write_rows(
        &mut self,
        first: u64,
        rows: &[Metrics],
        swept: &[Vec<f64>],
        precision: Precision,
    ) -> Result<()> {
        for (k, m) in rows.iter().enumerate() {
            let i = first + k as u64;
            self.write(i, &swept[k], m, precision)?;
        }
        Ok(())
    }
    /// Make every row written so far durable; returns the length the run record keeps.
    fn commit(&mut self) -> Result<u64>;
    /// After the last row: the finished file; returns its length.
    fn finish(&mut self) -> Result<u64>;
    /// Once the record says `complete`: remove what the run kept aside.
    fn clean_up(&mut self) -> Result<()>;
    /// The committed length (0 before the first commit).
    fn committed(&self) -> u64;
    /// Rows written.
    fn rows(&self) -> u64;
    /// The results file.
    fn path(&self) -> &Path;
    /// `run --refine`: the level of the rows written from now on (a file made with the
    /// level column; otherwise nothing).
    fn set_level(&mut self, level: u32);
}

impl RowSink for CsvSink {
    fn write(&mut self, i: u64, swept: &[f64], m: &Metrics, p: Precision) -> Result<()> {
        CsvSink::write(self, i, swept, m, p)
    }
    fn write_rows(
        &mut self,
        first: u64,
        rows: &[Metrics],
        swept: &[Vec<f64>],
        p: Precision,
    ) -> Result<()> {
        CsvSink::write_rows(self, first, rows, swept, p)
    }
    fn commit(&mut self) -> Result<u64> {
        CsvSink::commit(self)
    }
    fn finish(&mut self) -> Result<u64> {
        CsvSink::commit(self)
    }
    fn clean_up(&mut self) -> Result<()> {
        Ok(())
    }
    fn committed(&self) -> u64 {
        CsvSink::committed(self)
    }
    fn rows(&self) -> u64 {
        CsvSink::rows(self)
    }
    fn path(&self) -> &Path {
        CsvSink::path(self)
    }
    fn set_level(&mut self, level: u32) {
        CsvSink::set_level(self, level)
    }
}

impl RowSink for ParquetSink {
    fn write(&mut self, i: u64, swept: &[f64], m: &Metrics, p: Precision) -> Result<()> {
        ParquetSink::write(self, i, swept, m, p)
    }
    fn commit(&mut self) -> Result<u64> {
        ParquetSink::commit(self)
    }
    fn finish(&mut self) -> Result<u64> {
        ParquetSink::finish(self)
    }
    fn clean_up(&mut self) -> Result<()> {
        ParquetSink::clean_up(self)
    }
    fn committed(&self) -> u64 {
        ParquetSink::committed(self)
    }
    fn rows(&self) -> u64 {
        ParquetSink::rows(self)
    }
    fn path(&self) -> &Path {
        ParquetSink::path(self)
    }
    fn set_level(&mut self, level: u32) {
        ParquetSink::set_level(self, level)
    }
}
