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
        assert!(
            rel < 0.005,
            "{} Hz: up {} down {}",
            u.0.value,
            u.1.amp_y,
            d.1.amp_y
        );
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
        assert!(
            m.amp_spread < 0.01,
            "{} Hz: spread {}",
            step.value,
            m.amp_spread
        );
    }
    let fresh = sweep(&linear_ramp(
        "values = [50.0]\ndirection = \"up\"\nsettle_cycles = 0\nmeasure_cycles = 20",
    ));
    let cold = walk_rows(&fresh, be);
    assert!(
        cold[0].1.amp_spread > 0.5,
        "from rest: {:?}",
        cold[0].1.amp_spread
    );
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
    assert!(low
        .iter()
        .all(|(_, m)| m.regime == Some(vibrosweep::metrics::Regime::Stick)));
    assert_eq!(ramp::jumps(low), vec![]);
    assert_eq!(ramp::hysteresis(low), vec![]);
    for b in [Branch::Up, Branch::Down] {
        let p = peak_of(low, b);
        assert!(
            (p - loaded_peak_hz()).abs() <= 0.125 + 1e-9,
            "{b:?} peak at {p} Hz"
        );
    }
    let jumps = ramp::jumps(high);
    assert!(
        !jumps.is_empty(),
        "at 1 N the lump lifts off near resonance"
    );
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

/// A one-mass machine on an `ac` electromagnet (the force pulses at 100 Hz from 50 Hz
/// mains), its voltage stepped by 0.05 % after an odd number of cycles.
pub const AC_RAMP: &str = r#"
[run]
steps_per_cycle = 400
[machine]
kind = "one_mass"
vibration_angle = 90.0
mass = 1.0
[machine.x]
natural_frequency = 110.0
damping_ratio = 0.05
[machine.y]
natural_frequency = 110.0
damping_ratio = 0.05
[drive]
kind = "electromagnetic"
supply = "ac"
frequency = 100.0
turns = 200.0
resistance = 2.0
pole_area = 1.0e-3
gap = 2.0e-3
[ramp]
key = "drive.voltage"
values = [20.0, 20.01, 20.02]
direction = "up"
first_settle_cycles = 61
settle_cycles = 0
measure_cycles = 21
"#;

/// The `ac` supply's sign after an odd number of cycles is carried (the flux negated with
/// it): measured at once after each step, the machine does not ring and keeps its amplitude
/// (a supply that restarted at +U0 against the carried flux would drive it through zero).
pub fn ac_supply_keeps_its_phase(be: &mut dyn Backend) {
    let rows = walk_rows(&sweep(AC_RAMP), be);
    let a0 = rows[0].1.amp_y;
    assert!(a0 > 1e-6, "{a0}");
    for (step, m) in &rows[1..] {
        assert!(
            m.amp_spread < 0.01,
            "{} V: spread {}",
            step.value,
            m.amp_spread
        );
        assert!(
            (m.amp_y - a0).abs() < 0.01 * a0,
            "{} V: {} vs {a0}",
            step.value,
            m.amp_y
        );
    }
}

/// A kinematic tray carrying a compliant lump, its amplitude ramped through lift-off and
/// hopping (the tray's velocity at each start changes with the amplitude). Two period-1 hops
/// coexist at 0.2-0.25 mm: going up the lump keeps a short flight (8 % of the cycle at
/// 0.2 mm), coming down from the long hops it keeps those (98 %), at a faster speed.
pub const KINEMATIC_RAMP: &str = r#"
[run]
dt = 2.0e-5
[machine]
kind = "kinematic"
vibration_angle = 30.0
[drive]
frequency = 50.0
[material]
mass = 1.0
layers = 1
contact = "compliant"
stiffness = 39478417.60435743
damping_ratio = 0.2155
[material.friction]
static = 0.6
sliding = 0.5
[ramp]
key = "machine.amplitude"
values = [0.1e-3, 0.2e-3, 0.25e-3, 0.3e-3, 0.35e-3]
settle_cycles = 40
measure_cycles = 10
"#;

/// Ramp rows of two backends compared as ordinary rows are: amplitude within 1 %, speed
/// within max(2 %, 0.5 mm/s), the same regime and period, and the same jumps; rows the
/// reference finds chaotic (aperiodic, unsettled) are skipped, and so are the jumps of a
/// walk that has any.
pub fn assert_same_rows(g: &[WalkRows], c: &[WalkRows]) {
    use vibrosweep::metrics::Regime;
    let mut robust = 0;
    for (gw, cw) in g.iter().zip(c) {
        let mut chaotic = false;
        for ((gs, gm), (cs, cm)) in gw.iter().zip(cw) {
            assert_eq!(gs, cs);
            if matches!(cm.regime, Some(Regime::Aperiodic | Regime::Unsettled)) {
                chaotic = true;
                continue;
            }
            robust += 1;
            let at = format!("{} {}", gs.value, gs.branch.as_str());
            let (a, b) = (ramp::amplitude(gm), ramp::amplitude(cm));
            assert!((a - b).abs() <= 0.01 * b, "{at}: amplitude gpu {a} cpu {b}");
            let (v, w) = (gm.transport_speed, cm.transport_speed);
            let speed_ok =
                (v.is_nan() && w.is_nan()) || (v - w).abs() <= (0.02 * w.abs()).max(5e-4);
            assert!(speed_ok, "{at}: speed gpu {v} cpu {w}");
            assert_eq!((gm.regime, gm.period), (cm.regime, cm.period), "{at}");
        }
        let key = |w: &WalkRows| {
            ramp::jumps(w)
                .iter()
                .map(|j| (j.branch, j.from, j.to))
                .collect::<Vec<_>>()
        };
        if !chaotic {
            assert_eq!(key(gw), key(cw));
        }
    }
    assert!(robust > 0, "no robust row to compare");
}

/// The kinematic ramp's coexisting hops: a hysteresis interval over 0.2 .. 0.25 mm.
pub fn assert_kinematic_hysteresis(rows: &WalkRows) {
    let h = ramp::hysteresis(rows);
    assert!(
        h.iter().any(|f| f.from <= 0.2e-3 && f.to >= 0.25e-3),
        "no hysteresis over 0.2 .. 0.25 mm: {h:?}"
    );
}
