//! The command line end to end: run, validate, trace, and bad input (exit code 2, one line).

use std::path::Path;

use crate::common::{bin, run_in, stderr, temp_with, SMALL};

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

/// Every sweep file in `dir` (`.toml`) loads and validates; returns how many.
fn validate_every_sweep_in(dir: &Path) -> usize {
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let sweep = vibrosweep::sweep::Sweep::load(&path).unwrap_or_else(|e| panic!("{e}"));
            sweep.validate_all().unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    n
}

#[test]
fn every_bundled_sweep_validates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps");
    let n = validate_every_sweep_in(&dir);
    assert!(n >= 5, "bundled sweeps: {n}");
}

/// sweeps/paper/: one sweep per figure of the paper (docs/paper-figures.md), each naming its
/// figure in its first line; validated only (running them all takes a minute).
#[test]
fn every_paper_figure_sweep_validates_and_names_its_figure() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/paper");
    let n = validate_every_sweep_in(&dir);
    assert!(n >= 12, "paper sweeps: {n}");
    let doc = std::fs::read_to_string(dir.join("../../docs/paper-figures.md")).unwrap();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(dir.join(&name)).unwrap();
        assert!(
            text.starts_with("# Fig"),
            "{name} does not declare its figure"
        );
        assert!(
            doc.contains(&format!("sweeps/paper/{name}")),
            "docs/paper-figures.md lacks {name}"
        );
    }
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
    let level = vibrosweep::metrics::LEVEL_COLUMN;
    for (name, unit, _) in vibrosweep::metrics::METRIC_COLUMNS.iter().chain([&level]) {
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

/// Every number in a CPU results CSV is the shortest text of its f64 (exponent form where
/// shorter), and the run's summary counts rows per regime and per flag.
#[test]
fn run_writes_shortest_numbers_and_counts_regimes_and_flags() {
    let (dir, _) = temp_with("small.toml", SMALL);
    let o = run_in(dir.path(), &["run", "small.toml", "--out", "s.csv"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    let csv = std::fs::read_to_string(dir.path().join("s.csv")).unwrap();
    let mut regimes = std::collections::BTreeMap::<String, u64>::new();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let regime_col = header.iter().position(|h| *h == "regime").unwrap();
    for line in csv.lines().skip(1) {
        for (k, cell) in line.split(',').enumerate() {
            if k == regime_col {
                *regimes.entry(cell.to_string()).or_default() += 1;
            }
            if let Ok(v) = cell.parse::<f64>() {
                if !v.is_nan() {
                    let shortest = vibrosweep::output::csv_sink::format_real(v);
                    assert_eq!(cell, shortest, "{} not in its shortest form", header[k]);
                }
            }
        }
    }
    let summary = err
        .lines()
        .find(|l| l.contains("rows per regime"))
        .unwrap_or_else(|| panic!("no regime line in {err}"));
    for (r, n) in &regimes {
        assert!(
            summary.contains(&format!("{r} {n}")),
            "{r} {n} in {summary}"
        );
    }
    for flag in [
        "gap_closed 0",
        "nonfinite 0",
        "unresolved_contact 0",
        "painleve 0",
    ] {
        assert!(summary.contains(flag), "{flag} in {summary}");
    }
}

/// validate warns (never refuses) when the window is too short for the period search and when
/// settling is short against the machine's slowest decay; large numbers come in human units.
#[test]
fn validate_warns_about_short_windows_and_settling_and_speaks_human_units() {
    let (dir, _) = temp_with("small.toml", SMALL);
    let o = run_in(dir.path(), &["validate", "small.toml", "--backend", "cpu"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    // 5 measured cycles: period p needs 2p + 1, so 2 is the largest.
    assert!(
        out.lines()
            .any(|l| l.contains("warning") && l.contains("largest period it can find is 2")),
        "{out}"
    );
    let one_mass = r#"
[run]
settle_time = 0.1
measure_cycles = 40
steps_per_cycle = 100
[machine]
kind = "one_mass"
mass = 1.0
vibration_angle = 30.0
[machine.x]
natural_frequency = 50.0
damping_ratio = 0.02
[machine.y]
natural_frequency = 50.0
damping_ratio = 0.02
[drive]
kind = "force"
frequency = 45.0
force = 5.0
"#;
    let (dir, _) = temp_with("om.toml", one_mass);
    let o = run_in(dir.path(), &["validate", "om.toml"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    // tau = 1/(zeta omega_n) = 1/(0.02 * 2 pi 50) = 0.159 s; 9.2 tau = 1.47 s > 0.1 s.
    let w = out
        .lines()
        .find(|l| l.contains("warning") && l.contains("run.settle_time"))
        .unwrap_or_else(|| panic!("no settling warning in {out}"));
    assert!(w.contains("0.159") && w.contains("1.47"), "{w}");
    assert!(
        !out.contains("largest period"),
        "40 cycles are enough: {out}"
    );
    // 1e5 steps per cycle for 1e6 cycles: 1e11 steps, hours of work.
    let long = SMALL
        .replace("measure_cycles = 5", "measure_cycles = 1000000")
        .replace("steps_per_cycle = 100", "steps_per_cycle = 100000");
    let (dir, _) = temp_with("long.toml", &long);
    let o = run_in(dir.path(), &["validate", "long.toml"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    let steps = out.lines().find(|l| l.contains("steps:")).unwrap();
    assert!(
        steps.contains("billion (") && steps.contains(','),
        "{steps}"
    );
    let work = out.lines().find(|l| l.contains("work:")).unwrap();
    assert!(
        [" h (", " d (", " min ("].iter().any(|u| work.contains(u)),
        "{work}"
    );
}

/// An axis of material.mass through 0 makes empty-tray instances; the other material keys
/// do not apply to them.
#[test]
fn a_mass_axis_through_zero_runs_empty_trays() {
    let text = SMALL.replace(
        "[[axis]]\nkey = \"drive.frequency\"\nvalues = [25.0, 50.0]",
        "[[axis]]\nkey = \"material.mass\"\nvalues = [0.0, 1.0]",
    );
    assert!(text.contains("material.mass"));
    let (dir, _) = temp_with("m0.toml", &text);
    let o = run_in(dir.path(), &["run", "m0.toml", "--out", "m0.csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.path().join("m0.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 6);
    for r in &rows {
        // instance, amplitude, mass, transport_speed
        assert_eq!(r[3] == "NaN", r[2] == "0", "{r:?}");
    }
}

/// Flags out of range: exit code 2 and one line naming the flag, the value and what is allowed.
#[test]
fn zero_threads_and_zero_every_are_refused() {
    let (dir, _) = temp_with("small.toml", SMALL);
    for args in [
        &["run", "small.toml", "--threads", "0"][..],
        &["validate", "small.toml", "--threads", "0"],
        &["check", "small.toml", "--threads", "0"],
        &["trace", "small.toml", "--instance", "0", "--every", "0"],
    ] {
        let o = run_in(dir.path(), args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        let flag = args[args.len() - 2];
        assert!(
            err.contains(&format!("{flag} 0")) && err.contains(">= 1"),
            "{args:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    assert!(!dir.path().join("out/small.csv").exists());
}

/// The trace's units are in --help, its window column turns 1 at the settling time, and a
/// reader that stops early (`| head`) ends it quietly with exit code 0.
#[test]
fn trace_lists_units_marks_the_window_and_ends_quietly_on_a_closed_pipe() {
    let o = bin().args(["trace", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&o.stdout);
    for (name, unit, _, _) in vibrosweep::output::trace::TRACE_COLUMNS {
        assert!(
            help.lines()
                .any(|l| l.trim_start().starts_with(name) && l.contains(unit)),
            "{name} {unit} in {help}"
        );
    }
    let (dir, _) = temp_with("small.toml", SMALL);
    let o = run_in(
        dir.path(),
        &["trace", "small.toml", "--instance", "3", "--out", "t.csv"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.path().join("t.csv")).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let (t_col, w_col) = (0, header.iter().position(|h| *h == "window").unwrap());
    // Instance 3 runs at 50 Hz: 5 settling cycles = 0.1 s.
    for line in text.lines().skip(1) {
        let cells: Vec<&str> = line.split(',').collect();
        let t: f64 = cells[t_col].parse().unwrap();
        let want = if t >= 0.1 - 1e-12 { "1" } else { "0" };
        if (t - 0.1).abs() > 1e-9 {
            assert_eq!(cells[w_col], want, "t = {t}");
        }
    }
    let mut child = bin()
        .current_dir(dir.path())
        .args(["trace", "small.toml", "--instance", "3"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = child.stdout.take().unwrap();
    let mut first = [0u8; 64];
    std::io::Read::read_exact(&mut stdout, &mut first).unwrap();
    drop(stdout);
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).trim().is_empty(), "not quiet: {}", stderr(&o));
}

/// The rows of a CSV file as a header and records (no quoting in these files).
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

/// The trace's `event` column (MODEL.md section 4's impact rule). On period-1 orbits of
/// kinematic.toml (#8, #12, #52: one plastic landing per cycle, impacts_per_cycle exactly 1 in
/// the run's CSV) the impacts marked between the first and the last cycle boundary of the
/// window, the whole cycles `impacts_per_cycle` counts over, are impacts_per_cycle times those
/// cycles, and window_start and window_end appear once each, at the window's ends. A compliant
/// lump that hops (bench.toml #183) lands with touchdown+impact and lifts off; with --every,
/// every event row is kept.
#[test]
fn trace_marks_touchdowns_impacts_lift_offs_and_the_window() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let sweep = root.join("sweeps/kinematic.toml");
    let run_csv = dir.path().join("k.csv");
    let o = bin()
        .args(["run", sweep.to_str().unwrap(), "--backend", "cpu", "--out"])
        .arg(&run_csv)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let (head, rows) = read_csv(&run_csv);
    let col = |name: &str| head.iter().position(|h| h == name).unwrap();
    let trace = |sweep: &Path, i: u64, every: u64| {
        let out = dir.path().join(format!("t{i}_{every}.csv"));
        let o = bin()
            .args([
                "trace",
                sweep.to_str().unwrap(),
                "--instance",
                &i.to_string(),
            ])
            .args(["--every", &every.to_string(), "--force", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        read_csv(&out)
    };
    for i in [8u64, 12, 52] {
        let row = &rows[i as usize];
        let ipc: f64 = row[col("impacts_per_cycle")].parse().unwrap();
        let f: f64 = row[col("drive.frequency")].parse().unwrap();
        assert_eq!(
            (ipc, row[col("period")].as_str()),
            (1.0, "1"),
            "#{i}: a period-1 orbit"
        );
        let (th, tr) = trace(&sweep, i, 1);
        let (t_col, e_col) = (0, th.iter().position(|h| h == "event").unwrap());
        let marked = |name: &str| -> Vec<f64> {
            tr.iter()
                .filter(|r| r[e_col].split('+').any(|e| e == name))
                .map(|r| r[t_col].parse().unwrap())
                .collect()
        };
        let (start, end) = (marked("window_start"), marked("window_end"));
        assert_eq!((start.len(), end.len()), (1, 1), "#{i}: window marks");
        // 40 settling and 40 measured cycles: both ends of the window are cycle boundaries.
        let (first, last) = ((start[0] * f).round(), (end[0] * f).round());
        assert!((start[0] * f - first).abs() < 1e-9 && (end[0] * f - last).abs() < 1e-9);
        assert_eq!((first, last), (40.0, 80.0), "#{i}");
        let inside = marked("impact")
            .into_iter()
            .filter(|&t| t > start[0] && t <= end[0])
            .count();
        assert_eq!(
            inside as f64,
            ipc * (last - first),
            "#{i}: impacts in the window"
        );
        // Every impact is a touchdown here (plastic landings: no chatter cut off).
        for r in &tr {
            if r[e_col].contains("impact") {
                assert!(r[e_col].starts_with("touchdown+impact"), "{}", r[e_col]);
            }
        }
        // With --every 1000 the event rows are all kept.
        let (_, sparse) = trace(&sweep, i, 1000);
        let events = |rows: &[Vec<String>]| -> Vec<String> {
            rows.iter()
                .filter(|r| !r[e_col].is_empty())
                .map(|r| format!("{} {}", r[t_col], r[e_col]))
                .collect()
        };
        assert_eq!(events(&sparse), events(&tr), "#{i}: --every keeps events");
        assert!(sparse.len() < tr.len() / 10);
    }
    let (bh, br) = trace(&root.join("sweeps/bench.toml"), 183, 10);
    let e_col = bh.iter().position(|h| h == "event").unwrap();
    let count = |name: &str| br.iter().filter(|r| r[e_col] == name).count();
    assert!(count("touchdown+impact") > 10, "compliant landings");
    assert!(count("lift_off") > 10, "compliant lift-offs");
}

/// `check --sample 0` would check nothing and pass: it is refused (exit 2, one line).
#[test]
fn check_refuses_an_empty_sample() {
    let (dir, _) = temp_with("small.toml", SMALL);
    let o = run_in(
        dir.path(),
        &["check", "small.toml", "--sample", "0", "--backend", "cpu"],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("--sample 0"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

/// `VIBROSWEEP_PROFILE=1` adds one line of stage times to a run's summary (the stages the
/// backend went through, each in seconds and per instance), and changes no row.
#[test]
fn a_profiled_run_says_where_its_time_went_and_writes_the_same_rows() {
    let (dir, _) = temp_with("small.toml", SMALL);
    let plain = run_in(dir.path(), &["run", "small.toml", "--out", "plain.csv"]);
    assert!(plain.status.success(), "{}", stderr(&plain));
    assert!(!stderr(&plain).contains("profile"), "{}", stderr(&plain));
    let profiled = bin()
        .current_dir(dir.path())
        .env("VIBROSWEEP_PROFILE", "1")
        .args(["run", "small.toml", "--out", "profiled.csv"])
        .output()
        .unwrap();
    let e = stderr(&profiled);
    assert!(profiled.status.success(), "{e}");
    let line = e
        .lines()
        .find(|l| l.starts_with("vibrosweep: profile (wall, us per instance): "))
        .unwrap_or_else(|| panic!("no profile line in: {e}"));
    for stage in ["decode grid ", "rows ", "commit "] {
        assert!(line.contains(stage), "{stage:?} not in {line}");
    }
    let read = |f: &str| std::fs::read(dir.path().join(f)).unwrap();
    assert_eq!(read("plain.csv"), read("profiled.csv"));
}
