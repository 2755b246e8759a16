//! Shards: a deterministic part of a sweep's grid for one task of many (`run --shard K/N`,
//! or K and N from a Slurm array job or a Kubernetes indexed job), and `merge`, which joins
//! the shards' CSV or Parquet files into exactly the file one run of the whole grid writes.
//!
//! Shard K of N holds the instances `K n / N .. (K + 1) n / N` of a grid of n: contiguous, in
//! instance order, every instance in exactly one shard, sizes within one of each other.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::output::meta::{self, RunMeta};
use crate::output::parquet_sink::read_groups;
use crate::output::{Format, ParquetSink};

/// Shard `index` (from 0) of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// Which part, 0..count.
    pub index: u64,
    /// How many parts.
    pub count: u64,
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// The instances of a grid of `n` this shard holds.
    pub fn range(&self, n: u64) -> std::ops::Range<u64> {
        let at = |k: u64| (k as u128 * n as u128 / self.count as u128) as u64;
        at(self.index)..at(self.index + 1)
    }

    /// Parse `--shard`: `K/N` (K from 0), `slurm` (K and N of the Slurm array job this runs
    /// in: SLURM_ARRAY_TASK_ID less SLURM_ARRAY_TASK_MIN, SLURM_ARRAY_TASK_COUNT) or
    /// `index/N` (K from JOB_COMPLETION_INDEX, a Kubernetes indexed job's). `env` reads a
    /// variable (`std::env::var` in the tool; a table in tests).
    pub fn parse(spec: &str, env: &dyn Fn(&str) -> Option<String>) -> Result<Shard> {
        let bad = |why: String| Error::Usage(format!("--shard {spec}: {why}"));
        let number = |name: &str, text: &str| -> Result<u64> {
            text.trim()
                .parse::<u64>()
                .map_err(|_| bad(format!("{name} = {text:?} is not a whole number >= 0")))
        };
        let var = |name: &str| -> Result<u64> {
            let v = env(name).ok_or_else(|| {
                bad(format!(
                    "{name} is not set (not inside such a job?); give K/N instead"
                ))
            })?;
            number(name, &v)
        };
        let (index, count) = if spec == "slurm" {
            let id = var("SLURM_ARRAY_TASK_ID")?;
            let min = match env("SLURM_ARRAY_TASK_MIN") {
                Some(v) => number("SLURM_ARRAY_TASK_MIN", &v)?,
                None => 0,
            };
            if let Some(step) = env("SLURM_ARRAY_TASK_STEP") {
                if number("SLURM_ARRAY_TASK_STEP", &step)? != 1 {
                    return Err(bad(format!(
                        "SLURM_ARRAY_TASK_STEP = {step}: the array must be a plain range \
                         (--array=0-{}, no step)",
                        var("SLURM_ARRAY_TASK_COUNT")?.saturating_sub(1)
                    )));
                }
            }
            if id < min {
                return Err(bad(format!(
                    "SLURM_ARRAY_TASK_ID = {id} is below SLURM_ARRAY_TASK_MIN = {min}"
                )));
            }
            (id - min, var("SLURM_ARRAY_TASK_COUNT")?)
        } else if let Some(n) = spec.strip_prefix("index/") {
            (var("JOB_COMPLETION_INDEX")?, number("N", n)?)
        } else if let Some((k, n)) = spec.split_once('/') {
            (number("K", k)?, number("N", n)?)
        } else {
            return Err(bad(
                "must be K/N (shard K of N, K from 0), slurm or index/N".to_string(),
            ));
        };
        if count == 0 || index >= count {
            return Err(bad(format!(
                "shard {index} of {count}: need N >= 1 and 0 <= K < N"
            )));
        }
        Ok(Shard { index, count })
    }

    /// Parse the `shard` a run record holds (`K/N`).
    fn from_record(text: &str) -> Option<Shard> {
        let (k, n) = text.split_once('/')?;
        let s = Shard {
            index: k.parse().ok()?,
            count: n.parse().ok()?,
        };
        (s.count > 0 && s.index < s.count).then_some(s)
    }

    /// Where a shard writes by default: `x.csv` -> `x.shard-K-of-N.csv`.
    pub fn output_for(&self, whole: &Path) -> PathBuf {
        let stem = whole
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "sweep".into());
        let ext = whole
            .extension()
            .map(|e| format!(".{}", e.to_string_lossy()))
            .unwrap_or_default();
        whole.with_file_name(format!(
            "{stem}.shard-{}-of-{}{ext}",
            self.index, self.count
        ))
    }
}

