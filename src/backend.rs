//! The backend boundary: a batch of derived instances in, one metrics row per instance out,
//! in the same order. Backends never parse sweep files and never write output.

use crate::error::Result;
use crate::metrics::Metrics;
use crate::model::Instance;
use crate::sweep::Timing;

/// The precision of a backend's metrics, handed to the sink with its rows so that it writes
/// each number to the digits it carries (the sink never learns which backend produced a row).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Precision {
    /// f64 quantities: the shortest text that reads back to the same f64.
    #[default]
    F64,
    /// f32 quantities (the GPU integrator): the shortest text that reads back, as f32, to the
    /// value rounded to f32, not the 17 digits of that f32 widened to f64.
    F32,
}

/// One-off work a backend does before it can run a batch (a shader variant's compile), as it
/// happens: once with `seconds = None` when it starts, once with the time it took.
#[derive(Clone, Debug, PartialEq)]
pub struct SetupEvent {
    /// What is being prepared, in words (e.g. `shader variant m0d0c1k1 (kinematic, ...)`).
    pub what: String,
    /// Whether it is the first time on this machine as far as the backend can tell (the
    /// driver may still have it cached: then it is quick).
    pub first: bool,
    /// None when it starts; the wall time it took when done.
    pub seconds: Option<f64>,
}

/// Something that integrates instances: the f64 CPU reference or the f32 GPU integrator.
pub trait Backend {
    /// Short name for metadata and messages, e.g. `cpu` or `gpu`.
    fn name(&self) -> &'static str;
    /// The device it runs on, e.g. `cpu (2 threads)` or the wgpu adapter's name and type.
    fn device(&self) -> String;
    /// Integrate a batch; `metrics[i]` belongs to `batch[i]`. Called with batches of any size
    /// (the caller streams a sweep through in chunks of `preferred_batch()`).
    fn run_batch(&mut self, batch: &[(Instance, Timing)]) -> Result<Vec<Metrics>>;
    /// A good batch size for streaming (memory-bounded).
    fn preferred_batch(&self) -> usize;
    /// The precision its metrics carry (default f64); the sink writes that many digits.
    fn precision(&self) -> Precision {
        Precision::F64
    }
    /// Do the one-off work `run_batch` would need for this batch (compile what it lacks),
    /// reporting each piece through `report`; callers time it apart from the run. Default:
    /// nothing to prepare.
    fn prepare(
        &mut self,
        batch: &[(Instance, Timing)],
        report: &mut dyn FnMut(SetupEvent),
    ) -> Result<()> {
        let _ = (batch, report);
        Ok(())
    }
}

/// The f64 reference on a rayon pool; results do not depend on the thread count.
pub struct CpuBackend {
    pool: rayon::ThreadPool,
    threads: usize,
    /// Relative state noise after every step (0: the reference itself); see
    /// [`CpuBackend::with_step_noise`].
    step_noise: f64,
}

impl CpuBackend {
    /// A pool of `threads` workers (None: one per core).
    pub fn new(threads: Option<usize>) -> Result<CpuBackend> {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(n) = threads {
            b = b.num_threads(n);
        }
        let pool = b
            .build()
            .map_err(|e| crate::Error::Run(format!("thread pool: {e}")))?;
        let threads = pool.current_num_threads();
        Ok(CpuBackend {
            pool,
            threads,
            step_noise: 0.0,
        })
    }

    /// The reference with every state component multiplied by 1 + eps r after every step
    /// (r uniform in [-1, 1), seeded by each instance): what a backend that rounds its state
    /// at every step would give, for `check --calibrate --step-noise`. Not a reference.
    pub fn with_step_noise(mut self, eps: f64) -> CpuBackend {
        self.set_step_noise(eps);
        self
    }

    /// Set the step noise of [`CpuBackend::with_step_noise`] in place (0: the reference).
    pub fn set_step_noise(&mut self, eps: f64) {
        self.step_noise = eps;
    }

