//! A side table beside a results CSV (`<csv>.poincare.csv`, `<csv>.attractors.csv`): its
//! file, header and lines, with I/O errors naming the file.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The path of the side table `suffix` (e.g. `.poincare.csv`) beside the results `csv`.
pub fn side_path(csv: &Path, suffix: &str) -> PathBuf {
    let mut p = csv.as_os_str().to_owned();
    p.push(suffix);
    PathBuf::from(p)
}

/// A side table being written.
pub struct SideTable {
    path: PathBuf,
    out: BufWriter<File>,
}

impl SideTable {
    /// Create (or overwrite) `path` with the header `instance,<columns>`.
    pub fn create(path: PathBuf, columns: &[(&str, &str)]) -> Result<SideTable> {
        let names: Vec<&str> = columns.iter().map(|(n, _)| *n).collect();
        let mut t = SideTable {
            out: BufWriter::new(File::create(&path).map_err(|cause| Error::Io {
                path: path.clone(),
                cause,
            })?),
            path,
        };
        t.line(format_args!("instance,{}", names.join(",")))?;
        Ok(t)
    }

    /// One line.
    pub fn line(&mut self, text: std::fmt::Arguments<'_>) -> Result<()> {
        writeln!(self.out, "{text}").map_err(|cause| self.io(cause))
    }

    /// Flush what was written.
    pub fn flush(&mut self) -> Result<()> {
        self.out.flush().map_err(|cause| self.io(cause))
    }

    fn io(&self, cause: std::io::Error) -> Error {
        Error::Io {
            path: self.path.clone(),
            cause,
        }
    }
}
