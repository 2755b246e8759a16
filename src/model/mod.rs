//! The physical model of one instance in SI units and radians, derived and validated from the
//! raw [`Params`]: machine, drive, tray, material, contact, friction, initial state.
//! Both backends consume [`Instance`]; nothing downstream reads the raw parameters again.

pub mod contact;
mod decay;
pub mod params;

pub use params::{ContactKind, DriveKind, MachineKind, Params, ScalarKey, Supply, SCALAR_KEYS};

/// Standard gravity, m/s^2 (MODEL.md section 0).
pub const G: f64 = 9.81;
/// Vacuum permeability, H/m.
pub const MU0: f64 = 4.0e-7 * std::f64::consts::PI;

/// A parameter refused by validation: which key, what value, what is allowed.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    /// Dotted key (or keys) at fault.
    pub key: String,
    /// The offending value as written.
    pub value: String,
    /// What would be accepted.
    pub allowed: String,
}

impl std::fmt::Display for ParamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} = {}: {}", self.key, self.value, self.allowed)
    }
}

impl std::error::Error for ParamError {}

fn err(key: &str, value: impl std::fmt::Display, allowed: impl Into<String>) -> ParamError {
    ParamError {
        key: key.to_string(),
        value: value.to_string(),
        allowed: allowed.into(),
    }
}

fn missing(key: &str, allowed: impl Into<String>) -> ParamError {
    err(key, "(missing)", allowed)
}

/// Suspension law of one axis: `k(q) = c_pos q` for q >= 0, `c_neg q` for q < 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Suspension {
    /// Stiffness for q >= 0, N/m.
    pub c_pos: f64,
    /// Stiffness for q < 0, N/m.
    pub c_neg: f64,
    /// Viscous damping, N s/m.
    pub n: f64,
}

impl Suspension {
    /// Spring force k(q).
    #[inline]
    pub fn force(&self, q: f64) -> f64 {
        if q >= 0.0 {
            self.c_pos * q
        } else {
            self.c_neg * q
        }
    }
    /// Spring potential energy.
    #[inline]
    pub fn energy(&self, q: f64) -> f64 {
        0.5 * q * self.force(q)
    }
    /// Inverse of k: the displacement where the spring carries `force`.
    pub fn displacement(&self, force: f64) -> f64 {
        if force >= 0.0 {
            if self.c_pos > 0.0 {
                force / self.c_pos
            } else {
                0.0
            }
        } else if self.c_neg > 0.0 {
            force / self.c_neg
        } else {
            0.0
        }
    }
    /// True when the law has a kink at q = 0.
    pub fn is_bilinear(&self) -> bool {
        self.c_pos != self.c_neg
    }
}

/// The working body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Machine {
    /// `x = ax sin(wt)`, `y = ay sin(wt + psi)`.
    Kinematic {
        /// Amplitude along the tray, m.
        ax: f64,
        /// Amplitude normal to the tray, m.
        ay: f64,
        /// Phase lead of y, rad.
        psi: f64,
    },
    /// Active mass with separate x and y suspensions.
    OneMass {
        /// Active mass, kg.
        m: f64,
        /// Along-tray suspension.
        x: Suspension,
        /// Normal suspension.
        y: Suspension,
    },
    /// Active and reactive mass along the vibration direction.
    TwoMass {
        /// Active mass (carries the tray), kg.
        m1: f64,
        /// Reactive mass, kg.
        m2: f64,
        /// Main spring stiffness, N/m.
        c: f64,
        /// Main spring damping, N s/m.
        n: f64,
        /// Active suspension stiffness, N/m.
        c1: f64,
        /// Active suspension damping, N s/m.
        n1: f64,
        /// Reactive suspension stiffness, N/m.
        c2: f64,
        /// Reactive suspension damping, N s/m.
        n2: f64,
    },
}

/// What shakes the machine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Drive {
    /// Prescribed motion (kinematic machine).
    Kinematic,
    /// `F = F0 sin(omega t)`.
    Force {
        /// Amplitude, N.
        f0: f64,
    },
    /// `dPhi/dt = b cos(.) - c0 gap Phi`, `F = k Phi^2`, `gap = delta - s`.
    Electromagnetic {
        /// Supply waveform.
        supply: Supply,
        /// U0 / turns, V.
        b: f64,
        /// 2 R / (mu0 S turns^2), 1/(m s).
        c0: f64,
        /// 1 / (mu0 S), N/Wb^2.
        k: f64,
        /// Nominal gap, m.
        delta: f64,
    },
}

