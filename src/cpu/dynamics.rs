//! State, contact modes and the right-hand side of the f64 reference model (MODEL.md 1-3).
//!
//! Conventions: tray frame (t, n) = (u, w) = (x, y); `f = (F_t, N_1)` is the force the tray
//! exerts on the bottom layer; `W` is the inverse effective mass at the contact, so that the
//! relative acceleration of the material is `a_rel = W f + b`.

use nalgebra::{Matrix2, Vector2};

use crate::model::{Contact, Drive, Instance, Machine, Supply, MAX_LAYERS};

/// Running integrals (quadratures) carried in the state, integrated with the same RK4 steps.
pub mod quad {
    /// Mechanical drive input.
    pub const DRIVE: usize = 0;
    /// Machine damping loss.
    pub const DAMPING: usize = 1;
    /// Sliding friction loss.
    pub const FRICTION: usize = 2;
    /// Compliant contact loss.
    pub const CONTACT: usize = 3;
    /// Air drag loss.
    pub const DRAG: usize = 4;
    /// Electrical input U i.
    pub const ELECTRICAL: usize = 5;
    /// Copper loss R i^2.
    pub const COPPER: usize = 6;
    /// Gross mechanical input: the integral of |drive power| (the scale of the energy check).
    pub const DRIVE_ABS: usize = 7;
    /// Number of quadratures.
    pub const N: usize = 8;
}

/// Index of the first machine coordinate (one_mass: x, x', y, y'; two_mass: s1, s1', s2, s2').
pub const MACH: usize = quad::N;
/// Index of the magnetic flux.
pub const PHI: usize = MACH + 4;
/// Index of the material's along-tray position.
pub const U: usize = PHI + 1;
/// Index of the material's along-tray velocity.
pub const VU: usize = U + 1;
/// Index of layer j's normal position (j from 0).
#[inline]
pub const fn w(j: usize) -> usize {
    VU + 1 + 2 * j
}
/// Index of layer j's normal velocity (j from 0).
#[inline]
pub const fn vw(j: usize) -> usize {
    VU + 2 + 2 * j
}
/// Size of the state array: every component, rounded up to whole blocks of 4 so that the RK4
/// combinations run as 4-wide vector operations.
pub const NS: usize = w(MAX_LAYERS).div_ceil(4) * 4;

/// The integrated state: quadratures, machine, flux, material.
pub type State = [f64; NS];

/// Tangential contact state of the bottom layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Friction {
    /// No normal force: no friction, v_r free.
    Free,
    /// Sticking: u' = x'.
    Stick,
    /// Sliding with sign(v_r) = sigma.
    Slide(i8),
}

/// State of one compliant contact (layer j on what is under it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// p <= 0: apart.
    Open,
    /// p > 0 and c p + d p' > 0: pushing.
    Pressing,
    /// p > 0 but c p + d p' <= 0: the clamp holds the force at zero.
    Clamped,
}

/// The discrete mode: which smooth equations apply between events.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Mode {
    /// Rigid contact: the lump is in persistent contact.
    pub rigid_contact: bool,
    /// Friction at the bottom layer.
    pub friction: Friction,
    /// Compliant contacts, layer by layer.
    pub phase: [Phase; MAX_LAYERS],
    /// Half-wave supply: the diode blocks, Phi = 0.
    pub flux_blocked: bool,
}

/// The drive's phase at one time: sin and cos of omega t and of omega t / 2 (the supply phase
/// of an `ac` electromagnet). Carried from step to step by exact rotations, so that a step costs
/// no trigonometric call; recomputed from t at every cycle boundary and event.
#[derive(Clone, Copy, Debug, Default)]
pub struct Clock {
    /// sin(omega t).
    pub s: f64,
    /// cos(omega t).
    pub c: f64,
    /// sin(omega t / 2).
    pub sh: f64,
    /// cos(omega t / 2).
    pub ch: f64,
}

/// The rotation of a [`Clock`] by a time step.
#[derive(Clone, Copy, Debug)]
pub struct Rot(Clock);

impl Clock {
    /// The phase at time t, reduced by whole cycles first so that f64 keeps its digits.
    pub fn at(frequency: f64, t: f64) -> Clock {
        let x = t * frequency;
        let two = x - 2.0 * (0.5 * x).floor(); // in [0, 2): cycles modulo 2
        let (sh, ch) = (std::f64::consts::PI * two).sin_cos();
        Clock {
            s: 2.0 * sh * ch,
            c: ch * ch - sh * sh,
            sh,
            ch,
        }
    }

