//! Large studies that lose nothing, end to end on the CPU backend: the run record after a
//! signal, kill -9 and resume to the same bytes, `--force` that keeps the old results when
//! the new run fails, shards and their merge, a full disk, and a grid too large to run.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use vibrosweep::output::RunMeta;
use vibrosweep::results::Table;

use crate::common::{bin, run_in, stderr, temp_with, SMALL};

/// 1,200 instances of 10,000 steps (a rigid lump on a kinematic tray): about a second on the
/// reference, 75 batches of 16.
const MANY: &str = r#"
[run]
settle_cycles = 20
measure_cycles = 20
steps_per_cycle = 250
[machine]
kind = "kinematic"
vibration_angle = 30.0
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.2
[material.friction]
static = 0.5
sliding = 0.4
[[axis]]
key = "machine.amplitude"
linspace = [0.1e-3, 2e-3, 30]
[[axis]]
key = "drive.frequency"
linspace = [20.0, 80.0, 40]
"#;

fn record(csv: &Path) -> RunMeta {
    RunMeta::read(csv)
        .unwrap_or_else(|e| panic!("{e}"))
        .unwrap_or_else(|| panic!("no record beside {}", csv.display()))
}

fn spawn(dir: &Path, args: &[&str]) -> Child {
    bin()
        .current_dir(dir)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts")
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .expect("kill runs")
        .success();
    assert!(ok, "kill {sig}");
}

/// A one-line refusal with exit code 2 whose message contains `needle`.
fn refused(o: &Output, needle: &str) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "one line: {e}");
    assert!(e.contains(needle), "{needle:?} not in: {e}");
}

/// The CSV holds whole rows only: exactly `rows` after the header, each ending in a newline,
/// and its length is the committed one.
/// A run that failed on the way: exit code 2 and one error line containing `needle`.
fn failed_with(o: &Output, needle: &str) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    let errors: Vec<&str> = e.lines().filter(|l| l.contains("error")).collect();
    assert_eq!(errors.len(), 1, "one error line: {e}");
    assert!(
        errors[0].starts_with("vibrosweep: error: ") && errors[0].contains(needle),
        "{needle:?} not in: {e}"
    );
}

fn whole_rows(csv: &Path, m: &RunMeta) {
    let bytes = std::fs::read(csv).unwrap();
    assert_eq!(bytes.len() as u64, m.committed_bytes, "{}", csv.display());
    assert!(bytes.ends_with(b"\n"));
    let lines = bytes.iter().filter(|&&b| b == b'\n').count() as u64;
    assert_eq!(lines, m.completed + 1, "header and {} rows", m.completed);
}

#[test]
fn sigterm_and_sigint_stop_after_a_committed_batch_recorded_interrupted() {
    let (dir, _) = temp_with("many.toml", MANY);
    for sig in ["-TERM", "-INT"] {
        let out = dir.path().join(format!("r{sig}.csv"));
        let out_s = out.to_str().unwrap();
        let mut child = spawn(
            dir.path(),
            &["run", "many.toml", "--out", out_s, "--batch", "8"],
        );
        // Wait for the first committed batch, then ask it to stop.
        let t0 = Instant::now();
        while RunMeta::read(&out)
            .ok()
            .flatten()
            .is_none_or(|m| m.completed == 0)
        {
            assert!(t0.elapsed() < Duration::from_secs(60), "no batch committed");
            std::thread::sleep(Duration::from_millis(5));
        }
        signal(&child, sig);
        let status = child.wait().unwrap();
        let mut err = String::new();
        std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
        assert_eq!(status.code(), Some(130), "{err}");
        assert!(
            err.contains("interrupted") && err.contains("--resume"),
            "{err}"
        );
        let m = record(&out);
        assert_eq!(m.status, "interrupted");
        assert!(m.completed > 0 && m.completed < 1200, "{}", m.completed);
        assert!(m.wall_s > 0.0);
        whole_rows(&out, &m);
    }
}