/// A single impulse on the active mass along the vibration direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Impulse {
    /// N s.
    pub j: f64,
    /// Time of the impulse, s.
    pub time: f64,
}

/// Normal contact law, with per-contact coefficients.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Contact {
    /// Newton restitution (K = 1).
    Rigid {
        /// Restitution, [0, 1].
        e: f64,
    },
    /// Kelvin-Voigt at the tray and between layers.
    Compliant {
        /// Stiffness at the tray, N/m.
        c_tray: f64,
        /// Damping at the tray, N s/m.
        d_tray: f64,
        /// Stiffness between layers, N/m.
        c_layer: f64,
        /// Damping between layers, N s/m.
        d_layer: f64,
        /// Damping ratio used, 1.
        zeta: f64,
    },
}

/// The transported material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Total mass, kg.
    pub m_t: f64,
    /// Layers (1 = lump).
    pub layers: usize,
    /// Normal contact.
    pub contact: Contact,
    /// Static friction coefficient (paper f_k).
    pub f_static: f64,
    /// Sliding friction coefficient (paper f_s).
    pub f_sliding: f64,
    /// Drag kappa, kg/m (each layer gets kappa / K).
    pub kappa: f64,
}

impl Material {
    /// Mass of one layer.
    pub fn m_layer(&self) -> f64 {
        self.m_t / self.layers as f64
    }
}

/// How the material starts.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Initial {
    /// Released from this height above the tray (None = resting on the tray).
    pub drop_height: Option<f64>,
    /// Absolute along-tray velocity (None = with the tray / at rest when dropped).
    pub velocity_u: Option<f64>,
    /// Absolute normal velocity (dropped material only).
    pub velocity_w: Option<f64>,
    /// Offsets added to the initial state after it is set up (zero from sweep files; used by
    /// `check` to perturb the reference ensemble at the scale of f32 rounding).
    pub nudge: Nudge,
}

/// Small offsets of the initial state, m and m/s.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Nudge {
    /// Added to every layer's normal position.
    pub w: f64,
    /// Added to every layer's normal velocity.
    pub vw: f64,
    /// Added to the material's along-tray velocity.
    pub vu: f64,
    /// Added to the machine's first coordinate (one_mass x, two_mass s1; ignored by a kinematic tray).
    pub machine: f64,
}

/// The most layers a material may have (fixed-size integrator state).
pub const MAX_LAYERS: usize = 16;

/// One fully derived instance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Instance {
    /// Excitation frequency f, Hz.
    pub frequency: f64,
    /// 2 pi f.
    pub omega: f64,
    /// Vibration angle beta, rad.
    pub beta: f64,
    /// Tray inclination theta, rad.
    pub theta: f64,
    /// Gravity along the tray, `-g sin theta`.
    pub g_u: f64,
    /// Gravity normal to the tray, `-g cos theta`.
    pub g_w: f64,
    /// The working body.
    pub machine: Machine,
    /// The drive.
    pub drive: Drive,
    /// Optional impulse.
    pub impulse: Option<Impulse>,
    /// None = an empty tray.
    pub material: Option<Material>,
    /// Initial state of the material.
    pub initial: Initial,
}

/// Sine and cosine of an angle given in degrees, exact at multiples of 90 degrees.
pub fn sin_cos_deg(deg: f64) -> (f64, f64) {
    // Reduce to [-45, 45] so that sin 90 = 1 and cos 90 = 0 exactly (MODEL.md section 5).
    let q = (deg / 90.0).round();
    let r = (deg - 90.0 * q).to_radians();
    let (s, c) = r.sin_cos();
    match (q as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// Validation helpers that name the key at fault.
struct Checker;

fn req_pos(key: &str, v: Option<f64>, what: &str) -> Result<f64, ParamError> {
    let v = v.ok_or_else(|| missing(key, format!("{what} is required (a number > 0)")))?;
    pos(key, v)
}
fn pos(key: &str, v: f64) -> Result<f64, ParamError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(err(key, v, "must be a finite number > 0"))
    }
}
fn nonneg(key: &str, v: f64) -> Result<f64, ParamError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(err(key, v, "must be a finite number >= 0"))
    }
}
fn finite(key: &str, v: f64) -> Result<f64, ParamError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(err(key, v, "must be a finite number"))
    }
}

