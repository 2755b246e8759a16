//! Accumulators over the measurement window, and the metrics they become (MODEL.md section 4).

use nalgebra::Vector2;

use super::dynamics::{
    quad, vw, w, Aux, Body, Ctx, Friction, Mode, Phase, State, MACH, PHI, U, VU,
};
use crate::metrics::{FirstHalf, Metrics, PoincarePoint, WindowSums, IMPACT_SPEED};
use crate::model::{Drive, Machine, MAX_LAYERS};
use crate::sweep::Timing;

/// Largest period searched.
pub const PERIOD_CAP: usize = 64;
/// Poincare point size: 4 machine + 1 flux + 1 + 2 per layer.
const PDIM: usize = 6 + 2 * MAX_LAYERS;
/// Component classes of the Poincare point: position, velocity, flux.
#[derive(Clone, Copy, Debug)]
enum Class {
    Pos,
    Vel,
    Phi,
}

/// `acc.min(v)` for an accumulator that is never NaN, as one compare-select (`minsd`): the same
/// result as `f64::min` there, including a NaN `v` (ignored) and ties of signed zeros (`acc`
/// kept), without `f64::min`'s NaN test on `acc`.
#[inline(always)]
fn lower(acc: f64, v: f64) -> f64 {
    if v < acc {
        v
    } else {
        acc
    }
}

/// `acc.max(v)` for an accumulator that is never NaN; see [`lower`].
#[inline(always)]
fn higher(acc: f64, v: f64) -> f64 {
    if v > acc {
        v
    } else {
        acc
    }
}

/// Running extremes of one coordinate.
#[derive(Clone, Copy, Debug)]
struct Range {
    lo: f64,
    hi: f64,
}
impl Range {
    const EMPTY: Range = Range {
        lo: f64::INFINITY,
        hi: f64::NEG_INFINITY,
    };
    #[inline]
    fn add(&mut self, v: f64) {
        self.lo = lower(self.lo, v);
        self.hi = higher(self.hi, v);
    }
    fn half(&self) -> f64 {
        if self.hi >= self.lo {
            0.5 * (self.hi - self.lo)
        } else {
            f64::NAN
        }
    }
}

/// Relative rounding of the f64 energies, the residual's floor for a window without power
/// flow (a flight that lasts the window, where dE is rounding alone): measured up to 7.5e-14
/// of the energies on bench.toml's flights, so that residual stays below 1e-6.
const ENERGY_ROUNDING: f64 = 1e-7;

/// The scale A_ref of the impact rule while the run goes on: max(half range of x, of y) over
/// the last whole cycle (the window's A_ref once the motion is periodic), or over the running
/// cycle before the first whole one. A kinematic tray's prescribed amplitudes are the window's
/// up to the sampling of the grid, so both backends take those.
#[derive(Clone, Copy, Debug)]
struct ImpactScale {
    prescribed: Option<f64>,
    x: Range,
    y: Range,
    last: f64,
}

impl ImpactScale {
    fn new(ctx: &Ctx) -> ImpactScale {
        let prescribed = match ctx.inst.machine {
            Machine::Kinematic { ax, ay, .. } => Some(ax.abs().max(ay.abs())),
            _ => None,
        };
        ImpactScale {
            prescribed,
            x: Range::EMPTY,
            y: Range::EMPTY,
            last: f64::NAN,
        }
    }
    #[inline(always)]
    fn sample(&mut self, aux: &Aux) {
        if self.prescribed.is_none() {
            self.x.add(aux.x);
            self.y.add(aux.y);
        }
    }
    fn cycle_boundary(&mut self, aux: &Aux) {
        if self.prescribed.is_none() {
            self.last = self.x.half().max(self.y.half());
            self.x = Range::EMPTY;
            self.y = Range::EMPTY;
            self.sample(aux);
        }
    }
    fn a_ref(&self) -> f64 {
        match self.prescribed {
            Some(a) => a,
            None if self.last.is_nan() => self.x.half().max(self.y.half()),
            None => self.last,
        }
    }
}