#[test]
fn kill_9_at_20_moments_then_resume_gives_the_bytes_of_an_uninterrupted_run() {
    let (dir, _) = temp_with("many.toml", MANY);
    let args = |out: &str| -> Vec<String> {
        [
            "run",
            "many.toml",
            "--out",
            out,
            "--batch",
            "16",
            "--resume",
        ]
        .map(String::from)
        .to_vec()
    };
    let t0 = Instant::now();
    let whole = run_in(
        dir.path(),
        &["run", "many.toml", "--out", "whole.csv", "--batch", "16"],
    );
    assert!(whole.status.success(), "{}", stderr(&whole));
    let t_whole = t0.elapsed().as_secs_f64();
    let reference = std::fs::read(dir.path().join("whole.csv")).unwrap();
    let out = dir.path().join("killed.csv");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20);
    let (mut kills, mut partial) = (0, 0);
    for _ in 0..20 {
        let a = args("killed.csv");
        let mut child = spawn(
            dir.path(),
            &a.iter().map(String::as_str).collect::<Vec<_>>(),
        );
        // Moments spread so that 20 of them span about half an uninterrupted run: the 20 kills
        // land mid-run even where the machine runs the killed runs faster than the whole one
        // (t_whole is one measurement, on cores other jobs may share).
        let delay = rng.gen_range(0.0..2.0 * t_whole / 40.0);
        std::thread::sleep(Duration::from_secs_f64(delay));
        if child.try_wait().unwrap().is_some() {
            break; // it finished before this moment
        }
        signal(&child, "-KILL");
        child.wait().unwrap();
        kills += 1;
        if let Some(m) = RunMeta::read(&out).unwrap() {
            if m.completed > 0 && m.completed < 1200 {
                partial += 1;
            }
            // Whatever the record says is committed is the uninterrupted run's prefix.
            let now = std::fs::read(&out).unwrap_or_default();
            let c = m.committed_bytes as usize;
            assert!(now.len() >= c, "the file is shorter than its record");
            assert_eq!(
                &now[..c],
                &reference[..c],
                "committed prefix after kill {kills}"
            );
        }
    }
    let last = run_in(
        dir.path(),
        &args("killed.csv")
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(last.status.success(), "{}", stderr(&last));
    assert!(
        std::fs::read(&out).unwrap() == reference,
        "resumed CSV differs from the whole run"
    );
    let m = record(&out);
    assert_eq!((m.status.as_str(), m.completed), ("complete", 1200));
    assert!(
        kills >= 10 && partial >= 3,
        "kills {kills}, of them mid-run {partial}"
    );
}

#[test]
fn resume_refuses_a_changed_sweep_another_backend_or_version() {
    let (dir, sweep) = temp_with("many.toml", MANY);
    let out = dir.path().join("r.csv");
    let mut child = spawn(
        dir.path(),
        &["run", "many.toml", "--out", "r.csv", "--batch", "8"],
    );
    while RunMeta::read(&out)
        .ok()
        .flatten()
        .is_none_or(|m| m.completed == 0)
    {
        std::thread::sleep(Duration::from_millis(5));
    }
    signal(&child, "-TERM");
    assert_eq!(child.wait().unwrap().code(), Some(130));
    let resume = || {
        run_in(
            dir.path(),
            &["run", "many.toml", "--out", "r.csv", "--resume"],
        )
    };
    let meta_path = RunMeta::path_for(&out);
    let meta = std::fs::read_to_string(&meta_path).unwrap();
    for (from, to, needle) in [
        ("backend = \"cpu\"", "backend = \"gpu\"", "backend gpu"),
        (
            "version = \"",
            "version = \"0.0.0-",
            "written by vibrosweep 0.0.0-",
        ),
    ] {
        assert!(meta.contains(from));
        std::fs::write(&meta_path, meta.replacen(from, to, 1)).unwrap();
        refused(&resume(), needle);
    }
    std::fs::write(&meta_path, &meta).unwrap();
    std::fs::write(&sweep, format!("{MANY}# changed\n")).unwrap();
    refused(&resume(), "the sweep file changed");
    // A plain run over a recorded one, without --resume or --force, is refused too.
    refused(
        &run_in(dir.path(), &["run", "many.toml", "--out", "r.csv"]),
        "--force",
    );
}

/// Runs `bin ARGS` under a file size limit of `kb` KiB (RLIMIT_FSIZE).
fn run_limited(dir: &Path, kb: u64, args: &[&str]) -> Output {
    let exe = env!("CARGO_BIN_EXE_vibrosweep");
    Command::new("sh")
        .current_dir(dir)
        .arg("-c")
        .arg(format!("ulimit -f {kb} && exec \"$0\" \"$@\""))
        .arg(exe)
        .args(args)
        .output()
        .expect("sh runs")
}