impl Checker {
    /// Exactly one of two alternatives.
    fn one_of(
        &self,
        a: (&str, Option<f64>),
        b: (&str, Option<f64>),
    ) -> Result<(usize, f64), ParamError> {
        match (a.1, b.1) {
            (Some(v), None) => Ok((0, v)),
            (None, Some(v)) => Ok((1, v)),
            (Some(v), Some(_)) => Err(err(
                &format!("{} and {}", a.0, b.0),
                v,
                format!("give either {} or {}, not both", a.0, b.0),
            )),
            (None, None) => Err(missing(a.0, format!("give {} or {}", a.0, b.0))),
        }
    }

    /// A suspension axis of a mass m (one_mass, or the reduced mass of two_mass).
    fn spring(
        &self,
        prefix: &str,
        s: &params::SpringParams,
        m: f64,
        allow_bilinear: bool,
    ) -> Result<Suspension, ParamError> {
        let k = |f: &str| format!("{prefix}.{f}");
        let given_lin = s.stiffness.is_some() as u8 + s.natural_frequency.is_some() as u8;
        let given_bi = [
            s.stiffness_pos,
            s.stiffness_neg,
            s.natural_frequency_pos,
            s.natural_frequency_neg,
        ]
        .iter()
        .filter(|v| v.is_some())
        .count() as u8;
        if !allow_bilinear && given_bi > 0 {
            return Err(err(
                &k("stiffness_pos"),
                "(given)",
                "a bilinear law is allowed on one_mass axes only",
            ));
        }
        let (c_pos, c_neg) = if given_bi > 0 {
            if given_lin > 0 {
                return Err(err(
                    &k("stiffness"),
                    "(given)",
                    "give a linear or a bilinear law, not both",
                ));
            }
            let side = |st: Option<f64>, nf: Option<f64>, sfx: &str| -> Result<f64, ParamError> {
                match (st, nf) {
                    (Some(c), None) => pos(&k(&format!("stiffness_{sfx}")), c),
                    (None, Some(f)) => {
                        let f = pos(&k(&format!("natural_frequency_{sfx}")), f)?;
                        Ok(m * (2.0 * std::f64::consts::PI * f).powi(2))
                    }
                    (Some(c), Some(_)) => Err(err(
                        &k(&format!("stiffness_{sfx}")),
                        c,
                        format!("give stiffness_{sfx} or natural_frequency_{sfx}, not both"),
                    )),
                    (None, None) => Err(missing(
                        &k(&format!("stiffness_{sfx}")),
                        format!("a bilinear law needs stiffness_{sfx} or natural_frequency_{sfx}"),
                    )),
                }
            };
            (
                side(s.stiffness_pos, s.natural_frequency_pos, "pos")?,
                side(s.stiffness_neg, s.natural_frequency_neg, "neg")?,
            )
        } else {
            let (which, v) = self.one_of(
                (&k("stiffness"), s.stiffness),
                (&k("natural_frequency"), s.natural_frequency),
            )?;
            let c = if which == 0 {
                pos(&k("stiffness"), v)?
            } else {
                m * (2.0 * std::f64::consts::PI * pos(&k("natural_frequency"), v)?).powi(2)
            };
            (c, c)
        };
        let n = match (s.damping, s.damping_ratio) {
            (Some(_), Some(_)) => {
                return Err(err(
                    &k("damping"),
                    "(given)",
                    "give damping or damping_ratio, not both",
                ))
            }
            (Some(n), None) => nonneg(&k("damping"), n)?,
            (None, Some(z)) => {
                let z = nonneg(&k("damping_ratio"), z)?;
                // Bilinear: n = 2 zeta m omega_b, omega_b the bilinear mean (MODEL.md 1b).
                let wp = (c_pos / m).sqrt();
                let wn = (c_neg / m).sqrt();
                2.0 * z * m * (2.0 * wp * wn / (wp + wn))
            }
            (None, None) => 0.0,
        };
        Ok(Suspension { c_pos, c_neg, n })
    }

    fn ground_spring(
        &self,
        prefix: &str,
        s: &params::SpringParams,
    ) -> Result<(f64, f64), ParamError> {
        let k = |f: &str| format!("{prefix}.{f}");
        if s.natural_frequency.is_some()
            || s.damping_ratio.is_some()
            || s.stiffness_pos.is_some()
            || s.stiffness_neg.is_some()
            || s.natural_frequency_pos.is_some()
            || s.natural_frequency_neg.is_some()
        {
            return Err(err(
                prefix,
                "(shortcut given)",
                "a two_mass suspension takes stiffness and damping only",
            ));
        }
        Ok((
            nonneg(&k("stiffness"), s.stiffness.unwrap_or(0.0))?,
            nonneg(&k("damping"), s.damping.unwrap_or(0.0))?,
        ))
    }
}

