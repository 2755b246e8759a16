//! The f64 reference integrator: fixed-step RK4 on the nominal grid, with every event located
//! inside the step (touchdown, lift-off, stick/slip changes, compliant contact opening and
//! clamping, bilinear kinks, gap closure, diode blocking) and every time mark met exactly
//! (cycle boundaries, window start and end, impulse time).

use std::cell::RefCell;

use nalgebra::Vector2;

use super::accum::Window;
use super::dynamics::{
    vw, w, Aux, Body, Clock, Ctx, Friction, Mode, Phase, Rot, State, MACH, NS, PHI, U, VU,
};
use crate::metrics::Metrics;
use crate::model::{Drive, Instance, Machine, Supply, MAX_LAYERS};
use crate::sweep::Timing;
use crate::trace::TraceEvents;

#[path = "lyapunov.rs"]
pub(crate) mod lyapunov;

/// What a trace sees at each accepted step end and at each event.
pub struct Sample<'a> {
    /// Time, s.
    pub t: f64,
    /// The state.
    pub s: &'a State,
    /// Forces and tray kinematics.
    pub aux: &'a Aux,
    /// The mode after the step or event.
    pub mode: &'a Mode,
    /// The prepared instance.
    pub ctx: &'a Ctx,
    /// Touchdowns, impacts and the window's start and end since the sample before (the marks
    /// only the integrator knows; the trace derives lift-off, stick and slip from the mode).
    pub events: TraceEvents,
}

/// Receives samples during a run (a trace); the plain run uses [`NoObserver`].
pub trait Observer {
    /// Called at t = 0, after each step and after each event.
    fn sample(&mut self, sample: &Sample<'_>);
}

/// Observes nothing.
pub struct NoObserver;
impl Observer for NoObserver {
    #[inline]
    fn sample(&mut self, _: &Sample<'_>) {}
}

/// Why an instance stopped early.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// The air gap closed.
    GapClosed,
    /// The state became non-finite (or events stalled the clock).
    NonFinite,
    /// No consistent sliding contact force.
    Painleve,
}

/// One event function of the current mode; it fires when its value goes from > 0 to <= 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ev {
    Touch,
    Lift,
    Slip,
    Reverse,
    Press(usize),
    Clamp(usize),
    Open(usize),
    Repress(usize),
    Gap,
    FluxZero,
    FluxUnblock,
    KinkX,
    KinkY,
}

const MAX_EV: usize = 4 * MAX_LAYERS + 8;

/// The event functions of a mode at one state, each with the rounding noise of its value (a
/// value within the noise of zero is on its boundary: it neither fires nor counts as past).
struct Events {
    n: usize,
    kind: [Ev; MAX_EV],
    val: [f64; MAX_EV],
    noise: [f64; MAX_EV],
}

impl Events {
    fn new() -> Events {
        Events {
            n: 0,
            kind: [Ev::Touch; MAX_EV],
            val: [0.0; MAX_EV],
            noise: [0.0; MAX_EV],
        }
    }
    /// `scale`: the sum of the magnitudes the value was computed from.
    #[inline]
    fn push(&mut self, k: Ev, v: f64, scale: f64) {
        self.kind[self.n] = k;
        self.val[self.n] = v;
        self.noise[self.n] = 64.0 * f64::EPSILON * scale;
        self.n += 1;
    }
}

/// The state a ramp carries from the end of one value to the start of the next (MODEL.md
/// section 8): the integrated state (the window's running integrals are zeroed at the start),
/// the contact and friction modes, the bilinear kink sides and how the run stopped, if it did.
#[derive(Clone, Copy, Debug)]
pub struct Carry {
    /// The state vector.
    pub s: State,
    /// Contact, friction and diode modes.
    pub mode: Mode,
    /// Sides of the bilinear kinks.
    pub kink: [f64; 2],
    /// The last impact left the material sticking.
    pub last_impact_stuck: bool,
    /// How the run stopped (None: it reached the end).
    pub stop: Option<Stop>,
}

/// The integrator of one instance.
pub struct Integrator<'a, O: Observer> {
    /// Prepared constants.
    pub ctx: Ctx,
    timing: Timing,
    obs: &'a mut O,
    /// Current time.
    t: f64,
    s: State,
    mode: Mode,
    /// Side of the bilinear kink for x and y (+1: q >= 0).
    kink: [f64; 2],
    window: Window,
    /// Largest state magnitude for the nonfinite check.
    stop: Option<Stop>,
    impulse_done: bool,
    /// The last impact left the material sticking (v_r = 0).
    last_impact_stuck: bool,
    /// Buffers of event location, reused: a root search evaluates an event several times per
    /// located event, and zeroing fresh buffers each time took 6 % of a bulk run's time.
    loc: RefCell<Box<LocScratch>>,
    /// Closed-form flight takes whole grid steps in a loop of its own (see `run_gen`); off only
    /// to prove that it changes no bit.
    lean_flight: bool,
    /// Relative size of the noise put on every state component after every step (0: none);
    /// see [`Self::with_step_noise`].
    step_noise: f64,
    /// State of the noise's generator (xorshift64*).
    noise_rng: u64,
    /// Events for the observer's next sample (see [`Sample::events`]).
    marks: TraceEvents,
}

/// The values the step loop carries from one step to the next (see `Integrator::run_gen`).
struct StepCarry {
    /// Index of the last grid point reached.
    grid: u64,
    next_cycle: u64,
    /// The next cycle boundary's time, divided out once per cycle rather than per step (the
    /// division sat on every step's critical path, ahead of its length).
    t_cycle: f64,
    /// Start derivatives. Boxed, as the forces and event values below: handing the end values
    /// to the next step is a pointer swap.
    k1: Box<State>,
    aux0: Box<Aux>,
    aux1: Box<Aux>,
    ev0: Box<Events>,
    ev1: Box<Events>,
    /// `ev0` holds the current start's values.
    ev_fresh: bool,
    suppressed: Option<Ev>,
    last_event: Option<(Ev, f64)>,
    repeats: u32,
    rot_half: Rot,
    rot_full: Rot,
    /// Drive phase at the step's start.
    clk0: Clock,
    k_end: Box<State>,
    /// In free flight the start derivatives k1 are needed only when an event is located in the
    /// step, so the end of a flight step leaves them unevaluated: `k1_at` holds the drive phase
    /// they belong to (with the current state and mode, exactly the inputs the end evaluation
    /// would have had), and [`StepCarry::k1_ready`] evaluates them on demand.
    k1_at: Option<Clock>,
    aux_tmp: Box<Aux>,
    /// Debug builds also evaluate them at the step end, as before, and check that the deferred
    /// evaluation gives the same bits.
    k1_expect: Option<Box<State>>,
    /// Events handled inside the current step.
    events_here: u32,
    /// Times closer than this are one time.
    merge: f64,
}

impl StepCarry {
    /// Evaluate the deferred start derivatives (see `k1_at`) of state `s` in `mode`.
    #[inline(always)]
    fn k1_ready(&mut self, ctx: &Ctx, s: &State, mode: &Mode) {
        if let Some(clk) = self.k1_at.take() {
            ctx.eval_into(&clk, s, mode, &mut self.k1, &mut self.aux_tmp);
            if let Some(e) = &self.k1_expect {
                let n = ctx.len;
                assert!(
                    self.k1[..n]
                        .iter()
                        .zip(&e[..n])
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "deferred start derivatives differ from the step-end ones"
                );
            }
        }
    }
}

/// The trial end state of a step and RK4's buffers (see `Integrator::run_gen`).
struct Trial {
    s1: State,
    scratch: Scratch,
}

/// How a step of the loop ended.
enum StepEnd {
    /// The run stopped (Painleve, non-finite, a Zeno cascade, a closed gap).
    Stopped,
    /// At an event inside the step: the step restarts from there.
    AtEvent,
    /// At the step's end.
    Reached,
}

/// What one event evaluation inside a step needs besides the integrator (see `loc`).
struct LocScratch {
    sc: Scratch,
    se: State,
    kd: State,
    ev: Events,
}

