//! Chunked dispatch: buffers sized once at the largest chunk and reused, bounded submissions
//! (state carried in its storage buffer between them), and one readback at the end.

use crate::profile::{self, Stage};
use std::time::Instant;

use super::layout::{GpuDispatch, GpuParams, GpuState};
use super::shaders::WORKGROUP_SIZE;
use crate::error::{Error, GpuFaultKind, Result};

/// The buffers of one chunk size and Poincare stride.
pub(crate) struct Buffers {
    /// Instances they hold.
    pub capacity: usize,
    /// f32 words per instance in the ring.
    pub ring_stride: usize,
    uniform: wgpu::Buffer,
    params: wgpu::Buffer,
    states: wgpu::Buffer,
    ring: wgpu::Buffer,
    read_states: wgpu::Buffer,
    read_ring: wgpu::Buffer,
    /// The shader's progress counters (instances not done, steps taken, a cut instance).
    progress: wgpu::Buffer,
    read_progress: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

/// Bytes of the progress counters: four u32.
const PROGRESS_BYTES: u64 = 16;

/// Loop iterations one invocation may spend per submission on a software adapter: llvmpipe
/// ends every loop of an invocation after 65,535 iterations in all (gallivm's
/// LP_MAX_TGSI_LOOP_ITERATIONS, shared by all loops), so a submission stops well before.
pub(crate) const WORK_LIMIT: u32 = 60_000;

/// The lowest work limit tried after cuts: a lane may run STRETCH * WORK_ITER (1,600)
/// iterations past its limit before it can stop.
pub(crate) const MIN_WORK_LIMIT: u32 = 3_200;

/// What sees (and changes) every lane's state at a pause, and names the next pause cycle (0:
/// none): run.lyapunov's twins (src/gpu/lyapunov.rs).
pub(crate) type PauseHook<'a> = &'a mut dyn FnMut(&mut [GpuState]) -> u32;

/// A chunk's final states and rings as read back, kept from chunk to chunk so that each
/// reuses the memory of the last (fresh pages cost a short run more than the copy).
#[derive(Default)]
pub(crate) struct Readback {
    /// Every lane's final state.
    pub states: Vec<GpuState>,
    /// Every lane's ring (metric marks, Poincare samples), `ring_stride` words each.
    pub ring: Vec<f32>,
}

/// How a chunk ended.
pub(crate) enum ChunkEnd {
    /// Every instance finished: its final states and rings are in the [`Readback`].
    Done,
    /// The adapter's loop limiter ended a submission before the work limit stopped a lane
    /// (the state of that lane is lost): the chunk must be rerun with a lower limit.
    Cut {
        /// The instance of the chunk that was cut.
        instance: usize,
    },
}

/// Integration iterations of the shader's hot loop between two of its rare phases. A lane
/// that needs rare work (a mark, a cycle end, a rigid impact) waits for the next rare phase,
/// and every lane of a SIMD group pays for the rare phase's code once per phase: on llvmpipe
/// (which runs every branch, masked) this trades waiting against that code's cost.
pub(crate) const HOT_ITERS: u32 = 32;

const STATE_BYTES: u64 = std::mem::size_of::<GpuState>() as u64;
const PARAMS_BYTES: u64 = std::mem::size_of::<GpuParams>() as u64;

/// Bytes of device (and, on a software adapter, host) memory per instance.
pub(crate) fn bytes_per_instance(ring_stride: usize) -> u64 {
    PARAMS_BYTES + 2 * (STATE_BYTES + 4 * ring_stride as u64)
}

impl Buffers {
    pub fn new(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        capacity: usize,
        ring_stride: usize,
    ) -> Buffers {
        let n = capacity as u64;
        let ring_bytes = (4 * ring_stride as u64 * n).max(16);
        let buf = |label: &str, size: u64, usage: wgpu::BufferUsages| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        let uniform = buf(
            "sweep.integrate.dispatch",
            std::mem::size_of::<GpuDispatch>() as u64,
            U::UNIFORM | U::COPY_DST,
        );
        let params = buf(
            "sweep.integrate.params",
            PARAMS_BYTES * n,
            U::STORAGE | U::COPY_DST,
        );
        let states = buf(
            "sweep.integrate.states",
            STATE_BYTES * n,
            U::STORAGE | U::COPY_DST | U::COPY_SRC,
        );
        let ring = buf(
            "sweep.integrate.poincare",
            ring_bytes,
            U::STORAGE | U::COPY_DST | U::COPY_SRC,
        );
        let read_states = buf(
            "sweep.integrate.states.readback",
            STATE_BYTES * n,
            U::MAP_READ | U::COPY_DST,
        );
        let read_ring = buf(
            "sweep.integrate.poincare.readback",
            ring_bytes,
            U::MAP_READ | U::COPY_DST,
        );
        let progress = buf(
            "sweep.integrate.progress",
            PROGRESS_BYTES,
            U::STORAGE | U::COPY_SRC | U::COPY_DST,
        );
        let read_progress = buf(
            "sweep.integrate.progress.readback",
            PROGRESS_BYTES,
            U::MAP_READ | U::COPY_DST,
        );
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("sweep.integrate.bind_group"),
            layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniform.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: params.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: states.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: ring.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: progress.as_entire_binding(),
                },
            ],
        });
        Buffers {
            capacity,
            ring_stride,
            uniform,
            params,
            states,
            ring,
            read_states,
            read_ring,
            progress,
            read_progress,
            bind_group,
        }
    }
}