fn forbid(key: &str, v: Option<f64>, why: &str) -> Result<(), ParamError> {
    match v {
        Some(v) => Err(err(key, v, why)),
        None => Ok(()),
    }
}

impl Instance {
    /// Derive and validate one instance from raw parameters, section by section (in this order,
    /// so that the first error reported is the same whatever the sections hold).
    pub fn from_params(p: &Params) -> Result<Instance, ParamError> {
        let a = angles(p)?;
        let (kind, mp) = (a.kind, &p.machine);
        let machine = match kind {
            MachineKind::Kinematic => kinematic_machine(mp, &a)?,
            MachineKind::OneMass => one_mass_machine(mp)?,
            MachineKind::TwoMass => two_mass_machine(mp)?,
        };
        check_spring_sections(kind, mp)?;
        let drive = drive(kind, &p.drive)?;
        let impulse = impulse(kind, &p.impulse, a.frequency)?;
        let material = material(kind, machine, a.sb, &p.material)?;
        let initial = initial(&p.initial, material.is_some())?;
        let Angles {
            frequency,
            omega,
            beta_deg,
            theta_deg,
            g_u,
            g_w,
            ..
        } = a;
        Ok(Instance {
            frequency,
            omega,
            beta: beta_deg.to_radians(),
            theta: theta_deg.to_radians(),
            g_u,
            g_w,
            machine,
            drive,
            impulse,
            material,
            initial,
        })
    }

    /// sin and cos of the vibration angle, exact at multiples of 90 degrees.
    pub fn sin_cos_beta(&self) -> (f64, f64) {
        sin_cos_deg(self.beta.to_degrees())
    }

    /// The smallest undamped contact period over the material's contacts, s (None: no compliant contact).
    pub fn min_contact_period(&self) -> Option<f64> {
        let mat = self.material?;
        let Contact::Compliant {
            c_tray, c_layer, ..
        } = mat.contact
        else {
            return None;
        };
        let m_l = mat.m_layer();
        let (sb, _) = self.sin_cos_beta();
        let inv_tray = match self.machine {
            Machine::Kinematic { .. } => 0.0,
            Machine::OneMass { m, .. } => 1.0 / m,
            Machine::TwoMass { m1, .. } => sb * sb / m1,
        };
        let m_eff_tray = 1.0 / (1.0 / m_l + inv_tray);
        let mut t = 2.0 * std::f64::consts::PI * (m_eff_tray / c_tray).sqrt();
        if mat.layers > 1 {
            t = t.min(2.0 * std::f64::consts::PI * (m_l / 2.0 / c_layer).sqrt());
        }
        Some(t)
    }

    /// The largest step that resolves every contact (MODEL.md section 3): period / 20.
    pub fn max_contact_step(&self) -> Option<f64> {
        self.min_contact_period().map(|t| t / 20.0)
    }

    /// Reference amplitude scale of the tray for a kinematic machine (None for dynamic ones).
    pub fn kinematic_amplitude(&self) -> Option<(f64, f64)> {
        match self.machine {
            Machine::Kinematic { ax, ay, .. } => Some((ax, ay)),
            _ => None,
        }
    }
}

/// The frequency and the angles of an instance, with what is derived from them.
struct Angles {
    kind: MachineKind,
    frequency: f64,
    omega: f64,
    beta_deg: f64,
    theta_deg: f64,
    sb: f64,
    cb: f64,
    ct: f64,
    g_u: f64,
    g_w: f64,
}

/// `machine.kind`, `drive.frequency`, the vibration angle and the inclination.
fn angles(p: &Params) -> Result<Angles, ParamError> {
    let kind = p
        .machine
        .kind
        .ok_or_else(|| missing("machine.kind", "one of kinematic, one_mass, two_mass"))?;
    let frequency = req_pos(
        "drive.frequency",
        p.drive.frequency,
        "the excitation frequency",
    )?;
    let omega = 2.0 * std::f64::consts::PI * frequency;
    let beta_deg = p.machine.vibration_angle.ok_or_else(|| {
        missing(
            "machine.vibration_angle",
            "the vibration angle in degrees, in [-180, 180]",
        )
    })?;
    if !(beta_deg.is_finite() && (-180.0..=180.0).contains(&beta_deg)) {
        return Err(err(
            "machine.vibration_angle",
            beta_deg,
            "must be in [-180, 180] deg",
        ));
    }
    let theta_deg = finite("tray.inclination", p.tray.inclination.unwrap_or(0.0))?;
    if theta_deg.abs() >= 90.0 {
        return Err(err(
            "tray.inclination",
            theta_deg,
            "must satisfy |inclination| < 90 deg",
        ));
    }
    let (sb, cb) = sin_cos_deg(beta_deg);
    let (st, ct) = sin_cos_deg(theta_deg);
    let g_u = -G * st;
    let g_w = -G * ct;
    Ok(Angles {
        kind,
        frequency,
        omega,
        beta_deg,
        theta_deg,
        sb,
        cb,
        ct,
        g_u,
        g_w,
    })
}