    /// Advance by a rotation.
    #[inline]
    pub fn rotate(&self, r: &Rot) -> Clock {
        let r = &r.0;
        Clock {
            s: self.s * r.c + self.c * r.s,
            c: self.c * r.c - self.s * r.s,
            sh: self.sh * r.ch + self.ch * r.sh,
            ch: self.ch * r.ch - self.sh * r.sh,
        }
    }
}

impl Rot {
    /// The rotation by a step h.
    pub fn by(frequency: f64, h: f64) -> Rot {
        let (sh, ch) = (std::f64::consts::PI * frequency * h).sin_cos();
        Rot(Clock {
            s: 2.0 * sh * ch,
            c: ch * ch - sh * sh,
            sh,
            ch,
        })
    }
}

/// Machine codes for the monomorphised right-hand side.
pub const BODY_KIN: u8 = 0;
/// See [`BODY_KIN`].
pub const BODY_ONE: u8 = 1;
/// See [`BODY_KIN`].
pub const BODY_TWO: u8 = 2;
/// Contact codes for the monomorphised right-hand side: no material.
pub const CON_NONE: u8 = 0;
/// Rigid contact (lump).
pub const CON_RIGID: u8 = 1;
/// Compliant contacts.
pub const CON_COMPLIANT: u8 = 2;
/// Rigid contact without drag.
pub const CON_RIGID_PLAIN: u8 = 3;
/// One compliant layer (a lump) without drag.
pub const CON_LUMP: u8 = 4;

/// Evaluate `$body` with the consts `$b` and `$c` set to the instance's machine and contact
/// codes: the one place that maps an instance to its monomorphised code.
macro_rules! with_kinds {
    ($ctx:expr, |$b:ident, $c:ident| $body:expr) => {{
        use $crate::cpu::dynamics::{
            BODY_KIN, BODY_ONE, BODY_TWO, CON_COMPLIANT, CON_LUMP, CON_NONE, CON_RIGID,
            CON_RIGID_PLAIN,
        };
        macro_rules! arm {
            ($bb:expr, $cc:expr) => {{
                const $b: u8 = $bb;
                const $c: u8 = $cc;
                $body
            }};
        }
        match ($ctx.body_code(), $ctx.contact_code()) {
            (BODY_KIN, CON_NONE) => arm!(BODY_KIN, CON_NONE),
            (BODY_KIN, CON_RIGID) => arm!(BODY_KIN, CON_RIGID),
            (BODY_KIN, CON_RIGID_PLAIN) => arm!(BODY_KIN, CON_RIGID_PLAIN),
            (BODY_KIN, CON_LUMP) => arm!(BODY_KIN, CON_LUMP),
            (BODY_KIN, _) => arm!(BODY_KIN, CON_COMPLIANT),
            (BODY_ONE, CON_NONE) => arm!(BODY_ONE, CON_NONE),
            (BODY_ONE, CON_RIGID) => arm!(BODY_ONE, CON_RIGID),
            (BODY_ONE, CON_RIGID_PLAIN) => arm!(BODY_ONE, CON_RIGID_PLAIN),
            (BODY_ONE, CON_LUMP) => arm!(BODY_ONE, CON_LUMP),
            (BODY_ONE, _) => arm!(BODY_ONE, CON_COMPLIANT),
            (_, CON_NONE) => arm!(BODY_TWO, CON_NONE),
            (_, CON_RIGID) => arm!(BODY_TWO, CON_RIGID),
            (_, CON_RIGID_PLAIN) => arm!(BODY_TWO, CON_RIGID_PLAIN),
            (_, CON_LUMP) => arm!(BODY_TWO, CON_LUMP),
            _ => arm!(BODY_TWO, CON_COMPLIANT),
        }
    }};
}
pub(crate) use with_kinds;

/// Which machine equations apply (copied out of [`Machine`] for the hot loop).
#[derive(Clone, Copy, Debug)]
pub enum Body {
    /// Prescribed tray.
    Kinematic {
        /// Amplitude along x.
        ax: f64,
        /// Amplitude along y.
        ay: f64,
        /// Phase lead of y.
        psi: f64,
    },
    /// One active mass.
    OneMass,
    /// Two masses.
    TwoMass,
}