/// What [`merge`] did.
#[derive(Clone, Debug)]
pub struct Merged {
    /// Shards joined.
    pub shards: u64,
    /// Rows written.
    pub rows: u64,
    /// The merged record (also written beside the output).
    pub meta: RunMeta,
}

/// One shard's file and record, checked to be complete.
struct Part {
    csv: PathBuf,
    meta: RunMeta,
    shard: Shard,
}

/// Read and check one shard's record: it exists, is a shard, is complete, and its CSV has
/// the committed length.
fn read_part(csv: &Path) -> Result<Part> {
    let name = csv.display();
    let meta = RunMeta::read(csv)?.ok_or_else(|| {
        Error::Usage(format!(
            "merge: {name}: no run record beside it ({}): not a vibrosweep shard",
            RunMeta::path_for(csv).display()
        ))
    })?;
    let shard = meta
        .shard
        .as_deref()
        .and_then(Shard::from_record)
        .ok_or_else(|| {
            Error::Usage(format!(
                "merge: {name}: a whole run, not a shard (no shard = \"K/N\")"
            ))
        })?;
    if meta.status != meta::COMPLETE {
        return Err(Error::Usage(format!(
            "merge: {name}: shard {shard} is {} ({} of {} rows): finish it with `run --resume` first",
            meta.status,
            meta.completed,
            meta.end_instance - meta.first_instance
        )));
    }
    let len = std::fs::metadata(csv)
        .map_err(|cause| Error::Usage(format!("merge: {name}: {cause}")))?
        .len();
    if len != meta.committed_bytes {
        return Err(Error::Usage(format!(
            "merge: {name}: {len} bytes, but its record says {}: the file changed after its run",
            meta.committed_bytes
        )));
    }
    let range = shard.range(meta.instances);
    if (meta.first_instance, meta.end_instance) != (range.start, range.end) {
        return Err(Error::Usage(format!(
            "merge: {name}: shard {shard} of {} instances should hold {}..{}, its record says {}..{}",
            meta.instances, range.start, range.end, meta.first_instance, meta.end_instance
        )));
    }
    Ok(Part {
        csv: csv.to_path_buf(),
        meta,
        shard,
    })
}

