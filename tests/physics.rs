//! The f64 reference against analytic values and the paper's cases (MODEL.md section 7).

use std::path::Path;

use vibrosweep::cpu::dynamics::{vw, w, PHI, U, VU};
use vibrosweep::cpu::{simulate, simulate_observed, Observer, Sample};
use vibrosweep::metrics::Metrics;
use vibrosweep::sweep::Sweep;

use crate::common::sweep;

pub(crate) fn metrics(s: &Sweep, i: u64) -> Metrics {
    let (inst, timing) = s.instance(i).unwrap_or_else(|e| panic!("{e}"));
    simulate(&inst, &timing)
}

/// One recorded sample of a trace.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Row {
    pub t: f64,
    pub y: f64,
    pub vy: f64,
    pub ay: f64,
    pub u: f64,
    pub vu: f64,
    pub w0: f64,
    pub vw0: f64,
    pub phi: f64,
}

#[derive(Default)]
struct Recorder(Vec<Row>);
impl Observer for Recorder {
    fn sample(&mut self, p: &Sample<'_>) {
        let k = p.ctx.k;
        self.0.push(Row {
            t: p.t,
            y: p.aux.y,
            vy: p.aux.vy,
            ay: p.aux.ay,
            u: if k > 0 { p.s[U] } else { f64::NAN },
            vu: if k > 0 { p.s[VU] } else { f64::NAN },
            w0: if k > 0 { p.s[w(0)] } else { f64::NAN },
            vw0: if k > 0 { p.s[vw(0)] } else { f64::NAN },
            phi: p.s[PHI],
        });
    }
}

pub(crate) fn trace(s: &Sweep, i: u64) -> (Metrics, Vec<Row>) {
    let (inst, timing) = s.instance(i).unwrap();
    let mut rec = Recorder::default();
    let m = simulate_observed(&inst, &timing, &mut rec);
    (m, rec.0)
}

/// Phase (rad) of a signal sampled at rows, against sin(omega t), over t >= t0.
fn phase_of(rows: &[Row], omega: f64, t0: f64, f: impl Fn(&Row) -> f64) -> f64 {
    let (mut a, mut b) = (0.0, 0.0);
    for pair in rows.windows(2) {
        let (r0, r1) = (&pair[0], &pair[1]);
        if r0.t < t0 || r1.t <= r0.t {
            continue;
        }
        let dt = r1.t - r0.t;
        let tm = 0.5 * (r0.t + r1.t);
        let v = 0.5 * (f(r0) + f(r1));
        a += v * (omega * tm).sin() * dt;
        b += v * (omega * tm).cos() * dt;
    }
    b.atan2(a)
}

fn wrap_deg(d: f64) -> f64 {
    (d + 540.0).rem_euclid(360.0) - 180.0
}

const ONE_MASS_EMPTY: &str = r#"
[run]
settle_time = 1.0
measure_time = 0.5
steps_per_cycle = 400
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
[[axis]]
key = "drive.frequency"
values = [10.0, 30.0, 50.0, 70.0, 100.0]
"#;

#[test]
fn one_mass_forced_amplitude_matches_the_linear_response() {
    let s = sweep(ONE_MASS_EMPTY);
    let (m, c, zeta, f0) = (
        1.0f64,
        (2.0 * std::f64::consts::PI * 50.0f64).powi(2),
        0.05,
        10.0,
    );
    let w0 = (c / m).sqrt();
    let h = zeta * w0; // n / (2m)
    for (i, f) in [10.0f64, 30.0, 50.0, 70.0, 100.0].iter().enumerate() {
        let w = 2.0 * std::f64::consts::PI * f;
        let expect = f0 / (m * ((w0 * w0 - w * w).powi(2) + (2.0 * h * w).powi(2)).sqrt());
        let got = metrics(&s, i as u64);
        let rel = (got.amp_y - expect).abs() / expect;
        assert!(
            rel < 0.005,
            "f = {f} Hz: amp_y {} vs {expect} ({:.3} %)",
            got.amp_y,
            rel * 100.0
        );
        assert!(
            got.amp_x < 1e-12 * got.amp_y,
            "beta = 90 deg moves x: {}",
            got.amp_x
        );
        assert_eq!(
            got.period, 1,
            "a linear forced oscillator is period-1 at {f} Hz"
        );
        assert!(
            got.energy_residual.abs() < 1e-3,
            "energy residual {} at {f} Hz",
            got.energy_residual
        );
    }
}

