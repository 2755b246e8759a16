//! The backend boundary: a batch of derived instances in, one metrics row per instance out,
//! in the same order. Backends never parse sweep files and never write output.
//! This module is the interface only: it depends on neither backend (the CPU reference is
//! `crate::cpu::CpuBackend`, the GPU one `crate::gpu::GpuBackend`; the choice between them,
//! `--backend auto`, is `crate::study::auto_choice`).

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
    /// What the backend has to tell the user since it was last asked (a chunk retried
    /// smaller, a fallback to another device), one line each. Default: nothing.
    fn take_notes(&mut self) -> Vec<String> {
        Vec::new()
    }

    /// Run ramps (MODEL.md section 8): `walks[l]` is one grid point's values in the order
    /// visited, each starting from the state the one before ended in; `rows[l][k]` belongs to
    /// `walks[l][k]`. Every walk has the same state layout throughout.
    fn run_walks(&mut self, walks: &[Vec<(Instance, Timing)>]) -> Result<Vec<Vec<Metrics>>> {
        let _ = walks;
        Err(crate::error::Error::Usage(format!(
            "the {} backend cannot run [ramp]",
            self.name()
        )))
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