/// Everything constant about an instance, prepared for the right-hand side.
#[derive(Clone, Debug)]
pub struct Ctx {
    /// The instance.
    pub inst: Instance,
    /// Machine equations.
    pub body: Body,
    /// 2 pi f.
    pub omega: f64,
    /// sin beta.
    pub sb: f64,
    /// cos beta.
    pub cb: f64,
    /// Gravity along u.
    pub g_u: f64,
    /// Gravity along w.
    pub g_w: f64,
    /// Layers (0 = no material).
    pub k: usize,
    /// Total material mass (0 = none).
    pub m_t: f64,
    /// Layer mass.
    pub m_l: f64,
    /// Rigid contact.
    pub rigid: bool,
    /// Restitution (rigid).
    pub e: f64,
    /// Compliant stiffness and damping at the tray and between layers.
    pub c_tray: f64,
    /// See `c_tray`.
    pub d_tray: f64,
    /// See `c_tray`.
    pub c_layer: f64,
    /// See `c_tray`.
    pub d_layer: f64,
    /// Static friction.
    pub f_k: f64,
    /// Sliding friction.
    pub f_s: f64,
    /// Drag per layer, kappa / K.
    pub kappa_l: f64,
    /// Inverse effective mass at the bottom contact.
    pub w_mat: Matrix2<f64>,
    /// Length of the active part of the state.
    pub len: usize,
    /// Inverse of the bottom contact's W (constant: the sticking solve is a product).
    pub w_inv: Matrix2<f64>,
    /// 1 / m_t and 1 / m_l (0 without material).
    pub inv_mt: f64,
    /// See `inv_mt`.
    pub inv_ml: f64,
    /// 1 / W_tt.
    pub inv_w_tt: f64,
    /// cos and sin of the kinematic phase lead psi.
    pub cos_psi: f64,
    /// See `cos_psi`.
    pub sin_psi: f64,
}

/// Forces and kinematics at one state, for events, metrics and traces.
#[derive(Clone, Copy, Debug, Default)]
pub struct Aux {
    /// Tray displacement along / normal to the tray.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Tray velocity.
    pub vx: f64,
    /// See `vx`.
    pub vy: f64,
    /// Tray acceleration.
    pub ax: f64,
    /// See `ax`.
    pub ay: f64,
    /// Drive force F.
    pub force: f64,
    /// Air gap (electromagnet), m.
    pub gap: f64,
    /// Supply voltage over U0 (cos of the supply phase).
    pub supply: f64,
    /// Tangential force on the material.
    pub f_t: f64,
    /// Normal forces N_j (j from 0 = on the tray).
    pub n: [f64; MAX_LAYERS],
    /// The tangential force that sticking would need (F_t*), where defined.
    pub f_t_star: f64,
    /// Relative velocity u' - x'.
    pub v_r: f64,
}

impl Ctx {
    /// Prepare an instance.
    pub fn new(inst: &Instance) -> Ctx {
        let (sb, cb) = inst.sin_cos_beta();
        let body = match inst.machine {
            Machine::Kinematic { ax, ay, psi } => Body::Kinematic { ax, ay, psi },
            Machine::OneMass { .. } => Body::OneMass,
            Machine::TwoMass { .. } => Body::TwoMass,
        };
        let (mut k, mut m_t, mut m_l, mut rigid, mut e) = (0, 0.0, 0.0, false, 0.0);
        let (mut c_tray, mut d_tray, mut c_layer, mut d_layer) = (0.0, 0.0, 0.0, 0.0);
        let (mut f_k, mut f_s, mut kappa_l) = (0.0, 0.0, 0.0);
        if let Some(mat) = inst.material {
            k = mat.layers;
            m_t = mat.m_t;
            m_l = mat.m_layer();
            f_k = mat.f_static;
            f_s = mat.f_sliding;
            kappa_l = mat.kappa / k as f64;
            match mat.contact {
                Contact::Rigid { e: er } => {
                    rigid = true;
                    e = er;
                }
                Contact::Compliant {
                    c_tray: ct,
                    d_tray: dt,
                    c_layer: cl,
                    d_layer: dl,
                    ..
                } => {
                    (c_tray, d_tray, c_layer, d_layer) = (ct, dt, cl, dl);
                }
            }
        }
        let inv_mt = if m_t > 0.0 { 1.0 / m_t } else { 0.0 };
        let w_mat = match inst.machine {
            Machine::Kinematic { .. } => Matrix2::identity() * inv_mt,
            Machine::OneMass { m, .. } => Matrix2::identity() * (inv_mt + 1.0 / m),
            Machine::TwoMass { m1, .. } => {
                // Indices (t, n): the tray moves along (cos b, sin b) only.
                Matrix2::identity() * inv_mt + Matrix2::new(cb * cb, sb * cb, sb * cb, sb * sb) / m1
            }
        };
        Ctx {
            inst: *inst,
            body,
            omega: inst.omega,
            sb,
            cb,
            g_u: inst.g_u,
            g_w: inst.g_w,
            k,
            m_t,
            m_l,
            rigid,
            e,
            c_tray,
            d_tray,
            c_layer,
            d_layer,
            f_k,
            f_s,
            kappa_l,
            w_mat,
            w_inv: w_mat.try_inverse().unwrap_or(Matrix2::zeros()),
            inv_mt,
            inv_ml: if m_l > 0.0 { 1.0 / m_l } else { 0.0 },
            inv_w_tt: if w_mat[(0, 0)] > 0.0 {
                1.0 / w_mat[(0, 0)]
            } else {
                0.0
            },
            len: w(k),
            cos_psi: match inst.machine {
                Machine::Kinematic { psi, .. } => psi.cos(),
                _ => 1.0,
            },
            sin_psi: match inst.machine {
                Machine::Kinematic { psi, .. } => psi.sin(),
                _ => 0.0,
            },
        }
    }

