//! Ramp fixtures (MODEL.md section 8) shared by the reference's and the GPU's tests.

use vibrosweep::analysis::ramp::{self, WalkRows};
use vibrosweep::backend::Backend;
use vibrosweep::sweep::{Branch, Sweep};

use super::sweep;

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


/// Up and down branches of the linear machine on `be`: on the forced response within 0.5 %,
/// agreeing within 0.5 %, no jumps, no hysteresis.
pub fn linear_up_and_down(be: &mut dyn Backend) {
    let s = sweep(&linear_ramp(
        "linspace = [40.0, 60.0, 41]\nsettle_cycles = 60\nmeasure_cycles = 10",
    ));
    let rows = walk_rows(&s, be);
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

/// Small frequency steps of the settled linear machine on `be` measured at once: on the
/// response and no ring (amp_spread < 1 %); a start from rest rings.
pub fn no_kick_at_a_step(be: &mut dyn Backend) {
    // Settled at 49.99 Hz, then measured right after each 0.01 Hz step (no settling). The
    // steady response's phase moves by 0.004 rad per step (slope 1/zeta per unit of f/f0):
    // the transient that leaves is 0.4 % of the amplitude. A drive phase slip of a degree
    // would ring the resonant machine by 1.7 %; a start from rest by all of it.
    let s = sweep(&linear_ramp(
        "values = [49.99, 50.0, 50.01]\ndirection = \"up\"\nfirst_settle_cycles = 150\n\
         settle_cycles = 0\nmeasure_cycles = 20",
    ));
    let rows = walk_rows(&s, be);
    assert_eq!(rows.len(), 3);
    assert_linear(&rows, 0.005, false);
    for (step, m) in &rows[1..] {
        assert!(m.amp_spread < 0.01, "{} Hz: spread {}", step.value, m.amp_spread);
    }
    let fresh = sweep(&linear_ramp(
        "values = [50.0]\ndirection = \"up\"\nsettle_cycles = 0\nmeasure_cycles = 20",
    ));
    let cold = walk_rows(&fresh, be);
    assert!(cold[0].1.amp_spread > 0.5, "from rest: {:?}", cold[0].1.amp_spread);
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

/// The bundled `sweeps/afr.toml` cut to two forces and 42..47 Hz (the stick-hop transitions
/// of the lump), for comparing the backends.
pub fn loaded_ramp() -> Sweep {
    let text = std::fs::read_to_string(super::root().join("sweeps/afr.toml")).unwrap();
    let text = text
        .replace("values = [0.5, 1.0, 2.0, 4.0]", "values = [0.5, 1.0]")
        .replace("linspace = [40.0, 54.0, 57]", "linspace = [42.0, 47.0, 21]");
    assert!(text.contains("[0.5, 1.0]\n") && text.contains("[42.0, 47.0, 21]"));
    sweep(&text)
}

/// The loaded machine stuck to its lump resonates at 50 / sqrt(1.25) Hz (a linear machine
/// of mass 1.25 kg); with damping ratio zeta' = 0.03 / sqrt(1.25) of the loaded machine the
/// displacement peak lies at that times sqrt(1 - 2 zeta'^2).
pub fn loaded_peak_hz() -> f64 {
    let zeta = 0.03 / 1.25f64.sqrt();
    50.0 / 1.25f64.sqrt() * (1.0 - 2.0 * zeta * zeta).sqrt()
}

/// The value of the largest amplitude on a branch.
pub fn peak_of(rows: &WalkRows, branch: Branch) -> f64 {
    rows.iter()
        .filter(|(s, _)| s.branch == branch)
        .max_by(|a, b| ramp::amplitude(&a.1).total_cmp(&ramp::amplitude(&b.1)))
        .map(|(s, _)| s.value)
        .unwrap()
}

/// What the loaded machine's ramps must show on any backend: at 0.5 N the lump sticks
/// throughout, the branches agree (no findings) and peak at the stuck machine's resonance
/// within the 0.25 Hz grid; at 1 N every jump is a stick-hop regime change, mirrored on the
/// other branch (the same pair of values), and there is no hysteresis.
pub fn assert_loaded(walks: &[WalkRows]) {
    let (low, high) = (&walks[0], &walks[1]);
    assert!(low.iter().all(|(_, m)| m.regime == Some(vibrosweep::metrics::Regime::Stick)));
    assert_eq!(ramp::jumps(low), vec![]);
    assert_eq!(ramp::hysteresis(low), vec![]);
    for b in [Branch::Up, Branch::Down] {
        let p = peak_of(low, b);
        assert!((p - loaded_peak_hz()).abs() <= 0.125 + 1e-9, "{b:?} peak at {p} Hz");
    }
    let jumps = ramp::jumps(high);
    assert!(!jumps.is_empty(), "at 1 N the lump lifts off near resonance");
    for j in &jumps {
        let pair = [j.regime.0, j.regime.1];
        assert!(pair.contains(&"stick") && pair.contains(&"hop"), "{j:?}");
        let mirror = jumps
            .iter()
            .any(|k| k.branch != j.branch && k.from == j.to && k.to == j.from);
        assert!(mirror, "no mirror of {j:?} in {jumps:?}");
    }
    assert_eq!(ramp::hysteresis(high), vec![]);
}
