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
