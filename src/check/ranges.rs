//! Random instances over a table of realistic parameter ranges (`tests/data/parameter_ranges.toml`),
//! for the random `check` samples of issue 3, item 6.
//!
//! Each draw is written as raw [`Params`] (the dotted keys of a sweep file, with the option
//! chosen among their alternative spellings) and derived through [`Instance::from_params`] and
//! [`RunSpec::timing`], so the table exercises validation too. Candidate `i` of a kind depends
//! only on `(seed, kind, i)`, not on how many are drawn. Drives are sized from the linear
//! response of the machine (loaded with half the material) to a target throw number.

use std::path::{Path, PathBuf};

use nalgebra::Complex;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;

use super::Candidate;
use crate::cpu::splitmix;
use crate::error::{Error, Result};
use crate::model::params::{
    ContactKind, DriveKind, InitialParams, MachineKind, Params, SpringParams, Supply, SCALAR_KEYS,
};
use crate::model::{sin_cos_deg, Instance, G, MU0};
use crate::sweep::{RunSpec, Span, StepCheck, StepSpec};

/// A range: `[lo, hi]` uniform or `{ log = [lo, hi] }` log-uniform.
#[derive(Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(untagged)]
pub enum Range {
    /// Uniform in [lo, hi].
    Uniform([f64; 2]),
    /// Log-uniform in [lo, hi] (both > 0).
    Log {
        /// [lo, hi].
        log: [f64; 2],
    },
}

impl Range {
    fn draw(&self, rng: &mut ChaCha8Rng) -> f64 {
        match *self {
            Range::Uniform([a, b]) => a + (b - a) * rng.gen::<f64>(),
            Range::Log { log: [a, b] } => (a.ln() + (b.ln() - a.ln()) * rng.gen::<f64>()).exp(),
        }
    }
    #[cfg(test)]
    fn bounds(&self) -> [f64; 2] {
        match *self {
            Range::Uniform(v) | Range::Log { log: v } => v,
        }
    }
}

fn chance(rng: &mut ChaCha8Rng, p: f64) -> bool {
    rng.gen::<f64>() < p
}

/// `[run]` of the table.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunRanges {
    /// Settling cycles.
    pub settle_cycles: u64,
    /// Measured cycles.
    pub measure_cycles: u64,
    /// Nominal steps per cycle (compliant contacts refine).
    pub steps_per_cycle: u32,
    /// Largest period searched for.
    pub period_max: u32,
    /// Most steps a drawn instance may take (else the table is at fault).
    pub max_steps: f64,
}

/// `[tray]`.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrayRanges {
    /// Inclination, deg.
    pub inclination: Range,
    /// Probability of a horizontal tray.
    pub p_horizontal: f64,
}

/// `[material]`.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
#[expect(missing_docs, reason = "the fields are documented in the table file")]
pub struct MaterialRanges {
    pub p_empty: f64,
    pub p_lump: f64,
    pub layers: [u32; 2],
    pub p_rigid: f64,
    pub restitution_rigid: Range,
    pub p_plastic: f64,
    pub restitution_compliant: Range,
    pub p_damping_ratio: f64,
    pub damping_ratio: Range,
    pub contact_frequency_ratio: Range,
    pub p_layer_stiffness: f64,
    pub layer_stiffness_ratio: Range,
    pub friction_static: Range,
    pub sliding_ratio: Range,
    pub p_sliding_default: f64,
    pub p_drag: f64,
    pub drag_per_mass: Range,
    pub p_drop: f64,
    pub drop_height: Range,
    pub p_velocity_w: f64,
    pub velocity_w: Range,
    pub p_velocity_u: f64,
    pub velocity_u: Range,
}

/// `[drive]` (dynamic machines).
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
#[expect(missing_docs, reason = "the fields are documented in the table file")]
pub struct DriveRanges {
    pub p_electromagnetic: f64,
    pub p_half_wave: f64,
    pub p_paper_form: f64,
    pub pole_area: Range,
    pub turns: Range,
    pub resistance: Range,
    pub gap_margin: Range,
}

/// `[impulse]` (dynamic machines).
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
#[expect(missing_docs, reason = "the fields are documented in the table file")]
pub struct ImpulseRanges {
    pub p_impulse: f64,
    pub strength: Range,
    pub cycle: [u32; 2],
}

