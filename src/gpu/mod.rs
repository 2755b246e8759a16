//! The wgpu f32 backend (issue 3): adapter choice, the parameter block shared with the WGSL
//! integrator, pipelines specialised per option set, chunked and bounded dispatch, and the
//! conversion of the shader's accumulators into [`Metrics`] rows.
//!
//! Data path: `(Instance, Timing)` -> [`prepare`] (f64 -> f32 block + initial state) ->
//! [`dispatch`] (chunks, submissions, readback) -> [`finish`] (f64 metrics).

mod context;
mod dispatch;
pub mod finish;
pub mod layout;
mod lyapunov;
mod order;
mod pipeline;
pub mod prepare;
mod ramp;
pub mod shaders;

use std::collections::BTreeMap;

use rayon::prelude::*;

use crate::profile::{self, Stage};

pub use context::{list_adapters, open, AdapterSummary};

use crate::backend::{Backend, Precision, SetupEvent};
use crate::error::{Error, GpuFaultKind, Result};
use crate::metrics::Metrics;
use crate::model::Instance;
use crate::sweep::Timing;
use shaders::Variant;

/// Host memory the chunk buffers may take on a software adapter (its buffers live in RAM).
const SOFTWARE_BUDGET: u64 = 512 << 20;
/// Device memory the chunk buffers may take on a hardware adapter.
const HARDWARE_BUDGET: u64 = 2 << 30;

/// The wgpu backend.
pub struct GpuBackend {
    summary: AdapterSummary,
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipelines: pipeline::Pipelines,
    buffers: Option<dispatch::Buffers>,
    pacer: dispatch::Pacer,
    max_chunk: usize,
    work_limit: Option<u32>,
    skip: u32,
    cut_after: u32,
    raw: Option<Vec<layout::GpuState>>,
    faults: Option<FaultPlan>,
    chunks_started: u32,
    lost: std::sync::Arc<std::sync::atomic::AtomicBool>,
    notes: Vec<String>,
    /// The last chunk's packed lanes (parameters, initial states) and readback: each chunk
    /// reuses their memory.
    packed: (Vec<layout::GpuParams>, Vec<layout::GpuState>),
    readback: dispatch::Readback,
}

/// The fewest lanes a chunk is cut down to after the adapter ran out of memory.
const MIN_CHUNK: usize = 64;

/// Faults to inject, for tests of the recovery (the `VIBROSWEEP_GPU_FAULT` environment
/// variable, `KIND[:AFTER[:COUNT]]`, or [`GpuBackend::inject_faults`]): after `after` chunks
/// ran, the next `count` chunk attempts fail with `kind` as a real fault would.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FaultPlan {
    /// The fault.
    pub kind: GpuFaultKind,
    /// Chunks that run before the first fault.
    pub after: u32,
    /// Attempts that fail (u32::MAX: all; a lost device stays lost by default).
    pub count: u32,
}

impl FaultPlan {
    /// Parse `oom|lost[:AFTER[:COUNT]]` (COUNT default: 1 for oom, every attempt for lost).
    pub fn parse(text: &str) -> Result<FaultPlan> {
        let bad = || {
            Error::Usage(format!(
                "VIBROSWEEP_GPU_FAULT={text}: allowed: oom|lost[:AFTER[:COUNT]] (whole numbers)"
            ))
        };
        let mut it = text.split(':');
        let kind = match it.next() {
            Some("oom") => GpuFaultKind::OutOfMemory,
            Some("lost") => GpuFaultKind::Lost,
            _ => return Err(bad()),
        };
        let mut num = |default: u32| -> Result<u32> {
            it.next()
                .map_or(Ok(default), |v| v.parse().map_err(|_| bad()))
        };
        let after = num(0)?;
        let count = num(if kind == GpuFaultKind::Lost {
            u32::MAX
        } else {
            1
        })?;
        if it.next().is_some() {
            return Err(bad());
        }
        Ok(FaultPlan { kind, after, count })
    }
}

