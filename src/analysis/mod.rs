//! The analyses of MODEL.md section 8 that are more instances (ensemble members): expanded at
//! the study level, so that both backends run them as they run any instance, and reduced per
//! instance before the sink.

pub mod ensemble;
pub mod lyapunov;
pub mod poincare;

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
    if run.ensemble == 0 {
        return backend.run_batch(batch);
    }
    let eps = ensemble::perturbation(backend.precision());
    let members = ensemble::expand(batch, first, run.ensemble, eps);
    let rows = backend.run_batch(&members)?;
    Ok(rows
        .chunks(run.ensemble as usize + 1)
        .map(ensemble::reduce)
        .collect())
}

/// Instances a backend runs per sweep instance under `run` (for the rate): `lyapunov` runs
/// a twin beside each.
pub fn runs_per_instance(run: &RunSpec) -> u64 {
    (run.ensemble as u64 + 1) * if run.lyapunov { 2 } else { 1 }
}
