#![expect(
    missing_docs,
    reason = "criterion's macros generate undocumented items"
)]
//! Throughput of the GPU backend in instance-steps per second on sweeps/bench.toml (steps =
//! simulated time over the nominal step 2e-5 s). Setup (adapter, pipeline build, a warm-up
//! run) is outside the timed loop; upload, submissions, polling and readback are inside.
//! Without an adapter it prints a skip message.

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use vibrosweep::backend::Backend;
use vibrosweep::gpu::GpuBackend;
use vibrosweep::model::Instance;
use vibrosweep::sweep::{Sweep, Timing};

/// The nominal step of the benchmark sweep, s.
const NOMINAL_DT: f64 = 2e-5;

fn instance_steps(batch: &[(Instance, Timing)]) -> u64 {
    batch
        .iter()
        .map(|(_, t)| (t.t_end / NOMINAL_DT).round() as u64)
        .sum()
}

fn bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/bench.toml");
    let sweep = Sweep::load(&path).expect("sweeps/bench.toml");
    let mut gpu = match GpuBackend::new(std::env::var("VIBROSWEEP_ADAPTER").ok().as_deref()) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("gpu_sweep: skipped: no GPU adapter ({e})");
            return;
        }
    };
    eprintln!("gpu_sweep: adapter {}", gpu.device());
    let all: Vec<(Instance, Timing)> = (0..sweep.instance_count())
        .map(|i| sweep.instance(i).expect("instance"))
        .collect();
    // Every 8th instance: the whole parameter range at 1/8 of the cost.
    let sample: Vec<(Instance, Timing)> = all.iter().step_by(8).copied().collect();
    let mut group = c.benchmark_group("gpu_sweep");
    group.sample_size(10);
    for (name, batch) in [("bench_toml_1024", &sample), ("bench_toml_8192", &all)] {
        gpu.run_batch(batch).expect("warm-up run");
        group.throughput(Throughput::Elements(instance_steps(batch)));
        group.bench_function(name, |b| b.iter(|| gpu.run_batch(batch).expect("run")));
    }
    group.finish();
}

criterion_group!(
    name = benches;
    config = Criterion::default();
    targets = bench
);
criterion_main!(benches);
