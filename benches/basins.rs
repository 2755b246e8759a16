#![expect(
    missing_docs,
    reason = "criterion's macros generate undocumented items"
)]
//! The cost of `[basins] states = 32` (MODEL.md section 8) against a plain run of the same
//! instances of sweeps/bench.toml, on the f64 reference and (where an adapter is found) the
//! GPU backend, through `analysis::run_batch` as `run` calls it. Throughput counts the nominal
//! steps of every run, the members included; the time per iteration is the cost.

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use vibrosweep::analysis::basins::BasinSpec;
use vibrosweep::analysis::{run_batch, runs_per_instance};
use vibrosweep::backend::Backend;
use vibrosweep::gpu::GpuBackend;
use vibrosweep::sweep::Sweep;
use vibrosweep::CpuBackend;

fn bench_basins(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/bench.toml");
    let sweep = Sweep::load(&path).expect("sweeps/bench.toml loads");
    let n = sweep.instance_count();
    let sample: u64 = std::env::var("VIBROSWEEP_BENCH_SAMPLE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(64);
    // Spread over every axis, as benches/cpu_reference.rs does.
    let batch: Vec<_> = (0..sample.min(n))
        .map(|k| sweep.instance((k * 2_654_435_761) % n).unwrap())
        .collect();
    let steps: f64 = batch.iter().map(|(_, t)| t.t_end / t.dt).sum();
    let plain = sweep.run;
    let mut basins = sweep.run;
    basins.basins = BasinSpec {
        states: 32,
        seed: 1,
    };
    let mut backends: Vec<Box<dyn Backend>> = vec![Box::new(CpuBackend::new(None).unwrap())];
    match GpuBackend::new(None) {
        Ok(g) => backends.push(Box::new(g)),
        Err(e) => eprintln!("basins bench: no GPU backend ({e}); the reference only"),
    }
    let mut group = c.benchmark_group("basins");
    group.sample_size(10);
    for be in &mut backends {
        let name = be.name();
        be.prepare(&batch, &mut |_| {}).unwrap();
        for (label, run) in [("plain", &plain), ("states = 32", &basins)] {
            let runs = runs_per_instance(run) as f64;
            group.throughput(Throughput::Elements((steps * runs) as u64));
            group.bench_function(
                format!("{name}, bench.toml, {} instances, {label}", batch.len()),
                |b| b.iter(|| run_batch(be.as_mut(), &batch, 0, run).unwrap()),
            );
        }
    }
    group.finish();
}

criterion_group!(benches, bench_basins);
criterion_main!(benches);