/// Everything measured over the window.
#[derive(Clone, Debug)]
pub struct Window {
    /// The window has begun.
    pub started: bool,
    t_start: f64,
    u_start: f64,
    e_start: f64,
    wm_start: f64,
    q_start: [f64; quad::N],
    x: Range,
    y: Range,
    stroke: Range,
    cyc_x: Range,
    cyc_y: Range,
    cyc_dir: Range,
    in_cycle: bool,
    n_cycles: u64,
    sum_x: f64,
    sum_y: f64,
    sum_dir: f64,
    dir_amp: Range,
    max_neg_ay: f64,
    max_lift: f64,
    peak_n: f64,
    phi_max: f64,
    t_flight: f64,
    t_slide: f64,
    t_stick: f64,
    impacts: u64,
    // Impacts counted at the window's first cycle boundaries (up to period_max + 1) and at its
    // last: the count over whole periods of whole cycles.
    impact_marks: Vec<u64>,
    impacts_last: u64,
    impact_scale: ImpactScale,
    impact_friction: f64,
    impact_contact: f64,
    impact_drive: f64,
    impulse_work: f64,
    // Poincare points: ring of the last period_max, and per lag the largest difference per class.
    ring: Vec<[f64; PDIM]>,
    classes: Vec<Class>,
    n_points: u64,
    max_diff: Vec<[f64; 3]>,
    period_max: usize,
    /// Cycle boundaries passed since t = 0 (the last one's index n, at t = n/f).
    boundaries: u64,
    /// The boundary that splits the window into halves, and the first half's length (see
    /// [`crate::metrics::mid_boundary`]).
    mid: Option<(u64, f64)>,
    first_half: Option<FirstHalf>,
    /// The last `samples_kept` Poincare points (`run.poincare`), oldest first.
    samples: std::collections::VecDeque<PoincarePoint>,
    samples_kept: usize,
}