    /// Stiffness and damping of contact j (0 = at the tray).
    #[inline]
    pub fn contact_coeffs(&self, j: usize) -> (f64, f64) {
        if j == 0 {
            (self.c_tray, self.d_tray)
        } else {
            (self.c_layer, self.d_layer)
        }
    }

    /// Penetration p_j and its rate at contact j (0 = at the tray), given the tray's y, y'.
    #[inline]
    pub fn penetration(&self, s: &State, j: usize, y: f64, vy: f64) -> (f64, f64) {
        if j == 0 {
            (y - s[w(0)], vy - s[vw(0)])
        } else {
            (s[w(j - 1)] - s[w(j)], s[vw(j - 1)] - s[vw(j)])
        }
    }

    /// Tray kinematics that do not depend on contact forces: position, velocity, and the
    /// acceleration the machine would have without material (`a0`).
    #[inline(always)]
    pub fn tray(&self, clk: &Clock, s: &State, force: f64) -> ([f64; 6], f64) {
        match self.body {
            Body::Kinematic { .. } => self.tray_gen::<BODY_KIN>(clk, s, force),
            Body::OneMass => self.tray_gen::<BODY_ONE>(clk, s, force),
            Body::TwoMass => self.tray_gen::<BODY_TWO>(clk, s, force),
        }
    }

    /// Tray kinematics for a machine code known at compile time.
    #[inline(always)]
    pub fn tray_gen<const B: u8>(&self, clk: &Clock, s: &State, force: f64) -> ([f64; 6], f64) {
        // Returns ([x, y, vx, vy, a0x, a0y], s2'' for two_mass).
        match B {
            BODY_KIN => {
                let Body::Kinematic { ax, ay, .. } = self.body else {
                    unreachable!()
                };
                let w = self.omega;
                let (sx, cx) = (clk.s, clk.c);
                // sin and cos of omega t + psi by the addition theorem.
                let sy = sx * self.cos_psi + cx * self.sin_psi;
                let cy = cx * self.cos_psi - sx * self.sin_psi;
                (
                    [
                        ax * sx,
                        ay * sy,
                        ax * w * cx,
                        ay * w * cy,
                        -ax * w * w * sx,
                        -ay * w * w * sy,
                    ],
                    0.0,
                )
            }
            BODY_ONE => {
                let Machine::OneMass { m, x: sx, y: sy } = self.inst.machine else {
                    unreachable!()
                };
                let (x, vx, y, vy) = (s[MACH], s[MACH + 1], s[MACH + 2], s[MACH + 3]);
                let qx = force * self.cb - sx.n * vx - sx.force(x);
                let qy = force * self.sb - sy.n * vy - sy.force(y);
                ([x, y, vx, vy, qx / m, qy / m], 0.0)
            }
            _ => {
                let Machine::TwoMass {
                    m1,
                    m2,
                    c,
                    n,
                    c1,
                    n1,
                    c2,
                    n2,
                } = self.inst.machine
                else {
                    unreachable!()
                };
                let (s1, v1, s2, v2) = (s[MACH], s[MACH + 1], s[MACH + 2], s[MACH + 3]);
                let spring = n * (v1 - v2) + c * (s1 - s2);
                let p1 = force - spring - n1 * v1 - c1 * s1;
                let a2 = (-force + spring - n2 * v2 - c2 * s2) / m2;
                let a1 = p1 / m1;
                (
                    [
                        s1 * self.cb,
                        s1 * self.sb,
                        v1 * self.cb,
                        v1 * self.sb,
                        a1 * self.cb,
                        a1 * self.sb,
                    ],
                    a2,
                )
            }
        }
    }

