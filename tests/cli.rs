//! The command line end to end: run, validate, trace, and bad input (exit code 2, one line).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_vibrosweep"))
}

fn run_in(dir: &Path, args: &[&str]) -> Output {
    bin()
        .current_dir(dir)
        .args(args)
        .output()
        .expect("the binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

const SMALL: &str = r#"
output = "out/small.csv"
[run]
settle_cycles = 5
measure_cycles = 5
steps_per_cycle = 100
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
linspace = [0.1e-3, 2e-3, 3]
[[axis]]
key = "drive.frequency"
values = [25.0, 50.0]
"#;

fn temp_with(name: &str, text: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

#[test]
fn run_writes_rows_in_instance_order_with_metadata_and_refuses_to_overwrite() {
    let (dir, _) = temp_with("small.toml", SMALL);
    let o = run_in(dir.path(), &["run", "small.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("instance-steps/s"),
        "summary line: {}",
        stderr(&o)
    );
    let csv = std::fs::read_to_string(dir.path().join("out/small.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &header[..4],
        &[
            "instance",
            "machine.amplitude",
            "drive.frequency",
            "transport_speed"
        ]
    );
    for (name, _, _) in vibrosweep::metrics::METRIC_COLUMNS {
        assert!(header.contains(name), "column {name} missing");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 6);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r[0], i.to_string());
        assert_eq!(r.len(), header.len());
    }
    // First axis slowest: amplitude changes every 2 rows, frequency alternates.
    assert_eq!(rows[0][1], rows[1][1]);
    assert_ne!(rows[0][2], rows[1][2]);
    let meta = std::fs::read_to_string(dir.path().join("out/small.csv.meta.toml")).unwrap();
    for key in [
        "version",
        "sweep_sha256",
        "backend = \"cpu\"",
        "device",
        "command_line",
        "status = \"complete\"",
    ] {
        assert!(meta.contains(key), "metadata lacks {key}: {meta}");
    }
    let again = run_in(dir.path(), &["run", "small.toml"]);
    assert_eq!(again.status.code(), Some(2), "{}", stderr(&again));
    assert!(stderr(&again).contains("--force"), "{}", stderr(&again));
    let forced = run_in(
        dir.path(),
        &["run", "small.toml", "--force", "--threads", "1"],
    );
    assert!(forced.status.success(), "{}", stderr(&forced));
    assert_eq!(
        std::fs::read_to_string(dir.path().join("out/small.csv")).unwrap(),
        csv,
        "one thread, same rows"
    );
    let other = run_in(dir.path(), &["run", "small.toml", "--out", "elsewhere.csv"]);
    assert!(other.status.success() && dir.path().join("elsewhere.csv").exists());
}

#[test]
fn validate_prints_size_work_and_output_estimates() {
    let (dir, _) = temp_with("small.toml", SMALL);
    let o = run_in(dir.path(), &["validate", "small.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    for needle in ["instances:      6", "steps:", "work:", "output:"] {
        assert!(out.contains(needle), "{needle} in {out}");
    }
}

#[test]
fn trace_writes_the_time_series_of_one_instance() {
    let (dir, _) = temp_with("small.toml", SMALL);
    let o = run_in(
        dir.path(),
        &["trace", "small.toml", "--instance", "5", "--out", "t.csv"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.path().join("t.csv")).unwrap();
    let header = text.lines().next().unwrap();
    assert!(
        header.starts_with("t,x,y,vx,vy,ax,ay,force,u,vu,v_r,f_t,w1,vw1,n1,contact"),
        "{header}"
    );
    // 10 cycles at 100 steps plus events.
    assert!(text.lines().count() > 1000);
    let bad = run_in(dir.path(), &["trace", "small.toml", "--instance", "6"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(stderr(&bad).contains("6 instances"), "{}", stderr(&bad));
}

/// Each bad input: exit code 2 and one line naming the file, the key and the value.
#[test]
fn bad_input_is_refused_with_one_line_and_exit_code_2() {
    let cases: &[(&str, &str, &[&str])] = &[
        ("mass = 1.0\ncontact", "mass = -1.0\ncontact", &["material.mass", "-1"]),
        ("sliding = 0.4", "sliding = 0.6", &["material.friction.sliding", "0.6"]),
        ("restitution = 0.2", "restitution = 1.5", &["material.restitution", "1.5"]),
        ("values = [25.0, 50.0]", "values = [25.0, 0.0]", &["drive.frequency", "= 0"]),
        ("values = [25.0, 50.0]", "values = []", &["drive.frequency"]),
        ("kind = \"kinematic\"", "kind = \"kinematik\"", &["machine.kind", "kinematik"]),
        ("vibration_angle = 30.0", "vibration_angle = \"steep\"", &["machine.vibration_angle", "steep"]),
        ("[drive]", "[drive]\nfrequnecy = 3", &["frequnecy"]),
        ("key = \"machine.amplitude\"", "key = \"machine.amplitud\"", &["machine.amplitud"]),
        ("steps_per_cycle = 100", "steps_per_cycle 100", &["line"]),
        ("contact = \"rigid\"\nrestitution = 0.2", "contact = \"compliant\"\nstiffness = 1e9\nrestitution = 0.5", &["steps_per_cycle", "100"]),
        ("values = [25.0, 50.0]", "linspace = [1.0, 2.0, 1e7]\n[[axis]]\nkey = \"material.mass\"\nlinspace = [1.0, 2.0, 1e7]\n[[axis]]\nkey = \"tray.inclination\"\nlinspace = [1.0, 2.0, 1e7]", &["instances"]),
    ];
    for (from, to, needles) in cases {
        assert!(SMALL.contains(from), "case text {from}");
        let (dir, _) = temp_with("bad.toml", &SMALL.replacen(from, to, 1));
        for cmd in ["validate", "run"] {
            let o = run_in(dir.path(), &[cmd, "bad.toml"]);
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(2), "{cmd} {to}: {err}");
            assert_eq!(
                err.trim_end().lines().count(),
                1,
                "{cmd} {to}: not one line: {err}"
            );
            assert!(err.contains("bad.toml"), "{to}: no file name in {err}");
            for n in *needles {
                assert!(err.contains(n), "{to}: {n} missing in {err}");
            }
            assert!(
                !dir.path().join("out/small.csv").exists(),
                "nothing written for bad input"
            );
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let o = run_in(dir.path(), &["run", "missing.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("missing.toml"));
    // A check option out of range: named with its value and what is allowed, before any work.
    let (dir, _) = temp_with("small.toml", SMALL);
    let cases: [(&str, &[&str], &str); 4] = [
        ("--perturbation", &["0", "-1e-7", "0.5", "NaN"], "(0, 0.01)"),
        ("--ensemble", &["7", "0", "5000"], "8..=4096"),
        ("--step-noise", &["-1e-7", "0.5", "NaN"], "[0, 0.01)"),
        ("--member-step-noise", &["-1e-7", "0.5", "NaN"], "[0, 0.01)"),
    ];
    for (flag, bads, allowed) in cases {
        for bad in bads {
            let arg = format!("{flag}={bad}");
            let o = run_in(dir.path(), &["check", "small.toml", &arg]);
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(2), "{arg}: {err}");
            assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
            assert!(err.contains(flag) && err.contains(allowed), "{arg}: {err}");
        }
    }
    // Step noise perturbs the calibrating reference: without --calibrate it would do nothing.
    let o = run_in(dir.path(), &["check", "small.toml", "--step-noise=1e-7"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    assert!(err.contains("--step-noise 1e-7 needs --calibrate"), "{err}");
}

#[test]
fn every_bundled_sweep_validates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let sweep = vibrosweep::sweep::Sweep::load(&path).unwrap_or_else(|e| panic!("{e}"));
            sweep.validate_all().unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 5, "bundled sweeps: {n}");
}

#[test]
fn metrics_command_lists_every_column_with_its_unit() {
    let o = bin().arg("metrics").output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    for (name, unit, _) in vibrosweep::metrics::METRIC_COLUMNS {
        assert!(
            out.lines().any(|l| l.starts_with(name) && l.contains(unit)),
            "{name}"
        );
    }
}

#[test]
fn readme_documents_every_metric_and_bundled_sweep() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    for (name, unit, _) in vibrosweep::metrics::METRIC_COLUMNS {
        let row = format!("| `{name}` | {unit} |");
        assert!(readme.contains(&row), "README lacks the metric row {row}");
    }
    for entry in std::fs::read_dir(root.join("sweeps")).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        assert!(
            readme.contains(&format!("`sweeps/{name}`")),
            "README lacks sweeps/{name}"
        );
    }
    let ci = std::fs::read_to_string(root.join(".ci/run")).unwrap();
    assert!(
        readme.contains("cargo test ") && ci.lines().any(|l| l.trim() == "cargo test"),
        "README and CI share the test command"
    );
}

/// The streaming path of a large sweep at a size CI affords: many batches, rows in order.
#[test]
fn a_sweep_of_many_batches_streams_every_row_in_order() {
    let text = r#"
[run]
settle_cycles = 1
measure_cycles = 1
steps_per_cycle = 8
[machine]
kind = "kinematic"
vibration_angle = 30.0
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.3
[material.friction]
static = 0.5
[[axis]]
key = "machine.amplitude"
linspace = [0.1e-3, 3e-3, 100]
[[axis]]
key = "drive.frequency"
linspace = [10.0, 100.0, 60]
"#;
    let (dir, _) = temp_with("many.toml", text);
    let o = run_in(dir.path(), &["run", "many.toml", "--out", "many.csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.path().join("many.csv")).unwrap();
    let ids: Vec<u64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(ids, (0..6000).collect::<Vec<u64>>());
}
