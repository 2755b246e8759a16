#![expect(
    missing_docs,
    reason = "criterion's macros generate undocumented items"
)]
//! The yardstick for `cpu_reference` (and a second one for `gpu_sweep`): issue 3's
//! "hand-written, two-thread, JIT-compiled loop over the same equations, one instance per
//! iteration" (a numba `prange` kernel there: 1.05e8 instance-steps/s in f32, 6.6e7 in f64 on
//! the machine the targets were set on), written here in Rust over the same 8,192 instances of
//! sweeps/bench.toml, in f32 and in f64, on rayon's threads. Its equations are those of
//! benches/naive_rk4.wgsl (a lump on a horizontal kinematic tray, compliant contact, Coulomb
//! friction regularised over V_EPS, fixed-step RK4, four force evaluations per step, speed only).
//! It is not a model (the engine's physics is src/cpu and shaders/): it measures what
//! this VM gives such a loop today, so that the targets (the f64 reference at half of the f64
//! loop, the GPU backend at twice the f32 loop) can be read in the same minutes.

use std::ops::{Add, Mul, Neg, Sub};
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rayon::prelude::*;
use vibrosweep::model::Machine;
use vibrosweep::sweep::Sweep;

/// The arithmetic the loop needs, for f32 and f64.
trait Real:
    Copy
    + Send
    + Sync
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Neg<Output = Self>
    + std::ops::Div<Output = Self>
{
    fn of(x: f64) -> Self;
    fn to_f64(self) -> f64;
    fn sin(self) -> Self;
    fn clamp1(self) -> Self;
}

impl Real for f32 {
    fn of(x: f64) -> Self {
        x as f32
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn sin(self) -> Self {
        f32::sin(self)
    }
    fn clamp1(self) -> Self {
        self.clamp(-1.0, 1.0)
    }
}

impl Real for f64 {
    fn of(x: f64) -> Self {
        x
    }
    fn to_f64(self) -> f64 {
        self
    }
    fn sin(self) -> Self {
        f64::sin(self)
    }
    fn clamp1(self) -> Self {
        self.clamp(-1.0, 1.0)
    }
}

const G: f64 = 9.81;
const M: f64 = 1.0;
/// (2 pi 1000)^2 N/m and 2 zeta sqrt(c m), zeta = 0.2155: as benches/naive_rk4.wgsl.
const C: f64 = 39_478_417.6;
const D: f64 = 2708.0;
const V_EPS: f64 = 1e-3;

/// (omega, A cos beta, A sin beta, f_s) of one instance.
type Drive = [f64; 4];

/// (r', r'', u', u'') at phase angle `a` for the state (r, r', u, u'): r the gap (r < 0
/// pressed), u the position along the tray relative to it.
#[inline(always)]
fn rhs<T: Real>(s: [T; 4], a: T, p: [T; 4]) -> [T; 4] {
    let w2 = p[0] * p[0];
    let sn = a.sin();
    let ax = -(p[1] * w2 * sn);
    let ay = -(p[2] * w2 * sn);
    let zero = T::of(0.0);
    let mut n = zero;
    if s[0] < zero {
        let f = -(T::of(C) * s[0]) - T::of(D) * s[1];
        n = if f > zero { f } else { zero };
    }
    let ft = -(p[3] * n * (s[3] / T::of(V_EPS)).clamp1());
    [s[1], n / T::of(M) - T::of(G) - ay, s[3], ft / T::of(M) - ax]
}

#[inline(always)]
fn axpy<T: Real>(s: [T; 4], h: T, k: [T; 4]) -> [T; 4] {
    [
        s[0] + h * k[0],
        s[1] + h * k[1],
        s[2] + h * k[2],
        s[3] + h * k[3],
    ]
}

/// One instance from rest on the tray over `total` steps of `dt`; its transport speed over the
/// steps from `settle` on.
fn integrate<T: Real>(drive: &Drive, dt: f64, settle: u32, total: u32) -> f64 {
    let p = drive.map(T::of);
    let h = T::of(dt);
    let half = T::of(0.5 * dt);
    let sixth = T::of(dt / 6.0);
    let two = T::of(2.0);
    // The phase per step; each step's own phase from its index (never accumulated).
    let da = T::of(drive[0] * dt);
    let half_da = T::of(0.5 * drive[0] * dt);
    let mut s = [T::of(0.0); 4];
    let mut u0 = T::of(0.0);
    for n in 0..total {
        if n == settle {
            u0 = s[2];
        }
        let a = da * T::of(f64::from(n));
        let k1 = rhs(s, a, p);
        let k2 = rhs(axpy(s, half, k1), a + half_da, p);
        let k3 = rhs(axpy(s, half, k2), a + half_da, p);
        let k4 = rhs(axpy(s, h, k3), a + da, p);
        for j in 0..4 {
            s[j] = s[j] + sixth * (k1[j] + two * k2[j] + two * k3[j] + k4[j]);
        }
    }
    (s[2] - u0).to_f64() / (f64::from(total - settle) * dt)
}

/// Every instance, one per iteration of rayon's parallel loop; the mean speed keeps it live.
fn run<T: Real>(drives: &[Drive], dt: f64, settle: u32, total: u32) -> f64 {
    let sum: f64 = drives
        .par_iter()
        .map(|d| integrate::<T>(d, dt, settle, total))
        .sum();
    sum / drives.len() as f64
}

fn bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/bench.toml");
    let sweep = Sweep::load(&path).expect("sweeps/bench.toml");
    let mut drives = Vec::new();
    let mut timing = None;
    for i in 0..sweep.instance_count() {
        let (inst, t) = sweep.instance(i).expect("instance");
        let Machine::Kinematic { ax, ay, .. } = inst.machine else {
            panic!("sweeps/bench.toml: a kinematic machine");
        };
        let f_s = inst.material.expect("a lump").f_sliding;
        drives.push([inst.omega, ax, ay, f_s]);
        timing = Some(t);
    }
    let t = timing.expect("instances");
    let dt = t.dt;
    let settle = (t.t_settle / dt).round() as u32;
    let total = (t.t_end / dt).round() as u32;
    // A sample as the CPU reference's bench takes (the same hash), and all 8,192 for f32.
    let n = drives.len() as u64;
    let sample: Vec<Drive> = (0..512u64)
        .map(|k| drives[((k * 2_654_435_761) % n) as usize])
        .collect();
    eprintln!(
        "naive_cpu: mean transport speed f32 {:.4e} m/s, f64 {:.4e} m/s ({} threads)",
        run::<f32>(&sample, dt, settle, total),
        run::<f64>(&sample, dt, settle, total),
        rayon::current_num_threads()
    );
    let mut group = c.benchmark_group("naive_cpu");
    group.sample_size(10);
    group.throughput(Throughput::Elements(sample.len() as u64 * u64::from(total)));
    group.bench_function("f64, 512 instances", |b| {
        b.iter(|| run::<f64>(&sample, dt, settle, total))
    });
    group.bench_function("f32, 512 instances", |b| {
        b.iter(|| run::<f32>(&sample, dt, settle, total))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