/// `[machine]` of a kinematic tray: the prescribed path's amplitudes and phase lead.
fn kinematic_machine(mp: &params::MachineParams, a: &Angles) -> Result<Machine, ParamError> {
    let ck = Checker;
    let (sb, cb, ct, omega) = (a.sb, a.cb, a.ct, a.omega);
    for (key, v) in [
        ("machine.mass", mp.mass),
        ("machine.active_mass", mp.active_mass),
        ("machine.reactive_mass", mp.reactive_mass),
    ] {
        forbid(
            key,
            v,
            "not used by a kinematic machine (its tray follows a prescribed path)",
        )?;
    }
    let (which, v) = ck.one_of(
        ("machine.amplitude", mp.amplitude),
        ("machine.throw_number", mp.throw_number),
    )?;
    let a = if which == 0 {
        nonneg("machine.amplitude", v)?
    } else {
        let gamma = nonneg("machine.throw_number", v)?;
        if sb.abs() < 1e-12 {
            return Err(err(
                "machine.throw_number",
                gamma,
                "needs a vibration angle with a normal component (sin beta != 0); give machine.amplitude",
            ));
        }
        gamma * G * ct / (sb.abs() * omega * omega)
    };
    let psi = finite("machine.phase_lead", mp.phase_lead.unwrap_or(0.0))?.to_radians();
    Ok(Machine::Kinematic {
        ax: a * cb,
        ay: a * sb,
        psi,
    })
}

/// A machine with dynamics is driven: it takes no prescribed amplitude or throw number.
fn forbid_kinematic_motion(mp: &params::MachineParams) -> Result<(), ParamError> {
    forbid(
        "machine.amplitude",
        mp.amplitude,
        "only a kinematic machine takes an amplitude; drive this one",
    )?;
    forbid(
        "machine.throw_number",
        mp.throw_number,
        "only a kinematic machine takes a throw number",
    )
}

/// `[machine]` of a one_mass machine: its mass and x/y suspensions.
fn one_mass_machine(mp: &params::MachineParams) -> Result<Machine, ParamError> {
    let ck = Checker;
    forbid_kinematic_motion(mp)?;
    forbid(
        "machine.active_mass",
        mp.active_mass,
        "one_mass takes machine.mass",
    )?;
    let m = req_pos("machine.mass", mp.mass, "the active mass in kg")?;
    let x = ck.spring("machine.x", &mp.x, m, true)?;
    let y = ck.spring("machine.y", &mp.y, m, true)?;
    Ok(Machine::OneMass { m, x, y })
}

/// `[machine]` of a two_mass machine: both masses, the main spring, the ground suspensions.
fn two_mass_machine(mp: &params::MachineParams) -> Result<Machine, ParamError> {
    let ck = Checker;
    forbid_kinematic_motion(mp)?;
    forbid(
        "machine.mass",
        mp.mass,
        "two_mass takes machine.active_mass and machine.reactive_mass",
    )?;
    let m1 = req_pos(
        "machine.active_mass",
        mp.active_mass,
        "the active mass m1 in kg",
    )?;
    let m2 = req_pos(
        "machine.reactive_mass",
        mp.reactive_mass,
        "the reactive mass m2 in kg",
    )?;
    let mr = m1 * m2 / (m1 + m2);
    let s = ck.spring("machine.spring", &mp.spring, mr, false)?;
    let (c1, n1) = ck.ground_spring("machine.active_suspension", &mp.active_suspension)?;
    let (c2, n2) = ck.ground_spring("machine.reactive_suspension", &mp.reactive_suspension)?;
    Ok(Machine::TwoMass {
        m1,
        m2,
        c: s.c_pos,
        n: s.n,
        c1,
        n1,
        c2,
        n2,
    })
}