impl GpuBackend {
    /// adapter: case-insensitive substring of the adapter name; None = best (hardware first,
    /// then software). `Err(Error::Run(..))` naming what was found when nothing matches or
    /// there is no adapter.
    pub fn new(adapter: Option<&str>) -> Result<GpuBackend> {
        let (summary, device, queue) = context::open(adapter)?;
        let pipelines = pipeline::Pipelines::new(&device);
        let lost = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = lost.clone();
        device.set_device_lost_callback(move |_, _| {
            flag.store(true, std::sync::atomic::Ordering::SeqCst);
        });
        let faults = match std::env::var("VIBROSWEEP_GPU_FAULT") {
            Ok(v) if !v.is_empty() => Some(FaultPlan::parse(&v)?),
            _ => None,
        };
        Ok(GpuBackend {
            summary,
            device,
            queue,
            pipelines,
            buffers: None,
            pacer: dispatch::Pacer {
                rate: None,
                target_s: 0.5,
                fixed: None,
            },
            max_chunk: usize::MAX,
            work_limit: None,
            skip: layout::SKIP_FLIGHT | layout::SKIP_PRESSED | layout::SKIP_STAGES,
            cut_after: 0,
            raw: None,
            faults,
            chunks_started: 0,
            lost,
            notes: Vec::new(),
            packed: (Vec::new(), Vec::new()),
            readback: dispatch::Readback::default(),
        })
    }

    /// Inject faults (tests of the recovery; None: none).
    #[doc(hidden)]
    pub fn inject_faults(&mut self, plan: Option<FaultPlan>) {
        self.faults = plan;
        self.chunks_started = 0;
    }

    /// The chunk size in use after the adapter ran out of memory (usize::MAX: not capped).
    pub fn max_chunk(&self) -> usize {
        self.max_chunk
    }

    /// The adapter in use.
    pub fn adapter(&self) -> &AdapterSummary {
        &self.summary
    }

    /// Cap on instances per dispatch chunk (tests use it to prove chunked == unchunked).
    pub fn set_max_chunk(&mut self, n: usize) {
        self.max_chunk = n.max(1);
    }

    /// Loop-iteration budget of one submission in place of the adapter's (None: the
    /// adapter's). Tests use a small one to put many more submission boundaries into a run,
    /// and one above the limiter's to make it cut: the rows must not change.
    pub fn set_work_limit(&mut self, n: Option<u32>) {
        self.work_limit = n;
    }

    /// The work limit in use when set or lowered after a cut (None: the adapter's default).
    pub fn work_limit(&self) -> Option<u32> {
        self.work_limit
    }

    /// Work after which every invocation abandons its loops, as the loop limiter of Mesa
    /// 22.3's llvmpipe does after 65,535 iterations (None: never). Tests use it on drivers
    /// without such a limiter, so that the rerun of a cut chunk is exercised on every adapter.
    /// Set, runs use variants of their own (`Variant::cut_hook`): the others have no such code.
    #[doc(hidden)]
    pub fn set_cut_after(&mut self, work: Option<u32>) {
        self.cut_after = work.unwrap_or(0);
    }

    /// Grid steps per submission in place of the measured pace (None: measured). Tests use a
    /// small one: the rows must not depend on where submissions end.
    #[doc(hidden)]
    pub fn set_step_budget(&mut self, steps: Option<u32>) {
        self.pacer.fixed = steps;
    }

    /// Which work may be skipped, bits `layout::SKIP_*` (tests compare with doing it; the
    /// default is all).
    #[doc(hidden)]
    pub fn set_skip(&mut self, bits: u32) {
        self.skip = bits;
    }

