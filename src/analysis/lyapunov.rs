//! The largest Lyapunov exponent (MODEL.md section 8), the part both backends share: the
//! two-trajectory (Benettin) estimate over the cycle boundaries. A backend runs each instance
//! with a twin (its own events at its own times), stops both at every cycle start, and hands
//! them to [`Estimate::boundary`] through [`TwinPair`]; the estimate measures the scaled
//! distance of their Poincare points and pulls the twin back along the same direction.
//!
//! - The point is section 4's (machine positions and velocities, |Phi|, and per layer u' - x',
//!   w_j - y, w_j' - y'; never u), scaled by A_ref, A_ref omega and max |Phi|. The scales are
//!   the running ones until the window opens (A_ref of the last whole cycle, a kinematic
//!   tray's prescribed amplitude; the largest |Phi| seen at a cycle start) and frozen from
//!   then on, so that the window's sum telescopes to the growth of one tangent vector.
//! - The twin starts at the end of the first cycle (boundary 1), so that its direction has
//!   aligned with the most unstable one by the time the window opens if there is settling.
//! - Contact mode: a pulled-back twin takes the instance's discrete state (contact phases,
//!   friction, kink sides, blocked flux, flight), and the components that mode constrains are
//!   snapped onto the constraint (rigid contact: w_1 = y, w_1' = y'; stick: u' = x'); the
//!   displacement left is rescaled to exactly d0. A twin whose free components all vanish is
//!   left on the instance and counts as merged at the next boundary.
//! - A merge (d_k = 0) counts ln(1e-16 / 1e-7) ([`MERGED`], [`D0`]: the model's, whatever d0
//!   a backend starts its twin at) and restarts the twin along the first direction (equal
//!   weights on every component).
//! - lyapunov = sum ln(d_k / d_start) over the window's whole cycles / their time, 1/s; NaN
//!   when the window holds no whole cycle or the twin stopped where the instance did not.

/// The model's starting distance of the twin (scaled), the f64 reference's d0.
pub const D0: f64 = 1e-7;

/// The f32 backend's d0: the state's rounding (2^-24 relative per step, ~1e-6 of A_ref over a
/// cycle) stays at ~1 % of it, and 1e-4 A_ref is still in the linear regime (the reference
/// gives the same exponents from it: tests/lyapunov.rs).
pub const D0_F32: f64 = 1e-4;

/// The distance a merged cycle counts (MODEL.md section 8).
pub const MERGED: f64 = 1e-16;

/// Components of the point: 4 machine, |Phi|, slip, 2 per layer.
pub const PMAX: usize = 6 + 2 * crate::model::MAX_LAYERS;

/// What a component of the point is scaled by.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Class {
    /// A_ref.
    Pos = 0,
    /// A_ref omega.
    Vel = 1,
    /// max |Phi|.
    Phi = 2,
}

/// The classes of an instance's point components, in section 4's order.
pub fn classes(kinematic: bool, electromagnet: bool, layers: usize) -> Vec<Class> {
    let mut c = Vec::new();
    if !kinematic {
        c.extend([Class::Pos, Class::Vel, Class::Pos, Class::Vel]);
    }
    if electromagnet {
        c.push(Class::Phi);
    }
    if layers > 0 {
        c.push(Class::Vel);
        for _ in 0..layers {
            c.extend([Class::Pos, Class::Vel]);
        }
    }
    c
}

/// An instance and its twin, both at the same cycle boundary.
pub trait TwinPair {
    /// The Poincare points of the instance and of the twin.
    fn points(&self) -> ([f64; PMAX], [f64; PMAX]);
    /// The twin := the instance in its mode, its point moved by `delta` (unscaled), the
    /// components that mode constrains snapped.
    fn place(&mut self, delta: &[f64; PMAX]);
}

/// The estimate of one instance as it builds up.
#[derive(Clone, Debug)]
pub struct Estimate {
    classes: Vec<Class>,
    d0: f64,
    omega: f64,
    t_settle: f64,
    t_end: f64,
    frequency: f64,
    merge: f64,
    scale: Option<[f64; 3]>,
    phi_seen: f64,
    d_start: f64,
    started: bool,
    frozen: bool,
    sum: f64,
    counted: u64,
    /// The twin stopped, or a distance was not finite: NaN.
    pub failed: bool,
}