#[test]
fn a_failed_forced_run_keeps_the_old_results_and_a_full_disk_is_one_line_exit_2() {
    let (dir, _) = temp_with("many.toml", MANY);
    let out = dir.path().join("r.csv");
    let small = run_in(dir.path(), &["run", "many.toml", "--out", "r.csv"]);
    assert!(small.status.success(), "{}", stderr(&small));
    let old = std::fs::read(&out).unwrap();
    let old_meta = std::fs::read(RunMeta::path_for(&out)).unwrap();
    // 64 KiB of file: the new run fails writing its 200th row or so.
    let o = run_limited(
        dir.path(),
        64,
        &[
            "run",
            "many.toml",
            "--out",
            "r.csv",
            "--force",
            "--batch",
            "16",
        ],
    );
    failed_with(&o, "a file size limit was reached");
    assert!(stderr(&o).contains("r.csv.new"), "{}", stderr(&o));
    assert_eq!(
        std::fs::read(&out).unwrap(),
        old,
        "the old results are kept"
    );
    assert_eq!(std::fs::read(RunMeta::path_for(&out)).unwrap(), old_meta);
    let aside = dir.path().join("r.csv.new");
    let m = record(&aside);
    assert_eq!(m.status, "failed");
    assert!(
        m.error
            .as_deref()
            .is_some_and(|e| e.contains("File too large")),
        "{m:?}"
    );
    whole_rows(&aside, &m);
    assert_eq!(
        &old[..m.committed_bytes as usize],
        &std::fs::read(&aside).unwrap()[..]
    );
    // The same limit on a first run: one line, exit 2, whole rows, recorded failed.
    let o = run_limited(
        dir.path(),
        64,
        &["run", "many.toml", "--out", "first.csv", "--batch", "16"],
    );
    failed_with(&o, "first.csv: cannot write");
    let first = dir.path().join("first.csv");
    let m = record(&first);
    assert_eq!(m.status, "failed");
    whole_rows(&first, &m);
    // An output whose folder cannot be made: exit 2, one line (also when run as root).
    let o = run_in(dir.path(), &["run", "many.toml", "--out", "r.csv/x.csv"]);
    refused(&o, "cannot write");
}

