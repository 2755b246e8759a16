//! Ramps (MODEL.md section 8) on the reference: the state carried from value to value, the
//! drive phase continuous, and jumps and hysteresis as defined (their GPU twins: tests/gpu.rs).

use vibrosweep::CpuBackend;

use crate::common::ramp::{linear_up_and_down, no_kick_at_a_step};

fn cpu() -> CpuBackend {
    CpuBackend::new(Some(2)).unwrap()
}

#[test]
fn a_linear_machine_ramps_up_and_down_along_its_forced_response() {
    linear_up_and_down(&mut cpu());
}

#[test]
fn a_frequency_step_keeps_the_drive_phase_and_gives_no_kick() {
    no_kick_at_a_step(&mut cpu());
}

#[test]
fn the_loaded_machine_sticks_below_lift_off_and_jumps_to_hopping_above_it() {
    let s = crate::common::ramp::loaded_ramp();
    let walks = vibrosweep::analysis::ramp::run_range(&s, &mut cpu(), 0..2).unwrap();
    crate::common::ramp::assert_loaded(&walks);
}

#[test]
fn a_ramp_run_writes_its_rows_and_findings() {
    // The bundled sweep on the command line: one row per (force, frequency, branch), and the
    // findings in the side table and at the end of the run.
    let dir = tempfile::tempdir().unwrap();
    let sweep = crate::common::root().join("sweeps/afr.toml");
    let out = dir.path().join("afr.csv");
    let o = crate::common::run_in(
        dir.path(),
        &[
            "run",
            sweep.to_str().unwrap(),
            "--backend",
            "cpu",
            "--out",
            "afr.csv",
        ],
    );
    let err = crate::common::stderr(&o);
    assert!(o.status.success(), "{err}");
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &head[..4],
        &["instance", "drive.force", "drive.frequency", "branch"]
    );
    assert_eq!(head[4], "transport_speed");
    assert_eq!(lines.count(), 4 * 57 * 2);
    let jumps = std::fs::read_to_string(dir.path().join("afr.csv.jumps.csv")).unwrap();
    let found = jumps.lines().count() - 1;
    assert!(found > 0);
    assert!(
        err.contains(&format!("{found} jumps and hysteresis intervals")),
        "{err}"
    );
    assert!(err.contains("hysteresis interval drive.frequency"), "{err}");
    // Neither shards nor resumes.
    let o = crate::common::run_in(
        dir.path(),
        &[
            "run",
            sweep.to_str().unwrap(),
            "--backend",
            "cpu",
            "--shard",
            "1/2",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(crate::common::stderr(&o).contains("neither --shard nor --resume"));
}

#[test]
fn an_ac_electromagnet_keeps_its_supply_phase_across_a_step() {
    crate::common::ramp::ac_supply_keeps_its_phase(&mut cpu());
}

#[test]
fn a_kinematic_lump_ramp_finds_the_coexisting_hops() {
    let s = crate::common::sweep(crate::common::ramp::KINEMATIC_RAMP);
    let rows = crate::common::ramp::walk_rows(&s, &mut cpu());
    crate::common::ramp::assert_kinematic_hysteresis(&rows);
}

#[test]
fn bad_ramp_sections_are_refused_naming_the_key() {
    let load = |body: &str| {
        let text = crate::common::ramp::linear_ramp(body);
        vibrosweep::sweep::Sweep::from_toml(&text, std::path::Path::new("r.toml"))
            .unwrap_err()
            .to_string()
    };
    let lin = "linspace = [40.0, 60.0, 5]";
    for (body, want) in [
        (
            format!("{lin}\ndirection = \"sideways\"\nsettle_cycles = 10\nmeasure_cycles = 5"),
            "ramp.direction = \"sideways\"",
        ),
        (
            format!("{lin}\nsettle_cycles = 2.5\nmeasure_cycles = 5"),
            "ramp.settle_cycles = 2.5",
        ),
        (
            format!("{lin}\nsettle_cycles = 10\nmeasure_cycles = 0"),
            "ramp.measure_cycles = 0",
        ),
        (
            format!("values = [1.0]\n{lin}\nsettle_cycles = 10\nmeasure_cycles = 5"),
            "values and linspace given",
        ),
        (
            format!("{lin}\nspeed = 1\nsettle_cycles = 10\nmeasure_cycles = 5"),
            "speed",
        ),
        (
            format!("{lin}\nsettle_cycles = 10"),
            "measure_cycles: missing",
        ),
        (
            "values = [50.0, 50.0]\nsettle_cycles = 10\nmeasure_cycles = 5".to_string(),
            "given twice",
        ),
    ] {
        let err = load(&body);
        assert!(err.contains(want), "{body}: {err}");
    }
    let axis =
        crate::common::ramp::linear_ramp(&format!("{lin}\nsettle_cycles = 10\nmeasure_cycles = 5"))
            + "\n[[axis]]\nkey = \"drive.frequency\"\nvalues = [1.0]\n";
    let err = vibrosweep::sweep::Sweep::from_toml(&axis, std::path::Path::new("r.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("also swept by an [[axis]]"), "{err}");
}