/// Copy the active part of a state in whole blocks of 4 (inline vector moves; a library memcpy
/// call costs more than the copy at these lengths). A loop over the blocks is turned into a
/// memcpy call by the optimiser, so the copy is written as fixed-size pieces: the first 16
/// components (every machine without material or with one layer fits in 20), then one
/// conditional block of 4 at a time.
#[inline(always)]
fn copy_active(dst: &mut State, src: &State, len: usize) {
    const HEAD: usize = 16;
    const _: () = assert!(NS == HEAD + 4 * 8, "copy_active covers NS in blocks of 4");
    #[inline(always)]
    fn block(dst: &mut State, src: &State, i: usize) {
        let (d, s) = (&mut dst[i..i + 4], &src[i..i + 4]);
        d.copy_from_slice(s);
    }
    dst[..HEAD].copy_from_slice(&src[..HEAD]);
    // Not a loop: the optimiser would turn a loop back into a memcpy call.
    if len > 16 {
        block(dst, src, 16);
        if len > 20 {
            block(dst, src, 20);
            if len > 24 {
                block(dst, src, 24);
                if len > 28 {
                    block(dst, src, 28);
                    if len > 32 {
                        block(dst, src, 32);
                        if len > 36 {
                            block(dst, src, 36);
                            if len > 40 {
                                block(dst, src, 40);
                                if len > 44 {
                                    block(dst, src, 44);
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Stage buffers of one RK4 step, allocated once per run.
struct Scratch {
    aux: Aux,
    tmp: State,
    k2: State,
    k3: State,
    k4: State,
}

impl Scratch {
    fn new() -> Scratch {
        Scratch {
            aux: Aux::default(),
            tmp: [0.0; NS],
            k2: [0.0; NS],
            k3: [0.0; NS],
            k4: [0.0; NS],
        }
    }
}

/// RK4 with the first stage given and the drive phase at the step's middle and end given.
/// Only the active part of the state (`ctx.len`) is touched. Returns true on a Painleve case.
#[inline]
#[expect(
    clippy::too_many_arguments,
    reason = "the RK4 step's inputs are all distinct buffers"
)]
fn rk4(
    ctx: &Ctx,
    mid: &Clock,
    end: &Clock,
    s: &State,
    k1: &State,
    mode: &Mode,
    h: f64,
    out: &mut State,
    sc: &mut Scratch,
) -> bool {
    super::dynamics::with_kinds!(ctx, |B, C| rk4_gen::<B, C>(
        ctx, mid, end, s, k1, mode, h, out, sc
    ))
}

/// [`rk4`] for a machine and contact kind known at compile time.
#[inline(always)]
#[expect(
    clippy::too_many_arguments,
    reason = "the RK4 step's inputs are all distinct buffers"
)]
fn rk4_gen<const B: u8, const C: u8>(
    ctx: &Ctx,
    mid: &Clock,
    end: &Clock,
    s: &State,
    k1: &State,
    mode: &Mode,
    h: f64,
    out: &mut State,
    sc: &mut Scratch,
) -> bool {
    use super::dynamics::{BODY_KIN, CON_LUMP, CON_NONE, CON_RIGID_PLAIN};
    // Whole blocks of 4 over the active length (the padding lanes are never read): fixed-size
    // inner loops that compile to vector operations; for a lump the length is a constant.
    let n = match C {
        CON_NONE => w(0).div_ceil(4) * 4,
        CON_LUMP | CON_RIGID_PLAIN => w(1).div_ceil(4) * 4,
        _ => ctx.len.div_ceil(4) * 4,
    };
    debug_assert_eq!(n, ctx.len.div_ceil(4) * 4);
    // The stages' states feed only the right-hand side, which reads no quadrature and, for a
    // kinematic tray, no machine coordinate: their combinations start after those blocks.
    // A kinematic tray's machine block is zero throughout (no derivative is ever written to
    // it), so the final combination skips it too: it would write the zeros it holds.
    const _: () = assert!(MACH.is_multiple_of(4) && PHI == MACH + 4);
    let lo = if B == BODY_KIN { PHI } else { MACH };
    let (hh, h6) = (0.5 * h, h / 6.0);
    #[inline(always)]
    fn axpy(t: &mut [f64], a: &[f64], k: &[f64], c: f64) {
        for ((t, a), k) in t
            .chunks_exact_mut(4)
            .zip(a.chunks_exact(4))
            .zip(k.chunks_exact(4))
        {
            for l in 0..4 {
                t[l] = a[l] + c * k[l];
            }
        }
    }
    axpy(&mut sc.tmp[lo..n], &s[lo..n], &k1[lo..n], hh);
    let p2 = ctx.eval_gen::<B, C>(mid, &sc.tmp, mode, &mut sc.k2, &mut sc.aux);
    axpy(&mut sc.tmp[lo..n], &s[lo..n], &sc.k2[lo..n], hh);
    let p3 = ctx.eval_gen::<B, C>(mid, &sc.tmp, mode, &mut sc.k3, &mut sc.aux);
    axpy(&mut sc.tmp[lo..n], &s[lo..n], &sc.k3[lo..n], h);
    let p4 = ctx.eval_gen::<B, C>(end, &sc.tmp, mode, &mut sc.k4, &mut sc.aux);
    #[inline(always)]
    fn combine(o: &mut [f64], a: &[f64], k: [&[f64]; 4], h6: f64) {
        let blocks = o
            .chunks_exact_mut(4)
            .zip(a.chunks_exact(4))
            .zip(k[0].chunks_exact(4))
            .zip(k[1].chunks_exact(4))
            .zip(k[2].chunks_exact(4))
            .zip(k[3].chunks_exact(4));
        for (((((o, a), q1), q2), q3), q4) in blocks {
            for l in 0..4 {
                o[l] = a[l] + h6 * (q1[l] + 2.0 * (q2[l] + q3[l]) + q4[l]);
            }
        }
    }
    let (k2, k3, k4) = (&sc.k2, &sc.k3, &sc.k4);
    if B == BODY_KIN {
        combine(
            &mut out[..MACH],
            &s[..MACH],
            [&k1[..MACH], &k2[..MACH], &k3[..MACH], &k4[..MACH]],
            h6,
        );
        combine(
            &mut out[PHI..n],
            &s[PHI..n],
            [&k1[PHI..n], &k2[PHI..n], &k3[PHI..n], &k4[PHI..n]],
            h6,
        );
    } else {
        combine(
            &mut out[..n],
            &s[..n],
            [&k1[..n], &k2[..n], &k3[..n], &k4[..n]],
            h6,
        );
    }
    p2 || p3 || p4
}

impl<'a, O: Observer> Integrator<'a, O> {
    /// Set up the initial state (MODEL.md section 3, "Initial state").
    pub fn new(inst: &Instance, timing: &Timing, obs: &'a mut O) -> Self {
        let ctx = Ctx::new(inst);
        let mut s = [0.0; NS];
        let mut mode = Mode {
            rigid_contact: false,
            friction: Friction::Free,
            phase: [Phase::Open; MAX_LAYERS],
            flux_blocked: false,
        };
        let dropped = inst.initial.drop_height;
        // The weight the machine carries at rest (none while the material is in the air).
        let load = if dropped.is_none() { ctx.m_t } else { 0.0 };
        let (x0, y0, vx0, vy0) = match inst.machine {
            Machine::Kinematic { ax, ay, psi } => (
                0.0,
                ay * psi.sin(),
                ax * ctx.omega,
                ay * ctx.omega * psi.cos(),
            ),
            Machine::OneMass { x, y, .. } => {
                let x0 = x.displacement(load * ctx.g_u);
                let y0 = y.displacement(load * ctx.g_w);
                s[MACH] = x0;
                s[MACH + 2] = y0;
                (x0, y0, 0.0, 0.0)
            }
            Machine::TwoMass { c, c1, c2, .. } => {
                let wb = load * (ctx.g_u * ctx.cb + ctx.g_w * ctx.sb);
                let det = (c + c1) * (c + c2) - c * c;
                let (s1, s2) = if wb == 0.0 || det <= 0.0 {
                    (0.0, 0.0)
                } else {
                    ((c + c2) * wb / det, c * wb / det)
                };
                s[MACH] = s1;
                s[MACH + 2] = s2;
                (s1 * ctx.cb, s1 * ctx.sb, 0.0, 0.0)
            }
        };
        if ctx.k > 0 {
            match dropped {
                None => {
                    s[U] = 0.0;
                    s[VU] = inst.initial.velocity_u.unwrap_or(vx0);
                    let mut wj = y0;
                    for j in 0..ctx.k {
                        let (c, _) = ctx.contact_coeffs(j);
                        if !ctx.rigid {
                            // Static compression under the weight of the layers above.
                            wj -= -((ctx.k - j) as f64) * ctx.m_l * ctx.g_w / c;
                            mode.phase[j] = Phase::Pressing;
                        }
                        s[w(j)] = wj;
                        s[vw(j)] = vy0;
                    }
                    mode.rigid_contact = ctx.rigid;
                }
                Some(h) => {
                    s[VU] = inst.initial.velocity_u.unwrap_or(0.0);
                    for j in 0..ctx.k {
                        s[w(j)] = y0 + h;
                        s[vw(j)] = inst.initial.velocity_w.unwrap_or(0.0);
                        // Stacked layers touch at zero force; the bottom one is apart unless h = 0.
                        mode.phase[j] = if j == 0 && h > 0.0 {
                            Phase::Open
                        } else {
                            Phase::Pressing
                        };
                    }
                    mode.rigid_contact = ctx.rigid && h == 0.0;
                }
            }
        }
        // Offsets of the initial state (check's perturbed ensembles; zero from sweep files).
        let nudge = inst.initial.nudge;
        if !matches!(inst.machine, Machine::Kinematic { .. }) {
            s[MACH] += nudge.machine;
        }
        if ctx.k > 0 {
            s[VU] += nudge.vu;
            // A rigid lump resting on the tray is held on it: only its slip can be nudged.
            if !mode.rigid_contact {
                for j in 0..ctx.k {
                    s[w(j)] += nudge.w;
                    s[vw(j)] += nudge.vw;
                }
            }
        }
        let kink = [
            if x0 >= 0.0 { 1.0 } else { -1.0 },
            if y0 >= 0.0 { 1.0 } else { -1.0 },
        ];
        let window = Window::new(&ctx, timing);
        let mut it = Integrator {
            ctx,
            timing: *timing,
            obs,
            t: 0.0,
            s,
            mode,
            kink,
            window,
            stop: None,
            impulse_done: false,
            last_impact_stuck: false,
            lean_flight: true,
            step_noise: 0.0,
            noise_rng: 0,
            marks: TraceEvents::NONE,
            loc: RefCell::new(Box::new(LocScratch {
                sc: Scratch::new(),
                se: [0.0; NS],
                kd: [0.0; NS],
                ev: Events::new(),
            })),
        };
        let has_contact =
            it.ctx.k > 0 && (it.mode.rigid_contact || it.mode.phase[0] == Phase::Pressing);
        if has_contact {
            it.settle_contact(false);
        }
        it
    }

    fn eval(&self, t: f64, s: &State, mode: &Mode, d: &mut State) -> Aux {
        let (aux, _) = self.ctx.eval(t, s, mode, d);
        aux
    }

    /// Event functions of `mode` at a state.
    fn events(&self, s: &State, aux: &Aux, mode: &Mode, ev: &mut Events) {
        super::dynamics::with_kinds!(self.ctx, |B, C| self.events_gen::<B, C>(s, aux, mode, ev))
    }

    /// [`Self::events`] for a machine and contact kind known at compile time.
    #[inline(always)]
    fn events_gen<const B: u8, const C: u8>(
        &self,
        s: &State,
        aux: &Aux,
        mode: &Mode,
        ev: &mut Events,
    ) {
        use super::dynamics::{BODY_ONE, CON_LUMP, CON_NONE, CON_RIGID, CON_RIGID_PLAIN};
        ev.n = 0;
        let c = &self.ctx;
        let layers = if C == CON_LUMP { 1 } else { c.k };
        if C != CON_NONE {
            if C == CON_RIGID || C == CON_RIGID_PLAIN {
                if mode.rigid_contact {
                    ev.push(
                        Ev::Lift,
                        aux.n[0],
                        aux.n[0].abs() + c.m_t * (c.g_w.abs() + aux.ay.abs()),
                    );
                } else {
                    ev.push(Ev::Touch, s[w(0)] - aux.y, s[w(0)].abs() + aux.y.abs());
                }
            } else {
                for j in 0..layers {
                    let (cc, dd) = c.contact_coeffs(j);
                    let (p, pd) = c.penetration(s, j, aux.y, aux.vy);
                    // Magnitudes behind p and c p + d p', for the rounding noise.
                    let (lo, vlo) = if j == 0 {
                        (aux.y, aux.vy)
                    } else {
                        (s[w(j - 1)], s[vw(j - 1)])
                    };
                    let ps = lo.abs() + s[w(j)].abs();
                    let fs = cc * ps + dd * (vlo.abs() + s[vw(j)].abs());
                    match mode.phase[j] {
                        Phase::Open => ev.push(Ev::Press(j), -p, ps),
                        Phase::Pressing => ev.push(Ev::Clamp(j), cc * p + dd * pd, fs),
                        Phase::Clamped => {
                            ev.push(Ev::Open(j), p, ps);
                            ev.push(Ev::Repress(j), -(cc * p + dd * pd), fs);
                        }
                    }
                }
            }
            match mode.friction {
                Friction::Stick => ev.push(
                    Ev::Slip,
                    c.f_k * aux.n[0] - aux.f_t_star.abs(),
                    c.f_k * aux.n[0].abs()
                        + aux.f_t_star.abs()
                        + c.m_t * (c.g_w.abs() + aux.ax.abs() + aux.ay.abs()),
                ),
                Friction::Slide(sg) => {
                    ev.push(Ev::Reverse, sg as f64 * aux.v_r, s[VU].abs() + aux.vx.abs())
                }
                Friction::Free => {}
            }
        }
        if let Drive::Electromagnetic { supply, .. } = c.inst.drive {
            ev.push(
                Ev::Gap,
                aux.gap,
                aux.gap.abs() + (aux.x.abs() + aux.y.abs()),
            );
            if supply == Supply::HalfWave {
                if mode.flux_blocked {
                    ev.push(Ev::FluxUnblock, -aux.supply, 1.0);
                } else {
                    ev.push(Ev::FluxZero, s[PHI], s[PHI].abs());
                }
            }
        }
        if B != BODY_ONE {
            return;
        }
        if let Machine::OneMass { x, y, .. } = c.inst.machine {
            if x.is_bilinear() {
                ev.push(Ev::KinkX, self.kink[0] * s[MACH], s[MACH].abs());
            }
            if y.is_bilinear() {
                ev.push(Ev::KinkY, self.kink[1] * s[MACH + 2], s[MACH + 2].abs());
            }
        }
    }

    /// Without the lean loop of closed-form flight: every step through the general step, for
    /// tests that compare the two bit for bit.
    pub fn without_lean_flight(mut self) -> Self {
        self.lean_flight = false;
        self
    }

    /// With every state component multiplied by 1 + eps r after every step (r uniform in
    /// [-1, 1), drawn from `seed`): a stand-in for a backend that rounds its state at every
    /// step, as an f32 integrator does at eps = 2^-24 (`check --calibrate --step-noise`).
    pub fn with_step_noise(mut self, eps: f64, seed: u64) -> Self {
        self.step_noise = eps;
        // A nonzero, well-mixed start for xorshift.
        self.noise_rng = super::splitmix(seed) | 1;
        self
    }

    /// The step noise of [`Self::with_step_noise`] on a new state.
    fn jitter(&mut self, s: &mut State) {
        for x in &mut s[..self.ctx.len] {
            let mut r = self.noise_rng;
            r ^= r >> 12;
            r ^= r << 25;
            r ^= r >> 27;
            self.noise_rng = r;
            let u = (r.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 52) as f64;
            *x *= 1.0 + self.step_noise * (u - 1.0);
        }
    }

    /// The next mark: the next cycle boundary (`t_cycle`), the window's start, an impulse or the
    /// end, whichever comes first.
    #[inline(always)]
    fn next_mark(&self, t_cycle: f64) -> f64 {
        let mut t_mark = t_cycle;
        if !self.window.started && self.timing.t_settle < t_mark {
            t_mark = self.timing.t_settle;
        }
        t_mark = t_mark.min(self.timing.t_end);
        if let Some(imp) = self.ctx.inst.impulse {
            if !self.impulse_done && imp.time < t_mark {
                t_mark = imp.time;
            }
        }
        t_mark
    }

    /// Run to the end of the window and return the metrics.
    pub fn run(self) -> Metrics {
        super::dynamics::with_kinds!(self.ctx, |B, C| self.run_gen::<B, C>()).0
    }

    /// [`Self::run`], and the state at the end for the next value of a ramp.
    pub fn run_carry(self) -> (Metrics, Carry) {
        super::dynamics::with_kinds!(self.ctx, |B, C| self.run_gen::<B, C>())
    }

    /// Start from a state carried from the previous value of a ramp (MODEL.md section 8)
    /// instead of the initial state: the machine, flux, material and modes as they were.
    pub fn resume(inst: &Instance, timing: &Timing, obs: &'a mut O, carry: &Carry) -> Self {
        let mut it = Self::new(inst, timing, obs);
        it.s = carry.s;
        it.s[..super::dynamics::quad::N].fill(0.0);
        it.mode = carry.mode;
        it.kink = carry.kink;
        it.last_impact_stuck = carry.last_impact_stuck;
        it.stop = carry.stop;
        it
    }

    /// [`Self::run`] for a machine and contact kind known at compile time: the whole step loop
    /// (right-hand side, RK4, event functions) is specialised.
    fn run_gen<const B: u8, const C: u8>(mut self) -> (Metrics, Carry) {
        let (mut c, mut trial) = self.begin_gen();
        self.advance_gen::<B, C>(&mut c, &mut trial, u64::MAX);
        let carry = Carry {
            s: self.s,
            mode: self.mode,
            kink: self.kink,
            last_impact_stuck: self.last_impact_stuck,
            stop: self.stop,
        };
        (self.finish(), carry)
    }

    /// The step loop's carried values and buffers at time 0 (see [`Self::begin_run`]).
    fn begin_gen(&mut self) -> (StepCarry, Trial) {
        let c = self.begin_run();
        // The trial end state and RK4's buffers, apart from the carried values: their address
        // goes to functions that are not inlined, and the carried values stay in registers
        // only while theirs does not.
        let trial = Trial {
            s1: [0.0; NS],
            scratch: Scratch::new(),
        };
        (c, trial)
    }

    /// The step loop from where it stands until cycle boundary `until` has been passed (its
    /// marks done), the window's end or a stop. True when the run is over. Pausing between
    /// two turns of the loop changes nothing: everything it carries is in `c` and `trial`.
    #[inline(always)]
    fn advance_gen<const B: u8, const C: u8>(
        &mut self,
        c: &mut StepCarry,
        trial: &mut Trial,
        until: u64,
    ) -> bool {
        while self.stop.is_none() {
            if self.may_fly_lean::<B, C>(c) {
                self.lean_flight_gen::<B, C>(
                    c.t_cycle,
                    &c.rot_full,
                    &mut c.grid,
                    &mut c.clk0,
                    &mut trial.s1,
                    &mut c.aux0,
                    &mut c.aux1,
                    &mut c.ev0,
                    &mut c.ev1,
                    &mut c.k1_at,
                    &mut c.k1_expect,
                );
            }
            // Next time to reach: the grid point or a mark, whichever comes first.
            let (t_next, on_grid, on_mark) = self.next_stop(c.grid, c.t_cycle);
            let h = t_next - self.t;
            if !self.land_if_below_surface(c) {
                return true;
            }
            if h > 0.0 {
                match self.smooth_step::<B, C>(c, trial, t_next, h) {
                    StepEnd::Stopped => return true,
                    StepEnd::AtEvent => continue,
                    StepEnd::Reached => {}
                }
            }
            if self.reach_stop(c, t_next, on_grid, on_mark) {
                return true;
            }
            self.show(&c.aux0);
            if c.next_cycle > until {
                return false;
            }
        }
        true
    }

    /// The step loop's carried values at time 0 (the window opened now if there is no
    /// settling), after showing the initial state to the observer.
    fn begin_run(&mut self) -> StepCarry {
        let dt = self.timing.dt;
        let f = self.ctx.inst.frequency;
        let mut k1 = Box::new([0.0; NS]);
        let aux0 = Box::new(self.eval(0.0, &self.s, &self.mode, &mut k1));
        if self.timing.t_settle <= 0.0 {
            self.window
                .start(&self.ctx, 0.0, &self.s, &aux0, &self.mode);
            self.marks.insert(TraceEvents::WINDOW_START);
        }
        self.show(&aux0);
        StepCarry {
            grid: 0,
            next_cycle: 1,
            t_cycle: 1.0 / f,
            k1,
            aux0,
            aux1: Box::new(Aux::default()),
            ev0: Box::new(Events::new()),
            ev1: Box::new(Events::new()),
            ev_fresh: false,
            suppressed: None,
            last_event: None,
            repeats: 0,
            rot_half: Rot::by(f, 0.5 * dt),
            rot_full: Rot::by(f, dt),
            clk0: Clock::at(f, 0.0),
            k_end: Box::new([0.0; NS]),
            k1_at: None,
            aux_tmp: Box::new(Aux::default()),
            k1_expect: if cfg!(debug_assertions) {
                Some(Box::new([0.0; NS]))
            } else {
                None
            },
            events_here: 0,
            merge: 1e-9 * dt,
        }
    }

    /// Whether the next steps are closed-form flight for the lean loop: a lump in the air with
    /// nothing pending in this step (no event handled, none suppressed, fresh event values).
    #[inline(always)]
    fn may_fly_lean<const B: u8, const C: u8>(&self, c: &StepCarry) -> bool {
        self.lean_flight
            && self.step_noise == 0.0
            && c.ev_fresh
            && c.suppressed.is_none()
            && c.events_here == 0
            && self.mode.friction != Friction::Stick
            && !self.mode.rigid_contact
            && self.ballistic_gen::<B, C>()
    }

    /// A rigid lump found at or below the tray surface while approaching it (rounding at a
    /// lift-off, an impulse) lands now rather than sinking through. False if that stopped the
    /// run.
    #[inline(always)]
    fn land_if_below_surface(&mut self, c: &mut StepCarry) -> bool {
        if self.ctx.rigid && !self.mode.rigid_contact && self.ctx.k > 0 {
            if self.s[w(0)] - c.aux0.y <= 0.0 && self.s[vw(0)] - c.aux0.vy < 0.0 {
                self.touchdown();
                if self.stop.is_some() {
                    return false;
                }
                c.k1_at = None;
                let clk0 = c.clk0;
                *c.aux0 = self.ctx.eval_at(&clk0, &self.s, &self.mode, &mut c.k1).0;
                c.ev_fresh = false;
            }
        }
        true
    }

    /// One step of length `h` to `t_next`: the trial end state, then either the earliest event
    /// inside it (moved to and handled) or the whole step taken.
    #[inline(always)]
    fn smooth_step<const B: u8, const C: u8>(
        &mut self,
        c: &mut StepCarry,
        trial: &mut Trial,
        t_next: f64,
        h: f64,
    ) -> StepEnd {
        let Some((end, lazy)) = self.trial_step::<B, C>(c, trial, h) else {
            return StepEnd::Stopped;
        };
        // The start's event values are the last step's end values unless a transition
        // or a mark changed the state since.
        if !c.ev_fresh {
            self.events_gen::<B, C>(&self.s, &c.aux0, &self.mode, &mut c.ev0);
        }
        self.events_gen::<B, C>(&trial.s1, &c.aux1, &self.mode, &mut c.ev1);
        if let Some((theta, i)) = self.first_event(c, h) {
            return self.take_event(c, theta, i, h);
        }
        self.accept_step::<B, C>(c, &trial.s1, t_next, end, lazy);
        StepEnd::Reached
    }

    /// The trial end state `c.s1` of a step of length `h` (closed-form flight or RK4, then the
    /// step noise) and its end forces `c.aux1`; the end phase and whether the end derivatives
    /// were left unevaluated (`lazy`), or None if the run stopped (Painleve, non-finite).
    #[inline(always)]
    fn trial_step<const B: u8, const C: u8>(
        &mut self,
        c: &mut StepCarry,
        trial: &mut Trial,
        h: f64,
    ) -> Option<(Clock, bool)> {
        let (dt, f) = (self.timing.dt, self.ctx.inst.frequency);
        let (clk0, rot_half, rot_full) = (c.clk0, c.rot_half, c.rot_full);
        let Trial { s1, scratch } = trial;
        // The drive phase at the step's middle and end, by rotation (no trigonometry on the
        // nominal step).
        let (mid, end) = if (h - dt).abs() <= c.merge {
            (clk0.rotate(&rot_half), clk0.rotate(&rot_full))
        } else {
            (
                clk0.rotate(&Rot::by(f, 0.5 * h)),
                clk0.rotate(&Rot::by(f, h)),
            )
        };
        let flying = self.ballistic_gen::<B, C>();
        if flying {
            // A lump in free flight over a prescribed tray: the parabola in closed form (what
            // RK4 would give up to rounding, for a quarter of the work); its power integrands
            // are all zero, so the quadratures stand still.
            let n = self.ctx.len;
            copy_active(s1, &self.s, n);
            self.parabola(h, s1);
        } else {
            c.k1_ready(&self.ctx, &self.s, &self.mode);
            let pl = rk4_gen::<B, C>(
                &self.ctx, &mid, &end, &self.s, &c.k1, &self.mode, h, s1, scratch,
            );
            if pl {
                self.stop = Some(Stop::Painleve);
                return None;
            }
        }
        if self.step_noise > 0.0 {
            self.jitter(s1);
        }
        // A flight step needs only the end forces (for events and the window) unless the state
        // would be snapped after it: then the end derivatives now.
        let lazy = flying && self.mode.friction != Friction::Stick && !self.mode.rigid_contact;
        let pl = if lazy {
            self.ctx.aux_gen::<B, C>(&end, s1, &self.mode, &mut c.aux1)
        } else {
            self.ctx
                .eval_gen::<B, C>(&end, s1, &self.mode, &mut c.k_end, &mut c.aux1)
        };
        if pl {
            self.stop = Some(Stop::Painleve);
            return None;
        }
        // One vectorised sum: NaN or an infinity anywhere makes it non-finite.
        if !s1[..self.ctx.len].iter().sum::<f64>().is_finite() {
            self.stop = Some(Stop::NonFinite);
            return None;
        }
        Some((end, lazy))
    }

    /// The earliest event inside the step of length `h` (its fraction of the step and index),
    /// from the start and end event values.
    #[inline(always)]
    fn first_event(&self, c: &mut StepCarry, h: f64) -> Option<(f64, usize)> {
        let mut first: Option<(f64, usize)> = None;
        for i in 0..c.ev0.n {
            // Only an end value <= 0 can fire (a NaN does not).
            let at_or_past = c.ev1.val[i] <= 0.0;
            if Some(c.ev0.kind[i]) == c.suppressed || !at_or_past {
                continue;
            }
            // Locating or probing needs the start derivatives.
            c.k1_ready(&self.ctx, &self.s, &self.mode);
            if let Some(theta) = self.crossing(&c.ev0, &c.ev1, i, &c.k1, h, c.events_here) {
                if first.is_none_or(|(th, _)| theta < th) {
                    first = Some((theta, i));
                }
            }
        }
        first
    }

    /// Move to event `i` at fraction `theta` of the step of length `h` and apply its
    /// transition; the step restarts from there.
    #[inline(always)]
    fn take_event(&mut self, c: &mut StepCarry, theta: f64, i: usize, h: f64) -> StepEnd {
        c.events_here += 1;
        if c.events_here > 10_000 {
            // Events without end inside one step (a Zeno cascade): give up honestly.
            self.stop = Some(Stop::NonFinite);
            return StepEnd::Stopped;
        }
        let kind = c.ev0.kind[i];
        let te = self.t + theta * h;
        // An event that fires again at the same instant without having changed anything is
        // rounding on its boundary: ignore it for the rest of this step.
        if te == self.t && c.last_event == Some((kind, self.t)) {
            c.repeats += 1;
            if c.repeats >= 3 {
                c.suppressed = Some(kind);
            }
        } else {
            c.repeats = 0;
        }
        c.last_event = Some((kind, te));
        self.advance_to_event(kind, te, theta * h, &c.k1);
        c.ev_fresh = false;
        if self.stop.is_some() {
            return StepEnd::Stopped;
        }
        let clk0 = Clock::at(self.ctx.inst.frequency, self.t);
        c.clk0 = clk0;
        c.k1_at = None;
        *c.aux0 = self.ctx.eval_at(&clk0, &self.s, &self.mode, &mut c.k1).0;
        self.show(&c.aux0);
        StepEnd::AtEvent
    }

    /// Take the whole trial step to `t_next` (end phase `end`): book it in the window, make its
    /// end the new start (its derivatives deferred if `lazy`) and snap the state.
    #[inline(always)]
    fn accept_step<const B: u8, const C: u8>(
        &mut self,
        c: &mut StepCarry,
        s1: &State,
        t_next: f64,
        end: Clock,
        lazy: bool,
    ) {
        self.window
            .segment(&self.ctx, self.t, t_next, s1, &c.aux1, &self.mode);
        let n = self.ctx.len;
        copy_active(&mut self.s, s1, n);
        self.t = t_next;
        if lazy {
            c.k1_at = Some(end);
            if let Some(e) = &mut c.k1_expect {
                let mut a = Aux::default();
                self.ctx.eval_gen::<B, C>(&end, s1, &self.mode, e, &mut a);
            }
        } else {
            std::mem::swap(&mut c.k1, &mut c.k_end);
        }
        std::mem::swap(&mut c.aux0, &mut c.aux1);
        c.clk0 = end;
        self.snap(&c.aux0);
        std::mem::swap(&mut c.ev0, &mut c.ev1);
        c.ev_fresh = true;
        c.suppressed = None;
    }

    /// Arrive at `t_next` (a grid point, a mark or both) and pass the marks due there. True at
    /// the end of the window.
    #[inline(always)]
    fn reach_stop(&mut self, c: &mut StepCarry, t_next: f64, on_grid: bool, on_mark: bool) -> bool {
        self.t = t_next;
        c.events_here = 0;
        if on_grid {
            c.grid += 1;
        }
        if on_mark {
            // Marks due at this time, in order: window start, cycle boundary, impulse, end. The
            // clock is recomputed from t here, so rotations never drift past a cycle.
            let clk0 = Clock::at(self.ctx.inst.frequency, t_next);
            c.clk0 = clk0;
            let (mut t_cycle, mut next_cycle) = (c.t_cycle, c.next_cycle);
            let changed = self.pass_marks(t_next, c.merge, &mut t_cycle, &mut next_cycle, &c.aux0);
            (c.t_cycle, c.next_cycle) = (t_cycle, next_cycle);
            if changed {
                c.k1_at = None;
                *c.aux0 = self.ctx.eval_at(&clk0, &self.s, &self.mode, &mut c.k1).0;
                c.ev_fresh = false;
            }
            let t_end = self.timing.t_end;
            if (t_end - t_next).abs() <= c.merge || t_next >= t_end {
                self.marks.insert(TraceEvents::WINDOW_END);
                self.show(&c.aux0);
                return true;
            }
        }
        false
    }

    /// The next time the general step reaches: the next grid point or the next mark, whichever
    /// comes first (merged when within rounding), and whether it is on the grid, on a mark.
    #[inline(always)]
    fn next_stop(&self, grid: u64, t_cycle: f64) -> (f64, bool, bool) {
        let dt = self.timing.dt;
        let merge = 1e-9 * dt;
        let t_grid = (grid + 1) as f64 * dt;
        let t_mark = self.next_mark(t_cycle);
        if (t_grid - t_mark).abs() <= merge {
            (t_mark, true, true)
        } else if t_grid < t_mark {
            (t_grid, true, false)
        } else {
            (t_mark, false, true)
        }
    }

    /// A flight of length `h` in closed form: the parabola of the lump's four coordinates
    /// (what RK4 would give up to rounding, for a quarter of the work), written into `s1`.
    #[inline(always)]
    fn parabola(&self, h: f64, s1: &mut State) {
        let (gu, gw) = (self.ctx.g_u, self.ctx.g_w);
        s1[U] = self.s[U] + h * (self.s[VU] + 0.5 * h * gu);
        s1[VU] = self.s[VU] + h * gu;
        s1[w(0)] = self.s[w(0)] + h * (self.s[vw(0)] + 0.5 * h * gw);
        s1[vw(0)] = self.s[vw(0)] + h * gw;
    }

    /// Move to an event of `kind` located at `te`, a sub-step `sub_h` from the current time
    /// (start derivatives `k1`), book the smooth motion up to it and apply its transition.
    fn advance_to_event(&mut self, kind: Ev, te: f64, sub_h: f64, k1: &State) {
        let mut se = [0.0; NS];
        self.substep(k1, sub_h, &mut se);
        let mut kd = [0.0; NS];
        let auxe = self.eval(te, &se, &self.mode, &mut kd);
        self.window
            .segment(&self.ctx, self.t, te, &se, &auxe, &self.mode);
        self.t = te;
        self.s = se;
        self.transition(kind, &auxe);
    }

    /// Show the current time, state and marks to the observer (after each step and event).
    #[inline(always)]
    fn show(&mut self, aux: &Aux) {
        self.obs.sample(&Sample {
            t: self.t,
            s: &self.s,
            aux,
            mode: &self.mode,
            ctx: &self.ctx,
            events: self.marks,
        });
        self.marks = TraceEvents::NONE;
    }

    /// The lean loop of closed-form flight (a drag-free lump over a kinematic tray): whole grid
    /// steps while no mark and no event falls in them, carrying the general step's values
    /// (`grid`, the start phase `clk0`, the end state `s1`, the forces, the event values, the
    /// deferred start derivatives) exactly as the general step would leave them.
    #[inline(always)]
    #[expect(
        clippy::too_many_arguments,
        reason = "the step loop's carried values, lent to the flight loop"
    )]
    fn lean_flight_gen<const B: u8, const C: u8>(
        &mut self,
        t_cycle: f64,
        rot_full: &Rot,
        grid: &mut u64,
        clk0: &mut Clock,
        s1: &mut State,
        aux0: &mut Box<Aux>,
        aux1: &mut Box<Aux>,
        ev0: &mut Box<Events>,
        ev1: &mut Box<Events>,
        k1_at: &mut Option<Clock>,
        k1_expect: &mut Option<Box<State>>,
    ) {
        // Closed-form flight in a loop of its own: whole grid steps with no mark and no
        // event in them, each the same arithmetic as the general step below takes for
        // it (which redoes, bit for bit, the step this loop leaves at). Its few live
        // values stay in registers, where the general step keeps its many on the stack.
        let n = self.ctx.len;
        // No mark passes inside the loop, so the next one stays where it is.
        let t_mark = self.next_mark(t_cycle);
        let (dt, merge) = (self.timing.dt, 1e-9 * self.timing.dt);
        // Only the four coordinates of the parabola move: s1 and the state agree on the
        // rest from here on (the mode, and with it snap, leaves them alone in flight).
        copy_active(s1, &self.s, n);
        // The carried values as locals for the loop (registers; the boxes' contents are
        // swapped by swapping references), written back when it ends.
        let (mut g, mut clk, mut moved) = (*grid, *clk0, false);
        let (mut a0, mut a1): (&mut Aux, &mut Aux) = (&mut **aux0, &mut **aux1);
        let (mut e0, mut e1): (&mut Events, &mut Events) = (&mut **ev0, &mut **ev1);
        let mut swapped = false;
        loop {
            let t_grid = (g + 1) as f64 * dt;
            if (t_grid - t_mark).abs() <= merge || t_grid >= t_mark {
                break;
            }
            let h = t_grid - self.t;
            if !(h > 0.0 && (h - dt).abs() <= merge) {
                break;
            }
            if self.ctx.rigid && self.s[w(0)] - a0.y <= 0.0 && self.s[vw(0)] - a0.vy < 0.0 {
                break;
            }
            let end = clk.rotate(rot_full);
            self.parabola(h, s1);
            if self.ctx.aux_gen::<B, C>(&end, s1, &self.mode, a1) {
                break;
            }
            if !s1[..n].iter().sum::<f64>().is_finite() {
                break;
            }
            self.events_gen::<B, C>(s1, a1, &self.mode, e1);
            if (0..e0.n).any(|i| e1.val[i] <= 0.0) {
                break;
            }
            self.window
                .segment(&self.ctx, self.t, t_grid, s1, a1, &self.mode);
            for i in [U, VU, w(0), vw(0)] {
                self.s[i] = s1[i];
            }
            self.t = t_grid;
            if let Some(e) = k1_expect {
                let mut a = Aux::default();
                self.ctx.eval_gen::<B, C>(&end, s1, &self.mode, e, &mut a);
            }
            std::mem::swap(&mut a0, &mut a1);
            clk = end;
            moved = true;
            self.snap(a0);
            std::mem::swap(&mut e0, &mut e1);
            swapped = !swapped;
            g += 1;
            #[cfg(test)]
            tests::LEAN_STEPS.with(|c| c.set(c.get() + 1));
            self.show(a0);
        }
        if moved {
            // The start derivatives belong to the new start's phase, evaluated on demand.
            *k1_at = Some(clk);
        }
        (*grid, *clk0) = (g, clk);
        if swapped {
            std::mem::swap(aux0, aux1);
            std::mem::swap(ev0, ev1);
        }
    }

    /// Where inside a step of length `h` event `i` fires, as a fraction of the step, given its
    /// value at the start (`ev0`) and at the end (`ev1`, where it is <= 0); None if it does
    /// not. `events_here`: events already handled inside this step; `k1`: the start derivatives.
    #[inline(always)]
    fn crossing(
        &self,
        ev0: &Events,
        ev1: &Events,
        i: usize,
        k1: &State,
        h: f64,
        events_here: u32,
    ) -> Option<f64> {
        let (g0, g1) = (ev0.val[i], ev1.val[i]);
        let (n0, n1) = (ev0.noise[i], ev1.noise[i]);
        if g0 > n0 && g1 <= 0.0 {
            Some(self.locate(k1, h, ev0.kind[i], 0.0, g0, g1))
        } else if g0 <= n0 && g1 <= 0.0 && (events_here > 0 || g1 < -n1) {
            // The function starts on its boundary (within rounding of zero): after its own
            // transition it may leave and come back inside one step (a short bounce or slip);
            // otherwise, clearly past zero at the end, it is due now.
            match self.probe_positive(k1, h, ev0.kind[i]) {
                Some((a, ga)) => Some(self.locate(k1, h, ev0.kind[i], a, ga, g1)),
                None if g1 < -n1 => Some(0.0),
                None => None,
            }
        } else {
            None
        }
    }

    /// The marks due at `t` (within `merge`), in order: window start, cycle boundary (then
    /// `t_cycle` and `next_cycle` move on to the next), impulse. Returns whether the state
    /// changed (an impulse).
    fn pass_marks(
        &mut self,
        t: f64,
        merge: f64,
        t_cycle: &mut f64,
        next_cycle: &mut u64,
        aux: &Aux,
    ) -> bool {
        let mut changed = false;
        if !self.window.started && (self.timing.t_settle - t).abs() <= merge {
            self.window.start(&self.ctx, t, &self.s, aux, &self.mode);
            self.marks.insert(TraceEvents::WINDOW_START);
        }
        if (*t_cycle - t).abs() <= merge {
            self.window.cycle_boundary(&self.ctx, &self.s, aux);
            *next_cycle += 1;
            *t_cycle = (*next_cycle as f64) / self.ctx.inst.frequency;
        }
        if let Some(imp) = self.ctx.inst.impulse {
            if !self.impulse_done && (imp.time - t).abs() <= merge {
                self.impulse_done = true;
                self.apply_impulse(imp.j);
                changed = true;
            }
        }
        changed
    }

    /// The metrics at the end of the run (or of a run that stopped early).
    fn finish(self) -> Metrics {
        if let Some(stop) = self.stop {
            let mut m = Metrics::stopped_at(self.t, |m| match stop {
                Stop::GapClosed => m.gap_closed = true,
                Stop::NonFinite => m.nonfinite = true,
                Stop::Painleve => m.painleve = true,
            });
            m.unresolved_contact = self.timing.unresolved;
            return m;
        }
        let mut kd = [0.0; NS];
        let aux = self.eval(self.t, &self.s, &self.mode, &mut kd);
        let mut m = self
            .window
            .finish(&self.ctx, self.t, &self.s, &aux, &self.mode);
        m.unresolved_contact = self.timing.unresolved;
        m
    }

    /// The value of event `kind` and its rounding noise after a sub-step of `theta * h`.
    fn event_and_noise_at(&self, k1: &State, h: f64, kind: Ev, theta: f64) -> (f64, f64) {
        let mut loc = self.loc.borrow_mut();
        let LocScratch { sc, se, kd, ev } = &mut **loc;
        // The sub-step's end phase is the phase at t + theta h: no third sin/cos.
        let end = self.substep_with(k1, theta * h, se, sc);
        let aux = self.ctx.eval_at(&end, se, &self.mode, kd).0;
        self.events(se, &aux, &self.mode, ev);
        (0..ev.n)
            .find(|&i| ev.kind[i] == kind)
            .map(|i| (ev.val[i], ev.noise[i]))
            .unwrap_or((0.0, 0.0))
    }

    /// True while a drag-free lump flies over a kinematic tray: its motion is a parabola.
    #[inline(always)]
    fn ballistic_gen<const B: u8, const C: u8>(&self) -> bool {
        use super::dynamics::{BODY_KIN, CON_NONE};
        let c = &self.ctx;
        B == BODY_KIN
            && C != CON_NONE
            && matches!(c.body, Body::Kinematic { .. })
            && c.k == 1
            && c.kappa_l == 0.0
            && if c.rigid {
                !self.mode.rigid_contact
            } else {
                self.mode.phase[0] == Phase::Open
            }
    }

    /// One RK4 sub-step of length h from the current state (event location; phases computed
    /// directly from t).
    fn substep(&self, k1: &State, h: f64, out: &mut State) {
        let mut loc = self.loc.borrow_mut();
        self.substep_with(k1, h, out, &mut loc.sc);
    }

    /// [`Self::substep`] with the stage buffers given; returns the drive phase at its end.
    fn substep_with(&self, k1: &State, h: f64, out: &mut State, sc: &mut Scratch) -> Clock {
        let f = self.ctx.inst.frequency;
        let mid = Clock::at(f, self.t + 0.5 * h);
        let end = Clock::at(f, self.t + h);
        *out = self.s;
        rk4(&self.ctx, &mid, &end, &self.s, k1, &self.mode, h, out, sc);
        end
    }

    /// Look for a point inside the step where the event function is positive, nearest the
    /// start first (a bounce of duration 2 v / a returns at theta = 2 v / (a h)).
    fn probe_positive(&self, k1: &State, h: f64, kind: Ev) -> Option<(f64, f64)> {
        let mut theta = 0.5;
        for _ in 0..40 {
            let (g, noise) = self.event_and_noise_at(k1, h, kind, theta);
            if g > noise {
                return Some((theta, g));
            }
            theta *= 0.25;
        }
        None
    }

    /// Locate the root of an event function in [a, 1] (fraction of h), with g(a) > 0 >= g(1),
    /// by the Illinois method; returns the first point found on the fired side, or sooner a
    /// point on the fired side within the value's rounding noise of zero: closer than that the
    /// function has no sign to follow. (A layer's penetration is a difference of two positions:
    /// near its root it is exactly zero over a stretch of rounding, where the secant stalls on
    /// g = 0 and bisection ground on to the stretch's edge, some 35 sub-steps per event.)
    fn locate(&self, k1: &State, h: f64, kind: Ev, a: f64, ga: f64, g1: f64) -> f64 {
        let (mut a, mut ga, mut b, mut gb) = (a, ga, 1.0f64, g1);
        let mut side = 0i8;
        let tol = 1e-15f64.max(4.0 * f64::EPSILON * self.t.max(1e-300) / h.abs().max(1e-300));
        for _ in 0..100 {
            if b - a <= tol {
                break;
            }
            let mut c = b - gb * (b - a) / (gb - ga);
            if !(c > a && c < b) {
                c = 0.5 * (a + b);
            }
            let (gc, noise) = self.event_and_noise_at(k1, h, kind, c);
            if gc <= 0.0 && gc >= -noise {
                return c;
            }
            if gc > 0.0 {
                a = c;
                ga = gc;
                if side == -1 {
                    gb *= 0.5;
                }
                side = -1;
            } else {
                b = c;
                gb = gc;
                if side == 1 {
                    ga *= 0.5;
                }
                side = 1;
            }
        }
        b
    }

    /// Keep constrained coordinates exactly on their constraint after each step.
    #[inline]
    fn snap(&mut self, aux: &Aux) {
        if self.ctx.k == 0 {
            return;
        }
        if self.mode.rigid_contact {
            self.s[w(0)] = aux.y;
            self.s[vw(0)] = aux.vy;
        }
        if self.mode.friction == Friction::Stick {
            self.s[VU] = aux.vx;
        }
    }

    /// Tray position and velocity at the current state.
    fn tray_state(&self, t: f64) -> (f64, f64, f64, f64) {
        // Through the right-hand side's own tray kinematics, so that a snapped contact is exactly
        // on the surface the event functions see.
        let clk = Clock::at(self.ctx.inst.frequency, t);
        let ([x, y, vx, vy, _, _], _) = self.ctx.tray(&clk, &self.s, 0.0);
        (x, y, vx, vy)
    }

    /// Contact forces as if the mode were `mode`.
    fn aux_for(&self, mode: &Mode) -> (Aux, bool) {
        let mut d = [0.0; NS];
        self.ctx.eval(self.t, &self.s, mode, &mut d)
    }

    /// Choose the friction state once the bottom layer carries a normal force.
    /// `stuck`: the relative velocity is known to be zero (v_r reached 0, sticking impact).
    fn resolve_friction(&mut self, stuck: bool) {
        let (_, _, vx, _) = self.tray_state(self.t);
        let v_r = self.s[VU] - vx;
        if !stuck && v_r != 0.0 {
            self.mode.friction = Friction::Slide(if v_r > 0.0 { 1 } else { -1 });
            return;
        }
        let mut m = self.mode;
        m.friction = Friction::Stick;
        let (aux, _) = self.aux_for(&m);
        // N_1 = max(0, ...) (MODEL.md 3): a contact closing at N_1 = 0 may round below it.
        if aux.f_t_star.abs() <= self.ctx.f_k * aux.n[0].max(0.0) {
            self.mode.friction = Friction::Stick;
            self.s[VU] = vx;
        } else {
            self.mode.friction = Friction::Slide(if aux.f_t_star > 0.0 { -1 } else { 1 });
        }
    }

    /// After the bottom contact closed (or at t = 0): friction, then lift-off if N_req < 0.
    fn settle_contact(&mut self, stuck: bool) {
        self.resolve_friction(stuck);
        if self.ctx.rigid {
            let (aux, pl) = self.aux_for(&self.mode.clone());
            if pl {
                self.stop = Some(Stop::Painleve);
                return;
            }
            if aux.n[0] < 0.0 {
                // The material leaves as soon as N_req < 0.
                self.mode.rigid_contact = false;
                self.mode.friction = Friction::Free;
            }
        }
    }

    /// Apply the transition of an event that fired.
    fn transition(&mut self, kind: Ev, aux: &Aux) {
        match kind {
            Ev::Touch => self.touchdown(),
            Ev::Lift => {
                self.mode.rigid_contact = false;
                self.mode.friction = Friction::Free;
            }
            Ev::Slip => {
                self.mode.friction = Friction::Slide(if aux.f_t_star > 0.0 { -1 } else { 1 });
            }
            Ev::Reverse => self.resolve_friction(true),
            Ev::Press(j) => {
                let (cc, dd) = self.ctx.contact_coeffs(j);
                let (p, pd) = self.ctx.penetration(&self.s, j, aux.y, aux.vy);
                self.mode.phase[j] = if cc * p.max(0.0) + dd * pd > 0.0 {
                    Phase::Pressing
                } else {
                    Phase::Clamped
                };
                if j == 0 {
                    // The penetration rate p' = y' - w_1' is the incoming normal speed.
                    self.marks.insert(TraceEvents::TOUCHDOWN);
                    if self.window.touchdown(&self.ctx, pd) {
                        self.marks.insert(TraceEvents::IMPACT);
                    }
                    if self.mode.phase[0] == Phase::Pressing {
                        self.resolve_friction(false);
                    }
                }
            }
            Ev::Clamp(j) => {
                self.mode.phase[j] = Phase::Clamped;
                if j == 0 {
                    self.mode.friction = Friction::Free;
                }
            }
            Ev::Open(j) => self.mode.phase[j] = Phase::Open,
            Ev::Repress(j) => {
                self.mode.phase[j] = Phase::Pressing;
                if j == 0 {
                    self.resolve_friction(false);
                }
            }
            Ev::Gap => self.stop = Some(Stop::GapClosed),
            Ev::FluxZero => {
                self.mode.flux_blocked = true;
                self.s[PHI] = 0.0;
            }
            Ev::FluxUnblock => self.mode.flux_blocked = false,
            Ev::KinkX => self.kink[0] = -self.kink[0],
            Ev::KinkY => self.kink[1] = -self.kink[1],
        }
    }

    /// Rigid impact with restitution `e` (MODEL.md section 3). Returns false on a Painleve case.
    fn impact(&mut self, e: f64) -> bool {
        let c = &self.ctx;
        let (_, _, vx, vy) = self.tray_state(self.t);
        let vm = Vector2::new(self.s[VU] - vx, self.s[vw(0)] - vy);
        let wm = c.w_mat;
        let rhs = Vector2::new(-vm[0], -(1.0 + e) * vm[1]);
        let mut j = wm.lu().solve(&rhs).unwrap_or(Vector2::zeros());
        let mut stuck = true;
        if j[0].abs() > c.f_s * j[1] {
            stuck = false;
            let sg = if vm[0] != 0.0 {
                vm[0].signum()
            } else {
                -j[0].signum()
            };
            let den = wm[(1, 1)] - c.f_s * sg * wm[(1, 0)];
            if den <= 0.0 {
                return false;
            }
            let jn = -(1.0 + e) * vm[1] / den;
            j = Vector2::new(-c.f_s * sg * jn, jn);
        }
        // Material gets +J, the tray -J.
        self.s[VU] += j[0] / c.m_t;
        self.s[vw(0)] += j[1] / c.m_t;
        match c.inst.machine {
            Machine::Kinematic { .. } => {}
            Machine::OneMass { m, .. } => {
                self.s[MACH + 1] -= j[0] / m;
                self.s[MACH + 3] -= j[1] / m;
            }
            Machine::TwoMass { m1, .. } => {
                self.s[MACH + 1] -= (j[1] * c.sb + j[0] * c.cb) / m1;
            }
        }
        let (_, _, vx2, vy2) = self.tray_state(self.t);
        let mut vp = Vector2::new(self.s[VU] - vx2, self.s[vw(0)] - vy2);
        if stuck {
            vp[0] = 0.0;
            self.s[VU] = vx2;
        }
        self.window.impact_energy(j, vm, vp, Vector2::new(vx, vy));
        self.last_impact_stuck = stuck;
        true
    }

    fn touchdown(&mut self) {
        let e = self.ctx.e;
        let (_, y, _, vy) = self.tray_state(self.t);
        self.s[w(0)] = y;
        let v_n = self.s[vw(0)] - vy;
        if v_n >= 0.0 {
            return;
        }
        self.marks.insert(TraceEvents::TOUCHDOWN);
        if self.window.touchdown(&self.ctx, v_n) {
            self.marks.insert(TraceEvents::IMPACT);
        }
        let saved = self.s;
        let win_saved = self.window.clone();
        if !self.impact(e) {
            self.stop = Some(Stop::Painleve);
            return;
        }
        let mut plastic = e == 0.0;
        if !plastic {
            // Chatter that has run out: take it as one plastic impact.
            let mut m = self.mode;
            m.rigid_contact = true;
            let (_, _, vx, _) = self.tray_state(self.t);
            m.friction = if self.last_impact_stuck || self.s[VU] == vx {
                Friction::Stick
            } else {
                Friction::Slide(if self.s[VU] > vx { 1 } else { -1 })
            };
            let (a, _) = self.aux_for(&m);
            let a_n = a.n[0] / self.ctx.m_t;
            if a_n > 0.0 && 2.0 * e * v_n.abs() / ((1.0 - e) * a_n) < 1e-6 / self.ctx.inst.frequency
            {
                self.s = saved;
                self.window = win_saved;
                self.window.touchdown(&self.ctx, v_n);
                if self.window.chatter_tail(&self.ctx, v_n, e) {
                    // Rebounds counted as impacts without touchdowns of their own.
                    self.marks.insert(TraceEvents::IMPACT);
                }
                if !self.impact(0.0) {
                    self.stop = Some(Stop::Painleve);
                    return;
                }
                plastic = true;
            }
        }
        if plastic {
            self.mode.rigid_contact = true;
            let (_, y, _, vy) = self.tray_state(self.t);
            self.s[w(0)] = y;
            self.s[vw(0)] = vy;
            let stuck = self.last_impact_stuck;
            self.settle_contact(stuck);
        }
    }

    /// The impulse drive: a velocity jump of the active mass along the vibration direction.
    fn apply_impulse(&mut self, j: f64) {
        let c = &self.ctx;
        let (v_before, v_after);
        match c.inst.machine {
            Machine::OneMass { m, .. } => {
                v_before = self.s[MACH + 1] * c.cb + self.s[MACH + 3] * c.sb;
                self.s[MACH + 1] += j / m * c.cb;
                self.s[MACH + 3] += j / m * c.sb;
                v_after = v_before + j / m;
            }
            Machine::TwoMass { m1, .. } => {
                v_before = self.s[MACH + 1];
                self.s[MACH + 1] += j / m1;
                v_after = self.s[MACH + 1];
            }
            Machine::Kinematic { .. } => return,
        }
        self.window.impulse_work(j * 0.5 * (v_before + v_after));
        if c.k > 0 && self.mode.rigid_contact {
            // The jump is resolved by the impact law (or the tray moves away).
            let (_, _, _, vy) = self.tray_state(self.t);
            let v_n = self.s[vw(0)] - vy;
            if v_n < 0.0 {
                self.mode.rigid_contact = false;
                self.touchdown();
                if !self.mode.rigid_contact && self.stop.is_none() {
                    self.mode.friction = Friction::Free;
                }
            } else if v_n > 0.0 {
                self.mode.rigid_contact = false;
                self.mode.friction = Friction::Free;
            } else {
                self.settle_contact(false);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;
    use std::path::Path;

    use super::{Integrator, NoObserver, Observer, Sample};
    use crate::metrics::{Cell as Value, Metrics};
    use crate::sweep::Sweep;

    thread_local! {
        /// Grid steps the lean flight loop took on this thread.
        pub(super) static LEAN_STEPS: Cell<u64> = const { Cell::new(0) };
    }

    /// A row, its reals as bit patterns.
    fn bits(m: &Metrics) -> Vec<String> {
        m.cells()
            .iter()
            .map(|c| match c {
                Value::Real(v) => format!("{:016x}", v.to_bits()),
                Value::Int(v) => v.to_string(),
                Value::Flag(v) => v.to_string(),
                Value::Text(t) => format!("{t:?}"),
            })
            .collect()
    }

    /// Every state the integrator shows, bit for bit.
    #[derive(Default)]
    struct Trajectory(Vec<u64>);
    impl Observer for Trajectory {
        fn sample(&mut self, p: &Sample<'_>) {
            self.0.push(p.t.to_bits());
            self.0.extend(p.s[..p.ctx.len].iter().map(|x| x.to_bits()));
        }
    }

    /// The lean loop of closed-form flight changes no bit: rows and every step's time and state
    /// are those of the general step, on compliant lumps (bench.toml), rigid lumps
    /// (default.toml) and the kinematic sweep; and it takes most of bench.toml's steps.
    #[test]
    fn lean_flight_changes_no_bit() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let mut lean_share = 0.0;
        for (name, stride) in [("bench", 97usize), ("default", 29), ("kinematic", 3)] {
            let sweep = Sweep::load(&root.join(format!("sweeps/{name}.toml"))).unwrap();
            let (mut steps, mut lean) = (0.0, 0u64);
            for i in (0..sweep.instance_count()).step_by(stride) {
                let (inst, timing) = sweep.instance(i).unwrap();
                let before = LEAN_STEPS.with(Cell::get);
                let fast = Integrator::new(&inst, &timing, &mut NoObserver).run();
                lean += LEAN_STEPS.with(Cell::get) - before;
                steps += timing.t_end / timing.dt;
                let general = Integrator::new(&inst, &timing, &mut NoObserver)
                    .without_lean_flight()
                    .run();
                assert_eq!(bits(&fast), bits(&general), "{name} #{i}: rows differ");
                if i % (stride as u64 * 8) == 0 {
                    let (mut a, mut b) = (Trajectory::default(), Trajectory::default());
                    Integrator::new(&inst, &timing, &mut a).run();
                    Integrator::new(&inst, &timing, &mut b)
                        .without_lean_flight()
                        .run();
                    assert!(a.0 == b.0, "{name} #{i}: trajectories differ");
                }
            }
            if name == "bench" {
                lean_share = lean as f64 / steps;
            }
        }
        // bench.toml's lumps fly 78 % of the time.
        assert!(
            lean_share > 0.5,
            "lean loop took {lean_share:.2} of bench's steps"
        );
    }
}
