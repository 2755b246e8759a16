//! Compliant-contact coefficients: the damping ratio that gives a restitution coefficient.

/// Restitution of a clamped Kelvin-Voigt contact (force never negative) with damping ratio
/// `zeta` (Schwager and Poeschel 2007; MODEL.md section 3).
pub fn restitution_for_damping_ratio(zeta: f64) -> f64 {
    let t = zeta;
    if t <= 0.0 {
        1.0
    } else if t < 1.0 {
        let s = (1.0 - t * t).sqrt();
        (-(t / s) * (std::f64::consts::PI - (2.0 * t * s).atan2(1.0 - 2.0 * t * t))).exp()
    } else if t == 1.0 {
        (-2.0f64).exp()
    } else {
        let w = (t * t - 1.0).sqrt();
        (-(t / w) * ((t + w) / (t - w)).ln()).exp()
    }
}

/// The damping ratio whose clamped contact has restitution `e` in (0, 1], by bisection
/// (the relation is monotone decreasing in zeta).
pub fn damping_ratio_for_restitution(e: f64) -> f64 {
    if e >= 1.0 {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    while restitution_for_damping_ratio(hi) > e {
        hi *= 2.0;
        if hi > 1e12 {
            return hi;
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if restitution_for_damping_ratio(mid) > e {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-15 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restitution_relation_round_trips_and_is_monotone() {
        let mut last = 1.0;
        for i in 1..400 {
            let z = i as f64 * 0.01;
            let e = restitution_for_damping_ratio(z);
            assert!(e < last, "not monotone at zeta {z}");
            last = e;
            let back = damping_ratio_for_restitution(e);
            assert!(
                (back - z).abs() < 1e-9 * z.max(1.0),
                "zeta {z} -> e {e} -> {back}"
            );
        }
        // Continuity at zeta = 1.
        let a = restitution_for_damping_ratio(1.0 - 1e-7);
        let b = restitution_for_damping_ratio(1.0 + 1e-7);
        assert!((a - (-2.0f64).exp()).abs() < 1e-5 && (b - (-2.0f64).exp()).abs() < 1e-5);
    }

    /// The restitution of a clamped Kelvin-Voigt contact, simulated: a unit mass meets a unit
    /// spring with damping 2 zeta at unit speed; the force max(0, p + 2 zeta p') pushes it
    /// back until it vanishes (or the contact opens); then it leaves at constant speed.
    fn simulated_restitution(zeta: f64) -> f64 {
        let acc = |p: f64, v: f64| -(p + 2.0 * zeta * v).max(0.0);
        let (mut p, mut v, dt) = (0.0f64, 1.0f64, 1e-5);
        loop {
            let (k1p, k1v) = (v, acc(p, v));
            let (k2p, k2v) = (
                v + 0.5 * dt * k1v,
                acc(p + 0.5 * dt * k1p, v + 0.5 * dt * k1v),
            );
            let (k3p, k3v) = (
                v + 0.5 * dt * k2v,
                acc(p + 0.5 * dt * k2p, v + 0.5 * dt * k2v),
            );
            let (k4p, k4v) = (v + dt * k3v, acc(p + dt * k3p, v + dt * k3v));
            p += dt / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p);
            v += dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            if p <= 0.0 || (v < 0.0 && p + 2.0 * zeta * v <= 0.0) {
                return -v;
            }
        }
    }

    #[test]
    fn the_relation_is_that_of_a_simulated_clamped_contact() {
        for zeta in [0.05, 0.2155, 0.5, 1.0, 1.7] {
            let e = restitution_for_damping_ratio(zeta);
            let sim = simulated_restitution(zeta);
            assert!(
                (e - sim).abs() < 1e-4,
                "zeta {zeta}: relation {e}, simulated {sim}"
            );
        }
        // The clamp ends the contact early, so it takes more damping than the unclamped
        // relation -ln(e)/sqrt(pi^2 + ln^2 e) for the same e.
        let e: f64 = 0.5;
        let unclamped = -e.ln() / (std::f64::consts::PI.powi(2) + e.ln().powi(2)).sqrt();
        assert!(damping_ratio_for_restitution(e) > unclamped);
    }
}
