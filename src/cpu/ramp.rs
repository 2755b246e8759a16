//! A ramp on the f64 reference (MODEL.md section 8): each value starts from the state the
//! previous one ended in.

use super::dynamics::{vw, w, PHI, VU};
use super::integrator::{Carry, Integrator};
use super::NoObserver;
use crate::metrics::Metrics;
use crate::model::Instance;
use crate::sweep::{flux_flips, kinematic_tray_start, Timing};

/// Run one walk: `steps[k]` starts from the end of `steps[k - 1]`; one row per step. Once
/// the instance stops (gap closed, Painleve, non-finite), every later row repeats that row.
pub fn walk(steps: &[(Instance, Timing)]) -> Vec<Metrics> {
    let mut rows: Vec<Metrics> = Vec::with_capacity(steps.len());
    let mut carry: Option<Carry> = None;
    for (k, (inst, timing)) in steps.iter().enumerate() {
        if let Some(last) = rows.last().filter(|m| m.stopped()) {
            rows.push(last.clone());
            continue;
        }
        let (m, c) = match &carry {
            None => Integrator::new(inst, timing, &mut NoObserver).run_carry(),
            Some(c) => {
                let c = handover(&steps[k - 1], inst, c);
                Integrator::resume(inst, timing, &mut NoObserver, &c).run_carry()
            }
        };
        rows.push(m);
        carry = Some(c);
    }
    rows
}

/// The carried state made the start of the next value: the flux negated where an `ac`
/// supply's sign flipped, and over a kinematic tray the material moved with the tray's jump
/// (its position and velocity relative to the tray kept).
pub fn handover(prev: &(Instance, Timing), next: &Instance, c: &Carry) -> Carry {
    let mut c = *c;
    if flux_flips(&prev.0, &prev.1) {
        c.s[PHI] = -c.s[PHI];
    }
    if let (Some(a), Some(b)) = (kinematic_tray_start(&prev.0), kinematic_tray_start(next)) {
        if let Some(mat) = next.material {
            c.s[VU] += b[2] - a[2];
            for j in 0..mat.layers {
                c.s[w(j)] += b[1] - a[1];
                c.s[vw(j)] += b[3] - a[3];
            }
        }
    }
    c
}