    /// Displacement that closes the magnet's gap (s = x cos b + y sin b, or s1 - s2).
    #[inline]
    pub fn stroke(&self, s: &State, x: f64, y: f64) -> f64 {
        match self.body {
            Body::TwoMass => s[MACH] - s[MACH + 2],
            _ => x * self.cb + y * self.sb,
        }
    }

    /// Its rate.
    #[inline]
    pub fn stroke_rate(&self, s: &State, vx: f64, vy: f64) -> f64 {
        match self.body {
            Body::TwoMass => s[MACH + 1] - s[MACH + 3],
            _ => vx * self.cb + vy * self.sb,
        }
    }

    /// The drive: force, gap, supply phase and dPhi/dt.
    #[inline]
    fn drive(&self, clk: &Clock, s: &State, mode: &Mode) -> (f64, f64, f64, f64) {
        match self.inst.drive {
            Drive::Kinematic => (0.0, f64::NAN, f64::NAN, 0.0),
            Drive::Force { f0 } => (f0 * clk.s, f64::NAN, f64::NAN, 0.0),
            Drive::Electromagnetic {
                supply,
                b,
                c0,
                k,
                delta,
            } => {
                let (x, y) = match self.body {
                    Body::OneMass => (s[MACH], s[MACH + 2]),
                    _ => (0.0, 0.0),
                };
                let gap = delta - self.stroke(s, x, y);
                let u = match supply {
                    Supply::Ac => clk.ch,
                    Supply::HalfWave => clk.c,
                };
                let phi = s[PHI];
                let dphi = if mode.flux_blocked {
                    0.0
                } else {
                    b * u - c0 * gap * phi
                };
                (k * phi * phi, gap, u, dphi)
            }
        }
    }

    /// Contact forces `f = (F_t, N_1)` and the relative-acceleration offset `b`, for the mode.
    /// Returns (F_t, N_1, F_t*, painleve) where F_t* is the force sticking would need.
    #[inline]
    fn bottom_forces(
        &self,
        b: Vector2<f64>,
        n1_known: Option<f64>,
        mode: &Mode,
    ) -> (f64, f64, f64, bool) {
        let wm = &self.w_mat;
        match n1_known {
            // Compliant: N_1 comes from the contact law.
            Some(n1) => {
                let star = -(b[0] + wm[(0, 1)] * n1) * self.inv_w_tt;
                let ft = match mode.friction {
                    Friction::Free => 0.0,
                    Friction::Stick => star,
                    Friction::Slide(sg) => -self.f_s * sg as f64 * n1,
                };
                (ft, n1, star, false)
            }
            // Rigid: N_1 is a constraint force while in contact.
            None => {
                if !mode.rigid_contact {
                    return (0.0, 0.0, f64::NAN, false);
                }
                match mode.friction {
                    Friction::Stick | Friction::Free => {
                        let f = -(self.w_inv * b);
                        (f[0], f[1], f[0], false)
                    }
                    Friction::Slide(sg) => {
                        let sg = sg as f64;
                        let den = wm[(1, 1)] - self.f_s * sg * wm[(1, 0)];
                        if den <= 0.0 {
                            return (0.0, 0.0, f64::NAN, true);
                        }
                        let n = -b[1] / den;
                        // F_t* for this state (used when v_r reaches 0).
                        let star = -(self.w_inv * b)[0];
                        (-self.f_s * sg * n, n, star, false)
                    }
                }
            }
        }
    }

    /// Right-hand side: writes ds/dt into `d` and returns the forces and kinematics.
    /// `painleve` is set when the mode has no consistent contact force.
    pub fn eval(&self, t: f64, s: &State, mode: &Mode, d: &mut State) -> (Aux, bool) {
        self.eval_at(&Clock::at(self.inst.frequency, t), s, mode, d)
    }

    /// Right-hand side at a known drive phase (the hot path: no trigonometry).
    #[inline]
    pub fn eval_at(&self, clk: &Clock, s: &State, mode: &Mode, d: &mut State) -> (Aux, bool) {
        let mut aux = Aux::default();
        let painleve = self.eval_into(clk, s, mode, d, &mut aux);
        (aux, painleve)
    }