#[test]
fn displacement_velocity_acceleration_are_90_degrees_apart() {
    let s = sweep(ONE_MASS_EMPTY);
    for i in 0..5u64 {
        let (_, rows) = trace(&s, i);
        let f = [10.0, 30.0, 50.0, 70.0, 100.0][i as usize];
        let omega = 2.0 * std::f64::consts::PI * f;
        let py = phase_of(&rows, omega, 1.0, |r| r.y).to_degrees();
        let pv = phase_of(&rows, omega, 1.0, |r| r.vy).to_degrees();
        let pa = phase_of(&rows, omega, 1.0, |r| r.ay).to_degrees();
        let d1 = wrap_deg(pv - py);
        let d2 = wrap_deg(pa - pv);
        assert!((d1 - 90.0).abs() < 0.5, "{f} Hz: y' leads y by {d1} deg");
        assert!((d2 - 90.0).abs() < 0.5, "{f} Hz: y'' leads y' by {d2} deg");
    }
}

fn vertical_kinematic(contact: &str) -> String {
    format!(
        r#"
[run]
settle_cycles = 20
measure_cycles = 20
steps_per_cycle = 400
[machine]
kind = "kinematic"
vibration_angle = 90.0
[drive]
frequency = 50.0
[material]
mass = 1.0
{contact}
[material.friction]
static = 0.5
sliding = 0.4
[[axis]]
key = "machine.throw_number"
values = [0.98, 1.02]
"#
    )
}

#[test]
fn lift_off_starts_at_throw_number_one() {
    for contact in [
        "contact = \"rigid\"\nrestitution = 0.0",
        "contact = \"compliant\"\nstiffness = 1.0e7\ndamping_ratio = 0.5",
    ] {
        let s = sweep(&vertical_kinematic(contact));
        let below = metrics(&s, 0);
        let above = metrics(&s, 1);
        assert_eq!(
            below.flight, 0.0,
            "{contact}: flight at throw 0.98: {below:?}"
        );
        assert!(
            above.flight > 0.01,
            "{contact}: no flight at throw 1.02: {above:?}"
        );
        assert!(
            (below.throw_number - 0.98).abs() < 1e-3,
            "throw {}",
            below.throw_number
        );
        assert!(
            above.impacts_per_cycle > 0.5,
            "{contact}: impacts {}",
            above.impacts_per_cycle
        );
    }
}

fn drop_sweep(e: f64) -> String {
    crate::common::drop_on_still_tray(0.0, 0.4, e, 0.003)
}

/// Apex heights of the bottom layer above the tray between impacts.
fn apexes(rows: &[Row]) -> Vec<f64> {
    let mut out = Vec::new();
    let h: Vec<f64> = rows.iter().map(|r| r.w0 - r.y).collect();
    for i in 1..h.len() - 1 {
        if h[i] > 1e-9 && h[i] >= h[i - 1] && h[i] > h[i + 1] {
            out.push(h[i]);
        }
    }
    out
}

#[test]
fn dropped_lump_rebounds_by_e_squared() {
    for e in [0.9f64, 0.5] {
        let s = sweep(&drop_sweep(e));
        let (_, rows) = trace(&s, 0);
        let apex = apexes(&rows);
        assert!(apex.len() >= 3, "e = {e}: apexes {apex:?}");
        for k in 0..3 {
            let ratio = apex[k + 1] / apex[k];
            assert!(
                (ratio / (e * e) - 1.0).abs() < 0.01,
                "e = {e}: bounce {k} ratio {ratio} vs {}",
                e * e
            );
        }
    }
    let s = sweep(&drop_sweep(1.0));
    let (_, rows) = trace(&s, 0);
    let apex = apexes(&rows);
    assert!(apex.len() >= 3, "{apex:?}");
    for a in &apex[..3] {
        assert!((a / 0.003 - 1.0).abs() < 0.005, "e = 1 rebound to {a} m");
    }
}