impl Window {
    /// An empty window for an instance.
    pub fn new(ctx: &Ctx, timing: &Timing) -> Window {
        let period_max = (timing.period_max as usize).clamp(1, PERIOD_CAP);
        let mut classes = Vec::new();
        if !matches!(ctx.body, Body::Kinematic { .. }) {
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
        Window {
            started: false,
            t_start: 0.0,
            u_start: 0.0,
            e_start: 0.0,
            wm_start: 0.0,
            q_start: [0.0; quad::N],
            x: Range::EMPTY,
            y: Range::EMPTY,
            stroke: Range::EMPTY,
            cyc_x: Range::EMPTY,
            cyc_y: Range::EMPTY,
            cyc_dir: Range::EMPTY,
            in_cycle: false,
            n_cycles: 0,
            sum_x: 0.0,
            sum_y: 0.0,
            sum_dir: 0.0,
            dir_amp: Range::EMPTY,
            max_neg_ay: f64::NEG_INFINITY,
            max_lift: f64::NEG_INFINITY,
            peak_n: 0.0,
            phi_max: 0.0,
            t_flight: 0.0,
            t_slide: 0.0,
            t_stick: 0.0,
            impacts: 0,
            impact_marks: Vec::with_capacity(period_max + 1),
            impacts_last: 0,
            impact_scale: ImpactScale::new(ctx),
            impact_friction: 0.0,
            impact_contact: 0.0,
            impact_drive: 0.0,
            impulse_work: 0.0,
            ring: vec![[0.0; PDIM]; period_max + 1],
            classes,
            n_points: 0,
            max_diff: vec![[0.0; 3]; period_max + 1],
            period_max,
            boundaries: 0,
            mid: crate::metrics::mid_boundary(timing.t_settle, timing.t_end, ctx.inst.frequency)
                .map(|n| (n, n as f64 / ctx.inst.frequency - timing.t_settle)),
            first_half: None,
            samples: std::collections::VecDeque::with_capacity(timing.poincare as usize),
            samples_kept: timing.poincare as usize,
        }
    }

    /// A_ref as the run goes on (the impact rule's scale: the last whole cycle's, or a
    /// kinematic tray's prescribed amplitude); NaN before any motion is seen.
    pub fn running_a_ref(&self) -> f64 {
        self.impact_scale.a_ref()
    }

    /// Displacement along the vibration direction (for the per-cycle amplitude).
    fn along_drive(ctx: &Ctx, s: &State, aux: &Aux) -> f64 {
        match ctx.body {
            Body::TwoMass => s[MACH],
            _ => aux.x * ctx.cb + aux.y * ctx.sb,
        }
    }

    #[inline(always)]
    fn sample(&mut self, ctx: &Ctx, s: &State, aux: &Aux) {
        self.x.add(aux.x);
        self.y.add(aux.y);
        if let Body::TwoMass = ctx.body {
            self.stroke.add(s[MACH] - s[MACH + 2]);
        }
        if self.in_cycle {
            self.cyc_x.add(aux.x);
            self.cyc_y.add(aux.y);
            self.cyc_dir.add(Self::along_drive(ctx, s, aux));
        }
        self.max_neg_ay = higher(self.max_neg_ay, -aux.ay);
        self.phi_max = higher(self.phi_max, s[PHI].abs());
        if ctx.k > 0 {
            self.max_lift = higher(self.max_lift, s[w(0)] - aux.y);
            self.peak_n = higher(self.peak_n, aux.n[0]);
        }
    }

    /// Total mechanical energy: machine kinetic and suspension, material kinetic, contact and
    /// normal gravity (the along-tray gravity is booked as lift power).
    fn energy(ctx: &Ctx, s: &State, aux: &Aux) -> f64 {
        let mut e = match ctx.inst.machine {
            Machine::Kinematic { .. } => 0.0,
            Machine::OneMass { m, x, y } => {
                0.5 * m * (s[MACH + 1].powi(2) + s[MACH + 3].powi(2))
                    + x.energy(s[MACH])
                    + y.energy(s[MACH + 2])
            }
            Machine::TwoMass {
                m1, m2, c, c1, c2, ..
            } => {
                let (s1, v1, s2, v2) = (s[MACH], s[MACH + 1], s[MACH + 2], s[MACH + 3]);
                0.5 * (m1 * v1 * v1
                    + m2 * v2 * v2
                    + c * (s1 - s2).powi(2)
                    + c1 * s1 * s1
                    + c2 * s2 * s2)
            }
        };
        if ctx.k > 0 {
            e += 0.5 * ctx.m_t * s[VU] * s[VU];
            for j in 0..ctx.k {
                e += 0.5 * ctx.m_l * s[vw(j)].powi(2) - ctx.m_l * ctx.g_w * s[w(j)];
                if !ctx.rigid {
                    let (p, _) = ctx.penetration(s, j, aux.y, aux.vy);
                    if p > 0.0 {
                        e += 0.5 * ctx.contact_coeffs(j).0 * p * p;
                    }
                }
            }
        }
        e
    }

    fn magnetic_energy(ctx: &Ctx, s: &State, aux: &Aux) -> f64 {
        match ctx.inst.drive {
            Drive::Electromagnetic { k, .. } => k * aux.gap * s[PHI] * s[PHI],
            _ => 0.0,
        }
    }

    /// Open the window at time t.
    pub fn start(&mut self, ctx: &Ctx, t: f64, s: &State, aux: &Aux, _mode: &Mode) {
        self.started = true;
        self.t_start = t;
        self.u_start = s[U];
        self.e_start = Self::energy(ctx, s, aux);
        self.wm_start = Self::magnetic_energy(ctx, s, aux);
        self.q_start.copy_from_slice(&s[..quad::N]);
        self.sample(ctx, s, aux);
    }

    /// The smooth motion from t_a to t_b in `mode`, ending at state s.
    #[inline]
    pub fn segment(&mut self, ctx: &Ctx, t_a: f64, t_b: f64, s: &State, aux: &Aux, mode: &Mode) {
        self.impact_scale.sample(aux);
        if !self.started {
            return;
        }
        if ctx.k > 0 {
            let dt = t_b - t_a;
            let loaded = if ctx.rigid {
                mode.rigid_contact
            } else {
                mode.phase[0] == Phase::Pressing
            };
            match (loaded, mode.friction) {
                (false, _) | (true, Friction::Free) => self.t_flight += dt,
                (true, Friction::Slide(_)) => self.t_slide += dt,
                (true, Friction::Stick) => self.t_stick += dt,
            }
        }
        self.sample(ctx, s, aux);
    }

    /// A touchdown of the bottom layer with normal relative speed `v_n` (w_1' - y' before it):
    /// an impact if |v_n| >= IMPACT_SPEED A_ref omega. Returns whether it is one by that rule
    /// (the trace's `impact` mark), inside the window or not; only the window's are counted.
    pub fn touchdown(&mut self, ctx: &Ctx, v_n: f64) -> bool {
        let impact = v_n.abs() >= self.impact_speed(ctx);
        if self.started && impact {
            self.impacts += 1;
        }
        impact
    }

    /// The least normal speed of a touchdown that counts as an impact.
    fn impact_speed(&self, ctx: &Ctx) -> f64 {
        IMPACT_SPEED * self.impact_scale.a_ref() * ctx.inst.omega
    }

    /// A chatter taken as plastic at a touchdown of speed `v_n` (restitution e): the impacts
    /// its rebounds would have counted, e^k |v_n| at or above the impact speed for k >= 1 (the
    /// geometric sequence that the chatter-time rule assumes), so that the count does not
    /// depend on where a backend cuts the chatter off. Returns whether it counts any (inside
    /// the window or not; only the window's are counted).
    pub fn chatter_tail(&mut self, ctx: &Ctx, v_n: f64, e: f64) -> bool {
        let rebounds = crate::metrics::chatter_rebounds(v_n, e, self.impact_speed(ctx));
        if self.started {
            self.impacts += rebounds;
        }
        rebounds > 0
    }

    /// Book the energy of a rigid impact: J on the material, relative velocities before and
    /// after, tray velocity (the kinematic tray does work J . v_tray).
    pub fn impact_energy(
        &mut self,
        j: Vector2<f64>,
        vm: Vector2<f64>,
        vp: Vector2<f64>,
        v_tray: Vector2<f64>,
    ) {
        if !self.started {
            return;
        }
        self.impact_friction -= j[0] * 0.5 * (vm[0] + vp[0]);
        self.impact_contact -= j[1] * 0.5 * (vm[1] + vp[1]);
        self.impact_drive += j.dot(&v_tray);
    }

    /// Work of the impulse drive.
    pub fn impulse_work(&mut self, work: f64) {
        if self.started {
            self.impulse_work += work;
        }
    }

    /// A cycle boundary t = n/f (inside or before the window).
    pub fn cycle_boundary(&mut self, ctx: &Ctx, s: &State, aux: &Aux) {
        self.impact_scale.cycle_boundary(aux);
        self.boundaries += 1;
        if !self.started {
            return;
        }
        if self.in_cycle {
            self.n_cycles += 1;
            self.sum_x += self.cyc_x.half();
            self.sum_y += self.cyc_y.half();
            let d = self.cyc_dir.half();
            self.sum_dir += d;
            self.dir_amp.add(d);
        }
        self.in_cycle = true;
        self.cyc_x = Range::EMPTY;
        self.cyc_y = Range::EMPTY;
        self.cyc_dir = Range::EMPTY;
        self.cyc_x.add(aux.x);
        self.cyc_y.add(aux.y);
        self.cyc_dir.add(Self::along_drive(ctx, s, aux));
        if self.impact_marks.len() <= self.period_max {
            self.impact_marks.push(self.impacts);
        }
        self.impacts_last = self.impacts;
        if let Some((n, t)) = self.mid {
            if n == self.boundaries && ctx.k > 0 {
                self.first_half = Some(FirstHalf {
                    t,
                    du: s[U] - self.u_start,
                    n_cycles: self.n_cycles,
                    sum_x: self.sum_x,
                    sum_y: self.sum_y,
                });
            }
        }
        self.poincare(ctx, s, aux);
    }

    fn poincare(&mut self, ctx: &Ctx, s: &State, aux: &Aux) {
        let mut p = [0.0; PDIM];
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
            p[n] = s[VU] - aux.vx;
            n += 1;
            for j in 0..ctx.k {
                p[n] = s[w(j)] - aux.y;
                p[n + 1] = s[vw(j)] - aux.vy;
                n += 2;
            }
        }
        let slots = self.period_max + 1;
        let idx = (self.n_points % slots as u64) as usize;
        for lag in 1..=self.period_max.min(self.n_points as usize) {
            let old = &self.ring[(self.n_points as usize - lag) % slots];
            for (i, c) in self.classes.iter().enumerate() {
                let d = (p[i] - old[i]).abs();
                let k = *c as usize;
                if d > self.max_diff[lag][k] || d.is_nan() {
                    self.max_diff[lag][k] = if d.is_nan() { f64::INFINITY } else { d };
                }
            }
        }
        self.ring[idx] = p;
        self.n_points += 1;
        if self.samples_kept > 0 {
            self.keep_sample(ctx, s, aux);
        }
    }

