//! Basins (MODEL.md section 8) on the reference: coexisting attractors of a bouncing lump,
//! a stuck lump's single attractor, the members' initial states, the side table, and bad
//! `[basins]` input (their GPU twins: tests/gpu_basins.rs).

use std::path::Path;

use crate::common::{batch, bouncing_basins, one_flight_per_cycle_speed, run_in, stderr, sweep};
use vibrosweep::analysis::basins;
use vibrosweep::metrics::{Metrics, Regime};
use vibrosweep::sweep::Sweep;
use vibrosweep::CpuBackend;

fn with_basins(text: &str) -> (Sweep, Vec<Metrics>) {
    let s = sweep(text);
    let mut be = CpuBackend::new(None).unwrap();
    let rows = vibrosweep::analysis::run_batch(&mut be, &batch(&s), 0, &s.run).unwrap();
    (s, rows)
}

#[test]
fn a_bouncing_lump_has_a_chatter_and_lock_attractor_beside_a_one_flight_orbit() {
    let (s, rows) = with_basins(&bouncing_basins("[1.25]"));
    let r = &rows[0];
    let list = &r.attractor_list;
    assert_eq!(r.attractors, 2.0, "{list:?}");
    assert_eq!(list.len(), 2, "{list:?}");
    let shares: f64 = list.iter().map(|a| a.share).sum();
    assert!((shares - 1.0).abs() < 1e-12, "{list:?}");
    assert_eq!(list.iter().map(|a| a.states).sum::<u32>(), 32);
    // The faster one: one flight per cycle, at the closed-form speed.
    let (slow, fast) = if list[0].transport_speed < list[1].transport_speed {
        (&list[0], &list[1])
    } else {
        (&list[1], &list[0])
    };
    let v = one_flight_per_cycle_speed(0.5, 50.0, 30.0);
    assert!(
        (fast.transport_speed - v).abs() < 1e-6 * v,
        "{} vs {v}",
        fast.transport_speed
    );
    assert_eq!((fast.period, fast.regime), (1, Some(Regime::Hop)));
    // The slower one is the chatter-and-lock of the lump's own run, about half as fast.
    assert!(r.impacts_per_cycle > 3.0, "no chatter: {r:?}");
    assert!((r.transport_speed - slow.transport_speed).abs() < 1e-6);
    let ratio = fast.transport_speed / slow.transport_speed;
    assert!((1.7..2.2).contains(&ratio), "speed ratio {ratio}");
    eprintln!(
        "basins at throw 1.25: chatter {:.5} m/s share {}, one flight {:.5} m/s share {}",
        slow.transport_speed, slow.share, fast.transport_speed, fast.share
    );
    // The row names the largest basin.
    assert_eq!(
        (r.basin_speed, r.basin_share),
        (list[0].transport_speed, list[0].share)
    );
    assert!(list[0].states >= list[1].states);
    // Deterministic: the same rows again, and in another batch position the same draws.
    let mut be = CpuBackend::new(None).unwrap();
    let again = vibrosweep::analysis::run_batch(&mut be, &batch(&s), 0, &s.run).unwrap();
    assert_eq!(format!("{again:?}"), format!("{rows:?}"));
}

#[test]
fn a_stuck_lump_has_one_attractor_of_every_state() {
    let (_, rows) = with_basins(&bouncing_basins("[0.5]"));
    let r = &rows[0];
    assert_eq!((r.attractors, r.basin_share), (1.0, 1.0), "{r:?}");
    let a = &r.attractor_list[..];
    assert_eq!(a.len(), 1);
    assert_eq!((a[0].states, a[0].regime), (32, Some(Regime::Stick)));
    assert!(a[0].transport_speed.abs() < 1e-9, "{a:?}");
}

#[test]
fn members_start_inside_the_ranges_of_the_model() {
    let s = sweep(&bouncing_basins("[1.25]"));
    let b = batch(&s);
    let inst = b[0].0;
    let a_ref = basins::known_amplitude(&inst).unwrap();
    let (ax, ay) = inst.kinematic_amplitude().unwrap();
    assert_eq!(a_ref, ax.max(ay));
    let v = a_ref * inst.omega;
    let (members, counts) = basins::members(&b, &[Some(a_ref)], 7, &s.run.basins);
    assert_eq!(counts, [32]);
    let mut heights = Vec::new();
    for (m, t) in &members {
        let ini = m.initial;
        let h = ini.drop_height.unwrap();
        assert!((0.0..=4.0 * a_ref).contains(&h), "{ini:?}");
        for w in [ini.velocity_u.unwrap(), ini.velocity_w.unwrap()] {
            assert!(w.abs() <= v, "{ini:?}");
        }
        assert_eq!(*t, b[0].1);
        heights.push(h);
    }
    // Spread over the range, and seeded by instance index and seed.
    let lo = heights.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = heights.iter().copied().fold(0.0, f64::max);
    assert!(lo < a_ref && hi > 3.0 * a_ref, "{lo} {hi}");
    let (same, _) = basins::members(&b, &[Some(a_ref)], 7, &s.run.basins);
    assert_eq!(same, members);
    let (other, _) = basins::members(&b, &[Some(a_ref)], 8, &s.run.basins);
    assert_ne!(other[0].0.initial, members[0].0.initial);
    let reseeded = basins::BasinSpec {
        seed: 2,
        ..s.run.basins
    };
    let (other, _) = basins::members(&b, &[Some(a_ref)], 7, &reseeded);
    assert_ne!(other[0].0.initial, members[0].0.initial);
}

