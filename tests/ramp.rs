//! Ramps (MODEL.md section 8) on the reference: the state carried from value to value, the
//! drive phase continuous, and jumps and hysteresis as defined (their GPU twins: tests/gpu.rs).

use vibrosweep::analysis::ramp::{self, WalkRows};
use vibrosweep::backend::Backend;
use vibrosweep::sweep::{Branch, Sweep};
use vibrosweep::CpuBackend;

use crate::common::sweep;

/// A linear one-mass machine without material, ramped in frequency through its resonance.
pub fn linear_ramp(ramp: &str) -> String {
    format!(
        r#"
[run]
steps_per_cycle = 200
[machine]
kind = "one_mass"
vibration_angle = 90.0
mass = 1.0
[machine.x]
natural_frequency = 50.0
damping_ratio = 0.05
[machine.y]
natural_frequency = 50.0
damping_ratio = 0.05
[drive]
kind = "force"
force = 10.0
[ramp]
key = "drive.frequency"
{ramp}
"#
    )
}

/// The steady forced amplitude of the machine of [`linear_ramp`] at f Hz:
/// F / (k sqrt((1 - r^2)^2 + (2 zeta r)^2)).
pub fn linear_amplitude(f: f64) -> f64 {
    let (k, zeta, f0) = ((2.0 * std::f64::consts::PI * 50.0f64).powi(2), 0.05, 10.0);
    let r = f / 50.0;
    f0 / (k * ((1.0 - r * r).powi(2) + (2.0 * zeta * r).powi(2)).sqrt())
}

/// The rows of grid point 0 of a ramp sweep on a backend.
pub fn walk_rows(s: &Sweep, be: &mut dyn Backend) -> WalkRows {
    ramp::run_range(s, be, 0..1).unwrap().remove(0)
}

fn cpu() -> CpuBackend {
    CpuBackend::new(Some(2)).unwrap()
}

/// Check a linear machine's rows against the forced response within `tol` (relative), and
/// (`settled`) that each is period 1.
pub fn assert_linear(rows: &WalkRows, tol: f64, settled: bool) {
    for (step, m) in rows {
        let expect = linear_amplitude(step.value);
        let rel = (m.amp_y - expect).abs() / expect;
        assert!(
            rel < tol,
            "{} {} Hz: amp_y {} vs {expect} ({:.3} %)",
            step.branch.as_str(),
            step.value,
            m.amp_y,
            rel * 100.0
        );
        if settled {
            assert_eq!(m.period, 1, "{} Hz {}", step.value, step.branch.as_str());
        }
    }
}

#[test]
fn a_linear_machine_ramps_up_and_down_along_its_forced_response() {
    let s = sweep(&linear_ramp(
        "linspace = [40.0, 60.0, 41]\nsettle_cycles = 60\nmeasure_cycles = 10",
    ));
    let rows = walk_rows(&s, &mut cpu());
    assert_eq!(rows.len(), 82);
    assert_eq!(rows[0].0.branch, Branch::Up);
    assert_eq!((rows[40].0.value, rows[41].0.value), (60.0, 60.0));
    assert_eq!((rows[41].0.branch, rows[81].0.value), (Branch::Down, 40.0));
    assert_linear(&rows, 0.005, true);
    // Up and down agree within 0.5 % at every value: no false hysteresis, no jumps.
    for (u, d) in rows[..41].iter().zip(rows[41..].iter().rev()) {
        assert_eq!(u.0.value, d.0.value);
        let rel = (u.1.amp_y - d.1.amp_y).abs() / u.1.amp_y;
        assert!(rel < 0.005, "{} Hz: up {} down {}", u.0.value, u.1.amp_y, d.1.amp_y);
    }
    assert_eq!(ramp::jumps(&rows), vec![]);
    assert_eq!(ramp::hysteresis(&rows), vec![]);
}

#[test]
fn a_frequency_step_keeps_the_drive_phase_and_gives_no_kick() {
    // Settled at 49.99 Hz, then measured right after each 0.01 Hz step (no settling). The
    // steady response's phase moves by 0.004 rad per step (slope 1/zeta per unit of f/f0):
    // the transient that leaves is 0.4 % of the amplitude. A drive phase slip of a degree
    // would ring the resonant machine by 1.7 %; a start from rest by all of it.
    let s = sweep(&linear_ramp(
        "values = [49.99, 50.0, 50.01]\ndirection = \"up\"\nfirst_settle_cycles = 150\n\
         settle_cycles = 0\nmeasure_cycles = 20",
    ));
    let rows = walk_rows(&s, &mut cpu());
    assert_eq!(rows.len(), 3);
    assert_linear(&rows, 0.005, false);
    for (step, m) in &rows[1..] {
        assert!(m.amp_spread < 0.01, "{} Hz: spread {}", step.value, m.amp_spread);
    }
    let fresh = sweep(&linear_ramp(
        "values = [50.0]\ndirection = \"up\"\nsettle_cycles = 0\nmeasure_cycles = 20",
    ));
    let cold = walk_rows(&fresh, &mut cpu());
    assert!(cold[0].1.amp_spread > 0.5, "from rest: {:?}", cold[0].1.amp_spread);
}