#[test]
fn bilinear_free_vibration_has_the_bilinear_frequency() {
    let s = sweep(
        r#"
[run]
settle_time = 0.0
measure_time = 0.5
dt = 2.0e-5
[machine]
kind = "one_mass"
vibration_angle = 90.0
mass = 1.0
[machine.x]
stiffness = 98596.0
[machine.y]
stiffness_pos = 98596.0
stiffness_neg = 24548.0
[drive]
kind = "force"
frequency = 10.0
force = 0.0
[impulse]
impulse = 0.01
cycle = 0
phase = 0.0
"#,
    );
    let (m, rows) = trace(&s, 0);
    // Upward zero crossings of y, interpolated.
    let mut ups = Vec::new();
    for p in rows.windows(2) {
        if p[0].y < 0.0 && p[1].y >= 0.0 {
            ups.push(p[0].t + (p[1].t - p[0].t) * (-p[0].y) / (p[1].y - p[0].y));
        }
    }
    assert!(ups.len() > 10, "crossings {}", ups.len());
    let period = (ups[ups.len() - 1] - ups[0]) / (ups.len() - 1) as f64;
    let (f1, f2) = (
        98596.0f64.sqrt() / (2.0 * std::f64::consts::PI),
        24548.0f64.sqrt() / (2.0 * std::f64::consts::PI),
    );
    let fb = 2.0 * f1 * f2 / (f1 + f2);
    assert!(
        ((1.0 / period) / fb - 1.0).abs() < 0.005,
        "free frequency {} vs {fb}",
        1.0 / period
    );
    assert!(
        m.energy_residual.abs() < 1e-6,
        "undamped free vibration keeps its energy: {}",
        m.energy_residual
    );
}

#[test]
fn lump_in_contact_lowers_the_resonance_to_50_over_sqrt_1_25() {
    let s = sweep(crate::common::LOADED_RESONANCE);
    let amps: Vec<(f64, f64)> = (0..s.instance_count())
        .map(|i| {
            let m = metrics(&s, i);
            assert!(
                m.flight == 0.0 && m.throw_number < 1.0,
                "the lump must stay in contact: {m:?}"
            );
            (s.column_values(i)[0], m.amp_y)
        })
        .collect();
    let k = (1..amps.len() - 1)
        .max_by(|&a, &b| amps[a].1.total_cmp(&amps[b].1))
        .unwrap();
    // Parabola through the peak and its neighbours.
    let (f0, a0) = amps[k - 1];
    let (f1, a1) = amps[k];
    let (_, a2) = amps[k + 1];
    let df = f1 - f0;
    let peak = f1 + 0.5 * df * (a0 - a2) / (a0 - 2.0 * a1 + a2);
    let expect = 50.0 / 1.25f64.sqrt();
    assert!(
        (peak - expect).abs() < 0.3,
        "resonance at {peak} Hz, expected {expect}"
    );
}

#[test]
fn purely_horizontal_vibration_does_not_transport() {
    let s = sweep(
        r#"
[run]
settle_cycles = 150
measure_cycles = 40
steps_per_cycle = 400
[machine]
kind = "kinematic"
vibration_angle = 0.0
amplitude = 1.0e-3
[drive]
frequency = 50.0
[material]
mass = 1.0
[material.friction]
static = 0.4
sliding = 0.3
[[axis]]
key = "material.restitution"
values = [0.0, 0.5]
"#
        .replace(
            "[material]\nmass = 1.0",
            "[material]\nmass = 1.0\ncontact = \"rigid\"",
        )
        .as_str(),
    );
    // The mean slip relaxes slowly from the start-up; 150 settling cycles leave < 1e-6 A w.
    for i in 0..2 {
        let m = metrics(&s, i);
        let scale = 1.0e-3 * 2.0 * std::f64::consts::PI * 50.0;
        assert!(m.slide > 0.1, "the lump must slide: {m:?}");
        assert!(
            m.transport_speed.abs() < 1e-4 * scale,
            "transport {} vs A w {scale}",
            m.transport_speed
        );
    }
}

