//! The raw physical parameters as a sweep file writes them (serde), and the table of every
//! scalar that an axis may vary, by its dotted key.
//!
//! Every sweepable scalar is an `Option<f64>` here: `None` = not given (a default or an
//! alternative applies). Validation and unit conversion happen in [`super::Instance::from_params`].

use serde::Deserialize;

/// Machine kind (MODEL.md section 1).
#[derive(Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum MachineKind {
    /// The tray follows a prescribed path.
    Kinematic,
    /// One active mass on a suspension, x and y axes.
    OneMass,
    /// Active and reactive mass along the vibration direction.
    TwoMass,
}

/// Drive kind (MODEL.md section 2).
#[derive(Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum DriveKind {
    /// Prescribed tray motion (kinematic machine only).
    Kinematic,
    /// Harmonic force `F0 sin(omega t)` along the vibration direction.
    Force,
    /// Electromagnet with flux equation and air gap.
    Electromagnetic,
}

/// Electromagnet supply (MODEL.md section 2).
#[derive(Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Supply {
    /// `U0 cos(omega t / 2)`: force pulses at twice the supply frequency.
    Ac,
    /// Series diode: `U0 cos(omega t)` while current can flow.
    HalfWave,
}

/// Normal contact law between a layer and what is under it.
#[derive(Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ContactKind {
    /// Kelvin-Voigt spring-damper, unilateral, clamped at zero force.
    Compliant,
    /// Newton restitution impacts, lump only.
    Rigid,
}

/// One suspension or spring axis: stiffness (linear or bilinear) and damping, given directly
/// or by the unloaded natural frequency and damping ratio.
#[derive(Deserialize, Clone, Debug, Default, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SpringParams {
    /// Linear stiffness, N/m.
    pub stiffness: Option<f64>,
    /// Bilinear stiffness for q >= 0, N/m.
    pub stiffness_pos: Option<f64>,
    /// Bilinear stiffness for q < 0, N/m.
    pub stiffness_neg: Option<f64>,
    /// Unloaded natural frequency, Hz (`c = m (2 pi f0)^2`).
    pub natural_frequency: Option<f64>,
    /// Bilinear natural frequency for q >= 0, Hz.
    pub natural_frequency_pos: Option<f64>,
    /// Bilinear natural frequency for q < 0, Hz.
    pub natural_frequency_neg: Option<f64>,
    /// Viscous damping coefficient, N s/m.
    pub damping: Option<f64>,
    /// Damping ratio of the unloaded axis, 1.
    pub damping_ratio: Option<f64>,
}

/// `[machine]`
#[derive(Deserialize, Clone, Debug, Default, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MachineParams {
    /// kinematic | one_mass | two_mass.
    pub kind: Option<MachineKind>,
    /// Vibration angle beta from the tray surface towards +w, deg.
    pub vibration_angle: Option<f64>,
    /// Kinematic: zero-to-peak amplitude along the vibration direction, m.
    pub amplitude: Option<f64>,
    /// Kinematic: throw number `A sin(beta) omega^2 / (g cos theta)` instead of `amplitude`.
    pub throw_number: Option<f64>,
    /// Kinematic: phase lead psi of y over x, deg.
    pub phase_lead: Option<f64>,
    /// One-mass: active mass m, kg.
    pub mass: Option<f64>,
    /// One-mass: suspension along the tray (x).
    pub x: SpringParams,
    /// One-mass: suspension normal to the tray (y).
    pub y: SpringParams,
    /// Two-mass: active mass m1 (carries the tray), kg.
    pub active_mass: Option<f64>,
    /// Two-mass: reactive mass m2, kg.
    pub reactive_mass: Option<f64>,
    /// Two-mass: main springs between the masses (shortcuts refer to the reduced mass).
    pub spring: SpringParams,
    /// Two-mass: suspension of the active mass to ground (stiffness and damping only).
    pub active_suspension: SpringParams,
    /// Two-mass: suspension of the reactive mass to ground (stiffness and damping only).
    pub reactive_suspension: SpringParams,
}