impl Estimate {
    /// An estimate with a twin at `d0`, for an instance of these components and timing.
    pub fn new(
        classes: Vec<Class>,
        d0: f64,
        frequency: f64,
        timing: &crate::sweep::Timing,
    ) -> Self {
        Estimate {
            classes,
            d0,
            omega: std::f64::consts::TAU * frequency,
            t_settle: timing.t_settle,
            t_end: timing.t_end,
            frequency,
            merge: 1e-9 * timing.dt,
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
    pub fn value(&self) -> f64 {
        if self.failed || self.counted == 0 {
            return f64::NAN;
        }
        self.sum * self.frequency / self.counted as f64
    }

    /// Cycle boundary `k` (t = k/f), both trajectories on it; `a_ref` the instance's running
    /// A_ref (NaN or 0 while unknown).
    pub fn boundary(&mut self, k: u64, a_ref: f64, pair: &mut dyn TwinPair) {
        if k == 0 {
            return;
        }
        let t = k as f64 / self.frequency;
        let (pm, pt) = pair.points();
        let d = self.distance(&pm, &pt);
        if self.started {
            let t_prev = (k - 1) as f64 / self.frequency;
            if t_prev >= self.t_settle - self.merge && t <= self.t_end + self.merge {
                self.sum += if d == 0.0 {
                    (MERGED / D0).ln()
                } else {
                    (d / self.d_start).ln()
                };
                self.counted += 1;
            }
            if !d.is_finite() {
                self.failed = true;
                return;
            }
        }
        if !self.frozen {
            self.update_scale(a_ref, &pm);
            self.frozen = t >= self.t_settle - self.merge;
        }
        let Some(scale) = self.scale else {
            return;
        };
        let mut dir = [0.0; PMAX];
        if self.started && d > 0.0 {
            // The direction in the scales now in use (until the window: the new ones).
            let d_now = self.distance(&pm, &pt);
            for (i, c) in self.classes.iter().enumerate() {
                let s = scale[*c as usize];
                if s > 0.0 && d_now > 0.0 {
                    dir[i] = (pt[i] - pm[i]) / (s * d_now);
                }
            }
        }
        self.started = true;
        self.d_start = self.pull_back(pair, &dir);
        if self.d_start == 0.0 {
            // Merged, or a direction the mode constrains away: the first direction.
            let live: Vec<usize> = (0..self.classes.len())
                .filter(|&i| scale[self.classes[i] as usize] > 0.0)
                .collect();
            let mut first = [0.0; PMAX];
            for &i in &live {
                first[i] = 1.0 / (live.len() as f64).sqrt();
            }
            self.d_start = self.pull_back(pair, &first);
        }
    }

    /// The running scales (until the window opens).
    fn update_scale(&mut self, a_ref: f64, pm: &[f64; PMAX]) {
        for (i, c) in self.classes.iter().enumerate() {
            if *c == Class::Phi {
                self.phi_seen = self.phi_seen.max(pm[i]);
            }
        }
        if a_ref.is_finite() && a_ref > 0.0 {
            self.scale = Some([a_ref, a_ref * self.omega, self.phi_seen]);
        }
    }

    /// Scaled distance of two points (NaN before a scale is known).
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

    /// Put the twin at d0 along `dir` (scaled units) from the instance, snapped to its mode,
    /// the displacement left rescaled to d0. Returns the twin's scaled distance (0: none).
    fn pull_back(&self, pair: &mut dyn TwinPair, dir: &[f64; PMAX]) -> f64 {
        let scale = self.scale.expect("pulled back with a scale");
        let mut delta = [0.0; PMAX];
        for (i, c) in self.classes.iter().enumerate() {
            delta[i] = self.d0 * dir[i] * scale[*c as usize];
        }
        pair.place(&delta);
        let (pm, pt) = pair.points();
        let d = self.distance(&pm, &pt);
        if d > 0.0 && d.is_finite() && (d / self.d0 - 1.0).abs() > 1e-6 {
            for v in delta.iter_mut() {
                *v *= self.d0 / d;
            }
            pair.place(&delta);
        }
        let (pm, pt) = pair.points();
        self.distance(&pm, &pt)
    }
}
