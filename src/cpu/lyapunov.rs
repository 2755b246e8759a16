//! The largest Lyapunov exponent on the reference (MODEL.md section 8; the estimate itself:
//! [`crate::analysis::lyapunov`]): a twin integrator runs in lockstep with the instance, cycle
//! by cycle, each locating its own events; at every cycle boundary the pair goes to the
//! estimate, which measures their distance and pulls the twin back.

use super::{Integrator, NoObserver, Observer, StepCarry};
use crate::analysis::lyapunov::{classes, Estimate, TwinPair, PMAX};
use crate::cpu::dynamics::{vw, w, Body, Clock, Friction, MACH, PHI, U, VU};
use crate::metrics::Metrics;
use crate::model::Drive;

/// Run the instance with its twin at scaled distance `d0`; the instance's metrics with
/// `lyapunov` filled.
pub fn run<O: Observer>(
    main: Integrator<'_, O>,
    twin: Integrator<'_, NoObserver>,
    d0: f64,
) -> Metrics {
    crate::cpu::dynamics::with_kinds!(main.ctx, |B, C| run_gen::<B, C, O>(main, twin, d0))
}

fn run_gen<const B: u8, const C: u8, O: Observer>(
    mut main: Integrator<'_, O>,
    mut twin: Integrator<'_, NoObserver>,
    d0: f64,
) -> Metrics {
    let (mut cm, mut tm) = main.begin_gen();
    let (mut ct, mut tt) = twin.begin_gen();
    let ctx = &main.ctx;
    let kinds = classes(
        matches!(ctx.body, Body::Kinematic { .. }),
        matches!(ctx.inst.drive, Drive::Electromagnetic { .. }),
        ctx.k,
    );
    let mut est = Estimate::new(kinds, d0, ctx.inst.frequency, &main.timing);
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
            let a_ref = main.window.running_a_ref();
            let mut pair = Pair {
                main: &main,
                twin: &mut twin,
                carry: &mut ct,
            };
            est.boundary(next, a_ref, &mut pair);
        }
        if over {
            break;
        }
    }
    let mut m = main.finish();
    if !m.stopped() {
        m.lyapunov = est.value();
    }
    m
}

/// The instance and its twin at a boundary, with the twin's carried step values.
struct Pair<'p, 'a, 'b, O: Observer> {
    main: &'p Integrator<'a, O>,
    twin: &'p mut Integrator<'b, NoObserver>,
    carry: &'p mut StepCarry,
}

impl<O: Observer> TwinPair for Pair<'_, '_, '_, O> {
    fn points(&self) -> ([f64; PMAX], [f64; PMAX]) {
        (point(self.main), point(self.twin))
    }
    fn place(&mut self, delta: &[f64; PMAX]) {
        let pm = point(self.main);
        place(self.main, self.twin, &pm, delta);
        refresh(self.twin, self.carry);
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
    if !matches!(ctx.body, Body::Kinematic { .. }) {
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
    if !matches!(ctx.body, Body::Kinematic { .. }) {
        for (v, d) in twin.s[MACH..MACH + 4].iter_mut().zip(&delta[..4]) {
            *v += d;
        }
        i = 4;
    }
    if matches!(ctx.inst.drive, Drive::Electromagnetic { .. }) {
        let sign = if main.s[PHI] < 0.0 { -1.0 } else { 1.0 };
        twin.s[PHI] = sign * (pm[i] + delta[i]).max(0.0);
        i += 1;
    }
    if ctx.k > 0 {
        twin.s[U] = own[U];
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