/// `[drive]`
#[derive(Deserialize, Clone, Debug, Default, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DriveParams {
    /// kinematic | force | electromagnetic (default kinematic for a kinematic machine).
    pub kind: Option<DriveKind>,
    /// Mechanical excitation frequency f, Hz.
    pub frequency: Option<f64>,
    /// Force drive: amplitude F0, N.
    pub force: Option<f64>,
    /// Electromagnet: ac | half_wave.
    pub supply: Option<Supply>,
    /// Electromagnet: supply voltage amplitude U0, V.
    pub voltage: Option<f64>,
    /// Electromagnet: coil turns.
    pub turns: Option<f64>,
    /// Electromagnet: coil resistance R, ohm.
    pub resistance: Option<f64>,
    /// Electromagnet: pole-face area S of each of the two gaps, m^2.
    pub pole_area: Option<f64>,
    /// Electromagnet: nominal air gap delta (at s = 0), m.
    pub gap: Option<f64>,
    /// Electromagnet, paper form: b = U0/turns, V (Wb/s).
    pub b: Option<f64>,
    /// Electromagnet, paper form: c0 = 2 R / (mu0 S turns^2), 1/(m s).
    pub c0: Option<f64>,
    /// Electromagnet, paper form: k = 1/(mu0 S), N/Wb^2.
    pub k: Option<f64>,
}

/// `[impulse]` (optional).
#[derive(Deserialize, Clone, Debug, Default, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ImpulseParams {
    /// Impulse J on the active mass along the vibration direction, N s.
    pub impulse: Option<f64>,
    /// Cycle number n of `t = (n + phase/360)/f`.
    pub cycle: Option<f64>,
    /// Phase inside that cycle, deg.
    pub phase: Option<f64>,
}

/// `[tray]`
#[derive(Deserialize, Clone, Debug, Default, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TrayParams {
    /// Inclination theta above horizontal, deg (+ = conveying uphill).
    pub inclination: Option<f64>,
}

/// `[material.friction]`
#[derive(Deserialize, Clone, Debug, Default, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FrictionParams {
    /// Static coefficient (the paper's f_k).
    #[serde(rename = "static")]
    pub static_: Option<f64>,
    /// Sliding coefficient (the paper's f_s), <= static.
    pub sliding: Option<f64>,
}

/// `[material]` (absent or `mass = 0`: an empty tray).
#[derive(Deserialize, Clone, Debug, Default, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MaterialParams {
    /// Total mass m_t, kg.
    pub mass: Option<f64>,
    /// Number of layers K (1 = lump, >= 2 bulk).
    pub layers: Option<f64>,
    /// compliant | rigid.
    pub contact: Option<ContactKind>,
    /// Restitution e: rigid [0, 1], compliant (0, 1].
    pub restitution: Option<f64>,
    /// Compliant: contact damping ratio zeta_c (instead of restitution).
    pub damping_ratio: Option<f64>,
    /// Compliant: contact stiffness c_c at the tray, N/m.
    pub stiffness: Option<f64>,
    /// Compliant: stiffness between layers, N/m (default: `stiffness`).
    pub layer_stiffness: Option<f64>,
    /// Air drag kappa = rho C_d A / 2, kg/m.
    pub drag: Option<f64>,
    /// Static and sliding friction at the tray.
    pub friction: FrictionParams,
}

/// One initial state (`[initial]` or each `[[initial]]`).
#[derive(Deserialize, Clone, Debug, Default, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct InitialParams {
    /// Release the material from absolute rest this high above the tray, m.
    pub drop_height: Option<f64>,
    /// Initial along-tray velocity of the material (absolute), m/s.
    pub velocity_u: Option<f64>,
    /// Initial normal velocity of the material (absolute; with drop_height only), m/s.
    pub velocity_w: Option<f64>,
}

/// Everything physical about one instance, as written in a sweep file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Params {
    /// `[machine]`
    pub machine: MachineParams,
    /// `[drive]`
    pub drive: DriveParams,
    /// `[impulse]`
    pub impulse: ImpulseParams,
    /// `[tray]`
    pub tray: TrayParams,
    /// `[material]`
    pub material: MaterialParams,
    /// `[initial]` (one state; a sweep may list several).
    pub initial: InitialParams,
}

/// A scalar that a sweep axis may vary, by its dotted key.
pub struct ScalarKey {
    /// Dotted key as written in the sweep file, e.g. `drive.frequency`.
    pub key: &'static str,
    /// SI unit (angles in degrees).
    pub unit: &'static str,
    /// Write a value into the parameters.
    pub set: fn(&mut Params, f64),
    /// Read the value back (None = not given).
    pub get: fn(&Params) -> Option<f64>,
}

macro_rules! scalar_keys {
    ($( $key:literal $unit:literal => $($field:ident).+ ;)*) => {
        /// Every sweepable scalar, in the order of the sweep file's sections.
        pub static SCALAR_KEYS: &[ScalarKey] = &[
            $( ScalarKey {
                key: $key,
                unit: $unit,
                set: |p, v| p.$($field).+ = Some(v),
                get: |p| p.$($field).+,
            }, )*
        ];
    };
}

