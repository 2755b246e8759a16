//! The metadata file beside a results CSV: what produced it (tool version, sweep hash,
//! backend and adapter, command line, shard) and how far the run got. It is the run's
//! checkpoint: rewritten atomically (a temporary file, synced, renamed over the old one) after
//! every committed batch, so that it always describes rows that are on the disk.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// `status` while rows are still being written (or the process died without saying).
pub const RUNNING: &str = "running";
/// `status` of a run that wrote every row of its range.
pub const COMPLETE: &str = "complete";
/// `status` of a run stopped by SIGINT or SIGTERM after its last committed batch.
pub const INTERRUPTED: &str = "interrupted";
/// `status` of a run that failed; `error` says why.
pub const FAILED: &str = "failed";

/// Everything recorded about one run; written as TOML to `<csv>.meta.toml`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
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
    /// The part of the grid this file holds: instances `first_instance..end_instance`
    /// (the whole grid unless the run is a shard).
    #[serde(default)]
    pub first_instance: u64,
    /// End (exclusive) of the part of the grid this file holds.
    #[serde(default)]
    pub end_instance: u64,
    /// `K/N` for shard K (from 0) of N, absent for a whole run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<String>,
    /// `csv` or `parquet` ([`crate::output::Format`]); records without it are CSV.
    #[serde(default = "csv")]
    pub format: String,
    /// Parquet: rows per row group (the file's bytes depend on it).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub row_group_rows: u64,
    /// Rows committed to the results file (flushed and synced), from `first_instance` on.
    pub completed: u64,
    /// Length of the CSV in bytes up to the last committed row (header included); anything
    /// after it is a batch that was being written and is cut off on `--resume`. Parquet: the
    /// committed length of the row log in `<file>.parts/` while running, the file's length
    /// once complete.
    #[serde(default)]
    pub committed_bytes: u64,
    /// `running`, `complete`, `interrupted` or `failed`.
    pub status: String,
    /// Why the run failed (with `status = "failed"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Wall time so far, s (over every process that worked on the file, when resumed).
    pub wall_s: f64,
    /// Nominal instance-steps per second, setup excluded.
    pub instance_steps_per_s: f64,
    /// Of the wall time: one-off setup (shader variants compiled), s.
    pub setup_s: f64,
    /// What went wrong on the way and was got past (a GPU fault, the CPU reference taking
    /// over from a batch on), one line each.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// `run --refine`: the refinement (absent for a run of the grid alone).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refine: Option<RefineRecord>,
}

/// What `run --refine` did, in the run record's `[refine]` table.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct RefineRecord {
    /// Levels asked for (`--refine L`).
    pub levels: u32,
    /// The speed difference that splits a cell, m/s (`--refine-tol`, or its default).
    pub tolerance: f64,
    /// Rows of each level computed so far: the base grid's first.
    pub instances_per_level: Vec<u64>,
    /// Instances of the uniform grid 2^L times finer, for comparison.
    pub uniform_instances: u64,
}

fn csv() -> String {
    "csv".into()
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

impl RunMeta {
    /// The metadata path for a CSV: `results/x.csv` -> `results/x.csv.meta.toml`.
    pub fn path_for(csv: &Path) -> PathBuf {
        let mut s = csv.as_os_str().to_owned();
        s.push(".meta.toml");
        PathBuf::from(s)
    }

    /// Write (or rewrite) the file atomically: a temporary file beside it, synced, renamed
    /// over the old one; a crash leaves the old record or the new one, never half of one.
    pub fn write(&self, csv: &Path) -> Result<()> {
        let path = Self::path_for(csv);
        let text = toml::to_string(self).map_err(|e| Error::Run(format!("metadata: {e}")))?;
        write_atomically(&path, text.as_bytes())
    }

    /// Read the record beside a CSV; None when there is none.
    pub fn read(csv: &Path) -> Result<Option<RunMeta>> {
        let path = Self::path_for(csv);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(cause) => return Err(Error::Output { path, cause }),
        };
        toml::from_str(&text).map(Some).map_err(|e| {
            Error::Usage(format!(
                "{}: not a vibrosweep run record: {}",
                path.display(),
                e.message()
            ))
        })
    }
}

/// Replace `path` with `bytes` atomically (temporary file beside it, synced, renamed; the
/// folder synced so that the rename survives a power cut).
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let io = |cause| Error::Output {
        path: path.to_path_buf(),
        cause,
    };
    let mut f = std::fs::File::create(&tmp).map_err(io)?;
    let written = f.write_all(bytes).and_then(|_| f.sync_data());
    if let Err(cause) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(cause));
    }
    std::fs::rename(&tmp, path).map_err(io)?;
    sync_parent(path);
    Ok(())
}

/// Sync the folder holding `path` (a rename's durability); best effort.
pub fn sync_parent(path: &Path) {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
}
