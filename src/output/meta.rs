//! The metadata file beside a results CSV: what produced it (tool version, sweep hash,
//! backend and adapter, command line) and how far the run got.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Error, Result};

/// Everything recorded about one run; written as TOML to `<csv>.meta.toml`.
#[derive(Serialize, Clone, Debug)]
pub struct RunMeta {
    /// `vibrosweep`.
    pub tool: String,
    /// Crate version.
    pub version: String,
    /// The sweep file as given.
    pub sweep: String,
    /// SHA-256 of the sweep file's bytes.
    pub sweep_sha256: String,
    /// `cpu` or `gpu`.
    pub backend: String,
    /// The device or adapter.
    pub device: String,
    /// The command line, arguments joined by spaces.
    pub command_line: String,
    /// Seconds since the Unix epoch when the run started.
    pub started_unix: u64,
    /// Instances in the sweep.
    pub instances: u64,
    /// Instances whose rows are in the CSV.
    pub completed: u64,
    /// `running`, `complete` or `failed: ...`.
    pub status: String,
    /// Wall time so far, s.
    pub wall_s: f64,
    /// Nominal instance-steps per second, setup excluded.
    pub instance_steps_per_s: f64,
    /// Of the wall time: one-off setup (shader variants compiled), s.
    pub setup_s: f64,
}

impl RunMeta {
    /// The metadata path for a CSV: `results/x.csv` -> `results/x.csv.meta.toml`.
    pub fn path_for(csv: &Path) -> PathBuf {
        let mut s = csv.as_os_str().to_owned();
        s.push(".meta.toml");
        PathBuf::from(s)
    }

    /// Write (or rewrite) the file.
    pub fn write(&self, csv: &Path) -> Result<()> {
        let path = Self::path_for(csv);
        let text = toml::to_string(self).map_err(|e| Error::Run(format!("metadata: {e}")))?;
        std::fs::write(&path, text).map_err(|cause| Error::Io { path, cause })
    }
}