    /// Right-hand side writing the forces into `aux` in place (the RK4 stages' form: no copy of
    /// the aux block). Only the fields that apply are written (`n[j]` for j < K).
    #[inline]
    pub fn eval_into(
        &self,
        clk: &Clock,
        s: &State,
        mode: &Mode,
        d: &mut State,
        aux: &mut Aux,
    ) -> bool {
        with_kinds!(self, |B, C| self.eval_gen::<B, C>(clk, s, mode, d, aux))
    }

    /// The forces and kinematics that [`Ctx::eval_into`] writes into `aux`, bit for bit, without
    /// the derivatives (they go to a local buffer that the optimiser removes with the work
    /// that only feeds them). Returns the painleve flag as `eval_into` does.
    #[inline]
    pub fn aux_into(&self, clk: &Clock, s: &State, mode: &Mode, aux: &mut Aux) -> bool {
        with_kinds!(self, |B, C| self.aux_gen::<B, C>(clk, s, mode, aux))
    }

    /// [`Ctx::aux_into`] for a machine and contact kind known at compile time.
    #[inline(always)]
    pub fn aux_gen<const B: u8, const C: u8>(
        &self,
        clk: &Clock,
        s: &State,
        mode: &Mode,
        aux: &mut Aux,
    ) -> bool {
        let mut d = [0.0; NS];
        self.eval_gen::<B, C>(clk, s, mode, &mut d, aux)
    }

    /// The machine code of this instance.
    #[inline]
    pub fn body_code(&self) -> u8 {
        match self.body {
            Body::Kinematic { .. } => BODY_KIN,
            Body::OneMass => BODY_ONE,
            Body::TwoMass => BODY_TWO,
        }
    }

    /// The contact code of this instance.
    #[inline]
    pub fn contact_code(&self) -> u8 {
        let plain = self.kappa_l == 0.0;
        if self.k == 0 {
            CON_NONE
        } else if self.rigid {
            if plain && self.k == 1 {
                CON_RIGID_PLAIN
            } else {
                CON_RIGID
            }
        } else if plain && self.k == 1 {
            CON_LUMP
        } else {
            CON_COMPLIANT
        }
    }

    /// The right-hand side monomorphised for a machine and a contact kind, so that a sweep
    /// pays only for the options it uses (the branches on them fold away; the plain kinds fix
    /// one layer and no drag, so that the layer loops and the drag terms fold away too, with
    /// the same arithmetic).
    #[inline(always)]
    pub fn eval_gen<const B: u8, const C: u8>(
        &self,
        clk: &Clock,
        s: &State,
        mode: &Mode,
        d: &mut State,
        aux: &mut Aux,
    ) -> bool {
        let (force, gap, supply, dphi) = self.drive(clk, s, mode);
        let ([x, y, vx, vy, a0x, a0y], a2) = self.tray_gen::<B>(clk, s, force);
        aux.force = force;
        aux.gap = gap;
        aux.supply = supply;
        d[PHI] = dphi;
        let (ft, n1, painleve) = self.material_gen::<C>(s, mode, d, aux, [vx, y, vy, a0x, a0y]);
        aux.f_t = ft;
        let (ax, ay) = self.machine_gen::<B>(s, d, force, [vx, vy, a0x, a0y, a2], ft, n1);
        d[quad::DRIVE_ABS] = d[quad::DRIVE].abs();
        if let Drive::Electromagnetic { b, c0, k, .. } = self.inst.drive {
            // turns i = 2 k gap Phi;  U i = b cos(.) turns i;  R i^2 = 2 c0 k gap^2 Phi^2.
            let phi = s[PHI];
            d[quad::ELECTRICAL] = if mode.flux_blocked {
                0.0
            } else {
                b * supply * 2.0 * k * gap * phi
            };
            d[quad::COPPER] = 2.0 * c0 * k * gap * gap * phi * phi;
        } else {
            d[quad::ELECTRICAL] = 0.0;
            d[quad::COPPER] = 0.0;
        }
        aux.x = x;
        aux.y = y;
        aux.vx = vx;
        aux.vy = vy;
        aux.ax = ax;
        aux.ay = ay;
        painleve
    }