#[test]
fn frictionless_inclined_tray_accelerates_at_g_sin_theta() {
    let s = sweep(crate::common::FRICTIONLESS_INCLINE);
    let (_, rows) = trace(&s, 0);
    let first = rows.iter().find(|r| r.t >= 0.1).unwrap();
    let last = rows.last().unwrap();
    let accel = (last.vu - first.vu) / (last.t - first.t);
    let expect = -9.81 * 10.0f64.to_radians().sin();
    assert!(
        (accel / expect - 1.0).abs() < 1e-3,
        "accel {accel} vs {expect}"
    );
    // And the distance agrees with constant acceleration.
    let du = last.u - first.u;
    let t = last.t - first.t;
    let expect_du = first.vu * t + 0.5 * expect * t * t;
    assert!(
        (du / expect_du - 1.0).abs() < 1e-3,
        "distance {du} vs {expect_du}"
    );
    let _ = (first.vw0, first.w0);
}

fn energy_sweep(drive: &str, contact: &str) -> String {
    format!(
        r#"
[run]
settle_time = 0.5
measure_time = 0.5
steps_per_cycle = 400
[machine]
kind = "one_mass"
vibration_angle = 20.0
mass = 1.0
[machine.x]
natural_frequency = 55.0
damping_ratio = 0.05
[machine.y]
natural_frequency = 55.0
damping_ratio = 0.05
[drive]
frequency = 50.0
{drive}
[material]
mass = 0.25
{contact}
[material.friction]
static = 0.3
sliding = 0.2
"#
    )
}

