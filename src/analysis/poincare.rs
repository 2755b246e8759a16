//! Poincare samples (MODEL.md section 8): `run.poincare = K` keeps each instance's last K
//! Poincare points (both backends fill [`Metrics::poincare`]), written here to the side table
//! `<csv>.poincare.csv`: `instance`, then [`POINCARE_COLUMNS`], one row per point.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::backend::Precision;
use crate::error::{Error, Result};
use crate::metrics::{Metrics, POINCARE_COLUMNS};
use crate::output::csv_sink::format_in;

/// The side table's path beside the results CSV.
pub fn side_path(csv: &Path) -> PathBuf {
    let mut p = csv.as_os_str().to_owned();
    p.push(".poincare.csv");
    PathBuf::from(p)
}

/// Writes the Poincare side table.
pub struct PoincareSink {
    path: PathBuf,
    out: BufWriter<File>,
}

impl PoincareSink {
    /// Create (or overwrite) the side table of the results CSV `csv`, with its header.
    pub fn create(csv: &Path) -> Result<PoincareSink> {
        let path = side_path(csv);
        let io = |cause| Error::Io {
            path: path.clone(),
            cause,
        };
        let mut out = BufWriter::new(File::create(&path).map_err(io)?);
        let names: Vec<&str> = POINCARE_COLUMNS.iter().map(|(n, _)| *n).collect();
        writeln!(out, "instance,{}", names.join(",")).map_err(io)?;
        Ok(PoincareSink { path, out })
    }

    /// The points of instance `i`.
    pub fn write(&mut self, i: u64, m: &Metrics, precision: Precision) -> Result<()> {
        for p in &m.poincare {
            let r = |v: f64| format_in(v, precision);
            writeln!(
                self.out,
                "{i},{},{},{},{},{}",
                p.cycle,
                r(p.gap),
                r(p.slip),
                r(p.machine),
                r(p.machine_velocity)
            )
            .map_err(|cause| Error::Io {
                path: self.path.clone(),
                cause,
            })?;
        }
        Ok(())
    }

    /// Flush what was written.
    pub fn flush(&mut self) -> Result<()> {
        self.out.flush().map_err(|cause| Error::Io {
            path: self.path.clone(),
            cause,
        })
    }
}