/// Throughput memory for sizing submissions: instance-steps per second measured so far.
pub(crate) struct Pacer {
    /// Measured rate (None before the first submission).
    pub rate: Option<f64>,
    /// Target wall time of one submission, s.
    pub target_s: f64,
    /// Grid steps per submission in place of the measured pace (tests).
    pub fixed: Option<u32>,
}

impl Pacer {
    fn budget(&self, n: usize) -> u32 {
        if let Some(b) = self.fixed {
            return b.max(1);
        }
        // Before any measurement: a small first submission (2e7 instance-steps).
        let rate = self.rate.unwrap_or(2e7 / self.target_s);
        ((rate * self.target_s / n.max(1) as f64) as u64).clamp(256, 1 << 30) as u32
    }
}

/// A lost device, as the error the run recovers from.
pub(crate) fn lost(detail: String) -> Error {
    Error::GpuFault {
        kind: GpuFaultKind::Lost,
        detail,
    }
}

/// An error an out-of-memory scope caught, while doing `what`.
pub(crate) fn scope_fault(e: wgpu::Error, what: &str) -> Error {
    match e {
        wgpu::Error::OutOfMemory { .. } => Error::GpuFault {
            kind: GpuFaultKind::OutOfMemory,
            detail: format!("{what}: {e}"),
        },
        _ => Error::Run(format!("GPU, {what}: {e}")),
    }
}

/// A readback buffer's first `bytes` as values, copied once out of the mapping.
fn map_read<T: bytemuck::Pod>(
    device: &wgpu::Device,
    buf: &wgpu::Buffer,
    bytes: u64,
) -> Result<Vec<T>> {
    let mut out = Vec::new();
    map_read_into(device, buf, bytes, &mut out)?;
    Ok(out)
}

/// [`map_read`] into `out` (cleared first; its memory reused).
fn map_read_into<T: bytemuck::Pod>(
    device: &wgpu::Device,
    buf: &wgpu::Buffer,
    bytes: u64,
    out: &mut Vec<T>,
) -> Result<()> {
    let slice = buf.slice(..bytes);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    // A poll or a mapping that fails here has lost its device (wgpu reports nothing else
    // through them for a buffer this backend owns).
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| lost(format!("poll: {e}")))?;
    rx.recv()
        .map_err(|e| lost(format!("readback: {e}")))?
        .map_err(|e| lost(format!("readback map: {e}")))?;
    {
        let range = slice
            .get_mapped_range()
            .map_err(|e| Error::Run(format!("GPU readback range: {e}")))?;
        out.clear();
        match bytemuck::try_cast_slice::<u8, T>(&range) {
            Ok(values) => out.extend_from_slice(values),
            Err(_) => out.extend(
                range
                    .chunks_exact(std::mem::size_of::<T>())
                    .map(bytemuck::pod_read_unaligned::<T>),
            ),
        }
    }
    buf.unmap();
    Ok(())
}

