//! The largest Lyapunov exponent on the reference (MODEL.md section 8): a twin integrator runs
//! in lockstep with the instance, cycle by cycle, each locating its own events; at every
//! cycle boundary the scaled distance of their Poincare points is measured and the twin is
//! pulled back to [`D0`] along the same direction (Benettin's two-trajectory method).
//!
//! - The point is section 4's (machine positions and velocities, |Phi|, and per layer u' - x',
//!   w_j - y, w_j' - y'; never u), scaled by A_ref, A_ref omega and max |Phi|. The scales are
//!   the running ones until the window opens (A_ref of the last whole cycle, the largest |Phi|
//!   seen at a cycle start; a kinematic tray's prescribed amplitude) and frozen from then on,
//!   so that the window's sum telescopes to the growth of one tangent vector.
//! - The twin starts at the first cycle boundary with a valid scale (t = 0 for a kinematic
//!   tray, the end of the first cycle for a machine that starts at rest), so its direction has
//!   aligned with the most unstable one by the time the window opens if there is settling.
//! - Contact mode: a pulled-back twin takes the instance's discrete state (contact phases,
//!   friction, bilinear kink sides, blocked flux, impulse done), and the components that mode
//!   constrains are snapped onto the constraint (rigid contact: w_1 = y, w_1' = y'; stick:
//!   u' = x'); the rest of the displacement is rescaled to exactly D0. A twin whose free
//!   components all vanish is left on the instance and counts as merged at the next boundary.
//! - A merge (d_k = 0) counts ln(MERGED / D0) and restarts the twin along the first
//!   direction (equal weights on every component).
//! - lyapunov = sum ln(d_k / d_start) over the window's whole cycles / their time, 1/s; NaN
//!   when the window holds no whole cycle or the twin stopped where the instance did not.

use super::{Integrator, NoObserver, Observer, StepCarry};
use crate::cpu::dynamics::{vw, w, Clock, Friction, MACH, PHI, VU};
use crate::metrics::Metrics;
use crate::model::Drive;

/// Scaled distance the twin starts at and is pulled back to.
pub const D0: f64 = 1e-7;

/// The distance a merged cycle counts (MODEL.md section 8).
pub const MERGED: f64 = 1e-16;

/// Components of the point: 4 machine, |Phi|, slip, 2 per layer.
const PMAX: usize = 6 + 2 * crate::model::MAX_LAYERS;

/// What a component is scaled by.
#[derive(Clone, Copy, PartialEq)]
enum Class {
    Pos,
    Vel,
    Phi,
}

/// The estimate as it builds up.
struct Estimate {
    classes: Vec<Class>,
    /// Scale of each class: A_ref, A_ref omega, max |Phi| (None: not yet valid).
    scale: Option<[f64; 3]>,
    phi_seen: f64,
    /// Twin started (its distance at the last pull-back is `d_start`).
    d_start: f64,
    started: bool,
    frozen: bool,
    sum: f64,
    counted: u64,
    failed: bool,
}

/// Run the instance with its twin; the instance's metrics with `lyapunov` filled.
pub fn run<O: Observer>(main: Integrator<'_, O>, twin: Integrator<'_, NoObserver>) -> Metrics {
    crate::cpu::dynamics::with_kinds!(main.ctx, |B, C| run_gen::<B, C, O>(main, twin))
}

fn run_gen<const B: u8, const C: u8, O: Observer>(
    mut main: Integrator<'_, O>,
    mut twin: Integrator<'_, NoObserver>,
) -> Metrics {
    let (mut cm, mut tm) = main.begin_gen();
    let (mut ct, mut tt) = twin.begin_gen();
    let mut est = Estimate::new(&main);
    est.boundary(0, &main, &mut twin, &mut ct);
    loop {
        let next = cm.next_cycle;
        let over = main.advance_gen::<B, C>(&mut cm, &mut tm, next);
        let twin_over = twin.advance_gen::<B, C>(&mut ct, &mut tt, next);
        if main.stop.is_some() {
            break;
        }
        if twin.stop.is_some() || twin_over != over || ct.next_cycle != cm.next_cycle {
            est.failed = true;
            // The instance's own metrics do not depend on the twin: run it out alone.
            main.advance_gen::<B, C>(&mut cm, &mut tm, u64::MAX);
            break;
        }
        if cm.next_cycle > next {
            est.boundary(next, &main, &mut twin, &mut ct);
        }
        if over {
            break;
        }
    }
    let value = est.value(main.ctx.inst.frequency);
    let mut m = main.finish();
    if !m.stopped() {
        m.lyapunov = value;
    }
    m
}

