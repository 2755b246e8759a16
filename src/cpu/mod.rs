//! The f64 CPU reference integrator: the yardstick every other backend is checked against.
//! It is written from MODEL.md, independently of the shaders.

pub mod accum;
pub mod backend;
pub mod dynamics;
pub mod integrator;
pub mod ramp;
pub mod trace;

pub use backend::CpuBackend;
pub use integrator::{NoObserver, Observer, Sample};
pub use trace::trace;

use crate::metrics::Metrics;
use crate::model::Instance;
use crate::sweep::Timing;

/// SplitMix64: a well-mixed 64-bit value from a seed (the check ensembles' keys, the step
/// noise's start).
pub(crate) fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Integrate one instance over its settling and measured parts; returns its metrics.
pub fn simulate(inst: &Instance, timing: &Timing) -> Metrics {
    if timing.lyapunov {
        return with_twin(inst, timing, &mut NoObserver);
    }
    integrator::Integrator::new(inst, timing, &mut NoObserver).run()
}

/// The instance run in lockstep with its twin (`run.lyapunov`, MODEL.md section 8).
fn with_twin<O: Observer>(inst: &Instance, timing: &Timing, obs: &mut O) -> Metrics {
    let mut quiet = NoObserver;
    let main = integrator::Integrator::new(inst, timing, obs);
    let twin = integrator::Integrator::new(inst, timing, &mut quiet);
    integrator::lyapunov::run(main, twin, crate::analysis::lyapunov::D0)
}

/// Integrate one instance, showing every step and event to `obs` (for traces).
pub fn simulate_observed<O: Observer>(inst: &Instance, timing: &Timing, obs: &mut O) -> Metrics {
    if timing.lyapunov {
        return with_twin(inst, timing, obs);
    }
    integrator::Integrator::new(inst, timing, obs).run()
}

/// Integrate one instance with the state noise of `Integrator::with_step_noise` (relative size
/// `eps` after every step), seeded by the instance itself, so that the same inputs give the
/// same run and perturbed inputs runs of their own.
pub fn simulate_with_step_noise(inst: &Instance, timing: &Timing, eps: f64) -> Metrics {
    // FNV-1a over the instance's printed parameters (Debug prints every f64 exactly).
    let key = format!("{inst:?}")
        .bytes()
        .fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
    let mut obs = NoObserver;
    let main = integrator::Integrator::new(inst, timing, &mut obs).with_step_noise(eps, key);
    if !timing.lyapunov {
        return main.run();
    }
    let mut quiet = NoObserver;
    let twin = integrator::Integrator::new(inst, timing, &mut quiet).with_step_noise(eps, !key);
    integrator::lyapunov::run(main, twin, crate::analysis::lyapunov::D0)
}

/// [`simulate`] with `run.lyapunov`'s twin started at scaled distance `d0` in place of the
/// model's 1e-7 (tests: the f32 backend's d0 gives the reference's exponents).
#[doc(hidden)]
pub fn simulate_lyapunov_at(inst: &Instance, timing: &Timing, d0: f64) -> Metrics {
    let (mut a, mut b) = (NoObserver, NoObserver);
    let main = integrator::Integrator::new(inst, timing, &mut a);
    let twin = integrator::Integrator::new(inst, timing, &mut b);
    integrator::lyapunov::run(main, twin, d0)
}