/// The spring sections a machine kind does not have are refused.
fn check_spring_sections(kind: MachineKind, mp: &params::MachineParams) -> Result<(), ParamError> {
    if kind == MachineKind::Kinematic || kind == MachineKind::TwoMass {
        for (ax, s) in [("machine.x", &mp.x), ("machine.y", &mp.y)] {
            if *s != params::SpringParams::default() {
                return Err(err(
                    ax,
                    "(given)",
                    "x/y suspensions belong to a one_mass machine",
                ));
            }
        }
    }
    if kind != MachineKind::TwoMass {
        for (ax, s) in [
            ("machine.spring", &mp.spring),
            ("machine.active_suspension", &mp.active_suspension),
            ("machine.reactive_suspension", &mp.reactive_suspension),
        ] {
            if *s != params::SpringParams::default() {
                return Err(err(
                    ax,
                    "(given)",
                    "main spring and ground suspensions belong to a two_mass machine",
                ));
            }
        }
    }
    Ok(())
}

/// `[drive]`: kinematic, a harmonic force, or an electromagnet (physical or the paper's b, c0, k).
fn drive(kind: MachineKind, dp: &params::DriveParams) -> Result<Drive, ParamError> {
    let drive_kind = dp.kind.unwrap_or(if kind == MachineKind::Kinematic {
        DriveKind::Kinematic
    } else {
        DriveKind::Force
    });
    let em_keys = [
        ("drive.voltage", dp.voltage),
        ("drive.turns", dp.turns),
        ("drive.resistance", dp.resistance),
        ("drive.pole_area", dp.pole_area),
        ("drive.gap", dp.gap),
        ("drive.b", dp.b),
        ("drive.c0", dp.c0),
        ("drive.k", dp.k),
    ];
    let drive = match drive_kind {
        DriveKind::Kinematic => {
            if kind != MachineKind::Kinematic {
                return Err(err("drive.kind", "\"kinematic\"", "a kinematic drive needs machine.kind = \"kinematic\"; use force or electromagnetic"));
            }
            forbid(
                "drive.force",
                dp.force,
                "a kinematic machine is not driven by a force",
            )?;
            for (key, v) in em_keys {
                forbid(key, v, "a kinematic machine has no electromagnet")?;
            }
            Drive::Kinematic
        }
        DriveKind::Force => {
            if kind == MachineKind::Kinematic {
                return Err(err(
                    "drive.kind",
                    "\"force\"",
                    "a kinematic machine takes drive.kind = \"kinematic\" (or none)",
                ));
            }
            for (key, v) in em_keys {
                forbid(key, v, "belongs to drive.kind = \"electromagnetic\"")?;
            }
            let f0 = finite("drive.force", dp.force.unwrap_or(0.0))?;
            Drive::Force { f0 }
        }
        DriveKind::Electromagnetic => electromagnetic_drive(kind, dp)?,
    };
    if drive_kind != DriveKind::Electromagnetic && dp.supply.is_some() {
        return Err(err(
            "drive.supply",
            "(given)",
            "belongs to drive.kind = \"electromagnetic\"",
        ));
    }
    Ok(drive)
}

/// An electromagnetic `[drive]`.
fn electromagnetic_drive(kind: MachineKind, dp: &params::DriveParams) -> Result<Drive, ParamError> {
    if kind == MachineKind::Kinematic {
        return Err(err(
            "drive.kind",
            "\"electromagnetic\"",
            "a kinematic machine takes drive.kind = \"kinematic\" (or none)",
        ));
    }
    forbid("drive.force", dp.force, "belongs to drive.kind = \"force\"")?;
    let supply = dp.supply.unwrap_or(Supply::Ac);
    let delta = req_pos("drive.gap", dp.gap, "the nominal air gap in m")?;
    let physical = dp.voltage.is_some()
        || dp.turns.is_some()
        || dp.resistance.is_some()
        || dp.pole_area.is_some();
    let paper = dp.b.is_some() || dp.c0.is_some() || dp.k.is_some();
    let (b, c0, k) = if physical && paper {
        return Err(err(
            "drive.b",
            "(given)",
            "give voltage, turns, resistance, pole_area or the paper's b, c0, k, not both",
        ));
    } else if paper {
        (
            nonneg(
                "drive.b",
                dp.b.ok_or_else(|| missing("drive.b", "b = U0/turns in V"))?,
            )?,
            nonneg(
                "drive.c0",
                dp.c0
                    .ok_or_else(|| missing("drive.c0", "c0 = 2R/(mu0 S turns^2)"))?,
            )?,
            req_pos("drive.k", dp.k, "k = 1/(mu0 S)")?,
        )
    } else {
        let u0 = nonneg(
            "drive.voltage",
            dp.voltage.ok_or_else(|| {
                missing(
                    "drive.voltage",
                    "the supply amplitude U0 in V (or give b, c0, k)",
                )
            })?,
        )?;
        let turns = req_pos("drive.turns", dp.turns, "the coil's turns")?;
        let r = nonneg(
            "drive.resistance",
            dp.resistance
                .ok_or_else(|| missing("drive.resistance", "the coil resistance in ohm"))?,
        )?;
        let s = req_pos("drive.pole_area", dp.pole_area, "the pole-face area in m^2")?;
        (
            u0 / turns,
            2.0 * r / (MU0 * s * turns * turns),
            1.0 / (MU0 * s),
        )
    };
    Ok(Drive::Electromagnetic {
        supply,
        b,
        c0,
        k,
        delta,
    })
}