/// Integrate one chunk to the end: upload, bounded submissions, readback.
/// `max_steps` is the largest number of grid steps of an instance of the chunk.
#[allow(clippy::too_many_arguments)]
pub(crate) fn run_chunk(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    pipeline: &wgpu::ComputePipeline,
    b: &Buffers,
    pacer: &mut Pacer,
    params: &[GpuParams],
    states: &[GpuState],
    ring_lags: u32,
    work_limit: u32,
    max_steps: f64,
    skip: u32,
    cut_after: u32,
    mut pause: Option<PauseHook<'_>>,
    out: &mut Readback,
) -> Result<ChunkEnd> {
    // Every submission advances each unfinished instance by at least one piece; this many
    // submissions without finishing means something is wrong (reported as nonfinite).
    let max_passes = (max_steps as u64).saturating_mul(4).max(1000);
    let n = params.len();
    assert!(n <= b.capacity && states.len() == n);
    let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    profile::time(Stage::Pack, || {
        queue.write_buffer(&b.params, 0, bytemuck::cast_slice(params));
        queue.write_buffer(&b.states, 0, bytemuck::cast_slice(states));
    });
    let ring_bytes = 4 * (b.ring_stride * n) as u64;
    let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("sweep.integrate.clear"),
    });
    if ring_bytes > 0 {
        enc.clear_buffer(&b.ring, 0, Some(ring_bytes));
    }
    queue.submit([enc.finish()]);
    let groups = (n as u32).div_ceil(WORKGROUP_SIZE);
    let state_bytes = STATE_BYTES * n as u64;
    let mut passes = 0u64;
    // With a pause hook every lane stops at each cycle start in turn (pause_cycle 1, 2, ...);
    // the hook sees and changes the states there and names the next pause (0: none).
    let mut pause_cycle = if pause.is_some() { 1 } else { 0 };
    loop {
        let budget = pacer.budget(n);
        let d = GpuDispatch {
            n: n as u32,
            budget,
            ring_stride: b.ring_stride as u32,
            ring_lags,
            work_limit,
            hot_iters: HOT_ITERS,
            skip,
            cut_after,
            pause_cycle,
            ..GpuDispatch::default()
        };
        queue.write_buffer(&b.uniform, 0, bytemuck::bytes_of(&d));
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("sweep.integrate.pass"),
        });
        enc.clear_buffer(&b.progress, 0, None);
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("sweep.integrate.pass"),
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &b.bind_group, &[]);
            pass.dispatch_workgroups(groups, 1, 1);
        }
        // Between submissions only the progress counters come back (16 bytes, not every
        // state: that readback took a fifth of a bench.toml run on lavapipe).
        enc.copy_buffer_to_buffer(&b.progress, 0, &b.read_progress, 0, PROGRESS_BYTES);
        if pause_cycle != 0 {
            // A pause is the end of nearly every submission: its states come back with the
            // counters, in the same submission and wait.
            enc.copy_buffer_to_buffer(&b.states, 0, &b.read_states, 0, state_bytes);
        }
        let t0 = Instant::now();
        let words: Vec<u32> = profile::time(Stage::Kernel, || {
            queue.submit([enc.finish()]);
            map_read(device, &b.read_progress, PROGRESS_BYTES)
        })?;
        let secs = t0.elapsed().as_secs_f64();
        passes += 1;
        let (left, cut) = (words[0], words[3]);
        // Instance-steps this submission took, for sizing the next one.
        let taken = ((words[2] as u64) << 32 | words[1] as u64) as f64;
        if secs > 1e-3 && taken > 0.0 {
            let rate = taken / secs;
            pacer.rate = Some(pacer.rate.map_or(rate, |r| 0.5 * (r + rate)));
        }
        if cut != 0 {
            // Pop the scopes so that they do not outlive this chunk.
            let _ = pollster::block_on(scope.pop());
            let _ = pollster::block_on(oom.pop());
            return Ok(ChunkEnd::Cut {
                instance: cut as usize - 1,
            });
        }
        if left == 0 && pause_cycle != 0 && passes <= max_passes {
            let mut st: Vec<GpuState> = map_read(device, &b.read_states, state_bytes)?;
            let hook = pause.as_mut().expect("a pause hook");
            pause_cycle = hook(&mut st);
            queue.write_buffer(&b.states, 0, bytemuck::cast_slice(&st));
            continue;
        }
        if left == 0 || passes > max_passes {
            profile::time(Stage::Readback, || {
                read_final(device, queue, b, n, ring_bytes, out)
            })?;
            if let Some(e) = pollster::block_on(scope.pop()) {
                return Err(Error::Run(format!("GPU dispatch: {e}")));
            }
            if let Some(e) = pollster::block_on(oom.pop()) {
                return Err(scope_fault(e, "the chunk's submissions"));
            }
            return Ok(ChunkEnd::Done);
        }
    }
}

/// The chunk's final states and rings (metric marks and Poincare samples) into `out`: both
/// copies in one submission and one wait.
fn read_final(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    b: &Buffers,
    n: usize,
    ring_bytes: u64,
    out: &mut Readback,
) -> Result<()> {
    let state_bytes = STATE_BYTES * n as u64;
    let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("sweep.integrate.readback"),
    });
    enc.copy_buffer_to_buffer(&b.states, 0, &b.read_states, 0, state_bytes);
    if ring_bytes > 0 {
        enc.copy_buffer_to_buffer(&b.ring, 0, &b.read_ring, 0, ring_bytes);
    }
    queue.submit([enc.finish()]);
    map_read_into(device, &b.read_states, state_bytes, &mut out.states)?;
    if ring_bytes > 0 {
        map_read_into(device, &b.read_ring, ring_bytes, &mut out.ring)?;
    } else {
        out.ring.clear();
    }
    Ok(())
}
