//! The f64 reference as a [`Backend`]: a batch of instances on a rayon pool.

use crate::backend::{Backend, Precision};
use crate::error::Result;
use crate::metrics::Metrics;
use crate::model::Instance;
use crate::sweep::Timing;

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
    fn run_walks(&mut self, walks: &[Vec<(Instance, Timing)>]) -> Result<Vec<Vec<Metrics>>> {
        use rayon::prelude::*;
        if self.step_noise > 0.0 {
            return Err(crate::Error::Usage(
                "[ramp] runs on the reference only (no step noise)".to_string(),
            ));
        }
        Ok(self
            .pool
            .install(|| walks.par_iter().map(|w| super::ramp::walk(w)).collect()))
    }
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
                        super::simulate_with_step_noise(inst, timing, self.step_noise)
                    } else {
                        super::simulate(inst, timing)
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