#[test]
fn a_machine_with_dynamics_draws_its_members_from_its_own_amplitude() {
    let text = r#"
[run]
settle_time = 0.4
measure_time = 0.2
steps_per_cycle = 200
[machine]
kind = "one_mass"
vibration_angle = 60.0
mass = 1.0
[machine.x]
natural_frequency = 50.0
damping_ratio = 0.05
[machine.y]
natural_frequency = 50.0
damping_ratio = 0.05
[drive]
kind = "force"
frequency = 45.0
force = 2.0
[material]
mass = 0.25
contact = "rigid"
restitution = 0.0
[material.friction]
static = 0.5
sliding = 0.4
[basins]
states = 4
"#;
    let (s, rows) = with_basins(text);
    let r = &rows[0];
    // A_ref is the machine's own amplitude: no member before its run.
    let inst = batch(&s)[0].0;
    assert_eq!(basins::known_amplitude(&inst), None);
    assert_eq!(basins::amplitude(&inst, r), Some(r.amp_x.max(r.amp_y)));
    // Here (throw number 1.27, slow aperiodic hopping) every state ends on the lump's own motion.
    assert_eq!((r.attractors, r.basin_share), (1.0, 1.0), "{r:?}");
    let tol = vibrosweep::metrics::speed_tolerance(r.transport_speed);
    assert!((r.basin_speed - r.transport_speed).abs() <= tol, "{r:?}");
    // With an ensemble too: both analyses fill their columns.
    let both = text.replace(
        "steps_per_cycle = 200",
        "steps_per_cycle = 200\nensemble = 2",
    );
    let (_, rows) = with_basins(&both);
    assert!(
        rows[0].sensitive.is_finite() && rows[0].attractors == 1.0,
        "{:?}",
        rows[0]
    );
}