    /// Largest chunk for a Poincare stride: dispatch, binding and memory limits.
    fn chunk_limit(&self, ring_stride: usize) -> usize {
        let l = self.device.limits();
        let by_dispatch =
            l.max_compute_workgroups_per_dimension as u64 * shaders::WORKGROUP_SIZE as u64;
        let binding = l.max_storage_buffer_binding_size.min(l.max_buffer_size);
        let by_state = binding / std::mem::size_of::<layout::GpuState>() as u64;
        let by_params = binding / std::mem::size_of::<layout::GpuParams>() as u64;
        let by_ring = if ring_stride > 0 {
            binding / (4 * ring_stride as u64)
        } else {
            u64::MAX
        };
        let budget = if self.summary.is_software {
            SOFTWARE_BUDGET
        } else {
            HARDWARE_BUDGET
        };
        let by_memory = budget / dispatch::bytes_per_instance(ring_stride);
        [
            by_dispatch,
            by_state,
            by_params,
            by_ring,
            by_memory,
            self.max_chunk as u64,
        ]
        .into_iter()
        .min()
        .unwrap_or(1)
        .max(1) as usize
    }

    /// Raw final states of a batch of one option key (debugging and tests).
    #[doc(hidden)]
    pub fn run_raw(&mut self, batch: &[(Instance, Timing)]) -> Result<Vec<layout::GpuState>> {
        let items: Vec<&(Instance, Timing)> = batch.iter().collect();
        self.raw = Some(Vec::new());
        self.run_group(&items)?;
        Ok(self.raw.take().unwrap_or_default())
    }

    /// Run instances that share one (machine, drive, contact) key.
    fn run_group(&mut self, items: &[&(Instance, Timing)]) -> Result<Vec<Metrics>> {
        self.run_group_as(items, variant_of(items, self.cut_after != 0))
    }

    /// [`Self::run_group`] on a given variant (one that covers the items' options).
    fn run_group_as(
        &mut self,
        items: &[&(Instance, Timing)],
        variant: Variant,
    ) -> Result<Vec<Metrics>> {
        // run.lyapunov: each instance as two lanes, the instance and its twin (lyapunov.rs).
        let lyap = items.iter().any(|(_, t)| t.lyapunov);
        let doubled: Vec<&(Instance, Timing)>;
        let items = if lyap {
            doubled = items.iter().flat_map(|x| [*x, *x]).collect();
            &doubled[..]
        } else {
            items
        };
        let lags = items
            .iter()
            .map(|(_, t)| t.period_max.clamp(1, 64))
            .max()
            .unwrap_or(1) as usize;
        // Per lane: the largest lag differences, the Poincare ring, and the impacts counted at
        // the window's first lags + 1 cycle boundaries.
        let marks_at = 3 * lags + (lags + 1) * variant.poincare_dim() as usize;
        // Then the Poincare samples of the side table, 5 words each.
        let samples_at = marks_at + lags + 1;
        let kept = items.iter().map(|(_, t)| t.poincare).max().unwrap_or(0) as usize;
        let ring_stride = samples_at + 5 * kept;
        let mut chunk = self.chunk_limit(ring_stride).min(items.len());
        if lyap {
            chunk = (chunk & !1).max(2);
        }
        let fits = self
            .buffers
            .as_ref()
            .is_some_and(|b| b.capacity >= chunk && b.ring_stride == ring_stride);
        if !fits {
            let cap = chunk.max(
                self.buffers
                    .as_ref()
                    .map_or(0, |b| b.capacity)
                    .min(self.chunk_limit(ring_stride)),
            );
            self.buffers = None;
            self.allocate(cap, ring_stride)?;
        }
        self.pipelines.get(&self.device, &variant)?;
        let mut out = Vec::with_capacity(items.len());
        let mut chunk = chunk;
        let mut start = 0;
        while start < items.len() {
            let part = &items[start..(start + chunk).min(items.len())];
            let at = (lags, ring_stride, marks_at, samples_at);
            match self.run_part(part, variant, at, lyap) {
                Ok(rows) => {
                    out.extend(rows);
                    start += part.len();
                }
                // Smaller chunks need less of the adapter's memory: halve, and again.
                Err(Error::GpuFault {
                    kind: GpuFaultKind::OutOfMemory,
                    detail,
                }) if chunk > MIN_CHUNK => {
                    // Even: a Lyapunov twin runs in the lane after its instance's.
                    let smaller = (chunk / 2).max(MIN_CHUNK) & !1;
                    self.notes.push(format!(
                        "warning: GPU out of memory on a chunk of {chunk} instances ({detail}): \
                         retrying in chunks of {smaller}"
                    ));
                    chunk = smaller;
                    self.max_chunk = smaller;
                    self.buffers = None;
                    self.allocate(chunk, ring_stride)?;
                }
                Err(e) => return Err(e),
            }
        }
        Ok(out)
    }

