//! The paper's statements (MODEL.md section 7) as tests of the f64 reference: each names its
//! figure and the statement, and asserts against the analytic value or the paper's number.
//! The statements the model does not reproduce are listed in docs/paper-figures.md.

use std::f64::consts::PI;

use vibrosweep::metrics::{Direction, Metrics};

use crate::common::{batch, sweep};
use crate::physics::{metrics, trace};

/// Every instance of a sweep with one `drive.frequency` axis over `freqs`, as (f, metrics).
fn response(text: &str, freqs: &[f64]) -> Vec<(f64, Metrics)> {
    let list: Vec<String> = freqs.iter().map(|f| format!("{f:?}")).collect();
    let s = sweep(&format!(
        "{text}\n[[axis]]\nkey = \"drive.frequency\"\nvalues = [{}]\n",
        list.join(", ")
    ));
    freqs
        .iter()
        .enumerate()
        .map(|(i, &f)| (f, metrics(&s, i as u64)))
        .collect()
}

/// The frequency of the largest `amp` on an evenly spaced grid: the vertex of the parabola
/// through the largest sample and its neighbours. Panics when the largest is at an end (the
/// resonance is not inside the grid).
fn peak(rows: &[(f64, Metrics)], amp: impl Fn(&Metrics) -> f64) -> f64 {
    let a: Vec<f64> = rows.iter().map(|(_, m)| amp(m)).collect();
    let k = (0..a.len()).max_by(|&i, &j| a[i].total_cmp(&a[j])).unwrap();
    assert!(
        k > 0 && k + 1 < a.len(),
        "the largest amplitude is at the grid's end, {} Hz: {a:?}",
        rows[k].0
    );
    let df = rows[k].0 - rows[k - 1].0;
    rows[k].0 + 0.5 * df * (a[k - 1] - a[k + 1]) / (a[k - 1] - 2.0 * a[k] + a[k + 1])
}

/// Evenly spaced frequencies from `a` to `b` (inclusive) `step` apart.
fn grid(a: f64, b: f64, step: f64) -> Vec<f64> {
    let n = ((b - a) / step).round() as usize;
    (0..=n).map(|i| a + step * i as f64).collect()
}

/// Fig. 13: the paper's bilinear machine, m = 1 kg on c_pos = 98596 N/m (50 Hz) and
/// c_neg = 24548 N/m (25 Hz), damping ratio 0.05 (the paper gives none), forced by 1 N (the
/// response of a bilinear spring scales with the force).
const BILINEAR: &str = r#"
[run]
settle_time = 1.5
measure_time = 0.5
steps_per_cycle = 400
[machine]
kind = "one_mass"
vibration_angle = 90.0
mass = 1.0
[machine.x]
stiffness = 98596.0
[machine.y]
stiffness_pos = 98596.0
stiffness_neg = 24548.0
damping_ratio = 0.05
[drive]
kind = "force"
force = 1.0
"#;

