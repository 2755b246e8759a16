#![expect(
    missing_docs,
    reason = "criterion's macros generate undocumented items"
)]
//! Throughput of the f64 CPU reference on sweeps/bench.toml, in nominal instance-steps per
//! second (simulated time over the nominal step), through the same backend `run` uses.

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use vibrosweep::backend::Backend;
use vibrosweep::sweep::Sweep;
use vibrosweep::CpuBackend;

fn bench_sweep(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/bench.toml");
    let sweep = Sweep::load(&path).expect("sweeps/bench.toml loads");
    // A sample of the grid, sized so that one iteration takes a few seconds on 2 cores.
    let n = sweep.instance_count();
    let sample: u64 = std::env::var("VIBROSWEEP_BENCH_SAMPLE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(512);
    // A multiplicative hash spreads the sample over every axis (a plain stride would alias
    // with the mixed-radix numbering).
    let batch: Vec<_> = (0..sample.min(n))
        .map(|k| sweep.instance((k * 2_654_435_761) % n).unwrap())
        .collect();
    let steps: f64 = batch.iter().map(|(_, t)| t.t_end / t.dt).sum();
    let mut backend = CpuBackend::new(None).unwrap();
    let mut group = c.benchmark_group("cpu_reference");
    group.sample_size(10);
    group.throughput(Throughput::Elements(steps as u64));
    group.bench_function(
        format!(
            "bench.toml, {} instances, {} threads",
            batch.len(),
            rayon::current_num_threads()
        ),
        |b| b.iter(|| backend.run_batch(&batch).unwrap()),
    );
    group.finish();
}

criterion_group!(benches, bench_sweep);
criterion_main!(benches);
