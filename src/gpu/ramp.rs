//! Ramps on the GPU (MODEL.md section 8): every lane of a chunk is one walk; each ramp value
//! is one run of the chunk with the lanes' parameter blocks of that value, started from the
//! states the previous value ended in (read back, the window's accumulators and the clock
//! reset on the host, the integrated state, contact, friction and flight modes kept).

use super::layout::{bit, slot, GpuState, FLAGS, STATUS};
use super::{dispatch, finish, prepare, variant_of, GpuBackend};
use crate::error::{Error, Result};
use crate::metrics::Metrics;
use crate::model::{Instance, Machine};
use crate::sweep::{flux_flips, kinematic_tray_start, Timing};

/// The state a lane ended value `prev` in, made the start of the next value `next` (see
/// `crate::cpu::ramp::handover` for the same rules on the reference): the clock at cycle 0,
/// the window's accumulators empty, the flux negated where an `ac` supply's sign flipped, a
/// kinematic tray's jump in x' taken by u' (positions and normal velocities are relative to
/// the tray already), and a closed-form flight re-based at the new start.
pub fn handover(end: &GpuState, prev: &(Instance, Timing), next: &Instance) -> GpuState {
    let fl = |name: &str| bit(FLAGS, name);
    let mut s = GpuState::zeroed_state();
    s.y = end.y;
    s.y[slot::Q..].fill(0.0);
    s.phase = end.phase;
    s.fric = end.fric;
    s.sigma = end.sigma;
    s.kink_x = end.kink_x;
    s.kink_y = end.kink_y;
    s.i_next = 1;
    s.flags = fl("CYCLE_START") | (end.flags & (fl("RIGID_CONTACT") | fl("FLUX_BLOCKED")));
    if flux_flips(&prev.0, &prev.1) {
        s.y[slot::PHI] = -s.y[slot::PHI];
    }
    let tray_next = kinematic_tray_start(next);
    if let (Some(a), Some(b)) = (kinematic_tray_start(&prev.0), tray_next) {
        s.y[slot::VU] += (b[2] - a[2]) as f32;
    }
    if end.flags & fl("FLIGHT") != 0 {
        // The lift-off state of the closed-form flight, recorded now (as the shader's
        // record_flight does): absolute w and w' of the lump, u from this cycle's start.
        let (y, vy) = match (next.machine, tray_next) {
            (_, Some(t)) => (t[1] as f32, t[3] as f32),
            (Machine::OneMass { .. }, _) => (s.y[slot::M + 2], s.y[slot::M + 3]),
            (Machine::TwoMass { .. }, _) => {
                let sb = next.sin_cos_beta().0 as f32;
                (s.y[slot::M] * sb, s.y[slot::M + 1] * sb)
            }
            (Machine::Kinematic { .. }, None) => unreachable!("a kinematic tray has a start"),
        };
        s.flags |= fl("FLIGHT");
        s.fl_k = 0;
        s.fl_tau = 0.0;
        s.fl_w0 = s.y[slot::R] + y;
        s.fl_vw0 = s.y[slot::RV] + vy;
        s.fl_u0 = s.y[slot::U];
        s.fl_vu0 = s.y[slot::VU];
    }
    s
}