#[test]
fn the_attractor_side_table_has_a_row_per_attractor_per_point() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("b.toml"), bouncing_basins("[0.5, 1.25]")).unwrap();
    let o = run_in(
        dir.path(),
        &["run", "b.toml", "--backend", "cpu", "--out", "b.csv"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.path().join("b.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let at = header
        .iter()
        .position(|c| *c == "attractors")
        .expect("attractors");
    assert_eq!(
        header[at..at + 3],
        ["attractors", "basin_speed", "basin_share"]
    );
    let side = std::fs::read_to_string(dir.path().join("b.csv.attractors.csv")).unwrap();
    let mut lines = side.lines();
    assert_eq!(
        lines.next().unwrap(),
        "instance,attractor,states,share,transport_speed,period,regime,amp_x_cycle,amp_y_cycle"
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let attractors: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(at).unwrap().parse().unwrap())
        .collect();
    assert_eq!(attractors, [1.0, 2.0]);
    for (i, n) in attractors.iter().enumerate() {
        let mine: Vec<&Vec<&str>> = rows.iter().filter(|r| r[0] == i.to_string()).collect();
        assert_eq!(mine.len() as f64, *n, "{side}");
        let share: f64 = mine.iter().map(|r| r[3].parse::<f64>().unwrap()).sum();
        assert!((share - 1.0).abs() < 1e-12, "{side}");
    }
}

/// BASE with `[basins]` as given, refused at load with a one-line message naming the file,
/// the key and the value.
fn refused(table: &str, needles: &[&str]) {
    let text = bouncing_basins("[1.25]").replace("[basins]\nstates = 32\nseed = 1\n", table);
    match Sweep::from_toml(&text, Path::new("bad_basins.toml")) {
        Ok(_) => panic!("accepted: {table}"),
        Err(e) => {
            assert!(e.is_bad_input(), "{e}");
            let msg = e.to_string();
            assert!(!msg.contains('\n'), "more than one line: {msg}");
            assert!(msg.contains("bad_basins.toml"), "{msg}");
            for n in needles {
                assert!(msg.contains(n), "{n:?} missing from: {msg}");
            }
        }
    }
}

#[test]
fn bad_basins_input_is_refused_in_one_line() {
    let range = "1..=4096";
    refused("[basins]\nstates = 0\n", &["basins.states = 0", range]);
    refused("[basins]\nstates = -3\n", &["basins.states = -3", range]);
    refused(
        "[basins]\nstates = 2.5\n",
        &["basins.states = 2.5", "whole number"],
    );
    refused(
        "[basins]\nstates = 5000\n",
        &["basins.states = 5000", range],
    );
    refused("[basins]\nstates = \"many\"\n", &["basins.states", "many"]);
    refused("[basins]\nseed = 3\n", &["basins.states: missing"]);
    refused(
        "[basins]\nstates = 8\nstate = 8\n",
        &["basins.state", "unknown key", "states"],
    );
    refused(
        "[basins]\nstates = 8\nseed = -1\n",
        &["basins.seed = -1", "whole number"],
    );
    refused("[basins]\nstates = 8\nseed = 0.5\n", &["basins.seed = 0.5"]);
}

#[test]
fn check_compares_the_basin_columns() {
    use vibrosweep::check::{check_sweep, point_mismatches, CheckOptions, RowScales, Tolerances};
    let s = sweep(&bouncing_basins("[0.5, 1.25]"));
    let (mut a, mut r) = (
        CpuBackend::new(None).unwrap(),
        CpuBackend::new(None).unwrap(),
    );
    let opts = CheckOptions {
        sample: 2,
        ensemble: 8,
        ..Default::default()
    };
    let rep = check_sweep(&s, &mut a, &mut r, &opts).unwrap();
    assert!(rep.passed(), "{:?}", rep.failed_verdicts());
    let got: Vec<(f64, f64)> = rep
        .instances
        .iter()
        .map(|i| (i.gpu.attractors, i.reference.attractors))
        .collect();
    assert_eq!(got, [(1.0, 1.0), (2.0, 2.0)]);
    // The rules: attractors equal, the share within 1/N + 3 sqrt(2 p (1 - p) / N).
    let b = batch(&s);
    let row = &rep.instances[1].reference;
    let sc = RowScales::of(&b[1].0, &b[1].1);
    let tol = Tolerances::default();
    let names = |m: &Metrics| -> Vec<&str> {
        point_mismatches(m, row, &tol, &sc)
            .iter()
            .map(|x| x.metric)
            .collect()
    };
    assert!(names(row).is_empty());
    let p = row.basin_share;
    let allowed = vibrosweep::check::share_tolerance(p, 32);
    assert!((1.0 / 32.0 + 3.0 * (2.0 * p * (1.0 - p) / 32.0).sqrt() - allowed).abs() < 1e-15);
    let mut off = row.clone();
    off.attractors = 3.0;
    off.basin_share = p - 1.05 * allowed;
    assert_eq!(names(&off), ["attractors", "basin_share"]);
    off.attractors = 2.0;
    off.basin_share = p - 0.95 * allowed;
    off.basin_speed *= 1.5;
    assert_eq!(names(&off), ["basin_speed"]);
}

#[test]
fn a_run_with_basins_is_not_resumed() {
    use std::process::Stdio;
    use vibrosweep::output::RunMeta;
    let dir = tempfile::tempdir().unwrap();
    let values = format!(
        "{:?}",
        (0..24).map(|k| 1.0 + 0.02 * k as f64).collect::<Vec<_>>()
    );
    std::fs::write(dir.path().join("b.toml"), bouncing_basins(&values)).unwrap();
    let out = dir.path().join("b.csv");
    let mut child = crate::common::bin()
        .current_dir(dir.path())
        .args([
            "run",
            "b.toml",
            "--backend",
            "cpu",
            "--out",
            "b.csv",
            "--batch",
            "1",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    while RunMeta::read(&out)
        .ok()
        .flatten()
        .is_none_or(|m| m.completed == 0)
    {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let code = child.wait().unwrap().code();
    let o = run_in(
        dir.path(),
        &[
            "run",
            "b.toml",
            "--backend",
            "cpu",
            "--out",
            "b.csv",
            "--resume",
        ],
    );
    let e = stderr(&o);
    if code == Some(130) {
        assert_eq!(o.status.code(), Some(2), "{e}");
        assert!(
            e.lines()
                .any(|l| l.contains("[basins] states = 32") && l.contains("--force")),
            "{e}"
        );
    } else {
        // It finished before the signal: nothing left to resume.
        assert!(e.contains("already complete"), "{e}");
    }
}

#[test]
fn validate_counts_the_basin_states_in_the_work() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("b.toml"), bouncing_basins("[1.25]")).unwrap();
    let o = run_in(dir.path(), &["validate", "b.toml", "--backend", "cpu"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.contains("runs:           33 per instance"), "{out}");
}