/// Join complete shards of one sweep, run by one version on one backend, into `out` (and
/// its record): the header once, then every shard's rows in shard order. Refuses a missing,
/// duplicated or foreign shard (another sweep, version, backend or shard count) before
/// writing anything; the output is written beside `out` and renamed into place.
pub fn merge(out: &Path, shards: &[PathBuf], force: bool) -> Result<Merged> {
    if shards.is_empty() {
        return Err(Error::Usage("merge: no shard files given".into()));
    }
    let mut parts = shards
        .iter()
        .map(|p| read_part(p))
        .collect::<Result<Vec<_>>>()?;
    let first = &parts[0];
    for p in &parts[1..] {
        let same = |what: &str, a: &str, b: &str| -> Result<()> {
            if a == b {
                return Ok(());
            }
            Err(Error::Usage(format!(
                "merge: {}: a foreign shard: {what} {b}, where {} has {a}",
                p.csv.display(),
                first.csv.display()
            )))
        };
        same(
            "sweep SHA-256",
            &first.meta.sweep_sha256,
            &p.meta.sweep_sha256,
        )?;
        same("version", &first.meta.version, &p.meta.version)?;
        same("backend", &first.meta.backend, &p.meta.backend)?;
        same("format", &first.meta.format, &p.meta.format)?;
        same(
            "row-group size",
            &first.meta.row_group_rows.to_string(),
            &p.meta.row_group_rows.to_string(),
        )?;
        same(
            "shard count",
            &first.shard.count.to_string(),
            &p.shard.count.to_string(),
        )?;
    }
    parts.sort_by_key(|p| p.shard.index);
    for w in parts.windows(2) {
        if w[0].shard.index == w[1].shard.index {
            return Err(Error::Usage(format!(
                "merge: shard {} given twice: {} and {}",
                w[0].shard,
                w[0].csv.display(),
                w[1].csv.display()
            )));
        }
    }
    let count = parts[0].shard.count;
    let missing: Vec<String> = (0..count)
        .filter(|k| parts.binary_search_by_key(k, |p| p.shard.index).is_err())
        .map(|k| k.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(Error::Usage(format!(
            "merge: shards missing of {count}: {} (give every shard 0..{})",
            missing.join(", "),
            count - 1
        )));
    }
    crate::output::csv_sink::prepare_output(out, force)?;
    let mut parquet = None;
    let (rows, bytes) = match Format::parse(&parts[0].meta.format) {
        Some(Format::Csv) => write_joined(out, &parts)?,
        Some(Format::Parquet) => {
            let (rows, bytes, sink) = write_joined_parquet(out, &parts)?;
            parquet = Some(sink);
            (rows, bytes)
        }
        None => {
            return Err(Error::Usage(format!(
                "merge: {}: format = {:?} in its record: not one of csv, parquet",
                parts[0].csv.display(),
                parts[0].meta.format
            )))
        }
    };
    let m = &parts[0].meta;
    let busy: f64 = parts.iter().map(|p| p.meta.wall_s - p.meta.setup_s).sum();
    let steps: f64 = parts
        .iter()
        .map(|p| p.meta.instance_steps_per_s * (p.meta.wall_s - p.meta.setup_s))
        .sum();
    let mut devices: Vec<&str> = parts.iter().map(|p| p.meta.device.as_str()).collect();
    devices.dedup();
    let meta = RunMeta {
        device: devices.join("; "),
        command_line: std::env::args().collect::<Vec<_>>().join(" "),
        started_unix: parts.iter().map(|p| p.meta.started_unix).min().unwrap_or(0),
        first_instance: 0,
        end_instance: m.instances,
        shard: None,
        completed: rows,
        committed_bytes: bytes,
        status: meta::COMPLETE.into(),
        error: None,
        wall_s: parts.iter().map(|p| p.meta.wall_s).sum(),
        instance_steps_per_s: steps / busy.max(1e-9),
        setup_s: parts.iter().map(|p| p.meta.setup_s).sum(),
        ..m.clone()
    };
    meta.write(out)?;
    if let Some(mut sink) = parquet {
        sink.clean_up()?;
    }
    Ok(Merged {
        shards: count,
        rows,
        meta,
    })
}

/// Feed every shard's rows, in order, through one [`ParquetSink`] at `out`: the row groups
/// of one run of the whole grid, and so its bytes. Returns (rows, bytes, the sink, whose
/// parts go once the record is written).
fn write_joined_parquet(out: &Path, parts: &[Part]) -> Result<(u64, u64, ParquetSink)> {
    let swept = ParquetSink::swept_of(&parts[0].csv)?;
    let mut sink = ParquetSink::create(out, &swept, parts[0].meta.row_group_rows)?;
    let result = (|| -> Result<u64> {
        let schema = sink.schema().clone();
        for p in parts {
            let n = read_groups(&p.csv, &schema, |cols, n| sink.append(cols, n))
                .map_err(|e| Error::Usage(format!("merge: {e}")))?;
            let want = p.meta.end_instance - p.meta.first_instance;
            if n != want || p.meta.completed != want {
                return Err(Error::Usage(format!(
                    "merge: {}: {n} rows, but shard {} holds instances {}..{} ({want})",
                    p.csv.display(),
                    p.shard,
                    p.meta.first_instance,
                    p.meta.end_instance
                )));
            }
        }
        sink.finish()
    })();
    match result {
        Ok(bytes) => Ok((sink.rows(), bytes, sink)),
        Err(e) => {
            let _ = sink.clean_up();
            Err(e)
        }
    }
}