    /// Keep the Poincare point of this boundary for the side table (MODEL.md section 8).
    fn keep_sample(&mut self, ctx: &Ctx, s: &State, aux: &Aux) {
        let (machine, machine_velocity) = match ctx.body {
            Body::Kinematic { .. } => (aux.y, aux.vy),
            Body::TwoMass => (s[MACH], s[MACH + 1]),
            _ => (s[MACH + 2], s[MACH + 3]),
        };
        let (gap, slip) = if ctx.k > 0 {
            (s[w(0)] - aux.y, s[VU] - aux.vx)
        } else {
            (f64::NAN, f64::NAN)
        };
        if self.samples.len() == self.samples_kept {
            self.samples.pop_front();
        }
        self.samples.push_back(PoincarePoint {
            cycle: self.boundaries,
            gap,
            slip,
            machine,
            machine_velocity,
        });
    }

    /// The window's sums at its end (state s at time t), for [`crate::metrics::finish`].
    pub fn sums(&self, ctx: &Ctx, t: f64, s: &State, aux: &Aux) -> WindowSums {
        let q = |i: usize| s[i] - self.q_start[i];
        WindowSums {
            t_w: t - self.t_start,
            x: (self.x.lo, self.x.hi),
            y: (self.y.lo, self.y.hi),
            stroke: (self.stroke.lo, self.stroke.hi),
            n_cycles: self.n_cycles,
            sum_x: self.sum_x,
            sum_y: self.sum_y,
            sum_dir: self.sum_dir,
            dir_amp: (self.dir_amp.lo, self.dir_amp.hi),
            max_neg_ay: self.max_neg_ay,
            max_lift: self.max_lift,
            peak_n: self.peak_n,
            phi_max: self.phi_max,
            t_flight: self.t_flight,
            t_slide: self.t_slide,
            t_stick: self.t_stick,
            impacts: self.impacts,
            impact_marks: self.impact_marks.clone(),
            impacts_last: self.impacts_last,
            du: if ctx.k > 0 {
                s[U] - self.u_start
            } else {
                f64::NAN
            },
            q_drive: q(quad::DRIVE),
            q_damping: q(quad::DAMPING),
            q_friction: q(quad::FRICTION),
            q_contact: q(quad::CONTACT),
            q_drag: q(quad::DRAG),
            q_electrical: q(quad::ELECTRICAL),
            q_copper: q(quad::COPPER),
            q_drive_abs: q(quad::DRIVE_ABS),
            impact_friction: self.impact_friction,
            impact_contact: self.impact_contact,
            impact_drive: self.impact_drive,
            impulse_work: self.impulse_work,
            energy_rounding: ENERGY_ROUNDING,
            e_start: self.e_start,
            e_end: Self::energy(ctx, s, aux),
            wm_start: self.wm_start,
            wm_end: Self::magnetic_energy(ctx, s, aux),
            n_points: self.n_points,
            max_diff: self.max_diff[1..].to_vec(),
            first_half: self.first_half.clone(),
        }
    }

    /// The metrics at the end of the window (state s at time t).
    pub fn finish(&self, ctx: &Ctx, t: f64, s: &State, aux: &Aux, _mode: &Mode) -> Metrics {
        let mut m = crate::metrics::finish(&ctx.inst, &self.sums(ctx, t, s, aux));
        m.poincare = self.samples.iter().copied().collect();
        m
    }
}
