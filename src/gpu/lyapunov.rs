//! `run.lyapunov` on the f32 backend (MODEL.md section 8; the estimate:
//! [`crate::analysis::lyapunov`]). Each instance runs as two lanes side by side, the instance
//! (even lane) and its twin (odd lane); every lane stops at each cycle start
//! (`Dispatch::pause_cycle`), and [`Pairs::pause`] measures each pair on the host and pulls
//! the twin back in its state buffer: the twin becomes a copy of the instance's lane state
//! (mode, flight, compensation) with its point moved and its start values to be evaluated
//! again. The twin starts at [`D0_F32`] (f32 cannot hold 1e-7 of the state).

use super::layout::{acc, bit, slot, GpuParams, GpuState, FLAGS, STATUS};
use crate::analysis::lyapunov::{classes, Estimate, TwinPair, D0_F32, PMAX};
use crate::model::{Drive, Instance, Machine};
use crate::sweep::Timing;

/// The pairs of one chunk.
pub(crate) struct Pairs {
    est: Vec<Estimate>,
    shape: Vec<Shape>,
    done: Vec<bool>,
    /// The boundary the lanes stop at now.
    k: u32,
}

/// What the point of an instance is made of.
#[derive(Clone, Copy)]
struct Shape {
    machine: u8,
    em: bool,
    layers: usize,
    /// Kinematic tray: its prescribed A_ref.
    a_ref: Option<f64>,
    p: GpuParams,
}

impl Pairs {
    /// The pairs of a chunk whose lanes are (instance, twin) in turn.
    pub fn new(lanes: &[&(Instance, Timing)], params: &[GpuParams]) -> Pairs {
        let mut est = Vec::new();
        let mut shape = Vec::new();
        for (k, (inst, timing)) in lanes.iter().enumerate().step_by(2) {
            let machine = match inst.machine {
                Machine::Kinematic { .. } => 0,
                Machine::OneMass { .. } => 1,
                Machine::TwoMass { .. } => 2,
            };
            let em = matches!(inst.drive, Drive::Electromagnetic { .. });
            let layers = inst.material.map_or(0, |m| m.layers);
            let a_ref = match inst.machine {
                Machine::Kinematic { ax, ay, .. } => Some(ax.abs().max(ay.abs())),
                _ => None,
            };
            let kinds = classes(machine == 0, em, layers);
            est.push(Estimate::new(kinds, D0_F32, inst.frequency, timing));
            shape.push(Shape {
                machine,
                em,
                layers,
                a_ref,
                p: params[k],
            });
        }
        let n = est.len();
        Pairs {
            est,
            shape,
            done: vec![false; n],
            k: 1,
        }
    }

    /// lyapunov of pair `i`, 1/s.
    pub fn value(&self, i: usize) -> f64 {
        self.est[i].value()
    }

    /// Every lane stopped at the start of cycle `self.k` or done: measure and pull back; the
    /// next cycle to stop at (0: every instance is done).
    pub fn pause(&mut self, st: &mut [GpuState]) -> u32 {
        let done_bit = bit(STATUS, "DONE");
        let k = self.k as u64;
        for i in 0..self.est.len() {
            if self.done[i] {
                continue;
            }
            let (a, b) = st.split_at_mut(2 * i + 1);
            let (main, twin) = (&a[2 * i], &mut b[0]);
            let sh = self.shape[i];
            let m_done = main.status & done_bit != 0;
            let t_done = twin.status & done_bit != 0;
            let (bm, bt) = (boundary_of(main, &sh.p), boundary_of(twin, &sh.p));
            if bm == Some(k) && bt == Some(k) && m_done == t_done {
                let a_ref = sh.a_ref.unwrap_or_else(|| {
                    let a = main.acc[acc("TD_AMP")] as f64;
                    if a > 0.0 {
                        a
                    } else {
                        f64::NAN
                    }
                });
                let mut pair = Pair {
                    main,
                    twin,
                    sh: &sh,
                };
                self.est[i].boundary(k, a_ref, &mut pair);
            } else if !(m_done && t_done) {
                // The twin stopped (or ended) where the instance did not.
                self.est[i].failed = true;
                self.done[i] = true;
            }
            if m_done {
                self.done[i] = true;
            }
        }
        self.k += 1;
        if self.done.iter().all(|d| *d) {
            0
        } else {
            self.k
        }
    }
}