/// Fig. 13, "resonance at 34 Hz ... also a superharmonic resonance at 66 Hz": the primary
/// resonance lies at the bilinear frequency 2 f1 f2 / (f1 + f2) = 33.27 Hz, and near 66 Hz the
/// response is the period-2 subharmonic, peaking near 2 f_b = 66.5 Hz (MODEL.md section 7);
/// the superharmonic peak is near f_b / 2 = 16.6 Hz.
#[test]
fn fig13_bilinear_machine_resonates_at_33_27_hz_and_halves_its_frequency_near_66_hz() {
    let (f1, f2) = (
        98596.0f64.sqrt() / (2.0 * PI),
        24548.0f64.sqrt() / (2.0 * PI),
    );
    let fb = 2.0 * f1 * f2 / (f1 + f2);
    assert!((fb - 33.27).abs() < 0.005, "bilinear frequency {fb}");
    // A linear oscillator's damped peak lies at f0 sqrt(1 - 2 zeta^2), 0.25 % below f0 here;
    // the parabola on a 0.25 Hz grid is good to a few hundredths of a hertz.
    let primary = response(BILINEAR, &grid(31.0, 36.0, 0.25));
    let at = peak(&primary, |m| m.amp_y);
    assert!(
        (at - fb).abs() < 0.1,
        "primary resonance at {at:.3} Hz, bilinear theory {fb:.3} Hz"
    );
    assert!(primary.iter().all(|(_, m)| m.period == 1), "{primary:?}");
    // Around 2 f_b the orbit repeats every second cycle: it oscillates at f/2, near f_b.
    let sub = response(BILINEAR, &grid(62.0, 71.0, 0.5));
    for (f, m) in &sub {
        assert_eq!(m.period, 2, "{f} Hz: period {}", m.period);
    }
    let at = peak(&sub, |m| m.amp_y);
    assert!(
        (at / (2.0 * fb) - 1.0).abs() < 0.015,
        "period-2 peak at {at:.2} Hz, 2 f_b = {:.2} Hz",
        2.0 * fb
    );
    let sup = response(BILINEAR, &grid(15.0, 18.0, 0.25));
    let at = peak(&sup, |m| m.amp_y);
    assert!(
        (at / (0.5 * fb) - 1.0).abs() < 0.015,
        "superharmonic peak at {at:.2} Hz, f_b / 2 = {:.2} Hz",
        0.5 * fb
    );
}

/// Figs 14-15: a 1 kg machine tuned to 50 Hz carrying 0.25 kg as a compliant lump and as bulk
/// (8 layers), the material of sweeps/one_mass.toml.
const LOADED: &str = r#"
[run]
settle_time = 1.5
measure_time = 0.5
steps_per_cycle = 400
step_check = "refine"
[machine]
kind = "one_mass"
vibration_angle = 90.0
mass = 1.0
[machine.x]
natural_frequency = 50.0
damping_ratio = 0.03
[machine.y]
natural_frequency = 50.0
damping_ratio = 0.03
[drive]
kind = "force"
force = 0.25
[material]
mass = 0.25
layers = 1
contact = "compliant"
stiffness = 2.0e6
restitution = 0.5
[material.friction]
static = 0.5
sliding = 0.4
"#;

/// Figs 14-15, "adding 0.25 kg of process mass to a 1-kg machine with vibration amplitudes
/// x < 0.05 mm causes a resonant peak at 44 Hz, which gradually increases to 47 Hz with
/// increasing amplitude": below 0.05 mm the peak lies in the paper's 44-45 Hz (the load in
/// contact: 50/sqrt(1.25) = 44.72 Hz), for lump and bulk; at about 1 mm, the load in flight
/// most of the time, it has moved above the paper's 47 Hz (the model goes on to about the
/// unloaded 50 Hz: docs/paper-figures.md).
#[test]
fn fig14_15_loaded_resonance_at_44_45_hz_moves_up_past_47_hz_as_the_amplitude_grows() {
    for layers in [1, 8] {
        let text = LOADED.replace("layers = 1", &format!("layers = {layers}"));
        let small = response(&text, &grid(43.5, 46.0, 0.25));
        let at = peak(&small, |m| m.amp_y);
        let top = small.iter().map(|(_, m)| m.amp_y).fold(0.0, f64::max);
        assert!(top < 0.05e-3, "{layers} layers: amplitude {top} m");
        assert!(
            (44.0..=45.0).contains(&at),
            "{layers} layers: small-amplitude resonance at {at:.2} Hz"
        );
        assert!(small.iter().all(|(_, m)| m.flight == 0.0), "{small:?}");
        // At 8 N the load hops chaotically: take the largest mean cycle amplitude on a
        // 0.5 Hz grid, no parabola through noisy neighbours.
        let large = response(
            &text.replace("force = 0.25", "force = 8.0"),
            &grid(44.0, 52.0, 0.5),
        );
        let (at, m) = large
            .iter()
            .max_by(|a, b| a.1.amp_y_cycle.total_cmp(&b.1.amp_y_cycle))
            .unwrap();
        assert!(
            m.amp_y_cycle > 0.5e-3 && m.flight > 0.8,
            "{layers} layers at 8 N: {m:?}"
        );
        assert!(
            *at >= 47.0,
            "{layers} layers: resonance at {at} Hz at {:.2} mm",
            m.amp_y_cycle * 1e3
        );
    }
}

