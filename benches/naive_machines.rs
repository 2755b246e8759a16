#![expect(
    missing_docs,
    reason = "criterion's macros generate undocumented items"
)]
//! A yardstick per machine kind with dynamics: a naive WGSL kernel of the same equations
//! (benches/naive_machines.wgsl: fixed-step RK4, no event location, speed only, the state in
//! registers) over the same
//! instances as the engine, on the same adapter, beside the engine (the GPU backend) and the
//! f64 reference on them:
//! - `one_mass_lump`: sweeps/one_mass.toml's lump half (compliant lump, force drive);
//! - `one_mass_bulk`: its 8-layer half;
//! - `two_mass_magnet`: sweeps/two_mass.toml (half-wave electromagnet, 4-layer bulk).
//!
//! Throughput is in nominal instance-steps (simulated time over each instance's step), the
//! same count for all three, so their elements/s compare directly. Without an adapter only
//! the reference is measured.

use std::path::Path;

use criterion::{criterion_group, criterion_main, BenchmarkGroup, Criterion, Throughput};
use vibrosweep::backend::Backend;
use vibrosweep::gpu::GpuBackend;
use vibrosweep::model::{Contact, Drive, Instance, Machine, Supply};
use vibrosweep::sweep::{Sweep, Timing};
use vibrosweep::CpuBackend;
#[path = "naive/mod.rs"]
mod naive;

/// The kernel: the state in registers (a lump's as scalars, a column's as vec4s of layers
/// with layers beyond K masked). `integrate` (the same equations with the state in an array
/// indexed by layer) is kept in the shader to show what dynamic indexing costs: set ENTRY to
/// it and compare.
const ENTRY: &str = "integrate_column";

/// Steps per submission: under llvmpipe's 65,535 loop iterations per invocation.
const STEPS_PER_SUBMISSION: u32 = 5_000;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Run {
    step0: u32,
    steps: u32,
    kind: u32,
    drive: u32,
}

/// One lane's constants, as benches/naive_machines.wgsl reads them (8 x vec4).
#[rustfmt::skip]
fn lane(inst: &Instance, t: &Timing) -> [f32; 32] {
    let mut p = [0f32; 32];
    let (settle, total) = ((t.t_settle / t.dt).round(), (t.t_end / t.dt).round());
    let head = [inst.omega, inst.beta.sin(), inst.beta.cos(), t.dt];
    let gravity = [inst.g_u, inst.g_w, settle, total];
    let machine = match inst.machine {
        Machine::OneMass { m, x, y } => [m, x.c_pos, x.c_neg, x.n, y.c_pos, y.c_neg, y.n, 0.0],
        Machine::TwoMass { m1, m2, c, n, c1, n1, c2, n2 } => [m1, m2, c, n, c1, n1, c2, n2],
        Machine::Kinematic { .. } => panic!("a machine with dynamics"),
    };
    let drive = match inst.drive {
        Drive::Force { f0 } => [f0, 0.0, 0.0, 0.0],
        Drive::Electromagnetic { b, c0, k, delta, .. } => [b, c0, k, delta],
        Drive::Kinematic => panic!("a driven machine"),
    };
    let mat = inst.material.expect("material on the tray");
    let Contact::Compliant { c_tray, d_tray, c_layer, d_layer, .. } = mat.contact else {
        panic!("a compliant contact (a rigid lump has no naive form)");
    };
    let material = [mat.m_t, mat.layers as f64, c_tray, d_tray, c_layer, d_layer, mat.f_sliding, 0.0];
    for (k, v) in head.iter().chain(&gravity).chain(&machine).chain(&drive).chain(&material).enumerate() {
        p[k] = *v as f32;
    }
    p
}

struct Naive {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::ComputePipeline,
    lanes: Vec<[f32; 32]>,
    run: Run,
    longest: u32,
}

