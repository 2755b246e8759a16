//! Poincare samples (MODEL.md section 8): `run.poincare = K` keeps each instance's last K
//! Poincare points (both backends fill [`Metrics::poincare`]), written here to the side table
//! `<csv>.poincare.csv`: `instance`, then [`POINCARE_COLUMNS`], one row per point.

use std::path::{Path, PathBuf};

use crate::backend::Precision;
use crate::error::Result;
use crate::metrics::{Metrics, POINCARE_COLUMNS};
use crate::output::csv_sink::format_in;
use crate::output::side::SideTable;

/// The side table's path beside the results CSV.
pub fn side_path(csv: &Path) -> PathBuf {
    crate::output::side::side_path(csv, ".poincare.csv")
}

/// Writes the Poincare side table.
pub struct PoincareSink(SideTable);

impl PoincareSink {
    /// Create (or overwrite) the side table of the results CSV `csv`, with its header.
    pub fn create(csv: &Path) -> Result<PoincareSink> {
        Ok(PoincareSink(SideTable::create(
            side_path(csv),
            POINCARE_COLUMNS,
        )?))
    }

    /// The points of instance `i`.
    pub fn write(&mut self, i: u64, m: &Metrics, precision: Precision) -> Result<()> {
        let r = |v: f64| format_in(v, precision);
        for p in &m.poincare {
            self.0.line(format_args!(
                "{i},{},{},{},{},{}",
                p.cycle,
                r(p.gap),
                r(p.slip),
                r(p.machine),
                r(p.machine_velocity)
            ))?;
        }
        Ok(())
    }

    /// Flush what was written.
    pub fn flush(&mut self) -> Result<()> {
        self.0.flush()
    }
}
