//! A run's way past GPU faults: the GPU backend retries a chunk smaller after an
//! out-of-memory (src/gpu); when that is not enough, or the device is lost, this wrapper opens
//! the adapter once more and reruns the batch there, and after another fault runs the rest of
//! the study on the CPU reference, with a warning. The batch in flight is rerun whole, so
//! no row is lost and none is written twice; the rows before it stay the GPU's.

use crate::backend::{Backend, Precision, SetupEvent};
use crate::cpu::CpuBackend;
use crate::error::{Error, GpuFaultKind, Result};
use crate::metrics::Metrics;
use crate::model::Instance;
use crate::sweep::Timing;

/// Opens the GPU backend again (after a lost device).
pub type Reopen = Box<dyn FnMut() -> Result<Box<dyn Backend>>>;

/// A GPU backend that falls back to the CPU reference on a fault it cannot get past.
pub struct Fallback {
    gpu: Option<Box<dyn Backend>>,
    reopen: Option<Reopen>,
    cpu: Option<CpuBackend>,
    threads: Option<usize>,
    gpu_device: String,
    notes: Vec<String>,
}

impl Fallback {
    /// Wrap `gpu`; `reopen` opens a fresh one once after a fault; `threads` sizes the CPU
    /// reference if it comes to that.
    pub fn new(gpu: Box<dyn Backend>, reopen: Reopen, threads: Option<usize>) -> Fallback {
        Fallback {
            gpu_device: gpu.device(),
            gpu: Some(gpu),
            reopen: Some(reopen),
            cpu: None,
            threads,
            notes: Vec::new(),
        }
    }

    /// True once the CPU reference runs in the GPU's place.
    pub fn fell_back(&self) -> bool {
        self.cpu.is_some()
    }

    /// After a fault in a batch of `n`: a fresh GPU once, else the CPU reference.
    fn recover(&mut self, fault: &Error, n: usize) -> Result<()> {
        if let Some(g) = self.gpu.as_mut() {
            self.notes.extend(g.take_notes());
        }
        self.gpu = None;
        if let Some(mut reopen) = self.reopen.take() {
            if let Ok(fresh) = reopen() {
                self.notes.push(format!(
                    "warning: {fault}: the adapter opened again; rerunning the batch of {n} there"
                ));
                self.gpu = Some(fresh);
                return Ok(());
            }
        }
        self.notes.push(format!(
            "warning: {fault}: the rest of the run (from this batch of {n} on) goes to the f64 CPU \
             reference; rows before it are the GPU's"
        ));
        self.cpu = Some(CpuBackend::new(self.threads)?);
        Ok(())
    }

    fn current(&mut self) -> &mut dyn Backend {
        match (self.gpu.as_mut(), self.cpu.as_mut()) {
            (Some(g), _) => g.as_mut(),
            (None, Some(c)) => c,
            (None, None) => unreachable!("a fallback always has a backend"),
        }
    }
}

/// A fault a fresh device or the CPU may get past.
fn is_fault(e: &Error) -> bool {
    matches!(
        e,
        Error::GpuFault {
            kind: GpuFaultKind::OutOfMemory | GpuFaultKind::Lost,
            ..
        }
    )
}

impl Backend for Fallback {
    fn name(&self) -> &'static str {
        "gpu"
    }

    fn device(&self) -> String {
        if self.cpu.is_some() {
            format!(
                "{}, then the f64 CPU reference after a GPU fault",
                self.gpu_device
            )
        } else {
            self.gpu_device.clone()
        }
    }

    fn run_batch(&mut self, batch: &[(Instance, Timing)]) -> Result<Vec<Metrics>> {
        loop {
            if self.gpu.is_none() {
                return self.current().run_batch(batch);
            }
            match self.current().run_batch(batch) {
                Err(e) if is_fault(&e) => self.recover(&e, batch.len())?,
                other => return other,
            }
        }
    }

    fn run_walks(&mut self, walks: &[Vec<(Instance, Timing)>]) -> Result<Vec<Vec<Metrics>>> {
        loop {
            if self.gpu.is_none() {
                return self.current().run_walks(walks);
            }
            match self.current().run_walks(walks) {
                Err(e) if is_fault(&e) => self.recover(&e, walks.len())?,
                other => return other,
            }
        }
    }

    fn preferred_batch(&self) -> usize {
        match (&self.gpu, &self.cpu) {
            (Some(g), _) => g.preferred_batch(),
            (None, Some(c)) => c.preferred_batch(),
            (None, None) => 1,
        }
    }

    fn precision(&self) -> Precision {
        match (&self.gpu, &self.cpu) {
            (Some(g), _) => g.precision(),
            (None, Some(c)) => c.precision(),
            (None, None) => Precision::F64,
        }
    }

    fn take_notes(&mut self) -> Vec<String> {
        let mut notes = std::mem::take(&mut self.notes);
        if let Some(g) = self.gpu.as_mut() {
            notes.extend(g.take_notes());
        }
        notes
    }

    fn prepare(
        &mut self,
        batch: &[(Instance, Timing)],
        report: &mut dyn FnMut(SetupEvent),
    ) -> Result<()> {
        loop {
            if self.gpu.is_none() {
                return self.current().prepare(batch, report);
            }
            match self.current().prepare(batch, report) {
                Err(e) if is_fault(&e) => self.recover(&e, batch.len())?,
                other => return other,
            }
        }
    }
}