    /// The material's side of the right-hand side: drag, the contact forces of every layer
    /// (top down, each handed to the one below), friction at the bottom; the tray's motion
    /// `[vx, y, vy, a0x, a0y]` given. Returns the friction and normal force on the bottom layer and
    /// whether the rigid contact met Painleve's paradox.
    #[inline(always)]
    fn material_gen<const C: u8>(
        &self,
        s: &State,
        mode: &Mode,
        d: &mut State,
        aux: &mut Aux,
        [vx, y, vy, a0x, a0y]: [f64; 5],
    ) -> (f64, f64, bool) {
        let (mut ft, mut n1) = (0.0, 0.0);
        let mut painleve = false;
        if C != CON_NONE {
            let plain = C == CON_RIGID_PLAIN || C == CON_LUMP;
            let layers = if plain { 1 } else { self.k };
            let vu = s[VU];
            d[U] = vu;
            // Bounded by the arrays' size, so that the layer loops need no bounds checks (the
            // sweep file's validation keeps layers within it).
            debug_assert!(
                layers <= MAX_LAYERS,
                "{layers} layers, at most {MAX_LAYERS}"
            );
            let layers = layers.min(MAX_LAYERS);
            // Drag on each layer, from its absolute velocity: -kappa_l |v_j| v_j (each layer's
            // speed |v_j| taken once, for both components).
            let drag = !plain && self.kappa_l > 0.0;
            let mut speed = [0.0; MAX_LAYERS];
            let mut d_u = 0.0;
            if drag {
                let mut p_drag = 0.0;
                for j in 0..layers {
                    let vwj = s[vw(j)];
                    let sp = (vu * vu + vwj * vwj).sqrt();
                    speed[j] = sp;
                    d_u -= self.kappa_l * sp * vu;
                    p_drag += self.kappa_l * sp * sp * sp;
                }
                d[quad::DRAG] = p_drag;
            } else {
                d[quad::DRAG] = 0.0;
            }
            let drag_w = |j: usize| -self.kappa_l * speed[j] * s[vw(j)];
            let g_ut = self.m_t * self.g_u + d_u;
            if C == CON_RIGID || C == CON_RIGID_PLAIN {
                let g_wt = self.m_t * self.g_w + if drag { drag_w(0) } else { 0.0 };
                let b = Vector2::new(g_ut * self.inv_mt - a0x, g_wt * self.inv_mt - a0y);
                let (f_t, n, star, pl) = self.bottom_forces(b, None, mode);
                painleve |= pl;
                ft = f_t;
                n1 = n;
                aux.f_t_star = star;
                aux.n[0] = n1;
                d[w(0)] = s[vw(0)];
                d[vw(0)] = (n1 + g_wt) * self.inv_mt;
                d[quad::CONTACT] = 0.0;
            } else {
                // Compliant contacts from the mode's phases.
                let mut p_contact = 0.0;
                for j in 0..layers {
                    let (c, dd) = self.contact_coeffs(j);
                    let (p, pd) = self.penetration(s, j, y, vy);
                    aux.n[j] = match mode.phase[j] {
                        Phase::Pressing => {
                            p_contact += dd * pd * pd;
                            c * p + dd * pd
                        }
                        Phase::Clamped => {
                            p_contact -= c * p * pd;
                            0.0
                        }
                        Phase::Open => 0.0,
                    };
                }
                d[quad::CONTACT] = p_contact;
                n1 = aux.n[0];
                let b = Vector2::new(g_ut * self.inv_mt - a0x, 0.0);
                let (f_t, _, star, _) = self.bottom_forces(b, Some(n1), mode);
                ft = f_t;
                aux.f_t_star = star;
                // Top down, each layer's contact force handed to the one below.
                let mut above = 0.0;
                for j in (0..layers).rev() {
                    let nj = aux.n[j];
                    d[w(j)] = s[vw(j)];
                    let dw = if drag { drag_w(j) } else { 0.0 };
                    d[vw(j)] = (nj - above + dw) * self.inv_ml + self.g_w;
                    above = nj;
                }
            }
            d[VU] = (ft + g_ut) * self.inv_mt;
            aux.v_r = vu - vx;
            d[quad::FRICTION] = match mode.friction {
                Friction::Slide(_) => -ft * aux.v_r,
                _ => 0.0,
            };
        } else {
            d[quad::DRAG] = 0.0;
            d[quad::FRICTION] = 0.0;
            d[quad::CONTACT] = 0.0;
        }
        (ft, n1, painleve)
    }