    /// Allocate the chunk buffers for `cap` lanes (an out-of-memory is a fault to recover).
    fn allocate(&mut self, cap: usize, ring_stride: usize) -> Result<()> {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let b = dispatch::Buffers::new(&self.device, &self.pipelines.layout, cap, ring_stride);
        if let Some(e) = pollster::block_on(oom.pop()) {
            return Err(dispatch::scope_fault(
                e,
                &format!("buffers for {cap} instances"),
            ));
        }
        self.buffers = Some(b);
        Ok(())
    }

    /// An injected fault due at this chunk, or the device's loss, as the error.
    fn fault_due(&mut self) -> Result<()> {
        if self.lost.load(std::sync::atomic::Ordering::SeqCst) {
            return Err(dispatch::lost("the driver reported the device lost".into()));
        }
        self.chunks_started += 1;
        if let Some(f) = self.faults.as_mut() {
            if self.chunks_started > f.after && f.count > 0 {
                f.count = f
                    .count
                    .saturating_sub(if f.count == u32::MAX { 0 } else { 1 });
                return Err(Error::GpuFault {
                    kind: f.kind,
                    detail: format!(
                        "injected (VIBROSWEEP_GPU_FAULT) at chunk {}",
                        self.chunks_started
                    ),
                });
            }
        }
        Ok(())
    }