/// Write the header of the first shard and the rows of every shard to a file beside `out`,
/// synced, then rename it to `out`. Returns (rows, bytes).
fn write_joined(out: &Path, parts: &[Part]) -> Result<(u64, u64)> {
    let mut tmp = out.as_os_str().to_owned();
    tmp.push(".merging");
    let tmp = PathBuf::from(tmp);
    let werr = |cause| Error::Output {
        path: out.to_path_buf(),
        cause,
    };
    let file = std::fs::File::create(&tmp).map_err(werr)?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
    let mut header: Option<String> = None;
    let mut rows = 0u64;
    let mut bytes = 0u64;
    let result = (|| -> Result<()> {
        for p in parts {
            let rerr = |cause| Error::Io {
                path: p.csv.clone(),
                cause,
            };
            let mut r =
                BufReader::with_capacity(1 << 20, std::fs::File::open(&p.csv).map_err(rerr)?);
            let mut line = String::new();
            r.read_line(&mut line).map_err(rerr)?;
            match &header {
                None => {
                    w.write_all(line.as_bytes()).map_err(werr)?;
                    bytes += line.len() as u64;
                    header = Some(line);
                }
                Some(h) if *h == line => {}
                Some(_) => {
                    return Err(Error::Usage(format!(
                        "merge: {}: its columns differ from the first shard's",
                        p.csv.display()
                    )))
                }
            }
            let mut rest = Vec::new();
            r.read_to_end(&mut rest).map_err(rerr)?;
            let n = rest.iter().filter(|&&b| b == b'\n').count() as u64;
            let want = p.meta.end_instance - p.meta.first_instance;
            if n != want || p.meta.completed != want {
                return Err(Error::Usage(format!(
                    "merge: {}: {n} rows, but shard {} holds instances {}..{} ({want})",
                    p.csv.display(),
                    p.shard,
                    p.meta.first_instance,
                    p.meta.end_instance
                )));
            }
            w.write_all(&rest).map_err(werr)?;
            rows += n;
            bytes += rest.len() as u64;
        }
        w.flush().map_err(werr)?;
        w.get_ref().sync_data().map_err(werr)?;
        Ok(())
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, out).map_err(werr)?;
    meta::sync_parent(out);
    Ok((rows, bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_the_grid_once_in_order() {
        for n in [0u64, 1, 5, 7, 100, u64::MAX] {
            for count in [1u64, 2, 3, 7, 64] {
                let mut next = 0;
                for index in 0..count {
                    let r = Shard { index, count }.range(n);
                    assert_eq!(r.start, next);
                    assert!(r.end - r.start <= n / count + u64::from(n % count != 0));
                    next = r.end;
                }
                assert_eq!(next, n);
            }
        }
    }

    #[test]
    fn shard_specs_from_flags_slurm_and_indexed_jobs() {
        let none = |_: &str| None;
        assert_eq!(
            Shard::parse("2/5", &none).unwrap(),
            Shard { index: 2, count: 5 }
        );
        let slurm = |k: &str| match k {
            "SLURM_ARRAY_TASK_ID" => Some("7".to_string()),
            "SLURM_ARRAY_TASK_MIN" => Some("5".to_string()),
            "SLURM_ARRAY_TASK_COUNT" => Some("4".to_string()),
            _ => None,
        };
        assert_eq!(
            Shard::parse("slurm", &slurm).unwrap(),
            Shard { index: 2, count: 4 }
        );
        let k8s = |k: &str| (k == "JOB_COMPLETION_INDEX").then(|| "3".to_string());
        assert_eq!(
            Shard::parse("index/8", &k8s).unwrap(),
            Shard { index: 3, count: 8 }
        );
        for bad in ["5/5", "1/0", "x/2", "3", "slurm", "index/4", "-1/3", "1/"] {
            let e = Shard::parse(bad, &none).unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("--shard {bad}: ")) && !e.contains('\n'),
                "{e}"
            );
        }
        assert_eq!(
            Shard { index: 1, count: 4 }.output_for(Path::new("results/x.csv")),
            PathBuf::from("results/x.shard-1-of-4.csv")
        );
    }
}