#[test]
fn energy_balance_closes_for_force_and_electromagnetic_drives_with_sliding_material() {
    let force = "kind = \"force\"\nforce = 3.0";
    let magnet = |supply: &str| {
        format!(
            "kind = \"electromagnetic\"\nsupply = \"{supply}\"\nvoltage = 4.0\nturns = 500\nresistance = 1.0\npole_area = 4.0e-4\ngap = 2.0e-3"
        )
    };
    let rigid = "contact = \"rigid\"\nrestitution = 0.0";
    let compliant = "contact = \"compliant\"\nstiffness = 1.0e6\nrestitution = 0.5";
    let bulk = "layers = 4\ncontact = \"compliant\"\nstiffness = 1.0e6\nrestitution = 0.5";
    for (drive, contact) in [
        (force.to_string(), rigid),
        (force.to_string(), compliant),
        (force.to_string(), bulk),
        (magnet("ac"), rigid),
        (magnet("ac"), compliant),
        (magnet("half_wave"), rigid),
    ] {
        let s = sweep(&energy_sweep(&drive, contact));
        let m = metrics(&s, 0);
        assert!(
            m.slide > 0.5,
            "{drive} / {contact}: the material must slide: {m:?}"
        );
        assert!(m.friction_loss > 0.0 && m.drive_power > 0.0);
        assert!(
            m.energy_residual.abs() < 1e-6,
            "{drive} / {contact}: energy residual {}",
            m.energy_residual
        );
        if drive.contains("electromagnetic") {
            assert!(
                m.electrical_power > m.copper_loss && m.copper_loss > 0.0,
                "{m:?}"
            );
        } else {
            assert!(m.electrical_power.is_nan());
        }
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    use vibrosweep::backend::Backend;
    use vibrosweep::CpuBackend;
    let s = sweep(
        r#"
[run]
settle_cycles = 10
measure_cycles = 10
steps_per_cycle = 200
[machine]
kind = "kinematic"
vibration_angle = 30.0
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.4
[material.friction]
static = 0.5
sliding = 0.4
[[axis]]
key = "machine.amplitude"
linspace = [0.2e-3, 3e-3, 24]
"#,
    );
    let batch: Vec<_> = (0..s.instance_count())
        .map(|i| s.instance(i).unwrap())
        .collect();
    let one = CpuBackend::new(Some(1)).unwrap().run_batch(&batch).unwrap();
    let two = CpuBackend::new(Some(2)).unwrap().run_batch(&batch).unwrap();
    let three = CpuBackend::new(Some(3))
        .unwrap()
        .run_batch(&batch[5..])
        .unwrap();
    for i in 0..batch.len() {
        assert_eq!(
            format!("{:?}", one[i]),
            format!("{:?}", two[i]),
            "instance {i}"
        );
    }
    for i in 5..batch.len() {
        assert_eq!(
            format!("{:?}", one[i]),
            format!("{:?}", three[i - 5]),
            "instance {i}"
        );
    }
}

#[test]
fn two_mass_forced_response_matches_the_two_degree_of_freedom_solution() {
    let (m1, m2, f0) = (10.0f64, 30.0f64, 50.0f64);
    let (c, n, c1, n1, c2, n2) = (8.0e5f64, 300.0f64, 2.0e4f64, 20.0f64, 3.0e4f64, 40.0f64);
    let beta = 20.0f64.to_radians();
    let s = sweep(&format!(
        r#"
[run]
settle_time = 3.0
measure_time = 0.5
steps_per_cycle = 400
[machine]
kind = "two_mass"
vibration_angle = 20.0
active_mass = {m1}
reactive_mass = {m2}
[machine.spring]
stiffness = {c}
damping = {n}
[machine.active_suspension]
stiffness = {c1}
damping = {n1}
[machine.reactive_suspension]
stiffness = {c2}
damping = {n2}
[drive]
kind = "force"
force = {f0}
[[axis]]
key = "drive.frequency"
values = [20.0, 45.0, 52.0, 80.0]
"#
    ));
    for (i, f) in [20.0f64, 45.0, 52.0, 80.0].iter().enumerate() {
        let w = 2.0 * std::f64::consts::PI * f;
        // Complex amplitudes: [[a, b], [b, d]] [S1, S2] = [F0, -F0].
        let (ar, ai) = (c + c1 - w * w * m1, w * (n + n1));
        let (br, bi) = (-c, -w * n);
        let (dr, di) = (c + c2 - w * w * m2, w * (n + n2));
        let mul =
            |(pr, pi): (f64, f64), (qr, qi): (f64, f64)| (pr * qr - pi * qi, pr * qi + pi * qr);
        let div = |(pr, pi): (f64, f64), (qr, qi): (f64, f64)| {
            let d = qr * qr + qi * qi;
            ((pr * qr + pi * qi) / d, (pi * qr - pr * qi) / d)
        };
        let ad = mul((ar, ai), (dr, di));
        let bb = mul((br, bi), (br, bi));
        let det = (ad.0 - bb.0, ad.1 - bb.1);
        // Cramer: S1 = (F0 d + F0 b) / det, S2 = (-F0 a - F0 b) / det.
        let s1 = div((f0 * (dr + br), f0 * (di + bi)), det);
        let s2 = div((-f0 * (ar + br), -f0 * (ai + bi)), det);
        let amp_s1 = (s1.0 * s1.0 + s1.1 * s1.1).sqrt();
        let rel = ((s1.0 - s2.0).powi(2) + (s1.1 - s2.1).powi(2)).sqrt();
        let m = metrics(&s, i as u64);
        assert!(
            (m.amp_s / rel - 1.0).abs() < 0.005,
            "{f} Hz: stroke {} vs {rel}",
            m.amp_s
        );
        assert!(
            (m.amp_y / (amp_s1 * beta.sin()) - 1.0).abs() < 0.005,
            "{f} Hz: amp_y {} vs {}",
            m.amp_y,
            amp_s1 * beta.sin()
        );
        assert!(
            (m.amp_x / (amp_s1 * beta.cos()) - 1.0).abs() < 0.005,
            "{f} Hz: amp_x"
        );
        assert!(
            m.energy_residual.abs() < 1e-6,
            "{f} Hz: residual {}",
            m.energy_residual
        );
    }
}

#[test]
fn air_drag_limits_the_downhill_speed_to_the_terminal_velocity() {
    let (kappa, theta) = (0.5f64, 20.0f64);
    let s = sweep(&format!(
        r#"
[run]
settle_time = 5.0
measure_time = 0.5
steps_per_cycle = 100
[machine]
kind = "kinematic"
vibration_angle = 30.0
amplitude = 0.0
[drive]
frequency = 10.0
[tray]
inclination = {theta}
[material]
mass = 1.0
contact = "rigid"
restitution = 0.0
drag = {kappa}
[material.friction]
static = 0.0
"#
    ));
    let m = metrics(&s, 0);
    let v_t = (9.81 * theta.to_radians().sin() / kappa).sqrt();
    assert!(
        (m.transport_speed / -v_t - 1.0).abs() < 1e-4,
        "speed {} vs terminal {}",
        m.transport_speed,
        -v_t
    );
    // Gravity's power along the tray is what the drag dissipates.
    assert!(
        (m.drag_loss / -m.lift_power - 1.0).abs() < 1e-3,
        "{} vs {}",
        m.drag_loss,
        m.lift_power
    );
    assert_eq!(
        m.direction,
        Some(vibrosweep::metrics::Direction::InPlace),
        "a still tray has no velocity scale"
    );
}

#[test]
fn an_armature_strike_stops_its_instance_and_the_sweep_goes_on() {
    let s = sweep(
        r#"
[run]
settle_time = 0.3
measure_time = 0.2
steps_per_cycle = 400
[machine]
kind = "one_mass"
vibration_angle = 90.0
mass = 1.0
[machine.x]
natural_frequency = 55.0
[machine.y]
natural_frequency = 55.0
damping_ratio = 0.05
[drive]
kind = "electromagnetic"
frequency = 50.0
supply = "half_wave"
turns = 500
resistance = 1.0
pole_area = 4.0e-4
gap = 1.0e-3
[[axis]]
key = "drive.voltage"
values = [1.0, 200.0]
"#,
    );
    let weak = metrics(&s, 0);
    let strong = metrics(&s, 1);
    assert!(
        !weak.gap_closed && weak.amp_y > 0.0 && weak.electrical_power > 0.0,
        "{weak:?}"
    );
    assert!(strong.gap_closed && strong.stopped(), "{strong:?}");
    assert!(strong.transport_speed.is_nan() && strong.amp_y.is_nan());
    // A stopped row says so, and when: regime `stopped`, stop_time inside the run.
    assert_eq!(strong.regime, Some(vibrosweep::metrics::Regime::Stopped));
    assert!(
        strong.stop_time > 0.0 && strong.stop_time < 0.5,
        "stop_time {}",
        strong.stop_time
    );
    assert!(weak.stop_time.is_nan());
    // Half-wave: the diode never lets the flux reverse, and it blocks part of each cycle.
    let (_, rows) = trace(&s, 0);
    let phi_max = rows.iter().map(|r| r.phi).fold(0.0, f64::max);
    assert!(
        rows.iter().all(|r| r.phi >= -1e-12 * phi_max),
        "flux reversed"
    );
    let blocked = rows.iter().filter(|r| r.t > 0.3 && r.phi == 0.0).count();
    assert!(
        blocked > 100,
        "the diode never blocked ({blocked} samples at zero flux)"
    );
}

/// On every bundled sweep, a period-p row's impacts_per_cycle times p is a whole number (the
/// count runs over whole periods, and rounding touchdowns after a lift-off do not count), and
/// the reference's energy residual stays below 1e-6 with rigid contacts, and below 1e-5 and
/// 1e-4 with compliant ones, whose RK4 truncation error at the contact's kinks it shows
/// (bench.toml: 4.5e-6; one_mass.toml: 5.4e-5 at 400 steps per cycle, 5.4e-6 at 1,600).
#[test]
fn reference_rows_count_whole_impacts_per_period_and_balance_their_energy() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (name, stride, floor) in [
        ("kinematic", 1, 1e-6),
        ("default", 7, 1e-6),
        ("bench", 23, 1e-5),
        ("one_mass", 3, 1e-4),
        ("two_mass", 1, 1e-4),
    ] {
        let s = Sweep::load(&root.join(format!("sweeps/{name}.toml"))).unwrap();
        for i in (0..s.instance_count()).step_by(stride) {
            let m = metrics(&s, i);
            if m.period > 0 {
                let per_period = m.impacts_per_cycle * m.period as f64;
                assert!(
                    (per_period - per_period.round()).abs() < 1e-9,
                    "{name} #{i}: period {} and {} impacts per cycle",
                    m.period,
                    m.impacts_per_cycle
                );
            }
            if !m.stopped() && !m.unresolved_contact {
                assert!(
                    m.energy_residual.abs() < floor,
                    "{name} #{i}: energy residual {:e}",
                    m.energy_residual
                );
            }
        }
    }
}

/// sweeps/kinematic.toml's period-1 orbits with one landing per cycle count exactly one impact
/// per cycle: no rounding touchdown right after a lift-off is counted.
#[test]
fn one_landing_per_cycle_counts_one_impact() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let s = Sweep::load(&root.join("sweeps/kinematic.toml")).unwrap();
    for i in [8, 12, 52] {
        let m = metrics(&s, i);
        assert_eq!(m.period, 1, "#{i}");
        assert_eq!(m.impacts_per_cycle, 1.0, "#{i}");
    }
}
