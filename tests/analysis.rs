//! The analyses of MODEL.md section 8 on the reference (their GPU twins: tests/gpu.rs).

use crate::common::{batch, cpu, drop_on_hopping_tray, sweep};
use vibrosweep::metrics::{mid_boundary, Regime};

#[test]
fn the_mid_boundary_splits_the_window_into_whole_cycles() {
    // 0.25 s .. 0.5 s at 10 Hz: boundaries 3, 4, 5; the middle one is 4.
    assert_eq!(mid_boundary(0.25, 0.5, 10.0), Some(4));
    // At 50 Hz: boundaries 13..25, middle 19.
    assert_eq!(mid_boundary(0.25, 0.5, 50.0), Some(19));
    // One whole cycle (boundaries 1, 2) cannot be split; nor can a window of none.
    assert_eq!(mid_boundary(0.25, 0.5, 4.0), None);
    assert_eq!(mid_boundary(0.0, 0.1, 5.0), None);
    // A window from t = 0 starts at boundary 1 (there is no boundary 0 to open a cycle).
    assert_eq!(mid_boundary(0.0, 0.1, 50.0), Some(3));
}

#[test]
fn a_landing_transient_is_unsettled_until_it_dies() {
    // Measured from 0.04 s, the bounces of the drop are still dying: no period, and the
    // window's halves differ in speed. From 0.5 s it is a period-1 hop.
    let short = cpu(&batch(&sweep(&drop_on_hopping_tray(0.04))));
    let long = cpu(&batch(&sweep(&drop_on_hopping_tray(0.5))));
    for (i, (s, l)) in short.iter().zip(&long).enumerate() {
        assert_eq!(s.regime, Some(Regime::Unsettled), "row {i} short: {s:?}");
        assert_eq!(
            (l.regime, l.period),
            (Some(Regime::Hop), 1),
            "row {i} long: {l:?}"
        );
    }
}

#[test]
fn an_ensemble_flags_chaotic_hopping_and_not_a_period_1_hop() {
    let s = sweep(&crate::common::ensemble_on_hopping_tray());
    let b = batch(&s);
    let mut be = vibrosweep::cpu::CpuBackend::new(None).unwrap();
    let rows = vibrosweep::analysis::run_batch(&mut be, &b, 0, &s.run).unwrap();
    let plain = cpu(&b);
    let (hop, chaos) = (&rows[0], &rows[1]);
    // The row keeps the unperturbed metrics.
    assert_eq!(hop.transport_speed, plain[0].transport_speed);
    assert_eq!(chaos.transport_speed, plain[1].transport_speed);
    assert_eq!(
        (hop.regime, hop.period, hop.sensitive),
        (Some(Regime::Hop), 1, 0.0)
    );
    // Perturbed by 1e-9, a period-1 hop keeps its speed to 1e-8 relative.
    let spread = hop.transport_speed_max - hop.transport_speed_min;
    assert!(
        spread >= 0.0 && spread < 1e-8 * hop.transport_speed,
        "{hop:?}"
    );
    assert!(hop.transport_speed_min <= hop.transport_speed);
    assert!(hop.transport_speed <= hop.transport_speed_max);
    assert_eq!(chaos.sensitive, 1.0, "{chaos:?}");
    assert!(
        chaos.transport_speed_max - chaos.transport_speed_min > 5e-3,
        "{chaos:?}"
    );
    // Members are deterministic: the same rows again.
    let again = vibrosweep::analysis::run_batch(&mut be, &b, 0, &s.run).unwrap();
    assert_eq!(format!("{again:?}"), format!("{rows:?}"));
}

#[test]
fn poincare_samples_show_period_1_then_period_2_along_the_throw_number() {
    let rows = cpu(&batch(&sweep(crate::common::BOUNCING_POINCARE)));
    assert_eq!((rows[0].period, rows[1].period), (1, 2));
    crate::common::assert_samples_have_period(&rows[0], 1, 1e-9, "cpu");
    crate::common::assert_samples_have_period(&rows[1], 2, 1e-9, "cpu");
}

#[test]
fn the_bundled_bifurcation_sweep_doubles_its_period_at_gamma_3_72() {
    let s = crate::common::bundled("bifurcation");
    let rows = cpu(&batch(&s));
    crate::common::assert_period_doubling(&rows, &crate::common::bifurcation_gammas(&s), "cpu");
}