fn shard_run(dir: &Path, sweep: &str, k: u64, n: u64) -> PathBuf {
    let out = format!("{sweep}.{k}-of-{n}.csv");
    let spec = format!("{k}/{n}");
    let o = run_in(
        dir,
        &[
            "run", sweep, "--out", &out, "--shard", &spec, "--batch", "64",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    dir.join(out)
}

#[test]
fn shards_merge_into_the_bytes_of_one_run_and_bad_sets_are_refused() {
    let (dir, _) = temp_with("many.toml", MANY);
    let d = dir.path();
    let o = run_in(d, &["run", "many.toml", "--out", "whole.csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let whole = std::fs::read(d.join("whole.csv")).unwrap();
    // Shards from flags, from a Slurm array job (ids 1..=3) and from an indexed job.
    let s0 = shard_run(d, "many.toml", 0, 3);
    let slurm = bin()
        .current_dir(d)
        .args(["run", "many.toml", "--shard", "slurm", "--out", "s1.csv"])
        .env("SLURM_ARRAY_TASK_ID", "2")
        .env("SLURM_ARRAY_TASK_MIN", "1")
        .env("SLURM_ARRAY_TASK_COUNT", "3")
        .output()
        .unwrap();
    assert!(slurm.status.success(), "{}", stderr(&slurm));
    let indexed = bin()
        .current_dir(d)
        .args(["run", "many.toml", "--shard", "index/3", "--out", "s2.csv"])
        .env("JOB_COMPLETION_INDEX", "2")
        .output()
        .unwrap();
    assert!(indexed.status.success(), "{}", stderr(&indexed));
    let (s1, s2) = (d.join("s1.csv"), d.join("s2.csv"));
    assert_eq!(record(&s1).shard.as_deref(), Some("1/3"));
    assert_eq!(record(&s2).shard.as_deref(), Some("2/3"));
    let p = |p: &PathBuf| p.to_str().unwrap().to_string();
    let merge = |out: &str, parts: &[String]| {
        let mut a = vec!["merge".to_string(), out.to_string()];
        a.extend(parts.iter().cloned());
        run_in(d, &a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let o = merge("merged.csv", &[p(&s2), p(&s0), p(&s1)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::read(d.join("merged.csv")).unwrap() == whole,
        "merged != whole run"
    );
    let m = record(&d.join("merged.csv"));
    assert_eq!(
        (m.status.as_str(), m.completed, m.shard),
        ("complete", 1200, None)
    );
    // Missing, duplicated, foreign (another sweep file), and an unfinished shard.
    refused(
        &merge("m2.csv", &[p(&s0), p(&s2)]),
        "shards missing of 3: 1",
    );
    refused(
        &merge("m2.csv", &[p(&s0), p(&s1), p(&s1), p(&s2)]),
        "shard 1/3 given twice",
    );
    std::fs::write(d.join("other.toml"), format!("{MANY}# another sweep\n")).unwrap();
    let foreign = shard_run(d, "other.toml", 1, 3);
    refused(
        &merge("m2.csv", &[p(&s0), p(&foreign), p(&s2)]),
        "a foreign shard: sweep SHA-256",
    );
    let four = shard_run(d, "many.toml", 1, 4);
    refused(
        &merge("m2.csv", &[p(&s0), p(&four), p(&s2)]),
        "a foreign shard: shard count",
    );
    refused(
        &merge("m2.csv", &[p(&s0), "whole.csv".into(), p(&s2)]),
        "a whole run, not a shard",
    );
    let meta = std::fs::read_to_string(RunMeta::path_for(&s1)).unwrap();
    std::fs::write(
        RunMeta::path_for(&s1),
        meta.replace("\"complete\"", "\"interrupted\""),
    )
    .unwrap();
    refused(
        &merge("m2.csv", &[p(&s0), p(&s1), p(&s2)]),
        "shard 1/3 is interrupted",
    );
    assert!(!d.join("m2.csv").exists(), "a refused merge writes nothing");
    refused(
        &run_in(d, &["run", "many.toml", "--shard", "3/3"]),
        "--shard 3/3: shard 3 of 3",
    );
}

/// Five axes of 1,000 values: 10^15 instances.
fn huge() -> String {
    let mut s = SMALL.replace("[[axis]]\nkey = \"machine.amplitude\"\nlinspace = [0.1e-3, 2e-3, 3]\n[[axis]]\nkey = \"drive.frequency\"\nvalues = [25.0, 50.0]\n", "");
    for (key, lo, hi) in [
        ("machine.amplitude", 0.1e-3, 2e-3),
        ("drive.frequency", 10.0, 90.0),
        ("machine.vibration_angle", 10.0, 60.0),
        ("material.friction.sliding", 0.1, 0.4),
        ("tray.inclination", -5.0, 5.0),
    ] {
        s.push_str(&format!(
            "[[axis]]\nkey = \"{key}\"\nlinspace = [{lo}, {hi}, 1000]\n"
        ));
    }
    s
}

#[test]
fn a_sweep_of_1e15_instances_is_refused_in_one_line_and_validate_samples_it() {
    let (dir, _) = temp_with("huge.toml", &huge());
    let o = run_in(dir.path(), &["run", "huge.toml"]);
    refused(&o, "1,000,000,000,000,000) instances to run, about");
    assert!(stderr(&o).contains("--max-instances"), "{}", stderr(&o));
    assert!(!dir.path().join("out").exists(), "nothing written");
    // validate checks an even sample, within 1 GiB of address space.
    let exe = env!("CARGO_BIN_EXE_vibrosweep");
    let v = Command::new("sh")
        .current_dir(dir.path())
        .arg("-c")
        .arg("ulimit -v 1048576 && exec \"$0\" validate huge.toml --threads 1")
        .arg(exe)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&v.stdout);
    assert!(v.status.success(), "{}{}", text, stderr(&v));
    assert!(text.contains("a sample of 100,000 instances"), "{text}");
    assert!(
        text.contains("instances:      1,000,000,000,000,000"),
        "{text}"
    );
    assert!(text.contains("output:"), "{text}");
}

/// Parquet runs below: row groups of 64 rows, so that 1,200 rows make 19 of them and
/// batches of 16 and shards of 400 straddle their ends.
const GROUP: &str = "64";

/// `run SWEEP --format parquet --row-group 64 --out OUT ARGS`.
fn parquet_args<'a>(sweep: &'a str, out: &'a str, more: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![
        "run",
        sweep,
        "--out",
        out,
        "--format",
        "parquet",
        "--row-group",
        GROUP,
    ];
    a.extend_from_slice(more);
    a
}

/// Every row of a Parquet file as (column name, value).
fn parquet_rows(path: &Path) -> Vec<Vec<(String, parquet::record::Field)>> {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    let reader = SerializedFileReader::new(std::fs::File::open(path).unwrap()).unwrap();
    reader
        .get_row_iter(None)
        .unwrap()
        .map(|row| {
            row.unwrap()
                .get_column_iter()
                .map(|(n, f)| (n.clone(), f.clone()))
                .collect()
        })
        .collect()
}

/// A CSV cell and the Parquet value of the same row and column: the same number (bit for
/// bit, NaN for NaN), count, flag or word, null where the CSV writes NaN for a category.
fn same_cell(csv: &str, pq: &parquet::record::Field) -> bool {
    use parquet::record::Field;
    match pq {
        Field::Long(v) => csv.parse::<i64>() == Ok(*v),
        Field::Double(v) => {
            let c: f64 = csv.parse().unwrap_or_else(|_| panic!("{csv} is no number"));
            c.to_bits() == v.to_bits() || (c.is_nan() && v.is_nan())
        }
        Field::Bool(b) => csv == if *b { "1" } else { "0" },
        Field::Str(s) => csv == s && s != "NaN",
        Field::Null => csv == "NaN",
        _ => false,
    }
}

#[test]
fn a_parquet_run_holds_the_csv_runs_values_in_typed_columns() {
    use parquet::basic::{Encoding, LogicalType, Repetition, Type as Physical};
    use parquet::file::reader::{FileReader, SerializedFileReader};
    // With material (every regime a word) and without (every regime null).
    let bare: String = MANY
        .lines()
        .filter(|l| {
            ![
                "[material",
                "mass",
                "contact",
                "restitution",
                "static",
                "sliding",
            ]
            .iter()
            .any(|k| l.starts_with(k))
        })
        .map(|l| format!("{l}\n"))
        .collect();
    let (dir, _) = temp_with("many.toml", MANY);
    let d = dir.path();
    std::fs::write(d.join("bare.toml"), bare).unwrap();
    let mut nulls = 0;
    for sweep in ["many.toml", "bare.toml"] {
        let o = run_in(d, &["run", sweep, "--out", "r.csv", "--force"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let o = run_in(d, &parquet_args(sweep, "r.parquet", &["--force"]));
        assert!(o.status.success(), "{}", stderr(&o));
        let mut csv = csv::Reader::from_path(d.join("r.csv")).unwrap();
        let header: Vec<String> = csv.headers().unwrap().iter().map(String::from).collect();
        let rows = parquet_rows(&d.join("r.parquet"));
        let mut n = 0;
        for (record, row) in csv.records().zip(&rows) {
            let record = record.unwrap();
            let names: Vec<&String> = row.iter().map(|(name, _)| name).collect();
            assert_eq!(
                names,
                header.iter().collect::<Vec<_>>(),
                "the CSV's columns"
            );
            for ((name, value), text) in row.iter().zip(record.iter()) {
                assert!(
                    same_cell(text, value),
                    "{sweep} row {n} {name}: CSV {text}, Parquet {value:?}"
                );
                nulls += usize::from(matches!(value, parquet::record::Field::Null));
            }
            n += 1;
        }
        assert_eq!((n, rows.len()), (1200, 1200), "{sweep}");
        // The types, the row groups, and the categories dictionary-encoded.
        let reader =
            SerializedFileReader::new(std::fs::File::open(d.join("r.parquet")).unwrap()).unwrap();
        let meta = reader.metadata();
        assert_eq!(meta.num_row_groups(), 19);
        assert!((0..18).all(|g| meta.row_group(g).num_rows() == 64));
        let schema = meta.file_metadata().schema_descr();
        let kind = |name: &str| {
            let k = (0..schema.num_columns())
                .find(|&k| schema.column(k).name() == name)
                .unwrap_or_else(|| panic!("no column {name}"));
            let c = schema.column(k);
            let encodings: Vec<Encoding> = meta.row_group(0).column(k).encodings().collect();
            let nullable = c.self_type().get_basic_info().repetition() == Repetition::OPTIONAL;
            (
                c.physical_type(),
                c.logical_type_ref().cloned(),
                nullable,
                encodings,
            )
        };
        for (name, physical) in [
            ("instance", Physical::INT64),
            ("machine.amplitude", Physical::DOUBLE),
            ("transport_speed", Physical::DOUBLE),
            ("period", Physical::INT64),
            ("nonfinite", Physical::BOOLEAN),
        ] {
            let (p, logical, nullable, _) = kind(name);
            assert_eq!((p, logical, nullable), (physical, None, false), "{name}");
        }
        for name in ["regime", "direction"] {
            let (p, logical, nullable, encodings) = kind(name);
            assert_eq!(
                (p, logical, nullable),
                (Physical::BYTE_ARRAY, Some(LogicalType::String), true),
                "{name}"
            );
            assert!(
                encodings.contains(&Encoding::RLE_DICTIONARY),
                "{name}: {encodings:?}"
            );
        }
    }
    assert!(
        nulls >= 2400,
        "the bare sweep's regime and direction are null: {nulls}"
    );
    assert!(
        !d.join("r.parquet.parts").exists(),
        "the parts go at the end"
    );
}

#[test]
fn parquet_kill_9_then_resume_gives_the_bytes_of_an_uninterrupted_run() {
    let (dir, _) = temp_with("many.toml", MANY);
    let d = dir.path();
    let t0 = Instant::now();
    let whole = run_in(
        d,
        &parquet_args("many.toml", "whole.parquet", &["--batch", "16"]),
    );
    assert!(whole.status.success(), "{}", stderr(&whole));
    let t_whole = t0.elapsed().as_secs_f64();
    let reference = std::fs::read(d.join("whole.parquet")).unwrap();
    // Another batch size makes the same bytes: the row groups are fixed.
    let other = run_in(
        d,
        &parquet_args("many.toml", "other.parquet", &["--batch", "50"]),
    );
    assert!(other.status.success(), "{}", stderr(&other));
    assert!(std::fs::read(d.join("other.parquet")).unwrap() == reference);
    let out = d.join("killed.parquet");
    let args = parquet_args(
        "many.toml",
        "killed.parquet",
        &["--batch", "16", "--resume"],
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    let (mut kills, mut partial) = (0, 0);
    for _ in 0..8 {
        let mut child = spawn(d, &args);
        let delay = rng.gen_range(0.0..2.0 * t_whole / 8.0);
        std::thread::sleep(Duration::from_secs_f64(delay));
        if child.try_wait().unwrap().is_some() {
            break;
        }
        signal(&child, "-KILL");
        child.wait().unwrap();
        kills += 1;
        if let Some(m) = RunMeta::read(&out).unwrap() {
            if m.completed > 0 && m.completed < 1200 {
                partial += 1;
                // The committed row groups are in their parts, each a readable file.
                for g in 0..m.completed / 64 {
                    let part = d.join(format!("killed.parquet.parts/group-{g:06}.parquet"));
                    assert_eq!(parquet_rows(&part).len(), 64, "{}", part.display());
                }
            }
        }
    }
    let last = run_in(d, &args);
    assert!(last.status.success(), "{}", stderr(&last));
    assert!(
        std::fs::read(&out).unwrap() == reference,
        "resumed Parquet differs from the whole run"
    );
    let m = record(&out);
    assert_eq!((m.status.as_str(), m.completed), ("complete", 1200));
    assert_eq!((m.format.as_str(), m.row_group_rows), ("parquet", 64));
    assert_eq!(m.committed_bytes, reference.len() as u64);
    assert!(!d.join("killed.parquet.parts").exists());
    assert!(
        kills >= 4 && partial >= 2,
        "kills {kills}, mid-run {partial}"
    );
    // The format is the record's: resuming it as CSV is refused in one line.
    let o = run_in(
        d,
        &["run", "many.toml", "--out", "killed.parquet", "--resume"],
    );
    refused(
        &o,
        "the run writes parquet, not csv (give --format parquet)",
    );
}

#[test]
fn parquet_shards_merge_into_the_bytes_of_one_run_and_foreign_formats_are_refused() {
    let (dir, _) = temp_with("many.toml", MANY);
    let d = dir.path();
    let o = run_in(d, &parquet_args("many.toml", "whole.parquet", &[]));
    assert!(o.status.success(), "{}", stderr(&o));
    let whole = std::fs::read(d.join("whole.parquet")).unwrap();
    let shard = |k: u64| -> String {
        let out = format!("s{k}.parquet");
        let spec = format!("{k}/3");
        let o = run_in(
            d,
            &parquet_args("many.toml", &out, &["--shard", &spec, "--batch", "48"]),
        );
        assert!(o.status.success(), "{}", stderr(&o));
        out
    };
    let (s0, s1, s2) = (shard(0), shard(1), shard(2));
    let merge = |out: &str, parts: &[&str]| {
        let mut a = vec!["merge", out];
        a.extend_from_slice(parts);
        run_in(d, &a)
    };
    let o = merge("merged.parquet", &[&s2, &s0, &s1]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::read(d.join("merged.parquet")).unwrap() == whole,
        "merged != whole run"
    );
    let m = record(&d.join("merged.parquet"));
    assert_eq!(
        (m.status.as_str(), m.completed, m.format.as_str()),
        ("complete", 1200, "parquet")
    );
    assert!(!d.join("merged.parquet.parts").exists());
    refused(&merge("m2.parquet", &[&s0, &s2]), "shards missing of 3: 1");
    let csv1 = shard_run(d, "many.toml", 1, 3);
    refused(
        &merge("m2.parquet", &[&s0, csv1.to_str().unwrap(), &s2]),
        "a foreign shard: format csv",
    );
    assert!(
        !d.join("m2.parquet").exists(),
        "a refused merge writes nothing"
    );
    // A format that is not one: one line naming those there are.
    refused(
        &run_in(d, &["run", "many.toml", "--format", "xml"]),
        "--format xml: must be one of csv, parquet",
    );
}

#[test]
fn a_forced_parquet_run_failing_at_its_join_keeps_the_old_file_and_resumes_to_its_bytes() {
    let (dir, _) = temp_with("many.toml", MANY);
    let d = dir.path();
    let o = run_in(d, &parquet_args("many.toml", "r.parquet", &[]));
    assert!(o.status.success(), "{}", stderr(&o));
    let old = std::fs::read(d.join("r.parquet")).unwrap();
    assert!(old.len() > 150 << 10, "{} bytes", old.len());
    // 150 KiB of file: every row group's part fits, the joined file does not.
    let o = run_limited(
        d,
        150,
        &parquet_args("many.toml", "r.parquet", &["--force", "--batch", "16"]),
    );
    failed_with(&o, "r.parquet.new.joining: cannot write");
    assert!(
        std::fs::read(d.join("r.parquet")).unwrap() == old,
        "old file kept"
    );
    let m = record(&d.join("r.parquet.new"));
    assert_eq!((m.status.as_str(), m.completed), ("failed", 1200));
    // --resume takes the run aside up, joins it and puts it in place.
    let o = run_in(
        d,
        &parquet_args("many.toml", "r.parquet", &["--resume", "--batch", "16"]),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::read(d.join("r.parquet")).unwrap() == old);
    assert_eq!(record(&d.join("r.parquet")).status, "complete");
    for gone in [
        "r.parquet.new",
        "r.parquet.new.parts",
        "r.parquet.new.meta.toml",
    ] {
        assert!(!d.join(gone).exists(), "{gone}");
    }
}

/// sweeps/default.toml's grid (46 x 60) with a third of its cycles and a quarter of its steps
/// (a quick map of the same boundaries), without its figures; `counts` replaces the axes'
/// counts (46, 60) to make the uniform grid finer.
fn quick_default(counts: (u64, u64)) -> String {
    let text = std::fs::read_to_string(crate::common::root().join("sweeps/default.toml")).unwrap();
    let text = &text[..text.find("# The figures").expect("default.toml's figures")];
    text.replace("settle_cycles = 30", "settle_cycles = 10")
        .replace("measure_cycles = 30", "measure_cycles = 10")
        .replace("steps_per_cycle = 400", "steps_per_cycle = 100")
        .replace("100.0, 46]", &format!("100.0, {}]", counts.0))
        .replace("3.0e-3, 60]", &format!("3.0e-3, {}]", counts.1))
        .replace("output = \"results/default.csv\"\n", "")
}

/// The CSV's lines after the header.
fn csv_lines(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines().skip(1).map(str::to_string).collect()
}

#[test]
fn a_refined_default_map_is_the_uniform_grid_4x_finer_at_fewer_instances() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("q.toml"), quick_default((46, 60))).unwrap();
    std::fs::write(d.join("fine.toml"), quick_default((45 * 4 + 1, 59 * 4 + 1))).unwrap();
    let o = run_in(d, &["run", "q.toml", "--refine", "2", "--out", "r.csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run_in(d, &["run", "fine.toml", "--out", "u.csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let refined = csv_lines(&d.join("r.csv"));
    let uniform = Table::load(&d.join("u.csv")).unwrap();
    // Measured: 32,568 instances refined (2,760 + 6,660 + 23,148) against 42,897: the
    // speckled multistable region (hop, aperiodic, unsettled mixed) is split throughout.
    let m = record(&d.join("r.csv"));
    let r = m.refine.as_ref().expect("a [refine] record");
    assert_eq!(r.uniform_instances, 42_897);
    assert_eq!(
        r.instances_per_level.iter().sum::<u64>(),
        refined.len() as u64
    );
    assert_eq!(m.completed, refined.len() as u64);
    assert!(
        refined.len() as f64 <= 0.8 * 42_897.0,
        "{} instances refined",
        refined.len()
    );
    // A refined point is the uniform grid's very instance: the same row, but its number.
    let key = |cells: &[String]| (cells[1].clone(), cells[2].clone());
    let by_point: HashMap<_, _> = uniform
        .rows
        .iter()
        .map(|r| (key(r), r[3..].to_vec()))
        .collect();
    for line in &refined {
        let cells: Vec<String> = line.split(',').map(str::to_string).collect();
        let metrics = &cells[3..cells.len() - 1];
        assert_eq!(by_point[&key(&cells)], metrics, "row {line}");
    }
    // Rasterised on the fine grid, its regime map is the uniform one's but at the nodes of
    // cells left whole whose corners agree and whose inside does not (measured: 593 nodes, 1.4 %).
    let raster = Table::load(&d.join("r.csv")).unwrap();
    assert_eq!(raster.rows.len(), 42_897);
    assert_eq!(raster.axes[0].values, uniform.axes[0].values);
    assert_eq!(raster.axes[1].values, uniform.axes[1].values);
    let regime = uniform.column("regime").unwrap();
    let differ = raster
        .rows
        .iter()
        .filter(|r| by_point[&key(r)][regime - 3] != r[regime])
        .count();
    assert!(
        differ as f64 / raster.rows.len() as f64 <= 0.02,
        "{differ} of {} nodes differ in regime",
        raster.rows.len()
    );
}

#[test]
fn a_refined_run_keeps_the_base_rows_reruns_to_its_bytes_and_writes_parquet_alike() {
    let (dir, _) = temp_with("many.toml", MANY);
    let d = dir.path();
    let refine = ["--refine", "1", "--batch", "100"];
    for out in ["a.csv", "b.csv"] {
        let o = run_in(
            d,
            &[&["run", "many.toml", "--out", out][..], &refine].concat(),
        );
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let o = run_in(d, &["run", "many.toml", "--out", "plain.csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let a = std::fs::read(d.join("a.csv")).unwrap();
    assert!(
        a == std::fs::read(d.join("b.csv")).unwrap(),
        "a rerun differs"
    );
    // The base rows are the unrefined run's, numbered alike, with level 0 last.
    let plain = csv_lines(&d.join("plain.csv"));
    let refined = csv_lines(&d.join("a.csv"));
    assert!(refined.len() > plain.len(), "nothing refined");
    for (p, r) in plain.iter().zip(&refined) {
        assert_eq!(&format!("{p},0"), r);
    }
    for (k, r) in refined[plain.len()..].iter().enumerate() {
        assert!(r.starts_with(&format!("{},", plain.len() + k)), "{r}");
        assert!(r.ends_with(",1"), "{r}");
    }
    let m = record(&d.join("a.csv"));
    let r = m.refine.expect("a [refine] record");
    assert_eq!((r.levels, r.uniform_instances), (1, 59 * 79));
    assert_eq!(r.instances_per_level[0], 1200);
    assert_eq!(
        r.instances_per_level.iter().sum::<u64>(),
        refined.len() as u64
    );
    // Parquet: the same rows, the level an INT64 column.
    let o = run_in(
        d,
        &parquet_args(
            "many.toml",
            "a.parquet",
            &["--refine", "1", "--batch", "100"],
        ),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = parquet_rows(&d.join("a.parquet"));
    assert_eq!(rows.len(), refined.len());
    for (pq, line) in rows.iter().zip(&refined) {
        let (name, level) = pq.last().unwrap();
        assert_eq!(name, "level");
        assert!(
            matches!(level, parquet::record::Field::Long(_)),
            "{level:?}"
        );
        for ((_, f), cell) in pq.iter().zip(line.split(',')) {
            assert!(same_cell(cell, f), "{cell} vs {f:?}");
        }
    }
    let (t_csv, t_pq) = (
        Table::load(&d.join("a.csv")).unwrap(),
        Table::load(&d.join("a.parquet")).unwrap(),
    );
    assert_eq!(t_csv.rows, t_pq.rows);
}

#[test]
fn refine_refuses_what_it_does_not_take_in_one_line() {
    let (dir, _) = temp_with("many.toml", MANY);
    let d = dir.path();
    let root = crate::common::root();
    let afr = root.join("sweeps/afr.toml");
    std::fs::write(d.join("point.toml"), MANY.split("[[axis]]").next().unwrap()).unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["many.toml", "--refine", "0"], "must be 1 to 8"),
        (vec!["many.toml", "--refine", "9"], "must be 1 to 8"),
        (
            vec!["many.toml", "--refine", "1", "--shard", "0/2"],
            "--shard",
        ),
        (
            vec!["many.toml", "--refine", "1", "--resume"],
            "not resumed",
        ),
        (
            vec!["many.toml", "--refine", "1", "--refine-tol=-1"],
            "--refine-tol -1",
        ),
        (vec![afr.to_str().unwrap(), "--refine", "1"], "[ramp]"),
        (vec!["point.toml", "--refine", "1"], "no axis"),
    ];
    for (args, needle) in cases {
        let o = run_in(d, &[&["run"][..], &args, &["--out", "x.csv"]].concat());
        refused(&o, needle);
    }
    // The refined instances count against --max-instances: level 1 would pass 1,300.
    let o = run_in(
        d,
        &[
            "run",
            "many.toml",
            "--refine",
            "1",
            "--max-instances",
            "1300",
            "--out",
            "y.csv",
        ],
    );
    failed_with(&o, "above the limit of 1,300");
    assert_eq!(record(&d.join("y.csv")).status, "failed");
    // A refined run is not resumed.
    let o = run_in(d, &["run", "many.toml", "--resume", "--out", "y.csv"]);
    refused(&o, "refined");
}