impl Estimate {
    fn new<O: Observer>(main: &Integrator<'_, O>) -> Estimate {
        let ctx = &main.ctx;
        let mut classes = Vec::new();
        if !matches!(ctx.body, crate::cpu::dynamics::Body::Kinematic { .. }) {
            classes.extend([Class::Pos, Class::Vel, Class::Pos, Class::Vel]);
        }
        if matches!(ctx.inst.drive, Drive::Electromagnetic { .. }) {
            classes.push(Class::Phi);
        }
        if ctx.k > 0 {
            classes.push(Class::Vel);
            for _ in 0..ctx.k {
                classes.extend([Class::Pos, Class::Vel]);
            }
        }
        Estimate {
            classes,
            scale: None,
            phi_seen: 0.0,
            d_start: 0.0,
            started: false,
            frozen: false,
            sum: 0.0,
            counted: 0,
            failed: false,
        }
    }

    /// lyapunov, 1/s.
    fn value(&self, frequency: f64) -> f64 {
        if self.failed || self.counted == 0 {
            return f64::NAN;
        }
        self.sum * frequency / self.counted as f64
    }

    /// Cycle boundary `k` (t = k/f), both integrators on it.
    fn boundary<O: Observer>(
        &mut self,
        k: u64,
        main: &Integrator<'_, O>,
        twin: &mut Integrator<'_, NoObserver>,
        ct: &mut StepCarry,
    ) {
        let f = main.ctx.inst.frequency;
        let t = k as f64 / f;
        let merge = 1e-9 * main.timing.dt;
        let pm = point(main);
        if self.started {
            let d = self.distance(&pm, &point(twin));
            let t_prev = (k - 1) as f64 / f;
            let whole_in_window =
                t_prev >= main.timing.t_settle - merge && t <= main.timing.t_end + merge;
            if whole_in_window {
                self.sum += if d == 0.0 {
                    (MERGED / D0).ln()
                } else {
                    (d / self.d_start).ln()
                };
                self.counted += 1;
            }
            if !d.is_finite() {
                self.failed = true;
            }
        }
        let twin_point = point(twin);
        if !self.frozen {
            self.update_scale(main, &pm);
            self.frozen = t >= main.timing.t_settle - merge;
        }
        let Some(scale) = self.scale else {
            return;
        };
        let n = self.classes.len();
        let mut dir = [0.0; PMAX];
        let d = if self.started {
            self.distance(&pm, &twin_point)
        } else {
            0.0
        };
        if d > 0.0 && d.is_finite() {
            for i in 0..n {
                let s = scale[self.classes[i] as usize];
                if s > 0.0 {
                    dir[i] = (twin_point[i] - pm[i]) / (s * d);
                }
            }
        }
        self.started = true;
        self.d_start = self.pull_back(main, twin, ct, &pm, &dir);
        if self.d_start == 0.0 {
            // Merged, or a direction the mode constrains away: the first direction.
            let mut first = [0.0; PMAX];
            let live = (0..n)
                .filter(|&i| scale[self.classes[i] as usize] > 0.0)
                .count()
                .max(1);
            for i in 0..n {
                if scale[self.classes[i] as usize] > 0.0 {
                    first[i] = 1.0 / (live as f64).sqrt();
                }
            }
            self.d_start = self.pull_back(main, twin, ct, &pm, &first);
        }
    }

    /// The running scales (until the window opens).
    fn update_scale<O: Observer>(&mut self, main: &Integrator<'_, O>, pm: &[f64; PMAX]) {
        let a_ref = main.window.running_a_ref();
        for (i, c) in self.classes.iter().enumerate() {
            if *c == Class::Phi {
                self.phi_seen = self.phi_seen.max(pm[i]);
            }
        }
        if a_ref.is_finite() && a_ref > 0.0 {
            self.scale = Some([a_ref, a_ref * main.ctx.omega, self.phi_seen]);
        }
    }

    /// Scaled distance of two points.
    fn distance(&self, a: &[f64; PMAX], b: &[f64; PMAX]) -> f64 {
        let Some(scale) = self.scale else {
            return f64::NAN;
        };
        let mut sum = 0.0;
        for (i, c) in self.classes.iter().enumerate() {
            let s = scale[*c as usize];
            if s > 0.0 {
                sum += ((a[i] - b[i]) / s).powi(2);
            }
        }
        sum.sqrt()
    }