impl GpuBackend {
    /// Run walks of one option key: lanes = walks, one chunk run per value.
    pub(super) fn run_walk_group(
        &mut self,
        walks: &[&Vec<(Instance, Timing)>],
    ) -> Result<Vec<Vec<Metrics>>> {
        let steps = walks[0].len();
        if walks.iter().any(|w| w.len() != steps) {
            return Err(Error::Run("ramp walks of unequal length".into()));
        }
        let all: Vec<&(Instance, Timing)> = walks.iter().flat_map(|w| w.iter()).collect();
        let variant = variant_of(&all, self.cut_after != 0);
        let lags = all
            .iter()
            .map(|(_, t)| t.period_max.clamp(1, 64))
            .max()
            .unwrap_or(1) as usize;
        let marks_at = 3 * lags + (lags + 1) * variant.poincare_dim() as usize;
        let samples_at = marks_at + lags + 1;
        let ring_stride = samples_at;
        let chunk = self.chunk_limit(ring_stride).min(walks.len());
        let fits = self
            .buffers
            .as_ref()
            .is_some_and(|b| b.capacity >= chunk && b.ring_stride == ring_stride);
        if !fits {
            self.buffers = Some(dispatch::Buffers::new(
                &self.device,
                &self.pipelines.layout,
                chunk,
                ring_stride,
            ));
        }
        let stop_bits = bit(STATUS, "DONE");
        let mut out = Vec::with_capacity(walks.len());
        for part in walks.chunks(chunk) {
            let mut states: Vec<GpuState> = part
                .iter()
                .map(|w| prepare::initial_state(&w[0].0))
                .collect();
            let mut rows: Vec<Vec<Metrics>> = vec![Vec::with_capacity(steps); part.len()];
            for k in 0..steps {
                let params: Vec<_> = part
                    .iter()
                    .map(|w| prepare::params(&w[k].0, &w[k].1))
                    .collect();
                let max_steps = part
                    .iter()
                    .map(|w| w[k].1.t_end / w[k].1.dt)
                    .fold(0.0, f64::max)
                    + 2.0;
                let (st, ring) =
                    self.dispatch_lanes(&variant, &params, &states, lags, max_steps)?;
                for (l, w) in part.iter().enumerate() {
                    let (inst, timing) = &w[k];
                    let m = match rows[l].last().filter(|m| m.stopped()) {
                        Some(last) => last.clone(),
                        None => {
                            let lane = &ring[l * ring_stride..(l + 1) * ring_stride];
                            let (md, marks) = (&lane[..3 * lags], &lane[marks_at..samples_at]);
                            finish::metrics(inst, timing, &st[l], md, marks)
                        }
                    };
                    if k + 1 < steps {
                        states[l] = if m.stopped() {
                            // Stays stopped: the shader passes a lane marked done.
                            let mut s = st[l];
                            s.status |= stop_bits;
                            s
                        } else {
                            handover(&st[l], &w[k], &w[k + 1].0)
                        };
                    }
                    rows[l].push(m);
                }
            }
            out.extend(rows);
        }
        Ok(out)
    }

    /// One run of a chunk on `variant` from `states`, cut submissions rerun with a lower work
    /// limit (as `run_group_as` does): the final states and the ring.
    fn dispatch_lanes(
        &mut self,
        variant: &super::shaders::Variant,
        params: &[super::layout::GpuParams],
        states: &[GpuState],
        lags: usize,
        max_steps: f64,
    ) -> Result<(Vec<GpuState>, Vec<f32>)> {
        let mut readback = dispatch::Readback::default();
        loop {
            let limit = self.work_limit.unwrap_or(if self.summary.is_software {
                dispatch::WORK_LIMIT
            } else {
                0
            });
            let pipeline = self.pipelines.get(&self.device, variant)?;
            let b = self.buffers.as_ref().expect("buffers");
            match dispatch::run_chunk(
                &self.device,
                &self.queue,
                pipeline,
                b,
                &mut self.pacer,
                params,
                states,
                lags as u32,
                limit,
                max_steps,
                self.skip,
                self.cut_after,
                None,
                &mut readback,
            )? {
                dispatch::ChunkEnd::Done => return Ok((readback.states, readback.ring)),
                dispatch::ChunkEnd::Cut { instance } => {
                    let lower = if limit == 0 {
                        dispatch::WORK_LIMIT
                    } else {
                        limit / 2
                    };
                    if lower < dispatch::MIN_WORK_LIMIT {
                        return Err(Error::Run(format!(
                            "GPU submission cut short by the adapter's loop limit (ramp lane \
                             {instance}) even at a work limit of {limit}"
                        )));
                    }
                    self.work_limit = Some(lower);
                }
            }
        }
    }
}