scalar_keys! {
    "machine.vibration_angle" "deg" => machine.vibration_angle;
    "machine.amplitude" "m" => machine.amplitude;
    "machine.throw_number" "1" => machine.throw_number;
    "machine.phase_lead" "deg" => machine.phase_lead;
    "machine.mass" "kg" => machine.mass;
    "machine.x.stiffness" "N/m" => machine.x.stiffness;
    "machine.x.stiffness_pos" "N/m" => machine.x.stiffness_pos;
    "machine.x.stiffness_neg" "N/m" => machine.x.stiffness_neg;
    "machine.x.natural_frequency" "Hz" => machine.x.natural_frequency;
    "machine.x.natural_frequency_pos" "Hz" => machine.x.natural_frequency_pos;
    "machine.x.natural_frequency_neg" "Hz" => machine.x.natural_frequency_neg;
    "machine.x.damping" "N s/m" => machine.x.damping;
    "machine.x.damping_ratio" "1" => machine.x.damping_ratio;
    "machine.y.stiffness" "N/m" => machine.y.stiffness;
    "machine.y.stiffness_pos" "N/m" => machine.y.stiffness_pos;
    "machine.y.stiffness_neg" "N/m" => machine.y.stiffness_neg;
    "machine.y.natural_frequency" "Hz" => machine.y.natural_frequency;
    "machine.y.natural_frequency_pos" "Hz" => machine.y.natural_frequency_pos;
    "machine.y.natural_frequency_neg" "Hz" => machine.y.natural_frequency_neg;
    "machine.y.damping" "N s/m" => machine.y.damping;
    "machine.y.damping_ratio" "1" => machine.y.damping_ratio;
    "machine.active_mass" "kg" => machine.active_mass;
    "machine.reactive_mass" "kg" => machine.reactive_mass;
    "machine.spring.stiffness" "N/m" => machine.spring.stiffness;
    "machine.spring.natural_frequency" "Hz" => machine.spring.natural_frequency;
    "machine.spring.damping" "N s/m" => machine.spring.damping;
    "machine.spring.damping_ratio" "1" => machine.spring.damping_ratio;
    "machine.active_suspension.stiffness" "N/m" => machine.active_suspension.stiffness;
    "machine.active_suspension.damping" "N s/m" => machine.active_suspension.damping;
    "machine.reactive_suspension.stiffness" "N/m" => machine.reactive_suspension.stiffness;
    "machine.reactive_suspension.damping" "N s/m" => machine.reactive_suspension.damping;
    "drive.frequency" "Hz" => drive.frequency;
    "drive.force" "N" => drive.force;
    "drive.voltage" "V" => drive.voltage;
    "drive.turns" "1" => drive.turns;
    "drive.resistance" "ohm" => drive.resistance;
    "drive.pole_area" "m^2" => drive.pole_area;
    "drive.gap" "m" => drive.gap;
    "drive.b" "V" => drive.b;
    "drive.c0" "1/(m s)" => drive.c0;
    "drive.k" "N/Wb^2" => drive.k;
    "impulse.impulse" "N s" => impulse.impulse;
    "impulse.cycle" "1" => impulse.cycle;
    "impulse.phase" "deg" => impulse.phase;
    "tray.inclination" "deg" => tray.inclination;
    "material.mass" "kg" => material.mass;
    "material.layers" "1" => material.layers;
    "material.restitution" "1" => material.restitution;
    "material.damping_ratio" "1" => material.damping_ratio;
    "material.stiffness" "N/m" => material.stiffness;
    "material.layer_stiffness" "N/m" => material.layer_stiffness;
    "material.drag" "kg/m" => material.drag;
    "material.friction.static" "1" => material.friction.static_;
    "material.friction.sliding" "1" => material.friction.sliding;
    "initial.drop_height" "m" => initial.drop_height;
    "initial.velocity_u" "m/s" => initial.velocity_u;
    "initial.velocity_w" "m/s" => initial.velocity_w;
}

/// Look a dotted key up in [`SCALAR_KEYS`].
pub fn scalar_key(key: &str) -> Option<&'static ScalarKey> {
    SCALAR_KEYS.iter().find(|k| k.key == key)
}

/// Keys that must hold whole numbers.
pub fn is_integer_key(key: &str) -> bool {
    matches!(key, "material.layers" | "impulse.cycle")
}
