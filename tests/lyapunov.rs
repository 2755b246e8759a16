//! The largest Lyapunov exponent (MODEL.md section 8) on the reference (its GPU twins:
//! tests/gpu.rs, `gpu_lyapunov_*`).

use crate::common::{batch, cpu, sweep, LYAPUNOV_BOUNCING, LYAPUNOV_LINEAR};
use vibrosweep::metrics::Regime;

/// -zeta omega_n of the machine of [`LYAPUNOV_LINEAR`].
pub const LINEAR_EXPONENT: f64 = -0.05 * 2.0 * std::f64::consts::PI * 50.0;

#[test]
fn a_linear_damped_machine_decays_at_zeta_omega_n() {
    for (i, m) in cpu(&batch(&sweep(LYAPUNOV_LINEAR))).iter().enumerate() {
        let rel = (m.lyapunov / LINEAR_EXPONENT - 1.0).abs();
        assert!(
            rel < 0.02,
            "row {i}: {} vs {LINEAR_EXPONENT} 1/s",
            m.lyapunov
        );
    }
}

#[test]
fn the_column_is_nan_when_off_and_the_metrics_do_not_change_when_on() {
    let on = batch(&sweep(LYAPUNOV_BOUNCING));
    let off = batch(&sweep(&LYAPUNOV_BOUNCING.replace("lyapunov = true", "")));
    for (i, (a, b)) in cpu(&on).iter().zip(cpu(&off)).enumerate() {
        assert!(b.lyapunov.is_nan(), "row {i}: {b:?}");
        let mut a = a.clone();
        a.lyapunov = f64::NAN;
        // Every other column bit for bit: the twin never touches the instance.
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "row {i}");
    }
}

#[test]
fn stuck_and_periodic_bouncing_are_negative_and_chaotic_bouncing_positive() {
    let rows = cpu(&batch(&sweep(LYAPUNOV_BOUNCING)));
    let f = 50.0;
    // Stuck, and the chatter that ends on the tray every cycle: every cycle merges.
    let merged = f * (1e-16f64 / 1e-7).ln();
    assert_eq!(rows[0].regime, Some(Regime::Stick), "{:?}", rows[0]);
    assert_eq!(rows[1].period, 1, "{:?}", rows[1]);
    for m in &rows[..2] {
        assert!((m.lyapunov / merged - 1.0).abs() < 1e-9, "{m:?}");
    }
    // One impact a cycle (period 2): the impact map's eigenvalues are a conjugate pair of
    // modulus e per impact (determinant e^2), so the exponent is f ln e.
    let p2 = &rows[2];
    assert_eq!((p2.period, p2.impacts_per_cycle), (2, 1.0), "{p2:?}");
    let expect = f * 0.7f64.ln();
    assert!(
        (p2.lyapunov / expect - 1.0).abs() < 0.01,
        "{} vs {expect}",
        p2.lyapunov
    );
    for m in &rows[3..] {
        assert_eq!(m.period, 0, "{m:?}");
        assert!(m.lyapunov > 5.0, "chaotic bouncing: {m:?}");
    }
}

#[test]
fn lyapunov_must_be_true_or_false() {
    let text = LYAPUNOV_LINEAR.replace("lyapunov = true", "lyapunov = 1");
    let Err(e) = vibrosweep::sweep::Sweep::from_toml(&text, std::path::Path::new("t.toml")) else {
        panic!("lyapunov = 1 accepted");
    };
    assert!(e.to_string().contains("lyapunov"), "{e}");
}

#[test]
fn the_f32_backends_larger_start_distance_gives_the_same_exponents() {
    // The GPU's twin starts at 1e-4 (f32 cannot hold 1e-7 of the state): on the reference
    // that gives the same exponents, so 1e-4 A_ref is still the linear regime.
    use vibrosweep::analysis::lyapunov::D0_F32;
    for text in [LYAPUNOV_LINEAR, LYAPUNOV_BOUNCING] {
        for (i, (inst, timing)) in batch(&sweep(text)).iter().enumerate() {
            let model = vibrosweep::cpu::simulate(inst, timing);
            let wide = vibrosweep::cpu::simulate_lyapunov_at(inst, timing, D0_F32).lyapunov;
            let l = model.lyapunov;
            if model.period == 0 && inst.material.is_some() {
                // Chaotic: the same sign and size (a finite window's estimate).
                assert!(wide > 0.5 * l && wide < 1.5 * l, "row {i}: {l} vs {wide}");
            } else {
                assert!((wide / l - 1.0).abs() < 1e-3, "row {i}: {l} vs {wide}");
            }
        }
    }
}
