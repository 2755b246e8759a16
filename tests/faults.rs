//! Getting past GPU faults without a GPU: a stand-in backend that fails as a lost or
//! out-of-memory adapter does, wrapped as `run` wraps the GPU (src/fallback.rs). The real
//! adapter's recovery (chunks retried smaller, the command line's fallback) is in
//! tests/gpu_faults.rs.

use vibrosweep::backend::{Backend, Precision};
use vibrosweep::error::{Error, GpuFaultKind, Result};
use vibrosweep::fallback::Fallback;
use vibrosweep::gpu::FaultPlan;
use vibrosweep::metrics::Metrics;
use vibrosweep::model::Instance;
use vibrosweep::sweep::Timing;
use vibrosweep::CpuBackend;

use crate::common::{batch, cpu, sweep, SMALL};

/// The reference under another name, failing with `kind` from batch `fail_from` on.
struct Flaky {
    inner: CpuBackend,
    batches: u32,
    fail_from: u32,
    kind: GpuFaultKind,
}

impl Backend for Flaky {
    fn name(&self) -> &'static str {
        "gpu"
    }
    fn device(&self) -> String {
        "flaky stand-in".into()
    }
    fn run_batch(&mut self, b: &[(Instance, Timing)]) -> Result<Vec<Metrics>> {
        self.batches += 1;
        if self.batches > self.fail_from {
            return Err(Error::GpuFault {
                kind: self.kind,
                detail: "stand-in".into(),
            });
        }
        self.inner.run_batch(b)
    }
    fn preferred_batch(&self) -> usize {
        2
    }
    fn precision(&self) -> Precision {
        Precision::F32
    }
}

fn flaky(fail_from: u32, kind: GpuFaultKind) -> Box<dyn Backend> {
    Box::new(Flaky {
        inner: CpuBackend::new(Some(1)).unwrap(),
        batches: 0,
        fail_from,
        kind,
    })
}

#[test]
fn a_lost_gpu_reopens_once_then_hands_the_rest_to_the_reference_losing_no_row() {
    let b = batch(&sweep(SMALL));
    let want = cpu(&b);
    for kind in [GpuFaultKind::Lost, GpuFaultKind::OutOfMemory] {
        // The first device fails in its second batch, the reopened one in its first.
        let reopened = std::rc::Rc::new(std::cell::Cell::new(0));
        let count = reopened.clone();
        let reopen: vibrosweep::fallback::Reopen = Box::new(move || {
            count.set(count.get() + 1);
            Ok(flaky(0, kind))
        });
        let mut fb = Fallback::new(flaky(1, kind), reopen, Some(1));
        let mut rows = Vec::new();
        for part in b.chunks(2) {
            rows.extend(fb.run_batch(part).unwrap());
            assert_eq!(
                fb.precision(),
                if rows.len() <= 2 {
                    Precision::F32
                } else {
                    Precision::F64
                },
                "{kind:?}: the precision is that of the backend that ran the batch"
            );
        }
        assert!(fb.fell_back(), "{kind:?}");
        assert_eq!(
            reopened.get(),
            1,
            "{kind:?}: the adapter is opened again once"
        );
        assert_eq!(
            format!("{rows:?}"),
            format!("{want:?}"),
            "{kind:?}: every row, once"
        );
        let notes = fb.take_notes();
        assert_eq!(notes.len(), 2, "{kind:?}: {notes:?}");
        assert!(notes[0].contains("opened again"), "{notes:?}");
        assert!(
            notes[1].contains("CPU reference") && notes[1].contains("stand-in"),
            "{notes:?}"
        );
        assert!(fb.device().contains("CPU reference"), "{}", fb.device());
    }
}

#[test]
fn an_error_that_is_not_a_fault_fails_the_run() {
    struct Broken;
    impl Backend for Broken {
        fn name(&self) -> &'static str {
            "gpu"
        }
        fn device(&self) -> String {
            "broken".into()
        }
        fn run_batch(&mut self, _: &[(Instance, Timing)]) -> Result<Vec<Metrics>> {
            Err(Error::Run("a shader bug".into()))
        }
        fn preferred_batch(&self) -> usize {
            1
        }
    }
    let reopen: vibrosweep::fallback::Reopen = Box::new(|| panic!("not a fault: no reopen"));
    let mut fb = Fallback::new(Box::new(Broken), reopen, Some(1));
    let e = fb.run_batch(&batch(&sweep(SMALL))).unwrap_err();
    assert!(e.to_string().contains("a shader bug"), "{e}");
    assert!(!fb.fell_back());
}

#[test]
fn the_fault_injection_spec_parses_or_says_what_is_allowed() {
    let p = FaultPlan::parse("lost:3").unwrap();
    assert_eq!(
        (p.kind, p.after, p.count),
        (GpuFaultKind::Lost, 3, u32::MAX)
    );
    let p = FaultPlan::parse("oom:0:2").unwrap();
    assert_eq!(
        (p.kind, p.after, p.count),
        (GpuFaultKind::OutOfMemory, 0, 2)
    );
    assert_eq!(FaultPlan::parse("oom").unwrap().count, 1);
    for bad in ["", "fire", "oom:x", "lost:1:2:3", "oom:-1"] {
        let e = FaultPlan::parse(bad).unwrap_err().to_string();
        assert!(
            e.contains("oom|lost[:AFTER[:COUNT]]") && !e.contains('\n'),
            "{bad}: {e}"
        );
    }
}
