//! Ensemble spread (MODEL.md section 8): `ensemble = k` runs each instance k more times with
//! its parameters and initial state perturbed (seeded per instance and member), and the row
//! adds `transport_speed_min`, `transport_speed_max` (over the unperturbed run and its k
//! members) and `sensitive`.
//!
//! The perturbation is the one `check` uses ([`crate::check::perturb::perturb`]: every
//! physical scalar times `1 + eps r`, r uniform in [-1, 1], and an initial-state nudge of the
//! same relative size), with eps = 1e-9 on the f64 reference and 2^-23 (one f32 ulp at 1) on
//! the f32 GPU backend, where 1e-9 would round away and every member would be the
//! unperturbed run.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::backend::Precision;
use crate::check::perturb::perturb;
use crate::metrics::{speed_tolerance, Metrics};
use crate::model::Instance;
use crate::sweep::Timing;

/// Relative perturbation of the members on a backend of this precision.
pub fn perturbation(precision: Precision) -> f64 {
    match precision {
        Precision::F64 => 1e-9,
        Precision::F32 => 1.0 / 8_388_608.0,
    }
}

/// The seed of member `j` of sweep instance `i`: the same draws whatever the batching.
fn seed(i: u64, j: u32) -> u64 {
    i.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (u64::from(j) + 1).wrapping_mul(0xD1B5_4A32_D192_ED03)
}

/// Each instance followed by its `k` perturbed members (sweep indices from `first`).
pub fn expand(
    batch: &[(Instance, Timing)],
    first: u64,
    k: u32,
    eps: f64,
) -> Vec<(Instance, Timing)> {
    let mut out = Vec::with_capacity(batch.len() * (k as usize + 1));
    for (n, (inst, timing)) in batch.iter().enumerate() {
        out.push((*inst, *timing));
        for j in 0..k {
            let mut rng = ChaCha8Rng::seed_from_u64(seed(first + n as u64, j));
            out.push((perturb(inst, &mut rng, eps), *timing));
        }
    }
    out
}

/// The row of an instance from its unperturbed run (`runs[0]`) and its members: the
/// unperturbed metrics, the speed's range over all runs, and `sensitive` = 1 when that range
/// exceeds max(2 % of |mean|, 0.5 mm/s) or some member stopped where the instance did not
/// (NaN where the unperturbed run has no speed: no material, or stopped).
pub fn reduce(runs: &[Metrics]) -> Metrics {
    let mut m = runs[0].clone();
    if !m.transport_speed.is_finite() {
        return m;
    }
    let speeds: Vec<f64> = runs
        .iter()
        .map(|r| r.transport_speed)
        .filter(|v| v.is_finite())
        .collect();
    let (lo, hi) = speeds
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let mean = speeds.iter().sum::<f64>() / speeds.len() as f64;
    m.transport_speed_min = lo;
    m.transport_speed_max = hi;
    let spread = hi - lo > speed_tolerance(mean) || speeds.len() < runs.len();
    m.sensitive = if spread { 1.0 } else { 0.0 };
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(v: f64) -> Metrics {
        Metrics {
            transport_speed: v,
            ..Metrics::nan()
        }
    }

    #[test]
    fn sensitive_when_the_range_passes_the_speed_tolerance() {
        // Around 0.1 m/s the tolerance is 2 mm/s; around 0.01 m/s it is the 0.5 mm/s floor.
        let r = reduce(&[row(0.1), row(0.1012), row(0.0995)]);
        assert_eq!(
            (r.transport_speed_min, r.transport_speed_max),
            (0.0995, 0.1012)
        );
        assert_eq!(r.sensitive, 0.0);
        assert_eq!(reduce(&[row(0.1), row(0.1025)]).sensitive, 1.0);
        assert_eq!(reduce(&[row(0.01), row(0.0104)]).sensitive, 0.0);
        assert_eq!(reduce(&[row(0.01), row(0.0106)]).sensitive, 1.0);
        // A member that stopped: not reproducible.
        assert_eq!(reduce(&[row(0.01), row(f64::NAN)]).sensitive, 1.0);
        // No speed to spread: NaN columns.
        assert!(reduce(&[row(f64::NAN), row(0.01)]).sensitive.is_nan());
    }

    #[test]
    fn members_are_seeded_per_instance_and_member() {
        assert_ne!(seed(0, 0), seed(0, 1));
        assert_ne!(seed(0, 1), seed(1, 0));
        assert_eq!(seed(7, 3), seed(7, 3));
    }
}
