//! The GPU backend past its faults, on the real adapter with injected faults: an
//! out-of-memory retries the chunk smaller with the same rows; a lost device makes `run` open
//! it again, then hand the rest to the CPU reference, every row written once.

use vibrosweep::backend::Backend;
use vibrosweep::error::{Error, GpuFaultKind};
use vibrosweep::gpu::{FaultPlan, GpuBackend};

use crate::common::{batch, bundled, run_in, stderr};

fn gpu() -> GpuBackend {
    GpuBackend::new(None).unwrap_or_else(|e| panic!("no GPU adapter: {e}"))
}

pub fn gpu_out_of_memory_retries_the_chunk_smaller_with_the_same_rows() {
    let b = batch(&bundled("kinematic"));
    let mut g = gpu();
    let want = g.run_batch(&b).unwrap();
    // One out-of-memory: 92 lanes, then chunks of 64 (and the rest).
    g.inject_faults(Some(FaultPlan {
        kind: GpuFaultKind::OutOfMemory,
        after: 0,
        count: 1,
    }));
    let rows = g.run_batch(&b).unwrap();
    assert_eq!(
        format!("{rows:?}"),
        format!("{want:?}"),
        "rows do not depend on chunks"
    );
    assert_eq!(g.max_chunk(), 64);
    let notes = g.take_notes();
    assert!(
        notes.len() == 1 && notes[0].contains("out of memory") && notes[0].contains("chunks of 64"),
        "{notes:?}"
    );
    // At the smallest chunk it gives up, as the fault it is (the run falls back on it).
    g.inject_faults(Some(FaultPlan {
        kind: GpuFaultKind::OutOfMemory,
        after: 0,
        count: 2,
    }));
    match g.run_batch(&b) {
        Err(Error::GpuFault {
            kind: GpuFaultKind::OutOfMemory,
            ..
        }) => {}
        other => panic!("expected an out-of-memory fault: {other:?}"),
    }
}

pub fn a_lost_gpu_falls_back_to_the_reference_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = crate::common::root().join("sweeps/kinematic.toml");
    let sweep = sweep.to_str().unwrap();
    let run = |out: &str, backend: &str, fault: Option<&str>| {
        let mut c = crate::common::bin();
        c.current_dir(dir.path()).args([
            "run",
            sweep,
            "--backend",
            backend,
            "--batch",
            "30",
            "--out",
            out,
        ]);
        match fault {
            Some(f) => c.env("VIBROSWEEP_GPU_FAULT", f),
            None => c.env_remove("VIBROSWEEP_GPU_FAULT"),
        };
        let o = c.output().unwrap();
        assert!(o.status.success(), "{out}: {}", stderr(&o));
        (
            std::fs::read_to_string(dir.path().join(out)).unwrap(),
            stderr(&o),
        )
    };
    let (gpu_rows, _) = run("g.csv", "gpu", None);
    let (cpu_rows, _) = run("c.csv", "cpu", None);
    // Every device is lost after its first chunk (a compile's warm-up counts): the first
    // batch runs on the reopened device, the rest on the reference.
    let (rows, err) = run("f.csv", "gpu", Some("lost:1"));
    let (g, c, f): (Vec<&str>, Vec<&str>, Vec<&str>) = (
        gpu_rows.lines().collect(),
        cpu_rows.lines().collect(),
        rows.lines().collect(),
    );
    assert_eq!(f.len(), 93, "a header and 92 rows: {err}");
    assert_eq!(f[..31], g[..31], "the header and the GPU's first batch");
    assert_eq!(f[31..], c[31..], "the rest from the reference");
    assert!(
        err.contains("opened again") && err.contains("goes to the f64 CPU reference"),
        "{err}"
    );
    let meta = std::fs::read_to_string(dir.path().join("f.csv.meta.toml")).unwrap();
    assert!(
        meta.contains("status = \"complete\"")
            && meta.contains("warnings = [")
            && meta.contains("device lost"),
        "{meta}"
    );
    // Bad injection text is a one-line usage error.
    let o = run_in(dir.path(), &["adapters"]);
    assert!(o.status.success());
    let mut c = crate::common::bin();
    let o = c
        .current_dir(dir.path())
        .args(["run", sweep, "--backend", "gpu", "--out", "x.csv"])
        .env("VIBROSWEEP_GPU_FAULT", "fire")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("oom|lost"), "{}", stderr(&o));
}