/// Figs 5-6, "as the vibrating tray frequency (and thus the acceleration) increases, the
/// amplitude values at which mass separation begins decrease": a lump on a tray vibrating at
/// 20 deg lifts off at A sin(beta) omega^2 = g (Gamma = 1), so at 50 Hz at a quarter of the
/// 25 Hz amplitude: it flies at 1 % above its frequency's onset and not at 1 % below.
#[test]
fn fig5_6_lift_off_starts_at_a_lower_amplitude_at_50_hz_than_at_25_hz() {
    let onset = |f: f64| 9.81 / ((2.0 * PI * f).powi(2) * 20.0f64.to_radians().sin());
    let amps = [
        0.99 * onset(50.0),
        1.01 * onset(50.0),
        0.99 * onset(25.0),
        1.01 * onset(25.0),
    ];
    let list: Vec<String> = amps.iter().map(|a| format!("{a:?}")).collect();
    let s = sweep(&format!(
        r#"
[run]
settle_cycles = 20
measure_cycles = 20
steps_per_cycle = 400
[machine]
kind = "kinematic"
vibration_angle = 20.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.0
[material.friction]
static = 0.4
sliding = 0.3
[[axis]]
key = "drive.frequency"
values = [25.0, 50.0]
[[axis]]
key = "machine.amplitude"
values = [{}]
"#,
        list.join(", ")
    ));
    for (fi, f) in [25.0, 50.0].iter().enumerate() {
        for (ai, a) in amps.iter().enumerate() {
            let m = metrics(&s, (fi * amps.len() + ai) as u64);
            let flies = *a > onset(*f);
            assert_eq!(
                m.flight > 0.0,
                flies,
                "{f} Hz, {:.4} mm (onset {:.4} mm): flight {}",
                a * 1e3,
                onset(*f) * 1e3,
                m.flight
            );
        }
    }
    assert!((onset(25.0) / onset(50.0) - 4.0).abs() < 1e-12);
}

/// Fig. 7: a machine resonant at 50 Hz (1 kg, damping ratio 0.01) driven by 1 N, hit once at
/// cycle 200 by J = 0.2 m A omega (the paper's 1000 N s cannot be literal: MODEL.md section 2).
const KICKED: &str = r#"
[run]
settle_cycles = 196
measure_cycles = 8
steps_per_cycle = 400
[machine]
kind = "one_mass"
vibration_angle = 90.0
mass = 1.0
[machine.x]
natural_frequency = 50.0
damping_ratio = 0.01
[machine.y]
natural_frequency = 50.0
damping_ratio = 0.01
[drive]
kind = "force"
frequency = 50.0
force = 1.0
[impulse]
cycle = 200
"#;

