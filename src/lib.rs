//! vibrosweep: parameter sweeps of vibratory conveyors and feeders.
//!
//! Data flows one way: sweep file -> grid -> backend -> metrics -> sink -> plots.

pub mod analysis;
pub mod backend;
pub mod check;
pub mod cpu;
pub mod error;
pub mod fallback;
pub mod gpu;
pub mod metrics;
pub mod model;
pub mod output;
pub mod plot;
pub mod profile;
pub mod refine;
pub mod regions;
pub mod report;
pub mod results;
pub mod runner;
pub mod shard;
pub mod study;
pub mod sweep;
pub mod trace;

pub use cpu::CpuBackend;
pub use error::{Error, Result};

/// Integrate one instance and hand its trace to `sink` as backend-neutral samples: every
/// `every`-th step and every sample where the contact changed or an event happened (see
/// [`trace::TraceEvents`]). Runs the f64 reference; returns the instance's metrics.
pub fn trace<S: trace::TraceSink>(
    inst: &model::Instance,
    timing: &sweep::Timing,
    every: u64,
    sink: &mut S,
) -> metrics::Metrics {
    cpu::trace(inst, timing, every, sink)
}