    /// Run one chunk of a group: prepare its lanes, submit until done, finish its rows.
    /// `at`: the lags and the lane's ring layout (stride, marks, samples); `lyap`: lanes in
    /// pairs, an instance and its Lyapunov twin.
    fn run_part(
        &mut self,
        part: &[&(Instance, Timing)],
        variant: Variant,
        (lags, ring_stride, marks_at, samples_at): (usize, usize, usize, usize),
        lyap: bool,
    ) -> Result<Vec<Metrics>> {
        self.fault_due()?;
        let mut out = Vec::with_capacity(part.len());
        // On the host's threads (a tenth of a bench.toml run on one): the adapter waits.
        let (mut params, mut states) = std::mem::take(&mut self.packed);
        let mut readback = std::mem::take(&mut self.readback);
        profile::time(Stage::Pack, || {
            params.clear();
            params.par_extend(part.par_iter().map(|(i, t)| prepare::params(i, t)));
            states.clear();
            states.par_extend(part.par_iter().map(|(i, _)| prepare::initial_state(i)));
        });
        let max_steps = part.iter().map(|(_, t)| t.t_end / t.dt).fold(0.0, f64::max) + 2.0;
        let pipeline = self.pipelines.get(&self.device, &variant)?;
        let b = self.buffers.as_ref().expect("buffers");
        let mut pairs: Option<lyapunov::Pairs>;
        // A limiter that counts more loop iterations than WORK_ITER estimates (llvmpipe
        // behind OpenGL, whose GLSL keeps the constant loops) cuts a submission: the chunk
        // is rerun from its start with half the limit, which the backend keeps. Rows do not
        // depend on where submissions end.
        loop {
            let limit = self.work_limit.unwrap_or(if self.summary.is_software {
                dispatch::WORK_LIMIT
            } else {
                0
            });
            // A rerun starts its pairs afresh.
            pairs = lyap.then(|| lyapunov::Pairs::new(part, &params));
            let mut hook = |st: &mut [layout::GpuState]| pairs.as_mut().map_or(0, |p| p.pause(st));
            let pause = if lyap {
                Some(&mut hook as dispatch::PauseHook<'_>)
            } else {
                None
            };
            match dispatch::run_chunk(
                &self.device,
                &self.queue,
                pipeline,
                b,
                &mut self.pacer,
                &params,
                &states,
                lags as u32,
                limit,
                max_steps,
                self.skip,
                self.cut_after,
                pause,
                &mut readback,
            )? {
                dispatch::ChunkEnd::Done => break,
                dispatch::ChunkEnd::Cut { instance } => {
                    let lower = if limit == 0 {
                        dispatch::WORK_LIMIT
                    } else {
                        limit / 2
                    };
                    if lower < dispatch::MIN_WORK_LIMIT {
                        return Err(Error::Run(format!(
                            "GPU submission cut short by the adapter's loop limit (instance \
                             {instance} of the chunk) even at a work limit of {limit}; \
                             WORK_ITER in src/gpu/shaders.rs underestimates the shader's loops"
                        )));
                    }
                    self.work_limit = Some(lower);
                }
            }
        }
        let (st, ring) = (&readback.states, &readback.ring);
        if let Some(r) = self.raw.as_mut() {
            r.extend_from_slice(&st);
        }
        // The rows from the lanes on the host's threads too (a short run's host time).
        let pairs = pairs.as_ref();
        let stride = if lyap { 2 } else { 1 };
        profile::time(Stage::Finish, || {
            out.par_extend((0..part.len().div_ceil(stride)).into_par_iter().map(|j| {
                let k = j * stride;
                let (inst, timing) = part[k];
                let lane = &ring[k * ring_stride..(k + 1) * ring_stride];
                let (md, marks) = (&lane[..3 * lags], &lane[marks_at..samples_at]);
                let mut m = finish::metrics(inst, timing, &st[k], md, marks);
                m.poincare =
                    finish::poincare_samples(inst, timing, &st[k], &m, &lane[samples_at..]);
                if let Some(p) = pairs {
                    if !m.stopped() {
                        m.lyapunov = p.value(k / 2);
                    }
                }
                m
            }))
        });
        self.packed = (params, states);
        self.readback = readback;
        Ok(out)
    }
}

/// An instance's place in the lane order ([`order::lanes`]): its work estimate, and under
/// run.lyapunov first its grid steps per cycle. Every lane then stops at each cycle start
/// (src/gpu/lyapunov.rs), so that each submission integrates one cycle of every lane and a
/// SIMD group costs as much as its longest cycle: lanes of one cycle length go together.
fn lane_key((inst, timing): &(Instance, Timing)) -> f64 {
    let work = prepare::work_key(inst);
    if !timing.lyapunov {
        return work;
    }
    // work_key is below 4: the cycle length orders first.
    let steps_per_cycle = (1.0 / (inst.frequency * timing.dt)).round();
    4.0 * steps_per_cycle.min(1e12) + work
}

/// The pipeline variant a group of instances of one option key runs on (`cut_hook`: the
/// test-only stand-in for a loop limiter, while cut_after is set).
fn variant_of(items: &[&(Instance, Timing)], cut_hook: bool) -> Variant {
    let (machine, drive, contact) = prepare::kinds(&items[0].0);
    let kmax = items
        .iter()
        .map(|(i, _)| i.material.map_or(0, |m| m.layers as u32))
        .max()
        .unwrap_or(0);
    Variant {
        machine,
        drive,
        contact,
        kmax,
        drag: items
            .iter()
            .any(|(i, _)| i.material.is_some_and(|m| m.kappa > 0.0)),
        impulse: items.iter().any(|(i, _)| i.impulse.is_some()),
        bilinear: items.iter().any(|(i, _)| prepare::bilinear(i)),
        cut_hook,
    }
}

/// A batch's instances grouped by option key (machine, drive, contact), in index order.
fn groups_of(batch: &[(Instance, Timing)]) -> BTreeMap<(u8, u8, u8), Vec<usize>> {
    let mut groups: BTreeMap<(u8, u8, u8), Vec<usize>> = BTreeMap::new();
    for (i, (inst, _)) in batch.iter().enumerate() {
        let (m, d, c) = prepare::kinds(inst);
        groups
            .entry((m as u8, d as u8, c as u8))
            .or_default()
            .push(i);
    }
    groups
}

/// A variant in words: its label's code and the options it stands for.
fn describe(v: &Variant) -> String {
    let machine = match v.machine {
        shaders::MachineCode::Kinematic => "kinematic",
        shaders::MachineCode::OneMass => "one_mass",
        shaders::MachineCode::TwoMass => "two_mass",
    };
    let drive = match v.drive {
        shaders::DriveCode::Kinematic => None,
        shaders::DriveCode::Force => Some("force"),
        shaders::DriveCode::EmAc => Some("electromagnet ac"),
        shaders::DriveCode::EmHalfWave => Some("electromagnet half_wave"),
    };
    let material = match v.contact {
        shaders::ContactCode::None => "empty tray".to_string(),
        shaders::ContactCode::Rigid => "rigid lump".to_string(),
        shaders::ContactCode::Compliant => format!(
            "compliant, {} layer{}",
            v.kmax,
            if v.kmax == 1 { "" } else { "s" }
        ),
    };
    let mut words = vec![machine.to_string()];
    words.extend(drive.map(str::to_string));
    words.push(material);
    for (on, what) in [
        (v.drag, "drag"),
        (v.impulse, "impulse"),
        (v.bilinear, "bilinear"),
    ] {
        if on {
            words.push(what.to_string());
        }
    }
    let label = v.label();
    let code = label.trim_start_matches("sweep.integrate.");
    format!("{code} ({})", words.join(", "))
}

/// The marker file that says a variant was built on this adapter and driver before (its
/// compiled form is then in the driver's cache, e.g. Mesa's): under `$XDG_CACHE_HOME` (else
/// `~/.cache`) as `vibrosweep/shader-variants/<hash of the WGSL source, adapter and driver>`.
fn variant_marker(v: &Variant, adapter: &AdapterSummary) -> Option<std::path::PathBuf> {
    use sha2::{Digest, Sha256};
    let base = std::env::var_os("XDG_CACHE_HOME")
        .filter(|d| !d.is_empty())
        .map(std::path::PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| std::path::PathBuf::from(h).join(".cache")))?;
    let mut h = Sha256::new();
    h.update(v.source().as_bytes());
    h.update(adapter.name.as_bytes());
    h.update(adapter.driver.as_bytes());
    let hex: String = h.finalize()[..12]
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    Some(base.join("vibrosweep").join("shader-variants").join(hex))
}