    /// The machine's side: its accelerations loaded by the material's forces `ft`, `n1`, the
    /// drive's power and the damping losses; the tray's unloaded motion `[vx, vy, a0x, a0y,
    /// a2]` given. Returns the tray's accelerations.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn machine_gen<const B: u8>(
        &self,
        s: &State,
        d: &mut State,
        force: f64,
        [vx, vy, a0x, a0y, a2]: [f64; 5],
        ft: f64,
        n1: f64,
    ) -> (f64, f64) {
        let (ax, ay);
        match B {
            BODY_KIN => {
                ax = a0x;
                ay = a0y;
                d[quad::DRIVE] = ft * vx + n1 * vy;
                d[quad::DAMPING] = 0.0;
            }
            BODY_ONE => {
                let Machine::OneMass { m, x: sx, y: sy } = self.inst.machine else {
                    unreachable!()
                };
                ax = a0x - ft / m;
                ay = a0y - n1 / m;
                d[MACH] = vx;
                d[MACH + 1] = ax;
                d[MACH + 2] = vy;
                d[MACH + 3] = ay;
                d[quad::DRIVE] = force * (vx * self.cb + vy * self.sb);
                d[quad::DAMPING] = sx.n * vx * vx + sy.n * vy * vy;
            }
            _ => {
                let Machine::TwoMass {
                    m1, n, n1: nn1, n2, ..
                } = self.inst.machine
                else {
                    unreachable!()
                };
                let a1 = (a0x * self.cb + a0y * self.sb) - (ft * self.cb + n1 * self.sb) / m1;
                ax = a1 * self.cb;
                ay = a1 * self.sb;
                let (v1, v2) = (s[MACH + 1], s[MACH + 3]);
                d[MACH] = v1;
                d[MACH + 1] = a1;
                d[MACH + 2] = v2;
                d[MACH + 3] = a2;
                d[quad::DRIVE] = force * (v1 - v2);
                d[quad::DAMPING] = n * (v1 - v2).powi(2) + nn1 * v1 * v1 + n2 * v2 * v2;
            }
        }
        (ax, ay)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::Sweep;
    use std::path::Path;

    /// The bundled sweeps, and the bench case as bulk with drag.
    fn sweeps() -> Vec<Sweep> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps");
        let mut all: Vec<Sweep> = ["bench", "default", "kinematic", "one_mass", "two_mass"]
            .iter()
            .map(|n| Sweep::load(&dir.join(format!("{n}.toml"))).unwrap())
            .collect();
        let text = std::fs::read_to_string(dir.join("bench.toml")).unwrap();
        let bulk = text.replace("layers = 1", "layers = 3\ndrag = 0.5");
        assert_ne!(bulk, text);
        all.push(Sweep::from_toml(&bulk, Path::new("bulk.toml")).unwrap());
        all
    }

    /// Every mode the right-hand side distinguishes, for an instance with `k` layers.
    fn modes(k: usize) -> Vec<Mode> {
        let mut out = Vec::new();
        for rigid_contact in [false, true] {
            for friction in [
                Friction::Free,
                Friction::Stick,
                Friction::Slide(1),
                Friction::Slide(-1),
            ] {
                for phase in [Phase::Open, Phase::Pressing, Phase::Clamped] {
                    for flux_blocked in [false, true] {
                        let mut m = Mode {
                            rigid_contact,
                            friction,
                            phase: [Phase::Open; MAX_LAYERS],
                            flux_blocked,
                        };
                        m.phase[..k].fill(phase);
                        if k > 1 {
                            m.phase[k - 1] = Phase::Pressing;
                        }
                        out.push(m);
                    }
                }
            }
        }
        out
    }

    #[test]
    fn aux_into_writes_what_eval_into_writes_bit_for_bit() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for sweep in sweeps() {
            let n = sweep.instance_count();
            for idx in [0, n / 3, n / 2, n - 1] {
                let (inst, _) = sweep.instance(idx).unwrap();
                let ctx = Ctx::new(&inst);
                for trial in 0..20 {
                    let mut s = [0.0; NS];
                    for v in s[..ctx.len].iter_mut() {
                        *v = 4e-3 * next();
                    }
                    let clk = Clock::at(inst.frequency, trial as f64 * 1.234e-3);
                    for mode in modes(ctx.k) {
                        let (mut d, mut a, mut b) = ([0.0; NS], Aux::default(), Aux::default());
                        let pa = ctx.eval_into(&clk, &s, &mode, &mut d, &mut a);
                        let pb = ctx.aux_into(&clk, &s, &mode, &mut b);
                        assert_eq!(pa, pb);
                        assert_eq!(format!("{a:?}"), format!("{b:?}"), "{mode:?}");
                    }
                }
            }
        }
    }
}