impl Naive {
    fn new(device: wgpu::Device, queue: wgpu::Queue, batch: &[(Instance, Timing)]) -> Naive {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("naive_machines.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("naive_machines.wgsl").into()),
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("naive_machines"),
            layout: None,
            module: &module,
            entry_point: Some(ENTRY),
            compilation_options: Default::default(),
            cache: None,
        });
        let (inst, _) = &batch[0];
        let kind = u32::from(matches!(inst.machine, Machine::TwoMass { .. }));
        let drive = match inst.drive {
            Drive::Electromagnetic {
                supply: Supply::HalfWave,
                ..
            } => 2,
            Drive::Electromagnetic { .. } => 1,
            _ => 0,
        };
        let lanes: Vec<[f32; 32]> = batch.iter().map(|(i, t)| lane(i, t)).collect();
        let longest = lanes.iter().map(|p| p[7] as u32).max().unwrap_or(0);
        let run = Run {
            step0: 0,
            steps: 0,
            kind,
            drive,
        };
        Naive {
            device,
            queue,
            pipeline,
            lanes,
            run,
            longest,
        }
    }

    /// Integrates every instance; the mean transport speed (m/s), which keeps the work live.
    fn run(&self) -> f64 {
        let n = self.lanes.len();
        let mut submissions = Vec::new();
        let mut step0 = 0;
        while step0 < self.longest {
            let steps = STEPS_PER_SUBMISSION.min(self.longest - step0);
            submissions.push(Run {
                step0,
                steps,
                ..self.run
            });
            step0 += steps;
        }
        let out = naive::run_kernel(
            &self.device,
            &self.queue,
            &self.pipeline,
            n,
            bytemuck::cast_slice(&self.lanes),
            (n * 32 * 4) as u64,
            &submissions,
        );
        let states: &[[f32; 32]] = bytemuck::cast_slice(&out);
        states.iter().map(|s| f64::from(s[31])).sum::<f64>() / n as f64
    }
}

/// Nominal instance-steps of a batch.
fn instance_steps(batch: &[(Instance, Timing)]) -> u64 {
    batch
        .iter()
        .map(|(_, t)| (t.t_end / t.dt).round() as u64)
        .sum()
}

fn cases() -> Vec<(&'static str, Vec<(Instance, Timing)>)> {
    let load = |name: &str| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("sweeps/{name}.toml"));
        let sweep = Sweep::load(&path).expect("bundled sweep");
        (0..sweep.instance_count())
            .map(|i| sweep.instance(i).expect("instance"))
            .collect::<Vec<_>>()
    };
    let layers = |b: &(Instance, Timing)| b.0.material.map_or(0, |m| m.layers);
    let one_mass = load("one_mass");
    vec![
        (
            "one_mass_lump",
            one_mass
                .iter()
                .filter(|b| layers(b) == 1)
                .cloned()
                .collect(),
        ),
        (
            "one_mass_bulk",
            one_mass
                .iter()
                .filter(|b| layers(b) == 8)
                .cloned()
                .collect(),
        ),
        ("two_mass_magnet", load("two_mass")),
    ]
}

fn measure(
    group: &mut BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    batch: &[(Instance, Timing)],
    gpu: Option<&mut GpuBackend>,
) {
    let mut cpu = CpuBackend::new(None).expect("reference");
    group.throughput(Throughput::Elements(instance_steps(batch)));
    group.bench_function(format!("{name}/reference"), |b| {
        b.iter(|| cpu.run_batch(batch).expect("reference run"))
    });
    let Some(gpu) = gpu else { return };
    gpu.run_batch(batch)
        .expect("engine warm-up (compiles the variant)");
    group.bench_function(format!("{name}/engine"), |b| {
        b.iter(|| gpu.run_batch(batch).expect("engine run"))
    });
    let want = std::env::var("VIBROSWEEP_ADAPTER").ok();
    let (_, device, queue) = vibrosweep::gpu::open(want.as_deref()).expect("adapter");
    let naive = Naive::new(device, queue, batch);
    eprintln!(
        "naive_machines: {name}: naive mean transport speed {:.4e} m/s",
        naive.run()
    );
    group.bench_function(format!("{name}/naive"), |b| b.iter(|| naive.run()));
}

fn bench(c: &mut Criterion) {
    let mut gpu = match GpuBackend::new(std::env::var("VIBROSWEEP_ADAPTER").ok().as_deref()) {
        Ok(g) => {
            eprintln!("naive_machines: adapter {}", g.device());
            Some(g)
        }
        Err(e) => {
            eprintln!("naive_machines: no GPU adapter ({e}): the reference only");
            None
        }
    };
    let mut group = c.benchmark_group("naive_machines");
    group.sample_size(10);
    for (name, batch) in cases() {
        measure(&mut group, name, &batch, gpu.as_mut());
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