    /// Put the twin at the instance's point plus D0 along `dir` (scaled units), in the
    /// instance's mode, with the constrained components snapped; the displacement left is
    /// rescaled to D0. Returns the twin's scaled distance (0: none left).
    fn pull_back<O: Observer>(
        &self,
        main: &Integrator<'_, O>,
        twin: &mut Integrator<'_, NoObserver>,
        ct: &mut StepCarry,
        pm: &[f64; PMAX],
        dir: &[f64; PMAX],
    ) -> f64 {
        let scale = self.scale.expect("pulled back with a scale");
        let mut delta = [0.0; PMAX];
        for i in 0..self.classes.len() {
            delta[i] = D0 * dir[i] * scale[self.classes[i] as usize];
        }
        place(main, twin, pm, &delta);
        let d = self.distance(pm, &point(twin));
        if d > 0.0 && d.is_finite() && (d / D0 - 1.0).abs() > 1e-9 {
            for v in delta.iter_mut() {
                *v *= D0 / d;
            }
            place(main, twin, pm, &delta);
        }
        refresh(twin, ct);
        self.distance(pm, &point(twin))
    }
}

/// The Poincare point of an integrator at its time (section 4's order; see the module doc).
fn point<O: Observer>(it: &Integrator<'_, O>) -> [f64; PMAX] {
    let ctx = &it.ctx;
    let s = &it.s;
    let clk = Clock::at(ctx.inst.frequency, it.t);
    let ([_, y, vx, vy, _, _], _) = ctx.tray(&clk, s, 0.0);
    let mut p = [0.0; PMAX];
    let mut n = 0;
    if !matches!(ctx.body, crate::cpu::dynamics::Body::Kinematic { .. }) {
        p[..4].copy_from_slice(&s[MACH..MACH + 4]);
        n = 4;
    }
    if matches!(ctx.inst.drive, Drive::Electromagnetic { .. }) {
        p[n] = s[PHI].abs();
        n += 1;
    }
    if ctx.k > 0 {
        p[n] = s[VU] - vx;
        n += 1;
        for j in 0..ctx.k {
            p[n] = s[w(j)] - y;
            p[n + 1] = s[vw(j)] - vy;
            n += 2;
        }
    }
    p
}

/// The twin := the instance's state and mode, its point moved by `delta` (unscaled), the
/// constrained components snapped.
fn place<O: Observer>(
    main: &Integrator<'_, O>,
    twin: &mut Integrator<'_, NoObserver>,
    pm: &[f64; PMAX],
    delta: &[f64; PMAX],
) {
    let ctx = &main.ctx;
    let n = ctx.len;
    // Everything but the point's components (u, the quadratures) stays the twin's own: they
    // do not enter the dynamics.
    let own = twin.s;
    twin.s[..n].copy_from_slice(&main.s[..n]);
    twin.s[..MACH].copy_from_slice(&own[..MACH]);
    twin.mode = main.mode;
    twin.kink = main.kink;
    twin.impulse_done = main.impulse_done;
    twin.last_impact_stuck = main.last_impact_stuck;
    let mut i = 0;
    if !matches!(ctx.body, crate::cpu::dynamics::Body::Kinematic { .. }) {
        for c in 0..4 {
            twin.s[MACH + c] += delta[c];
        }
        i = 4;
    }
    if matches!(ctx.inst.drive, Drive::Electromagnetic { .. }) {
        let sign = if main.s[PHI] < 0.0 { -1.0 } else { 1.0 };
        twin.s[PHI] = sign * (pm[i] + delta[i]).max(0.0);
        i += 1;
    }
    if ctx.k > 0 {
        twin.s[crate::cpu::dynamics::U] = own[crate::cpu::dynamics::U];
        let clk = Clock::at(ctx.inst.frequency, twin.t);
        let ([_, y, vx, vy, _, _], _) = ctx.tray(&clk, &twin.s, 0.0);
        twin.s[VU] = vx + pm[i] + delta[i];
        i += 1;
        for j in 0..ctx.k {
            twin.s[w(j)] = y + pm[i] + delta[i];
            twin.s[vw(j)] = vy + pm[i + 1] + delta[i + 1];
            i += 2;
        }
        if twin.mode.rigid_contact {
            twin.s[w(0)] = y;
            twin.s[vw(0)] = vy;
        }
        if twin.mode.friction == Friction::Stick {
            twin.s[VU] = vx;
        }
    }
}

/// The twin's carried start values after its state changed at a boundary (as after an
/// impulse: fresh derivatives, forces and event values).
fn refresh(twin: &mut Integrator<'_, NoObserver>, c: &mut StepCarry) {
    c.k1_at = None;
    let clk0 = c.clk0;
    *c.aux0 = twin.ctx.eval_at(&clk0, &twin.s, &twin.mode, &mut c.k1).0;
    c.ev_fresh = false;
    c.suppressed = None;
    c.last_event = None;
    c.repeats = 0;
}