/// The cycle boundary a lane stands on (at a cycle start, or done at a cycle's end).
fn boundary_of(s: &GpuState, p: &GpuParams) -> Option<u64> {
    if s.tau == 0.0 {
        Some(s.cyc as u64)
    } else if s.tau >= p.period * (1.0 - 1e-6) {
        Some(s.cyc as u64 + 1)
    } else {
        None
    }
}

/// The instance's lane and its twin's.
struct Pair<'a> {
    main: &'a GpuState,
    twin: &'a mut GpuState,
    sh: &'a Shape,
}

/// The tray's x', y, y' at a cycle start, as the shader has them (f32).
fn tray(s: &GpuState, sh: &Shape) -> (f32, f32, f32) {
    let p = &sh.p;
    let y = &s.y;
    match sh.machine {
        0 => {
            let om = std::f32::consts::TAU * p.freq;
            (
                p.mach0[0] * om,
                p.mach0[1] * p.mach0[2],
                p.mach0[1] * om * p.mach0[3],
            )
        }
        1 => (y[slot::M + 1], y[slot::M + 2], y[slot::M + 3]),
        _ => (
            y[slot::M + 1] * p.cb,
            y[slot::M] * p.sb,
            y[slot::M + 1] * p.sb,
        ),
    }
}

fn point(s: &GpuState, sh: &Shape) -> [f64; PMAX] {
    let mut p = [0.0; PMAX];
    let mut n = 0;
    if sh.machine != 0 {
        for (v, y) in p[..4].iter_mut().zip(&s.y[slot::M..slot::M + 4]) {
            *v = *y as f64;
        }
        n = 4;
    }
    if sh.em {
        p[n] = (s.y[slot::PHI] as f64).abs();
        n += 1;
    }
    if sh.layers > 0 {
        let (vx, _, _) = tray(s, sh);
        p[n] = s.y[slot::VU] as f64 - vx as f64;
        n += 1;
        for j in 0..sh.layers {
            p[n] = s.y[slot::R + j] as f64;
            p[n + 1] = s.y[slot::RV + j] as f64;
            n += 2;
        }
    }
    p
}

impl TwinPair for Pair<'_> {
    fn points(&self) -> ([f64; PMAX], [f64; PMAX]) {
        (point(self.main, self.sh), point(self.twin, self.sh))
    }

    fn place(&mut self, delta: &[f64; PMAX]) {
        let (m, sh) = (self.main, self.sh);
        let mut t = *m;
        let add = |v: f32, d: f64| (v as f64 + d) as f32;
        let mut i = 0;
        if sh.machine != 0 {
            for (c, d) in delta[..4].iter().enumerate() {
                let k = slot::M + c;
                t.y[k] = add(m.y[k], *d);
            }
            i = 4;
        }
        if sh.em {
            let phi = m.y[slot::PHI];
            let mag = (phi.abs() as f64 + delta[i]).max(0.0) as f32;
            t.y[slot::PHI] = if phi < 0.0 { -mag } else { mag };
            i += 1;
        }
        if sh.layers > 0 {
            let rigid = m.flags & bit(FLAGS, "RIGID_CONTACT") != 0;
            let stick = m.fric == 1;
            let (vx_m, _, _) = tray(m, sh);
            let (vx_t, _, _) = tray(&t, sh);
            let slip = if stick { 0.0 } else { delta[i] };
            t.y[slot::VU] = add(m.y[slot::VU] + (vx_t - vx_m), slip);
            i += 1;
            for j in 0..sh.layers {
                let held = rigid && j == 0;
                if !held {
                    t.y[slot::R + j] = add(m.y[slot::R + j], delta[i]);
                    t.y[slot::RV + j] = add(m.y[slot::RV + j], delta[i + 1]);
                }
                i += 2;
            }
            if t.flags & bit(FLAGS, "FLIGHT") != 0 {
                // Closed-form flight from the twin's own state now (shaders/flight.wgsl,
                // record_flight).
                let (_, y, vy) = tray(&t, sh);
                t.fl_k = t.cyc;
                t.fl_tau = t.tau;
                t.fl_w0 = t.y[slot::R] + y;
                t.fl_vw0 = t.y[slot::RV] + vy;
                t.fl_u0 = t.y[slot::U];
                t.fl_vu0 = t.y[slot::VU];
            }
        }
        // Its start values (k1, event values) belong to the instance's state: evaluate again.
        t.flags &= !bit(FLAGS, "K1_VALID");
        *self.twin = t;
    }
}