/// `[impulse]`: a velocity jump of the active mass at a cycle and phase.
fn impulse(
    kind: MachineKind,
    ip: &params::ImpulseParams,
    frequency: f64,
) -> Result<Option<Impulse>, ParamError> {
    let impulse = match ip.impulse {
        None => {
            forbid("impulse.cycle", ip.cycle, "give impulse.impulse too")?;
            forbid("impulse.phase", ip.phase, "give impulse.impulse too")?;
            None
        }
        Some(j) => {
            let j = finite("impulse.impulse", j)?;
            if kind == MachineKind::Kinematic {
                return Err(err(
                    "impulse.impulse",
                    j,
                    "an impulse needs a dynamic machine (one_mass or two_mass)",
                ));
            }
            let n = nonneg("impulse.cycle", ip.cycle.unwrap_or(0.0))?;
            if n.fract() != 0.0 {
                return Err(err(
                    "impulse.cycle",
                    n,
                    "must be a whole number of cycles >= 0",
                ));
            }
            let ph = ip.phase.unwrap_or(0.0);
            if !(ph.is_finite() && (0.0..360.0).contains(&ph)) {
                return Err(err("impulse.phase", ph, "must be in [0, 360) deg"));
            }
            Some(Impulse {
                j,
                time: (n + ph / 360.0) / frequency,
            })
        }
    };
    Ok(impulse)
}

/// `[material]`: none (mass 0 or absent), or a lump or bulk with its contact and friction.
fn material(
    kind: MachineKind,
    machine: Machine,
    sb: f64,
    mtp: &params::MaterialParams,
) -> Result<Option<Material>, ParamError> {
    let m_tray_inv = |kind: MachineKind| -> f64 {
        // Inverse mass of the tray seen by a normal contact (MODEL.md section 3).
        match (kind, machine) {
            (MachineKind::Kinematic, _) => 0.0,
            (_, Machine::OneMass { m, .. }) => 1.0 / m,
            (_, Machine::TwoMass { m1, .. }) => sb * sb / m1,
            _ => 0.0,
        }
    };
    let m_t = nonneg("material.mass", mtp.mass.unwrap_or(0.0))?;
    let material = if m_t == 0.0 {
        // `mass = 0` (given, e.g. a material.mass axis through 0) is an empty tray: the
        // other material keys do not apply to it. Absent mass with material keys set is
        // most likely a forgotten mass: refused, naming the first such key.
        if mtp.mass.is_none() {
            for (key, v) in [
                ("material.layers", mtp.layers),
                ("material.restitution", mtp.restitution),
                ("material.damping_ratio", mtp.damping_ratio),
                ("material.stiffness", mtp.stiffness),
                ("material.layer_stiffness", mtp.layer_stiffness),
                ("material.drag", mtp.drag),
                ("material.friction.static", mtp.friction.static_),
                ("material.friction.sliding", mtp.friction.sliding),
            ] {
                forbid(
                    key,
                    v,
                    "material.mass is absent (no material on the tray); give material.mass \
                     in kg (0 = an empty tray)",
                )?;
            }
        }
        None
    } else {
        let layers_f = mtp.layers.unwrap_or(1.0);
        if !(layers_f.fract() == 0.0 && layers_f >= 1.0 && layers_f <= MAX_LAYERS as f64) {
            return Err(err(
                "material.layers",
                layers_f,
                format!("must be a whole number in 1..={MAX_LAYERS}"),
            ));
        }
        let layers = layers_f as usize;
        let contact_kind = mtp
            .contact
            .ok_or_else(|| missing("material.contact", "compliant or rigid"))?;
        let f_static = mtp.friction.static_.ok_or_else(|| {
            missing(
                "material.friction.static",
                "the static coefficient f_k >= 0",
            )
        })?;
        let f_static = nonneg("material.friction.static", f_static)?;
        let f_sliding = nonneg(
            "material.friction.sliding",
            mtp.friction.sliding.unwrap_or(f_static),
        )?;
        if f_sliding > f_static {
            return Err(err(
                "material.friction.sliding",
                f_sliding,
                format!("must be <= material.friction.static ({f_static})"),
            ));
        }
        let kappa = nonneg("material.drag", mtp.drag.unwrap_or(0.0))?;
        let contact = match contact_kind {
            ContactKind::Rigid => rigid_contact(mtp, layers)?,
            ContactKind::Compliant => compliant_contact(mtp, m_t, layers, m_tray_inv(kind))?,
        };
        Some(Material {
            m_t,
            layers,
            contact,
            f_static,
            f_sliding,
            kappa,
        })
    };
    Ok(material)
}