/// `[kinematic]`.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
#[expect(missing_docs, reason = "the fields are documented in the table file")]
pub struct KinematicRanges {
    pub frequency: Range,
    pub vibration_angle: Range,
    pub p_negative_angle: f64,
    pub negative_vibration_angle: Range,
    pub p_vertical: f64,
    pub throw_number: Range,
    pub amplitude_limits: [f64; 2],
    pub p_throw_key: f64,
    pub p_phase_lead: f64,
    pub phase_lead: Range,
    pub material_mass: Range,
}

/// `[one_mass]`.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
#[expect(missing_docs, reason = "the fields are documented in the table file")]
pub struct OneMassRanges {
    pub frequency: Range,
    pub vibration_angle: Range,
    pub mass: Range,
    pub material_ratio: Range,
    pub tuning: Range,
    pub damping_ratio: Range,
    pub p_bilinear: f64,
    pub bilinear_ratio: Range,
    pub p_direct_keys: f64,
    pub throw_number: Range,
    pub amplitude_limits: [f64; 2],
}

/// `[two_mass]`.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
#[expect(missing_docs, reason = "the fields are documented in the table file")]
pub struct TwoMassRanges {
    pub frequency: Range,
    pub vibration_angle: Range,
    pub active_mass: Range,
    pub reactive_ratio: Range,
    pub material_ratio: Range,
    pub tuning: Range,
    pub damping_ratio: Range,
    pub isolation_tuning: Range,
    pub isolation_damping_ratio: Range,
    pub p_direct_keys: f64,
    pub throw_number: Range,
    pub amplitude_limits: [f64; 2],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TableFile {
    run: RunRanges,
    tray: TrayRanges,
    material: MaterialRanges,
    drive: DriveRanges,
    impulse: ImpulseRanges,
    kinematic: KinematicRanges,
    one_mass: OneMassRanges,
    two_mass: TwoMassRanges,
}

/// The parsed table of parameter ranges.
#[derive(Clone, Debug, PartialEq)]
pub struct RangeTable {
    /// The file (for messages).
    pub path: PathBuf,
    /// `[run]`.
    pub run: RunRanges,
    /// `[tray]`.
    pub tray: TrayRanges,
    /// `[material]`.
    pub material: MaterialRanges,
    /// `[drive]`.
    pub drive: DriveRanges,
    /// `[impulse]`.
    pub impulse: ImpulseRanges,
    /// `[kinematic]`.
    pub kinematic: KinematicRanges,
    /// `[one_mass]`.
    pub one_mass: OneMassRanges,
    /// `[two_mass]`.
    pub two_mass: TwoMassRanges,
}

impl RangeTable {
    /// Read and parse a table file.
    pub fn load(path: &Path) -> Result<RangeTable> {
        let text = std::fs::read_to_string(path).map_err(|cause| Error::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        RangeTable::from_toml(&text, path)
    }

    /// Parse a table from its text; `path` is used in messages.
    pub fn from_toml(text: &str, path: &Path) -> Result<RangeTable> {
        let t: TableFile = toml::from_str(text).map_err(|e| Error::Sweep {
            path: path.to_path_buf(),
            reason: e.message().to_string(),
        })?;
        Ok(RangeTable {
            path: path.to_path_buf(),
            run: t.run,
            tray: t.tray,
            material: t.material,
            drive: t.drive,
            impulse: t.impulse,
            kinematic: t.kinematic,
            one_mass: t.one_mass,
            two_mass: t.two_mass,
        })
    }

    /// The `[run]` every drawn instance uses (compliant contacts refine the step).
    pub fn run_spec(&self) -> RunSpec {
        RunSpec {
            settle: Span::Cycles(self.run.settle_cycles),
            measure: Span::Cycles(self.run.measure_cycles),
            step: StepSpec::PerCycle(self.run.steps_per_cycle),
            step_check: StepCheck::Refine,
            period_max: self.run.period_max,
            ensemble: 0,
            poincare: 0,
            basins: crate::analysis::basins::BasinSpec::NONE,
            lyapunov: false,
        }
    }
}

/// The raw parameters of a draw as one line: the machine, drive and contact kinds, then every
/// given scalar as `key=value` (shortest round-trip form, so the instance can be rebuilt).
pub fn describe(p: &Params) -> String {
    let mut parts = Vec::new();
    let name = |s: &str| s.to_string();
    if let Some(k) = p.machine.kind {
        parts.push(format!(
            "machine.kind={}",
            match k {
                MachineKind::Kinematic => name("kinematic"),
                MachineKind::OneMass => name("one_mass"),
                MachineKind::TwoMass => name("two_mass"),
            }
        ));
    }
    if let Some(d) = p.drive.kind {
        parts.push(format!(
            "drive.kind={}",
            match d {
                DriveKind::Kinematic => "kinematic",
                DriveKind::Force => "force",
                DriveKind::Electromagnetic => "electromagnetic",
            }
        ));
    }
    if let Some(s) = p.drive.supply {
        parts.push(format!(
            "drive.supply={}",
            match s {
                Supply::Ac => "ac",
                Supply::HalfWave => "half_wave",
            }
        ));
    }
    if let Some(c) = p.material.contact {
        parts.push(format!(
            "material.contact={}",
            match c {
                ContactKind::Rigid => "rigid",
                ContactKind::Compliant => "compliant",
            }
        ));
    }
    for k in SCALAR_KEYS {
        if let Some(v) = (k.get)(p) {
            parts.push(format!("{}={v}", k.key));
        }
    }
    parts.join(" ")
}

/// `n` random candidates of one machine kind over the table; candidate `i` depends only on
/// `(seed, kind, i)`. A draw refused by validation, or needing more than `run.max_steps`
/// steps, is an error naming it.
pub fn random_candidates(
    table: &RangeTable,
    kind: MachineKind,
    n: usize,
    seed: u64,
) -> Result<Vec<Candidate>> {
    let run = table.run_spec();
    let tag = match kind {
        MachineKind::Kinematic => 1u64,
        MachineKind::OneMass => 2,
        MachineKind::TwoMass => 3,
    };
    (0..n)
        .map(|i| {
            let mut rng =
                ChaCha8Rng::seed_from_u64(splitmix(seed ^ splitmix((tag << 56) | i as u64)));
            let p = draw(table, kind, &mut rng);
            let label = format!("#{i} {}", describe(&p));
            let fail = |problem| Error::Instance {
                path: table.path.clone(),
                instance: i as u64,
                point: label.clone(),
                problem: Box::new(problem),
            };
            let instance = Instance::from_params(&p).map_err(fail)?;
            let timing = run.timing(&instance).map_err(fail)?;
            let steps = (timing.t_end / timing.dt).round();
            if steps > table.run.max_steps {
                return Err(Error::Sweep {
                    path: table.path.clone(),
                    reason: format!(
                        "candidate {label}: {steps} steps, more than run.max_steps = {}",
                        table.run.max_steps
                    ),
                });
            }
            Ok(Candidate {
                label,
                instance,
                timing,
            })
        })
        .collect()
}

/// Draw the raw parameters of one instance.
fn draw(t: &RangeTable, kind: MachineKind, rng: &mut ChaCha8Rng) -> Params {
    let mut p = Params::default();
    p.machine.kind = Some(kind);
    let theta = if chance(rng, t.tray.p_horizontal) {
        0.0
    } else {
        t.tray.inclination.draw(rng)
    };
    p.tray.inclination = Some(theta);
    let (_, ct) = sin_cos_deg(theta);

    // Machine and the mass the material's contact sees.
    let (m_t, inv_tray) = match kind {
        MachineKind::Kinematic => draw_kinematic(t, &mut p, rng, ct),
        MachineKind::OneMass => draw_one_mass(t, &mut p, rng, ct),
        MachineKind::TwoMass => draw_two_mass(t, &mut p, rng, ct),
    };
    draw_material(t, &mut p, rng, m_t, inv_tray);
    p
}

/// A kinematic tray's drive and motion; returns the material's mass and the tray's inverse
/// mass as the contact sees it (0: the tray is not moved by the material).
fn draw_kinematic(t: &RangeTable, p: &mut Params, rng: &mut ChaCha8Rng, ct: f64) -> (f64, f64) {
    let k = &t.kinematic;
    let f = k.frequency.draw(rng);
    let beta = if chance(rng, k.p_vertical) {
        90.0
    } else if chance(rng, k.p_negative_angle) {
        k.negative_vibration_angle.draw(rng)
    } else {
        k.vibration_angle.draw(rng)
    };
    let (sb, _) = sin_cos_deg(beta);
    let omega = 2.0 * std::f64::consts::PI * f;
    let gamma = k.throw_number.draw(rng);
    let a = (gamma * G * ct / (sb.abs() * omega * omega))
        .clamp(k.amplitude_limits[0], k.amplitude_limits[1]);
    p.drive.frequency = Some(f);
    p.machine.vibration_angle = Some(beta);
    if chance(rng, k.p_throw_key) {
        p.machine.throw_number = Some(a * sb.abs() * omega * omega / (G * ct));
    } else {
        p.machine.amplitude = Some(a);
    }
    if chance(rng, k.p_phase_lead) {
        p.machine.phase_lead = Some(k.phase_lead.draw(rng));
    }
    (k.material_mass.draw(rng), 0.0)
}

/// A one-mass machine on its suspension and its drive; returns (material mass, inverse mass).
fn draw_one_mass(t: &RangeTable, p: &mut Params, rng: &mut ChaCha8Rng, ct: f64) -> (f64, f64) {
    let r = &t.one_mass;
    let f = r.frequency.draw(rng);
    let beta = r.vibration_angle.draw(rng);
    let (sb, cb) = sin_cos_deg(beta);
    let omega = 2.0 * std::f64::consts::PI * f;
    let m = r.mass.draw(rng);
    let m_t = m * r.material_ratio.draw(rng);
    let direct = chance(rng, r.p_direct_keys);
    let mut axis = |sp: &mut SpringParams| -> (Complex<f64>, f64) {
        let f0 = r.tuning.draw(rng) * f;
        let zeta = r.damping_ratio.draw(rng);
        let wp = 2.0 * std::f64::consts::PI * f0;
        let (c_pos, c_neg) = if chance(rng, r.p_bilinear) {
            (m * wp * wp, m * wp * wp * r.bilinear_ratio.draw(rng))
        } else {
            (m * wp * wp, m * wp * wp)
        };
        let (wpos, wneg) = ((c_pos / m).sqrt(), (c_neg / m).sqrt());
        let wb = 2.0 * wpos * wneg / (wpos + wneg);
        let n = 2.0 * zeta * m * wb;
        let f0_sq = |c: f64| c / (m * 4.0 * std::f64::consts::PI.powi(2));
        if c_pos != c_neg {
            if direct {
                sp.stiffness_pos = Some(c_pos);
                sp.stiffness_neg = Some(c_neg);
                sp.damping = Some(n);
            } else {
                sp.natural_frequency_pos = Some(f0_sq(c_pos).sqrt());
                sp.natural_frequency_neg = Some(f0_sq(c_neg).sqrt());
                sp.damping_ratio = Some(zeta);
            }
        } else if direct {
            sp.stiffness = Some(c_pos);
            sp.damping = Some(n);
        } else {
            sp.natural_frequency = Some(f0);
            sp.damping_ratio = Some(zeta);
        }
        // Receptance of the axis loaded with half the material, at the bilinear mean.
        let me = m + 0.5 * m_t;
        let h = Complex::new(m * wb * wb - me * omega * omega, n * omega).inv();
        (h, c_pos)
    };
    let (hx, c_x) = axis(&mut p.machine.x);
    let (hy, c_y) = axis(&mut p.machine.y);
    p.machine.mass = Some(m);
    p.drive.frequency = Some(f);
    p.machine.vibration_angle = Some(beta);
    // Along the vibration direction: s = x cos b + y sin b (a closing force loads c_pos).
    let h_s = hx * (cb * cb) + hy * (sb * sb);
    let static_s = cb * cb / c_x + sb * sb / c_y;
    let a_y = (r.throw_number.draw(rng) * G * ct / (omega * omega))
        .clamp(r.amplitude_limits[0] * sb, r.amplitude_limits[1] * sb);
    let f_alt = a_y / (sb * hy.norm());
    drive(t, p, rng, omega, f_alt, static_s, h_s.norm());
    impulse(t, p, rng, m, a_y / sb, omega);
    (m_t, 1.0 / m)
}

/// A two-mass machine (active, reactive, spring, isolation) and its drive; returns (material
/// mass, the inverse mass the material's contact sees along the vibration direction).
fn draw_two_mass(t: &RangeTable, p: &mut Params, rng: &mut ChaCha8Rng, ct: f64) -> (f64, f64) {
    let r = &t.two_mass;
    let f = r.frequency.draw(rng);
    let beta = r.vibration_angle.draw(rng);
    let (sb, _) = sin_cos_deg(beta);
    let omega = 2.0 * std::f64::consts::PI * f;
    let m1 = r.active_mass.draw(rng);
    let m2 = m1 * r.reactive_ratio.draw(rng);
    let m_t = m1 * r.material_ratio.draw(rng);
    let mr = m1 * m2 / (m1 + m2);
    let f0 = r.tuning.draw(rng) * f;
    let zeta = r.damping_ratio.draw(rng);
    let w0 = 2.0 * std::f64::consts::PI * f0;
    let c = mr * w0 * w0;
    let n = 2.0 * zeta * (c * mr).sqrt();
    if chance(rng, r.p_direct_keys) {
        p.machine.spring.stiffness = Some(c);
        p.machine.spring.damping = Some(n);
    } else {
        p.machine.spring.natural_frequency = Some(f0);
        p.machine.spring.damping_ratio = Some(zeta);
    }
    let mut ground = |mi: f64, sp: &mut SpringParams| -> (f64, f64) {
        let wi = r.isolation_tuning.draw(rng) * omega;
        let ci = mi * wi * wi;
        let ni = 2.0 * r.isolation_damping_ratio.draw(rng) * (ci * mi).sqrt();
        sp.stiffness = Some(ci);
        sp.damping = Some(ni);
        (ci, ni)
    };
    let (c1, n1) = ground(m1, &mut p.machine.active_suspension);
    let (c2, n2) = ground(m2, &mut p.machine.reactive_suspension);
    p.machine.active_mass = Some(m1);
    p.machine.reactive_mass = Some(m2);
    p.drive.frequency = Some(f);
    p.machine.vibration_angle = Some(beta);
    // Response to F on m1 and -F on m2 (material: half of it, along beta, on m1).
    let solve = |w: f64| -> (Complex<f64>, Complex<f64>) {
        let m1e = m1 + 0.5 * m_t * sb * sb;
        let a11 = Complex::new(c + c1 - m1e * w * w, (n + n1) * w);
        let a22 = Complex::new(c + c2 - m2 * w * w, (n + n2) * w);
        let a12 = Complex::new(-c, -n * w);
        let det = a11 * a22 - a12 * a12;
        let x1 = (a22 + a12) / det;
        let x2 = (-a11 - a12) / det;
        (x1, x2)
    };
    let (x1, x2) = solve(omega);
    let (s1, s2) = solve(0.0);
    let a_s1 = (r.throw_number.draw(rng) * G * ct / (sb * omega * omega))
        .clamp(r.amplitude_limits[0], r.amplitude_limits[1]);
    let f_alt = a_s1 / x1.norm();
    drive(t, p, rng, omega, f_alt, (s1 - s2).re, (x1 - x2).norm());
    impulse(t, p, rng, m1, a_s1, omega);
    (m_t, sb * sb / m1)
}

/// The material (none, a lump or a bulk column), its contact, friction, drag and initial state.
fn draw_material(t: &RangeTable, p: &mut Params, rng: &mut ChaCha8Rng, m_t: f64, inv_tray: f64) {
    let mr = &t.material;
    if chance(rng, mr.p_empty) {
        return;
    }
    let mt = &mut p.material;
    mt.mass = Some(m_t);
    let lump = chance(rng, mr.p_lump);
    let layers = if lump {
        1
    } else {
        rng.gen_range(mr.layers[0]..=mr.layers[1])
    };
    mt.layers = Some(layers as f64);
    let f = p.drive.frequency.unwrap_or(50.0);
    if lump && chance(rng, mr.p_rigid) {
        mt.contact = Some(ContactKind::Rigid);
        mt.restitution = Some(if chance(rng, mr.p_plastic) {
            0.0
        } else {
            mr.restitution_rigid.draw(rng)
        });
    } else {
        mt.contact = Some(ContactKind::Compliant);
        if chance(rng, mr.p_damping_ratio) {
            mt.damping_ratio = Some(mr.damping_ratio.draw(rng));
        } else {
            mt.restitution = Some(mr.restitution_compliant.draw(rng));
        }
        let m_l = m_t / layers as f64;
        let m_eff = if lump {
            1.0 / (1.0 / m_l + inv_tray)
        } else {
            0.5 * m_l
        };
        let wc = 2.0 * std::f64::consts::PI * mr.contact_frequency_ratio.draw(rng) * f;
        let c = m_eff * wc * wc;
        mt.stiffness = Some(c);
        if !lump && chance(rng, mr.p_layer_stiffness) {
            mt.layer_stiffness = Some(c * mr.layer_stiffness_ratio.draw(rng));
        }
    }
    let fk = mr.friction_static.draw(rng);
    mt.friction.static_ = Some(fk);
    if !chance(rng, mr.p_sliding_default) {
        mt.friction.sliding = Some(fk * mr.sliding_ratio.draw(rng));
    }
    if chance(rng, mr.p_drag) {
        mt.drag = Some(m_t * mr.drag_per_mass.draw(rng));
    }
    let mut ini = InitialParams::default();
    if chance(rng, mr.p_drop) {
        ini.drop_height = Some(mr.drop_height.draw(rng));
        if chance(rng, mr.p_velocity_w) {
            ini.velocity_w = Some(mr.velocity_w.draw(rng));
        }
    }
    if chance(rng, mr.p_velocity_u) {
        ini.velocity_u = Some(mr.velocity_u.draw(rng));
    }
    p.initial = ini;
}

/// Size the drive of a dynamic machine for an alternating force `f_alt` (N) along the
/// vibration direction; `static_s` and `stroke` are the static compliance and the receptance
/// magnitude of the gap coordinate s (m/N), from which the nominal gap is set.
fn drive(
    t: &RangeTable,
    p: &mut Params,
    rng: &mut ChaCha8Rng,
    omega: f64,
    f_alt: f64,
    static_s: f64,
    stroke: f64,
) {
    let d = &t.drive;
    if !chance(rng, d.p_electromagnetic) {
        p.drive.kind = Some(DriveKind::Force);
        p.drive.force = Some(f_alt);
        return;
    }
    p.drive.kind = Some(DriveKind::Electromagnetic);
    let half_wave = chance(rng, d.p_half_wave);
    p.drive.supply = Some(if half_wave {
        Supply::HalfWave
    } else {
        Supply::Ac
    });
    let s = d.pole_area.draw(rng);
    let turns = d.turns.draw(rng).round();
    let r = d.resistance.draw(rng);
    let k = 1.0 / (MU0 * s);
    let c0 = 2.0 * r / (MU0 * s * turns * turns);
    // ac: Phi = Phi_a cos(wt/2): F = k Phi_a^2 (1 + cos wt) / 2, mean = alternating = f_alt.
    // half_wave (inductive): Phi = (b/w)(1 + sin wt): mean 1.5 k (b/w)^2, fundamental 2 k (b/w)^2.
    let mean = if half_wave { 0.75 * f_alt } else { f_alt };
    let gap = d.gap_margin.draw(rng) * (mean * static_s.abs() + f_alt * stroke);
    let b = if half_wave {
        (f_alt / (2.0 * k)).sqrt() * omega.hypot(c0 * gap)
    } else {
        (2.0 * f_alt / k).sqrt() * (0.5 * omega).hypot(c0 * gap)
    };
    p.drive.gap = Some(gap);
    if chance(rng, d.p_paper_form) {
        p.drive.b = Some(b);
        p.drive.c0 = Some(c0);
        p.drive.k = Some(k);
    } else {
        p.drive.voltage = Some(b * turns);
        p.drive.turns = Some(turns);
        p.drive.resistance = Some(r);
        p.drive.pole_area = Some(s);
    }
}

/// An optional impulse of the order of `m A omega` on the active mass `m`.
fn impulse(t: &RangeTable, p: &mut Params, rng: &mut ChaCha8Rng, m: f64, a: f64, omega: f64) {
    let r = &t.impulse;
    if !chance(rng, r.p_impulse) {
        return;
    }
    let sign = if rng.gen::<bool>() { 1.0 } else { -1.0 };
    p.impulse.impulse = Some(sign * r.strength.draw(rng) * m * a * omega);
    p.impulse.cycle = Some(rng.gen_range(r.cycle[0]..=r.cycle[1]) as f64);
    p.impulse.phase = Some(360.0 * rng.gen::<f64>());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_draw_inside_their_bounds() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for r in [Range::Uniform([1.0, 2.0]), Range::Log { log: [1e-3, 1e3] }] {
            let [lo, hi] = r.bounds();
            for _ in 0..1000 {
                let v = r.draw(&mut rng);
                assert!(lo <= v && v <= hi, "{v} outside {lo}..{hi}");
            }
        }
    }
}
