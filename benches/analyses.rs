#![expect(
    missing_docs,
    reason = "criterion's macros generate undocumented items"
)]
//! What the analyses of MODEL.md section 8 cost against a plain run of the same instances, on
//! the f64 reference and (where an adapter is found) the GPU backend.
//!
//! - A sample of sweeps/bench.toml (`VIBROSWEEP_BENCH_SAMPLE`, default 64 on the reference and
//!   512 on the GPU, hashed over the grid) run plain, with `ensemble = 8`, with `lyapunov = true` and with `[basins] states =
//!   32`, each sweep read from bench.toml's text with that one key added, through
//!   `analysis::run_batch` as `run` calls it.
//! - A ramp: sweeps/afr.toml's walks shortened to 15 frequencies (each value settles and
//!   measures as in afr.toml), through `analysis::ramp::run_range` as `run` calls it, against
//!   the same values run as plain instances from rest (the same steps, nothing carried).
//!
//! Throughput counts the nominal steps of every run, members and twins included; the time per
//! iteration beside the plain one is the cost.

use std::path::{Path, PathBuf};

use criterion::{criterion_group, criterion_main, BenchmarkGroup, Criterion, Throughput};
use vibrosweep::analysis::{ramp, run_batch, runs_per_instance};
use vibrosweep::backend::Backend;
use vibrosweep::gpu::GpuBackend;
use vibrosweep::model::Instance;
use vibrosweep::sweep::{Sweep, Timing};
use vibrosweep::CpuBackend;

fn sweep_file(name: &str) -> (PathBuf, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("sweeps/{name}.toml"));
    let text = std::fs::read_to_string(&path).expect("a bundled sweep");
    (path, text)
}

/// bench.toml with `extra` added to its `[run]` (or appended, for a table of its own).
fn bench_variant(text: &str, path: &Path, run_key: Option<&str>, table: &str) -> Sweep {
    let mut t = match run_key {
        Some(k) => text.replacen("[run]\n", &format!("[run]\n{k}\n"), 1),
        None => text.to_string(),
    };
    t.push_str(table);
    Sweep::from_toml(&t, path).expect("bench.toml's variant loads")
}

fn steps_of(batch: &[(Instance, Timing)]) -> f64 {
    batch.iter().map(|(_, t)| t.t_end / t.dt).sum()
}

fn backends() -> Vec<Box<dyn Backend>> {
    let mut b: Vec<Box<dyn Backend>> = vec![Box::new(CpuBackend::new(None).unwrap())];
    match GpuBackend::new(None) {
        Ok(g) => b.push(Box::new(g)),
        Err(e) => eprintln!("analyses bench: no GPU backend ({e}); the reference only"),
    }
    b
}

fn bench_sample(group: &mut BenchmarkGroup<'_, criterion::measurement::WallTime>) {
    let (path, text) = sweep_file("bench");
    let variants = [
        ("plain", bench_variant(&text, &path, None, "")),
        (
            "ensemble = 8",
            bench_variant(&text, &path, Some("ensemble = 8"), ""),
        ),
        (
            "lyapunov",
            bench_variant(&text, &path, Some("lyapunov = true"), ""),
        ),
        (
            "basins states = 32",
            bench_variant(&text, &path, None, "\n[basins]\nstates = 32\nseed = 1\n"),
        ),
    ];
    let n = variants[0].1.instance_count();
    let given: Option<u64> = std::env::var("VIBROSWEEP_BENCH_SAMPLE")
        .ok()
        .and_then(|s| s.parse().ok());
    for mut be in backends() {
        let name = be.name();
        // The GPU needs more lanes than the reference threads: 64 instances leave lavapipe's
        // SIMD groups nearly idle, so that a plain run is mostly a few lanes' latency.
        let sample = given.unwrap_or(if name == "cpu" { 64 } else { 512 });
        // A multiplicative hash spreads the sample over every axis, as in
        // benches/cpu_reference.rs.
        let picks: Vec<u64> = (0..sample.min(n))
            .map(|k| (k * 2_654_435_761) % n)
            .collect();
        for (label, sw) in &variants {
            let batch: Vec<_> = picks.iter().map(|&i| sw.instance(i).unwrap()).collect();
            // Compile the variant (the twin's pause, the members' lanes) outside the timing.
            be.prepare(&batch, &mut |_| {}).unwrap();
            run_batch(be.as_mut(), &batch[..1], 0, &sw.run).unwrap();
            let runs = runs_per_instance(&sw.run) as f64;
            group.throughput(Throughput::Elements((steps_of(&batch) * runs) as u64));
            group.bench_function(
                format!("{name}, bench.toml, {} instances, {label}", batch.len()),
                |b| b.iter(|| run_batch(be.as_mut(), &batch, 0, &sw.run).unwrap()),
            );
        }
    }
}

fn bench_ramp(group: &mut BenchmarkGroup<'_, criterion::measurement::WallTime>) {
    let (path, text) = sweep_file("afr");
    let short = text.replacen(
        "linspace = [40.0, 54.0, 57]",
        "linspace = [40.0, 54.0, 15]",
        1,
    );
    assert_ne!(short, text, "afr.toml's ramp line moved: update this bench");
    let sw = Sweep::from_toml(&short, &path).expect("the shortened afr.toml loads");
    let n = sw.instance_count();
    let walks = ramp::walks_of(&sw, 0..n).unwrap();
    let values: Vec<(Instance, Timing)> = walks
        .iter()
        .flat_map(|w| w.iter().map(|(_, i, t)| (*i, *t)))
        .collect();
    let steps = steps_of(&values);
    for mut be in backends() {
        let name = be.name();
        be.prepare(&values, &mut |_| {}).unwrap();
        ramp::run_range(&sw, be.as_mut(), 0..1).unwrap();
        group.throughput(Throughput::Elements(steps as u64));
        group.bench_function(
            format!("{name}, afr.toml, {} values from rest, plain", values.len()),
            |b| b.iter(|| run_batch(be.as_mut(), &values, 0, &sw.run).unwrap()),
        );
        group.bench_function(
            format!(
                "{name}, afr.toml, {n} walks of {} values, ramp",
                walks[0].len()
            ),
            |b| b.iter(|| ramp::run_range(&sw, be.as_mut(), 0..n).unwrap()),
        );
    }
}

fn bench_analyses(c: &mut Criterion) {
    let mut group = c.benchmark_group("analyses");
    group.sample_size(10);
    bench_sample(&mut group);
    bench_ramp(&mut group);
    group.finish();
}

criterion_group!(benches, bench_analyses);
criterion_main!(benches);
