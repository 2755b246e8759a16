#![expect(
    missing_docs,
    reason = "criterion's macros generate undocumented items"
)]
//! The yardstick for `gpu_sweep`: instance-steps per second of a naive WGSL kernel of the
//! bench sweep's equations (benches/naive_rk4.wgsl: fixed-step RK4, four force evaluations per
//! step, speed only) over the same 8,192 instances, on the same adapter. Issue 3 sets the
//! engine's bar at this kernel's speed (2.0-2.1e8 on lavapipe on the machine it was measured
//! on); running both here reads the engine's figure against this machine, not another.
//! Setup is outside the timed loop; upload, submissions and readback are inside. Without an
//! adapter it prints a skip message.

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use vibrosweep::model::Machine;
use vibrosweep::sweep::Sweep;
#[path = "naive/mod.rs"]
mod naive;

/// Steps per submission: under llvmpipe's 65,535 loop iterations per invocation.
const STEPS_PER_SUBMISSION: u32 = 12_500;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Run {
    step0: u32,
    steps: u32,
    settle: u32,
    total: u32,
    dt: f32,
    t_meas: f32,
    _pad: [f32; 2],
}

struct Naive {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::ComputePipeline,
    /// (omega, A cos beta, A sin beta, f_s) per instance.
    drive: Vec<[f32; 4]>,
    dt: f64,
    settle: u32,
    total: u32,
}

impl Naive {
    fn new(device: wgpu::Device, queue: wgpu::Queue, sweep: &Sweep) -> Naive {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("naive_rk4.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("naive_rk4.wgsl").into()),
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("naive_rk4"),
            layout: None,
            module: &module,
            entry_point: Some("integrate"),
            compilation_options: Default::default(),
            cache: None,
        });
        let mut drive = Vec::new();
        let mut timing = None;
        for i in 0..sweep.instance_count() {
            let (inst, t) = sweep.instance(i).expect("instance");
            let Machine::Kinematic { ax, ay, .. } = inst.machine else {
                panic!("sweeps/bench.toml: a kinematic machine");
            };
            let f_s = inst.material.expect("a lump").f_sliding;
            drive.push([inst.omega as f32, ax as f32, ay as f32, f_s as f32]);
            timing = Some(t);
        }
        let t = timing.expect("instances");
        Naive {
            device,
            queue,
            pipeline,
            drive,
            dt: t.dt,
            settle: (t.t_settle / t.dt).round() as u32,
            total: (t.t_end / t.dt).round() as u32,
        }
    }

    /// Integrates every instance; the mean transport speed (m/s), which keeps the work live.
    fn run(&self) -> f64 {
        let n = self.drive.len();
        let mut submissions = Vec::new();
        let mut step0 = 0;
        while step0 < self.total {
            let steps = STEPS_PER_SUBMISSION.min(self.total - step0);
            submissions.push(Run {
                step0,
                steps,
                settle: self.settle,
                total: self.total,
                dt: self.dt as f32,
                t_meas: ((self.total - self.settle) as f64 * self.dt) as f32,
                _pad: [0.0; 2],
            });
            step0 += steps;
        }
        let bytes = naive::run_kernel(
            &self.device,
            &self.queue,
            &self.pipeline,
            n,
            bytemuck::cast_slice(&self.drive),
            (n * 32) as u64,
            &submissions,
        );
        let lumps: &[[f32; 8]] = bytemuck::cast_slice(&bytes);
        lumps.iter().map(|l| f64::from(l[5])).sum::<f64>() / n as f64
    }
}

fn bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/bench.toml");
    let sweep = Sweep::load(&path).expect("sweeps/bench.toml");
    // The adapter gpu_sweep takes (the backend's own choice).
    let want = std::env::var("VIBROSWEEP_ADAPTER").ok();
    let (summary, device, queue) = match vibrosweep::gpu::open(want.as_deref()) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("naive_kernel: skipped: no GPU adapter ({e})");
            return;
        }
    };
    eprintln!(
        "naive_kernel: adapter {} ({}, {})",
        summary.name, summary.backend, summary.device_type
    );
    let naive = Naive::new(device, queue, &sweep);
    let speed = naive.run();
    eprintln!("naive_kernel: mean transport speed {speed:.4e} m/s");
    let steps = naive.drive.len() as u64 * u64::from(naive.total);
    let mut group = c.benchmark_group("naive_kernel");
    group.sample_size(10);
    group.throughput(Throughput::Elements(steps));
    group.bench_function("bench_toml_8192", |b| b.iter(|| naive.run()));
    group.finish();
}

criterion_group!(
    name = benches;
    config = Criterion::default();
    targets = bench
);
criterion_main!(benches);
