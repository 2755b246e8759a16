//! The f64 CPU reference integrator: the yardstick every other backend is checked against.
//! It is written from MODEL.md, independently of the shaders.

pub mod accum;
pub mod dynamics;
pub mod integrator;

pub use integrator::{NoObserver, Observer, Sample};

use crate::metrics::Metrics;
use crate::model::Instance;
use crate::sweep::Timing;

/// Integrate one instance over its settling and measured parts; returns its metrics.
pub fn simulate(inst: &Instance, timing: &Timing) -> Metrics {
    integrator::Integrator::new(inst, timing, &mut NoObserver).run()
}

/// Integrate one instance, showing every step and event to `obs` (for traces).
pub fn simulate_observed<O: Observer>(inst: &Instance, timing: &Timing, obs: &mut O) -> Metrics {
    integrator::Integrator::new(inst, timing, obs).run()
}
