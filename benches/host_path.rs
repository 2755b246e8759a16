#![expect(
    missing_docs,
    reason = "criterion's macros generate undocumented items"
)]
//! The host's work per instance on the GPU path, apart from the kernel: decoding the grid,
//! packing parameters and initial states for the lanes, the f64 metrics from a lane's final
//! state, and the CSV row. Short runs (scripts/ten_million.sh's instances: 200 steps) are
//! bound by these, so each is measured per instance (criterion's elements/s); with an
//! adapter, the whole GPU run of the same instances too (upload, kernel, readback, finish,
//! CSV), for the share the host takes of it.

use std::path::Path;

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use vibrosweep::backend::{Backend, Precision};
use vibrosweep::gpu::{finish, prepare, GpuBackend};
use vibrosweep::model::Instance;
use vibrosweep::output::csv_sink::CsvSink;
use vibrosweep::sweep::{Sweep, Timing};

/// scripts/ten_million.sh's sweep at 20,000 instances: rigid lump on a kinematic tray, 2
/// settling and 2 measured cycles of 50 steps.
const SHORT_RUNS: &str = r#"
name = "short_runs"
[run]
settle_cycles = 2
measure_cycles = 2
steps_per_cycle = 50
[machine]
kind = "kinematic"
vibration_angle = 30.0
amplitude = 1.0e-3
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.3
[material.friction]
static = 0.5
sliding = 0.4
[[axis]]
key = "drive.frequency"
linspace = [10.0, 100.0, 100]
[[axis]]
key = "machine.amplitude"
linspace = [0.1e-3, 3.0e-3, 20]
[[axis]]
key = "machine.vibration_angle"
linspace = [5.0, 85.0, 10]
"#;

fn bench(c: &mut Criterion) {
    let sweep = Sweep::from_toml(SHORT_RUNS, Path::new("short_runs.toml")).expect("sweep");
    let n = sweep.instance_count();
    let batch: Vec<(Instance, Timing)> = (0..n)
        .map(|i| sweep.instance(i).expect("instance"))
        .collect();
    let mut group = c.benchmark_group("host_path");
    group.throughput(Throughput::Elements(n));
    group.sample_size(10);

    group.bench_function("decode grid point", |b| {
        b.iter(|| {
            for i in 0..n {
                black_box(sweep.instance(i).expect("instance"));
                black_box(sweep.column_values(i));
            }
        })
    });
    group.bench_function("pack lane", |b| {
        b.iter(|| {
            for (inst, timing) in &batch {
                black_box(prepare::params(inst, timing));
                black_box(prepare::initial_state(inst));
            }
        })
    });

    let gpu = GpuBackend::new(std::env::var("VIBROSWEEP_ADAPTER").ok().as_deref());
    let states = match gpu {
        Ok(mut g) => {
            eprintln!("host_path: adapter {}", g.device());
            let states = g.run_raw(&batch).expect("GPU run");
            group.bench_function("whole GPU run", |b| {
                b.iter(|| black_box(g.run_batch(&batch).expect("GPU run")))
            });
            states
        }
        Err(e) => {
            // Lanes as they start: finish still walks every accumulator.
            eprintln!("host_path: no GPU adapter ({e}): metrics from initial states");
            batch
                .iter()
                .map(|(inst, _)| prepare::initial_state(inst))
                .collect()
        }
    };
    group.bench_function("metrics from lane", |b| {
        b.iter(|| {
            for ((inst, timing), s) in batch.iter().zip(&states) {
                black_box(finish::metrics(inst, timing, s, &[], &[]));
            }
        })
    });

    let rows: Vec<_> = batch
        .iter()
        .zip(&states)
        .map(|((inst, timing), s)| finish::metrics(inst, timing, s, &[], &[]))
        .collect();
    let dir = tempfile::tempdir().expect("temporary folder");
    group.bench_function("CSV row (f32)", |b| {
        b.iter(|| {
            let mut sink =
                CsvSink::create(&dir.path().join("rows.csv"), &sweep.columns()).expect("sink");
            for (i, m) in rows.iter().enumerate() {
                sink.write(i as u64, &sweep.column_values(i as u64), m, Precision::F32)
                    .expect("row");
            }
            sink.flush().expect("flush");
        })
    });
    let swept: Vec<Vec<f64>> = (0..n).map(|i| sweep.column_values(i)).collect();
    group.bench_function("CSV rows (f32, a batch on every core)", |b| {
        b.iter(|| {
            let mut sink =
                CsvSink::create(&dir.path().join("rows.csv"), &sweep.columns()).expect("sink");
            sink.write_rows(0, &rows, &swept, Precision::F32)
                .expect("rows");
            sink.flush().expect("flush");
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
