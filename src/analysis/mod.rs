//! The analyses of MODEL.md section 8 that are more instances (ensemble members): expanded at
//! the study level, so that both backends run them as they run any instance, and reduced per
//! instance before the sink.

pub mod basins;
pub mod ensemble;
pub mod lyapunov;
pub mod poincare;
pub mod ramp;

use crate::backend::Backend;
use crate::error::Result;
use crate::metrics::Metrics;
use crate::model::Instance;
use crate::sweep::{RunSpec, Timing};

/// Run a batch of instances (sweep indices from `first`) with the analyses `run` asks for:
/// one row per instance, the analyses' columns filled.
pub fn run_batch(
    backend: &mut dyn Backend,
    batch: &[(Instance, Timing)],
    first: u64,
    run: &RunSpec,
) -> Result<Vec<Metrics>> {
    let own = own_runs(backend, batch, first, run);
    if run.basins.states == 0 {
        let rows = backend.run_batch(&own)?;
        return Ok(reduce_own(rows, run));
    }
    // Basins: on a kinematic tray A_ref is known, and the members run in the instances' pass;
    // a machine with dynamics needs the instance's own amplitude first.
    let known: Vec<Option<f64>> = batch
        .iter()
        .map(|(i, _)| basins::known_amplitude(i))
        .collect();
    let dynamic = batch.iter().any(|(i, _)| {
        i.material.is_some() && !matches!(i.machine, crate::model::Machine::Kinematic { .. })
    });
    let (mut rows, member_rows, counts) = if dynamic {
        let rows = reduce_own(backend.run_batch(&own)?, run);
        let a_ref: Vec<Option<f64>> = batch
            .iter()
            .zip(&rows)
            .map(|((inst, _), m)| basins::amplitude(inst, m))
            .collect();
        let (members, counts) = basins::members(batch, &a_ref, first, &run.basins);
        (rows, backend.run_batch(&members)?, counts)
    } else {
        let (members, counts) = basins::members(batch, &known, first, &run.basins);
        let mut lanes = own;
        let n_own = lanes.len();
        lanes.extend(members);
        let mut all = backend.run_batch(&lanes)?;
        let member_rows = all.split_off(n_own);
        (reduce_own(all, run), member_rows, counts)
    };
    let mut at = 0;
    for (row, n) in rows.iter_mut().zip(counts) {
        basins::reduce(row, &member_rows[at..at + n]);
        at += n;
    }
    Ok(rows)
}

/// The runs of the instances themselves: each instance, followed by its ensemble members.
fn own_runs(
    backend: &dyn Backend,
    batch: &[(Instance, Timing)],
    first: u64,
    run: &RunSpec,
) -> Vec<(Instance, Timing)> {
    if run.ensemble == 0 {
        return batch.to_vec();
    }
    let eps = ensemble::perturbation(backend.precision());
    ensemble::expand(batch, first, run.ensemble, eps)
}

/// One row per instance from [`own_runs`]' rows.
fn reduce_own(rows: Vec<Metrics>, run: &RunSpec) -> Vec<Metrics> {
    if run.ensemble == 0 {
        return rows;
    }
    rows.chunks(run.ensemble as usize + 1)
        .map(ensemble::reduce)
        .collect()
}

/// Instances a backend runs per sweep instance under `run` (for the rate): `lyapunov` runs
/// a twin beside each.
pub fn runs_per_instance(run: &RunSpec) -> u64 {
    (run.ensemble as u64 + 1 + run.basins.states as u64) * if run.lyapunov { 2 } else { 1 }
}
