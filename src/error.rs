//! The library's error type: every failure names what it is about (file, key, instance).

use std::path::PathBuf;

use crate::model::ParamError;

/// Everything that can go wrong in vibrosweep.
#[derive(thiserror::Error, Debug)]
pub enum Error {
    /// The sweep file is malformed or refers to something that does not exist.
    #[error("{path}: {reason}", path = one_line(&.path.display().to_string()), reason = one_line(.reason))]
    Sweep {
        /// The sweep file.
        path: PathBuf,
        /// One line: key, value, what is allowed.
        reason: String,
    },
    /// One instance of the sweep has parameters out of range.
    #[error("{path}: instance {instance} ({point}): {problem}", path = .path.display())]
    Instance {
        /// The sweep file.
        path: PathBuf,
        /// Instance index (from 0).
        instance: u64,
        /// The swept values of that instance, `key=value` separated by spaces.
        point: String,
        /// The parameter at fault (in the message, not chained: it would print twice).
        problem: Box<ParamError>,
    },
    /// Bad command-line usage (e.g. an output file that exists without `--force`).
    #[error("{}", one_line(.0))]
    Usage(String),
    /// Reading or writing a file failed.
    #[error("{path}: {cause}", path = .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause (in the message, not chained).
        cause: std::io::Error,
    },
    /// Writing an output (results, their record, a merge) failed: an unwritable path, a full
    /// disk, a file size limit. The user's path or disk is at fault: exit code 2.
    #[error("{path}: cannot write: {cause}{hint}", path = .path.display(), hint = output_hint(.cause))]
    Output {
        /// The file.
        path: PathBuf,
        /// The cause (in the message, not chained).
        cause: std::io::Error,
    },
    /// Writing CSV failed.
    #[error("{path}: {cause}", path = .path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// The cause (in the message, not chained).
        cause: csv::Error,
    },
    /// The run itself failed.
    #[error("run failed: {0}")]
    Run(String),
    /// The GPU ran out of memory or was lost: a smaller chunk, a new device or the CPU
    /// reference may get past it (`run` tries them in that order).
    #[error("GPU {kind}: {detail}")]
    GpuFault {
        /// Out of memory or device lost.
        kind: GpuFaultKind,
        /// What failed, in words.
        detail: String,
    },
}

/// The GPU faults a run recovers from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GpuFaultKind {
    /// An allocation or a submission ran out of the adapter's memory.
    OutOfMemory,
    /// The device was lost (a driver reset, a removed or hung GPU).
    Lost,
}

impl std::fmt::Display for GpuFaultKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            GpuFaultKind::OutOfMemory => "out of memory",
            GpuFaultKind::Lost => "device lost",
        })
    }
}

impl Error {
    /// True for errors caused by the user's input (exit code 2); false for run failures (1).
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            Error::Sweep { .. } | Error::Instance { .. } | Error::Usage(_) | Error::Output { .. }
        )
    }
}

/// A message on one line whatever text of the user's it quotes: control characters (a
/// newline in a key, say) written as escapes (`\n`).
fn one_line(s: &str) -> std::borrow::Cow<'_, str> {
    if !s.chars().any(char::is_control) {
        return s.into();
    }
    s.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_debug().to_string()
            } else {
                c.to_string()
            }
        })
        .collect::<String>()
        .into()
}

/// What to do about an output error the message alone may not make plain.
fn output_hint(cause: &std::io::Error) -> &'static str {
    use std::io::ErrorKind as K;
    match cause.kind() {
        K::StorageFull | K::QuotaExceeded => {
            " (the disk is full: free space, or write elsewhere with --out)"
        }
        K::FileTooLarge => " (a file size limit was reached: see `ulimit -f`)",
        K::PermissionDenied | K::ReadOnlyFilesystem => {
            " (no permission to write there: give --out a writable path)"
        }
        _ => "",
    }
}

/// Result with the library's error.
pub type Result<T, E = Error> = std::result::Result<T, E>;