impl Backend for GpuBackend {
    fn name(&self) -> &'static str {
        "gpu"
    }

    fn device(&self) -> String {
        format!(
            "{} ({}, {}; {})",
            self.summary.name, self.summary.device_type, self.summary.backend, self.summary.driver
        )
    }

    fn run_walks(&mut self, walks: &[Vec<(Instance, Timing)>]) -> Result<Vec<Vec<Metrics>>> {
        // Group by option key (of a walk's first value: a walk keeps its kinds throughout).
        let mut groups: BTreeMap<(u8, u8, u8), Vec<usize>> = BTreeMap::new();
        for (i, w) in walks.iter().enumerate().filter(|(_, w)| !w.is_empty()) {
            let (m, d, c) = prepare::kinds(&w[0].0);
            groups
                .entry((m as u8, d as u8, c as u8))
                .or_default()
                .push(i);
        }
        let mut rows: Vec<Vec<Metrics>> = vec![Vec::new(); walks.len()];
        for idx in groups.values() {
            let items: Vec<&Vec<(Instance, Timing)>> = idx.iter().map(|&i| &walks[i]).collect();
            for (&i, r) in idx.iter().zip(self.run_walk_group(&items)?) {
                rows[i] = r;
            }
        }
        Ok(rows)
    }

    fn run_batch(&mut self, batch: &[(Instance, Timing)]) -> Result<Vec<Metrics>> {
        // Group by option key (one group for a sweep), run each, put rows back in order.
        let mut groups = groups_of(batch);
        let mut rows: Vec<Option<Metrics>> = vec![None; batch.len()];
        for idx in groups.values_mut() {
            // Lanes in load-balanced order (rows go back in instance order).
            *idx = profile::time(Stage::Order, || {
                let keys: Vec<f64> = idx.par_iter().map(|&i| lane_key(&batch[i])).collect();
                order::lanes(&keys, shaders::WORKGROUP_SIZE as usize)
                    .into_iter()
                    .map(|k| idx[k])
                    .collect()
            });
            let items: Vec<&(Instance, Timing)> = idx.iter().map(|&i| &batch[i]).collect();
            let res = self.run_group(&items)?;
            for (&i, m) in idx.iter().zip(res) {
                rows[i] = Some(m);
            }
        }
        rows.into_iter()
            .map(|m| m.ok_or_else(|| Error::Run("GPU backend lost a row".into())))
            .collect()
    }

    fn prepare(
        &mut self,
        batch: &[(Instance, Timing)],
        report: &mut dyn FnMut(SetupEvent),
    ) -> Result<()> {
        // Build every pipeline the batch lacks, so that its compile is timed apart from the
        // run. First-ness: a marker file per variant, adapter and driver (the driver caches the
        // compiled shader: a variant built before is quick, though a cleared driver cache makes
        // it slow again, which the reported time shows).
        for idx in groups_of(batch).values() {
            let items: Vec<&(Instance, Timing)> = idx.iter().map(|&i| &batch[i]).collect();
            let variant = variant_of(&items, self.cut_after != 0);
            if self.pipelines.has(&variant) {
                continue;
            }
            let marker = variant_marker(&variant, &self.summary);
            let first = marker.as_ref().is_none_or(|m| !m.exists());
            let what = format!("shader variant {}", describe(&variant));
            report(SetupEvent {
                what: what.clone(),
                first,
                seconds: None,
            });
            let t0 = std::time::Instant::now();
            self.pipelines.get(&self.device, &variant)?;
            // lavapipe compiles a pipeline at its first dispatch, not at its creation: run one
            // instance of the group for two steps, so that the compile happens here, timed as
            // setup (the pacer's rate is kept: that submission's time is the compile's).
            let (inst, t) = &batch[idx[0]];
            let mut short = *t;
            short.t_end = t.t_end.min(2.0 * t.dt);
            short.t_settle = t.t_settle.min(0.5 * short.t_end);
            let warm = (*inst, short);
            let rate = self.pacer.rate;
            self.run_group_as(&[&warm], variant)?;
            self.pacer.rate = rate;
            report(SetupEvent {
                what,
                first,
                seconds: Some(t0.elapsed().as_secs_f64()),
            });
            if let Some(m) = marker.filter(|_| first) {
                // Best effort: without a writable cache the next run just says it again.
                if let Some(dir) = m.parent() {
                    let _ = std::fs::create_dir_all(dir);
                }
                let _ = std::fs::write(&m, format!("{}\n", variant.label()));
            }
        }
        Ok(())
    }

    fn take_notes(&mut self) -> Vec<String> {
        std::mem::take(&mut self.notes)
    }

    fn precision(&self) -> Precision {
        // The shader's accumulators are f32: its metrics carry f32 precision.
        Precision::F32
    }

    fn preferred_batch(&self) -> usize {
        if self.summary.is_software {
            8192
        } else {
            1 << 18
        }
    }
}