/// Fig. 7, "the amplitude of the oscillation increases due to the action of the impulsive
/// force ... a decrease ... the effect of the impulsive force is not observed": at resonance
/// y = -A cos(omega t), so its velocity peaks at phase 90 deg. An impulse there raises the next
/// peak to A + (J/(m omega_d)) e^(-zeta pi/2), one at 270 deg lowers it by as much, and one at
/// 0 deg (y at its extreme, at rest) leaves it within sqrt(1 + 0.2^2) = 1.02 A. The motion after
/// the impulse is the steady state plus the free response to dy' = J/m, to 0.2 % of A.
#[test]
fn fig7_an_impulse_at_peak_velocity_raises_the_amplitude_and_the_opposite_one_lowers_it() {
    let (m, zeta, f, f0) = (1.0f64, 0.01f64, 50.0f64, 1.0f64);
    let w = 2.0 * PI * f;
    let amp = f0 / (m * 2.0 * zeta * w * w);
    let j = 0.2 * m * amp * w;
    let wd = w * (1.0 - zeta * zeta).sqrt();
    let t_hit = 200.0 / f;
    let phases = [90.0, 270.0, 0.0];
    let list: Vec<String> = phases.iter().map(|p| format!("{p:?}")).collect();
    let s = sweep(&format!(
        "{KICKED}impulse = {j:?}\n[[axis]]\nkey = \"impulse.phase\"\nvalues = [{}]\n",
        list.join(", ")
    ));
    let mut after = Vec::new();
    for (i, p) in phases.iter().enumerate() {
        let (_, rows) = trace(&s, i as u64);
        let t_i = t_hit + p / 360.0 / f;
        let peak_in = |a: f64, b: f64| {
            rows.iter()
                .filter(|r| r.t >= a && r.t < b)
                .map(|r| r.y.abs())
                .fold(0.0, f64::max)
        };
        let before = peak_in(t_hit - 2.0 / f, t_hit);
        assert!(
            (before / amp - 1.0).abs() < 1e-3,
            "steady amplitude {before} vs {amp}"
        );
        // Superposition: the steady -A cos(omega t) plus the free response to the kick.
        let mut worst = 0.0f64;
        for r in rows.iter().filter(|r| r.t > t_i && r.t < t_i + 2.0 / f) {
            let tau = r.t - t_i;
            let expect =
                -amp * (w * r.t).cos() + j / (m * wd) * (-zeta * w * tau).exp() * (wd * tau).sin();
            worst = worst.max((r.y - expect).abs());
        }
        assert!(worst < 2e-3 * amp, "phase {p}: off by {worst} of {amp}");
        after.push(peak_in(t_i, t_i + 1.0 / f) / amp);
    }
    let kick = j / (m * wd * amp) * (-zeta * PI / 2.0).exp();
    assert!(
        (after[0] - (1.0 + kick)).abs() < 0.01,
        "at peak velocity: {}",
        after[0]
    );
    assert!(
        (after[1] - (1.0 - kick)).abs() < 0.01,
        "at the opposite phase: {}",
        after[1]
    );
    assert!(
        after[2] < 1.0 + 0.021 && after[2] > 0.99,
        "at the extreme: {}",
        after[2]
    );
}

/// Fig. 19, "the additional soft elasticity of the m_t material at certain resonant amplitudes
/// and frequencies leads to its reverse motion": a 1 kg lump on a kinematic tray (50 Hz,
/// 20 deg, horizontal), restitution 0.9. On a soft contact resonant near the drive
/// (1e5 N/m: sqrt(c/m)/(2 pi) = 50.3 Hz) it moves backwards at 0.1-0.3 mm, where the same lump
/// on a stiff contact (1e7 N/m, 503 Hz) moves forwards; at 0.65 mm it moves forwards again
/// (chaotically: every ensemble member forward). On the GPU: tests/gpu.rs.
#[test]
fn fig19_a_soft_material_reverses_the_transport_in_a_resonant_amplitude_range() {
    let s = sweep(&crate::common::soft_contact_reversal(4));
    let mut be = vibrosweep::CpuBackend::new(Some(2)).unwrap();
    let rows = vibrosweep::analysis::run_batch(&mut be, &batch(&s), 0, &s.run).unwrap();
    for (i, a) in [0.1e-3, 0.2e-3, 0.3e-3].iter().enumerate() {
        let (soft, stiff) = (&rows[i], &rows[4 + i]);
        assert_eq!(
            soft.direction,
            Some(Direction::Reverse),
            "soft at {a}: {soft:?}"
        );
        assert!(
            soft.transport_speed_max < -5e-3,
            "soft at {a}: {} m/s",
            soft.transport_speed_max
        );
        assert_eq!(
            stiff.direction,
            Some(Direction::Forward),
            "stiff at {a}: {stiff:?}"
        );
        assert!(stiff.transport_speed_min > 5e-3, "stiff at {a}: {stiff:?}");
    }
    let above = &rows[3];
    assert!(
        above.transport_speed_min > 0.0,
        "soft at 0.65 mm: {above:?}"
    );
}
