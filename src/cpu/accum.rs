//! Accumulators over the measurement window, and the metrics they become (MODEL.md section 4).

use nalgebra::Vector2;

use super::dynamics::{
    quad, vw, w, Aux, Body, Ctx, Friction, Mode, Phase, State, MACH, PHI, U, VU,
};
use crate::metrics::{classify_direction, classify_regime, Metrics};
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
        self.lo = self.lo.min(v);
        self.hi = self.hi.max(v);
    }
    fn half(&self) -> f64 {
        if self.hi >= self.lo {
            0.5 * (self.hi - self.lo)
        } else {
            f64::NAN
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
            impact_friction: 0.0,
            impact_contact: 0.0,
            impact_drive: 0.0,
            impulse_work: 0.0,
            ring: vec![[0.0; PDIM]; period_max + 1],
            classes,
            n_points: 0,
            max_diff: vec![[0.0; 3]; period_max + 1],
            period_max,
        }
    }

    /// Displacement along the vibration direction (for the per-cycle amplitude).
    fn along_drive(ctx: &Ctx, s: &State, aux: &Aux) -> f64 {
        match ctx.body {
            Body::TwoMass => s[MACH],
            _ => aux.x * ctx.cb + aux.y * ctx.sb,
        }
    }

    #[inline]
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
        self.max_neg_ay = self.max_neg_ay.max(-aux.ay);
        self.phi_max = self.phi_max.max(s[PHI].abs());
        if ctx.k > 0 {
            self.max_lift = self.max_lift.max(s[w(0)] - aux.y);
            self.peak_n = self.peak_n.max(aux.n[0]);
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

    /// A touchdown of the bottom layer.
    pub fn impact(&mut self) {
        if self.started {
            self.impacts += 1;
        }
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
    }

    /// The smallest period p with every lag-p difference within 1e-4 of its scale.
    fn period(&self, a_ref: f64, omega: f64) -> u32 {
        let cycles = self.n_points.saturating_sub(1);
        let scale = [a_ref, a_ref * omega, self.phi_max];
        for p in 1..=self.period_max {
            if cycles < 2 * p as u64 + 1 {
                break;
            }
            if (0..3).all(|k| self.max_diff[p][k] <= 1e-4 * scale[k]) {
                return p as u32;
            }
        }
        0
    }

    /// The metrics at the end of the window (state s at time t).
    pub fn finish(&self, ctx: &Ctx, t: f64, s: &State, aux: &Aux, _mode: &Mode) -> Metrics {
        let mut m = Metrics::nan();
        let tw = t - self.t_start;
        let omega = ctx.omega;
        let g_n = -ctx.g_w; // g cos theta
        m.amp_x = self.x.half();
        m.amp_y = self.y.half();
        if let Body::TwoMass = ctx.body {
            m.amp_s = self.stroke.half();
        }
        let a_ref = m.amp_x.max(m.amp_y);
        if self.n_cycles > 0 {
            let n = self.n_cycles as f64;
            m.amp_x_cycle = self.sum_x / n;
            m.amp_y_cycle = self.sum_y / n;
            let mean = self.sum_dir / n;
            m.amp_spread = if mean > 0.0 {
                (self.dir_amp.hi - self.dir_amp.lo) / mean
            } else {
                0.0
            };
        }
        m.throw_number = m.amp_y * omega * omega / g_n;
        m.accel_number = self.max_neg_ay / g_n;
        m.period = self.period(a_ref, omega);

        let q = |i: usize| (s[i] - self.q_start[i]) / tw;
        let drive = q(quad::DRIVE) + (self.impact_drive + self.impulse_work) / tw;
        m.drive_power = drive;
        let damping = if matches!(ctx.body, Body::Kinematic { .. }) {
            f64::NAN
        } else {
            q(quad::DAMPING)
        };
        m.damping_loss = damping;
        let d_e = (Self::energy(ctx, s, aux) - self.e_start) / tw;
        let mut losses = if damping.is_nan() { 0.0 } else { damping };
        let mut abs_terms = losses.abs() + d_e.abs();
        if ctx.k > 0 {
            m.transport_speed = (s[U] - self.u_start) / tw;
            m.speed_ratio = if m.amp_x > 0.0 && m.amp_x >= 1e-9 * a_ref {
                m.transport_speed / (m.amp_x * omega)
            } else {
                f64::NAN
            };
            m.flight = self.t_flight / tw;
            m.slide = self.t_slide / tw;
            m.stick = self.t_stick / tw;
            m.impacts_per_cycle = self.impacts as f64 / (tw * ctx.inst.frequency);
            m.max_flight_height = self.max_lift;
            m.peak_load_ratio = self.peak_n / (ctx.m_t * g_n);
            m.friction_loss = q(quad::FRICTION) + self.impact_friction / tw;
            m.contact_loss = q(quad::CONTACT) + self.impact_contact / tw;
            m.drag_loss = q(quad::DRAG);
            m.lift_power = -ctx.m_t * ctx.g_u * m.transport_speed;
            for v in [m.friction_loss, m.contact_loss, m.drag_loss, m.lift_power] {
                losses += v;
                abs_terms += v.abs();
            }
            m.regime = classify_regime(m.flight, m.slide, m.period);
            m.direction = classify_direction(m.transport_speed, a_ref * omega);
        }
        // Scale: the larger of the net and the gross power flow, so that a state that only
        // exchanges energy with the tray (stick, no loss) is judged against what flows.
        // Floor: rounding of the energy itself, for a window with no power flow at all (a
        // long free flight), where the mismatch is 0/0.
        let e_end = Self::energy(ctx, s, aux);
        let floor = 1e-9 * (self.e_start.abs() + e_end.abs()) / tw;
        let scale = drive
            .abs()
            .max(abs_terms)
            .max(q(quad::DRIVE_ABS))
            .max(floor);
        let mut residual = if scale > 0.0 {
            (drive - losses - d_e) / scale
        } else {
            0.0
        };
        if let Drive::Electromagnetic { .. } = ctx.inst.drive {
            m.electrical_power = q(quad::ELECTRICAL);
            m.copper_loss = q(quad::COPPER);
            let d_wm = (Self::magnetic_energy(ctx, s, aux) - self.wm_start) / tw;
            let fs = q(quad::DRIVE);
            let scale_el = m
                .electrical_power
                .abs()
                .max(m.copper_loss.abs() + fs.abs() + d_wm.abs());
            let r_el = if scale_el > 0.0 {
                (m.electrical_power - m.copper_loss - fs - d_wm) / scale_el
            } else {
                0.0
            };
            if r_el.abs() > residual.abs() {
                residual = r_el;
            }
        }
        m.energy_residual = residual;
        m
    }
}