    /// The step noise in use (0: the reference).
    pub fn step_noise(&self) -> f64 {
        self.step_noise
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> &'static str {
        "cpu"
    }
    fn device(&self) -> String {
        format!(
            "f64 reference{}, {} thread{}",
            if self.step_noise > 0.0 {
                format!(" with step noise {:.1e}", self.step_noise)
            } else {
                String::new()
            },
            self.threads,
            if self.threads == 1 { "" } else { "s" }
        )
    }
    fn run_batch(&mut self, batch: &[(Instance, Timing)]) -> Result<Vec<Metrics>> {
        use rayon::prelude::*;
        Ok(self.pool.install(|| {
            batch
                .par_iter()
                .with_min_len(1)
                .map(|(inst, timing)| {
                    if self.step_noise > 0.0 {
                        crate::cpu::simulate_with_step_noise(inst, timing, self.step_noise)
                    } else {
                        crate::cpu::simulate(inst, timing)
                    }
                })
                .collect()
        }))
    }
    fn preferred_batch(&self) -> usize {
        256 * self.threads
    }
    fn precision(&self) -> Precision {
        Precision::F64
    }
}

/// What `--backend auto` takes for a sweep, and why (one line for the user).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum AutoChoice {
    /// The GPU backend on the adapter of this name.
    Gpu {
        /// Adapter name.
        adapter: String,
        /// Why, in words.
        why: String,
    },
    /// The CPU reference.
    Cpu {
        /// Why, in words.
        why: String,
    },
}

/// `--backend auto`: a hardware GPU always; a software adapter (lavapipe, device type Cpu)
/// only where it is expected to beat the f64 reference on this sweep, which on 2-core
/// lavapipe (measured) is a kinematic tray with a lump (about 6x the reference) and not one_mass
/// (about 1x), two_mass (about 0.3x) or bulk (about 1x): so only when every instance is a
/// kinematic tray with a lump. `adapters` best first, as [`crate::gpu::list_adapters`] gives them.
pub fn auto_choice(
    adapters: &[crate::gpu::AdapterSummary],
    sweep: &crate::sweep::Summary,
) -> AutoChoice {
    if let Some(a) = adapters.iter().find(|a| !a.is_software) {
        return AutoChoice::Gpu {
            adapter: a.name.clone(),
            why: format!("hardware GPU {} ({}, {})", a.name, a.device_type, a.backend),
        };
    }
    let Some(a) = adapters.first() else {
        return AutoChoice::Cpu {
            why: "no GPU adapter found; the CPU reference".into(),
        };
    };
    let others = sweep.instances - sweep.kinematic_lump;
    if others == 0 && sweep.instances > 0 {
        AutoChoice::Gpu {
            adapter: a.name.clone(),
            why: format!(
                "no hardware GPU; the software adapter {} ({}), since every instance is a \
                 kinematic tray with a lump, where it runs about 6x the CPU reference (measured \
                 on 2 cores)",
                a.name, a.device_type
            ),
        }
    } else {
        AutoChoice::Cpu {
            why: format!(
                "no hardware GPU, and the software adapter {} ({}) is not faster than the CPU \
                 reference here: {others} of {} instances are not a kinematic tray with a lump \
                 (measured on 2 cores: one_mass about 1x, two_mass 0.3x, bulk 1x); the CPU \
                 reference",
                a.name, a.device_type, sweep.instances
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::AdapterSummary;
    use crate::sweep::Summary;

    fn adapter(name: &str, software: bool) -> AdapterSummary {
        AdapterSummary {
            name: name.into(),
            backend: "Vulkan".into(),
            device_type: if software { "Cpu" } else { "DiscreteGpu" }.into(),
            driver: String::new(),
            is_software: software,
            limits: String::new(),
        }
    }

    #[test]
    fn auto_takes_software_only_for_kinematic_lumps() {
        let lumps = Summary {
            instances: 10,
            kinematic_lump: 10,
            ..Default::default()
        };
        let mixed = Summary {
            instances: 10,
            kinematic_lump: 9,
            ..Default::default()
        };
        let soft = [adapter("llvmpipe", true)];
        let both = [adapter("RTX", false), adapter("llvmpipe", true)];
        let gpu = |c: AutoChoice| match c {
            AutoChoice::Gpu { adapter, .. } => Some(adapter),
            AutoChoice::Cpu { .. } => None,
        };
        assert_eq!(gpu(auto_choice(&soft, &lumps)).as_deref(), Some("llvmpipe"));
        assert_eq!(gpu(auto_choice(&soft, &mixed)), None);
        assert_eq!(gpu(auto_choice(&both, &mixed)).as_deref(), Some("RTX"));
        assert_eq!(gpu(auto_choice(&[], &lumps)), None);
        match auto_choice(&soft, &mixed) {
            AutoChoice::Cpu { why } => assert!(why.contains("1 of 10"), "{why}"),
            other => panic!("{other:?}"),
        }
    }
}