/// `[initial]`: where the material starts.
fn initial(ini: &params::InitialParams, has_material: bool) -> Result<Initial, ParamError> {
    let initial = Initial {
        drop_height: ini
            .drop_height
            .map(|h| nonneg("initial.drop_height", h))
            .transpose()?,
        velocity_u: ini
            .velocity_u
            .map(|v| finite("initial.velocity_u", v))
            .transpose()?,
        velocity_w: ini
            .velocity_w
            .map(|v| finite("initial.velocity_w", v))
            .transpose()?,
        nudge: Nudge::default(),
    };
    if let (Some(vw), None) = (initial.velocity_w, initial.drop_height) {
        return Err(err(
            "initial.velocity_w",
            vw,
            "needs initial.drop_height (material resting on the tray moves with it)",
        ));
    }
    if !has_material && *ini != params::InitialParams::default() {
        return Err(err(
            "initial",
            "(given)",
            "there is no material to place (material.mass is 0 or absent)",
        ));
    }
    Ok(initial)
}

/// A rigid `material.contact` (a lump): its restitution.
fn rigid_contact(mtp: &params::MaterialParams, layers: usize) -> Result<Contact, ParamError> {
    if layers != 1 {
        return Err(err(
            "material.layers",
            layers,
            "rigid contact is for a lump (layers = 1); use compliant for bulk",
        ));
    }
    forbid(
        "material.stiffness",
        mtp.stiffness,
        "a rigid contact has no stiffness",
    )?;
    forbid(
        "material.layer_stiffness",
        mtp.layer_stiffness,
        "a rigid contact has no stiffness",
    )?;
    forbid(
        "material.damping_ratio",
        mtp.damping_ratio,
        "a rigid contact takes restitution",
    )?;
    let e = mtp
        .restitution
        .ok_or_else(|| missing("material.restitution", "restitution e in [0, 1]"))?;
    if !(e.is_finite() && (0.0..=1.0).contains(&e)) {
        return Err(err(
            "material.restitution",
            e,
            "must be in [0, 1] for rigid contact",
        ));
    }
    Ok(Contact::Rigid { e })
}

/// A compliant `material.contact`: stiffness and damping at the tray and between layers
/// (`inv_tray`: the inverse mass of the tray a contact sees).
fn compliant_contact(
    mtp: &params::MaterialParams,
    m_t: f64,
    layers: usize,
    inv_tray: f64,
) -> Result<Contact, ParamError> {
    let c_tray = req_pos(
        "material.stiffness",
        mtp.stiffness,
        "the contact stiffness c_c in N/m",
    )?;
    let c_layer = pos(
        "material.layer_stiffness",
        mtp.layer_stiffness.unwrap_or(c_tray),
    )?;
    let zeta = match (mtp.restitution, mtp.damping_ratio) {
        (Some(_), Some(_)) => {
            return Err(err(
                "material.restitution",
                "(given)",
                "give restitution or damping_ratio, not both",
            ))
        }
        (Some(e), None) => {
            if !(e.is_finite() && e > 0.0 && e <= 1.0) {
                return Err(err(
                    "material.restitution",
                    e,
                    "must be in (0, 1] for compliant contact",
                ));
            }
            contact::damping_ratio_for_restitution(e)
        }
        (None, Some(z)) => nonneg("material.damping_ratio", z)?,
        (None, None) => {
            return Err(missing(
                "material.restitution",
                "give restitution (0, 1] or damping_ratio >= 0",
            ))
        }
    };
    let m_l = m_t / layers as f64;
    let m_eff_tray = 1.0 / (1.0 / m_l + inv_tray);
    let m_eff_layer = m_l / 2.0;
    Ok(Contact::Compliant {
        c_tray,
        d_tray: 2.0 * zeta * (c_tray * m_eff_tray).sqrt(),
        c_layer,
        d_layer: 2.0 * zeta * (c_layer * m_eff_layer).sqrt(),
        zeta,
    })
}
