//! The reference ensemble's perturbation: every physical scalar of an [`Instance`] times
//! `1 + eps r` (r uniform in [-1, 1], eps = 2^-24 by default, the scale of f32 rounding), and an
//! initial-state [`Nudge`] of the same relative size, from a seeded RNG.
//!
//! Derived quantities are kept consistent: `omega = 2 pi f`, gravity from the perturbed
//! inclination, a linear suspension stays linear (both sides share a factor), sliding friction
//! stays <= static (both share a factor), a restitution stays in [0, 1].

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::model::{sin_cos_deg, Contact, Drive, Instance, Machine, Nudge, Suspension, G};

/// 2^-24: half an ulp of 1 in f32, the relative size of the ensemble's perturbations.
pub const F32_EPS: f64 = 1.0 / 16_777_216.0;

/// A factor `1 + eps r`, r uniform in [-1, 1].
fn factor(rng: &mut ChaCha8Rng, eps: f64) -> f64 {
    1.0 + eps * rng.gen_range(-1.0..=1.0)
}

fn scale(rng: &mut ChaCha8Rng, eps: f64, v: &mut f64) {
    *v *= factor(rng, eps);
}

fn suspension(rng: &mut ChaCha8Rng, eps: f64, s: &mut Suspension) {
    if s.is_bilinear() {
        scale(rng, eps, &mut s.c_pos);
        scale(rng, eps, &mut s.c_neg);
    } else {
        let k = factor(rng, eps);
        s.c_pos *= k;
        s.c_neg = s.c_pos;
    }
    scale(rng, eps, &mut s.n);
}

/// A rough amplitude scale of the tray, m: the kinematic amplitude, or 1 mm for a dynamic
/// machine (whose amplitude is an outcome).
fn amplitude_scale(inst: &Instance) -> f64 {
    match inst.machine {
        Machine::Kinematic { ax, ay, .. } if ax.hypot(ay) > 0.0 => ax.hypot(ay),
        _ => 1e-3,
    }
}

/// The instance with every physical scalar perturbed by a relative `eps` and a nudge of the
/// initial state of the same relative size (see the module doc).
pub fn perturb(inst: &Instance, rng: &mut ChaCha8Rng, eps: f64) -> Instance {
    let mut p = *inst;
    scale(rng, eps, &mut p.frequency);
    p.omega = 2.0 * std::f64::consts::PI * p.frequency;
    scale(rng, eps, &mut p.beta);
    scale(rng, eps, &mut p.theta);
    let (st, ct) = sin_cos_deg(p.theta.to_degrees());
    p.g_u = -G * st;
    p.g_w = -G * ct;
    match &mut p.machine {
        Machine::Kinematic { ax, ay, psi } => {
            for v in [ax, ay, psi] {
                scale(rng, eps, v);
            }
        }
        Machine::OneMass { m, x, y } => {
            scale(rng, eps, m);
            suspension(rng, eps, x);
            suspension(rng, eps, y);
        }
        Machine::TwoMass {
            m1,
            m2,
            c,
            n,
            c1,
            n1,
            c2,
            n2,
        } => {
            for v in [m1, m2, c, n, c1, n1, c2, n2] {
                scale(rng, eps, v);
            }
        }
    }
    match &mut p.drive {
        Drive::Kinematic => {}
        Drive::Force { f0 } => scale(rng, eps, f0),
        Drive::Electromagnetic {
            b, c0, k, delta, ..
        } => {
            for v in [b, c0, k, delta] {
                scale(rng, eps, v);
            }
        }
    }
    if let Some(imp) = &mut p.impulse {
        scale(rng, eps, &mut imp.j);
        scale(rng, eps, &mut imp.time);
    }
    if let Some(mat) = &mut p.material {
        scale(rng, eps, &mut mat.m_t);
        let k = factor(rng, eps);
        mat.f_static *= k;
        mat.f_sliding *= k;
        scale(rng, eps, &mut mat.kappa);
        match &mut mat.contact {
            Contact::Rigid { e } => *e = (*e * factor(rng, eps)).clamp(0.0, 1.0),
            Contact::Compliant {
                c_tray,
                d_tray,
                c_layer,
                d_layer,
                zeta,
            } => {
                for v in [c_tray, d_tray, c_layer, d_layer, zeta] {
                    scale(rng, eps, v);
                }
            }
        }
    }
    let ini = &mut p.initial;
    for v in [
        &mut ini.drop_height,
        &mut ini.velocity_u,
        &mut ini.velocity_w,
    ]
    .into_iter()
    .flatten()
    {
        scale(rng, eps, v);
    }
    let a = amplitude_scale(inst);
    let v = a * inst.omega;
    let mut off = |s: f64| eps * s * rng.gen_range(-1.0..=1.0);
    ini.nudge = Nudge {
        w: inst.initial.nudge.w + off(a),
        vw: inst.initial.nudge.vw + off(v),
        vu: inst.initial.nudge.vu + off(v),
        machine: inst.initial.nudge.machine + off(a),
    };
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    use crate::model::{Material, Suspension};

    fn one_mass() -> Instance {
        let s = Suspension {
            c_pos: 1e5,
            c_neg: 1e5,
            n: 10.0,
        };
        Instance {
            frequency: 50.0,
            omega: 2.0 * std::f64::consts::PI * 50.0,
            beta: 20f64.to_radians(),
            theta: 5f64.to_radians(),
            g_u: -G * 5f64.to_radians().sin(),
            g_w: -G * 5f64.to_radians().cos(),
            machine: Machine::OneMass { m: 1.0, x: s, y: s },
            drive: Drive::Force { f0: 10.0 },
            impulse: None,
            material: Some(Material {
                m_t: 0.25,
                layers: 1,
                contact: Contact::Rigid { e: 1.0 },
                f_static: 0.5,
                f_sliding: 0.5,
                kappa: 0.0,
            }),
            initial: Default::default(),
        }
    }

    #[test]
    fn perturbation_keeps_the_model_consistent_and_small() {
        let base = one_mass();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200 {
            let p = perturb(&base, &mut rng, F32_EPS);
            assert!((p.frequency / base.frequency - 1.0).abs() <= F32_EPS * 1.0001);
            assert_eq!(p.omega, 2.0 * std::f64::consts::PI * p.frequency);
            assert!((p.g_u - (-G * p.theta.sin())).abs() < 1e-15);
            let Machine::OneMass { x, y, .. } = p.machine else {
                panic!()
            };
            assert!(!x.is_bilinear() && !y.is_bilinear());
            let mat = p.material.unwrap();
            assert!(mat.f_sliding <= mat.f_static);
            let Contact::Rigid { e } = mat.contact else {
                panic!()
            };
            assert!((0.0..=1.0).contains(&e));
            let n = p.initial.nudge;
            assert!(n.w.abs() <= F32_EPS * 1e-3 && n.machine.abs() <= F32_EPS * 1e-3);
            assert!(n.vu.abs() <= F32_EPS * 1e-3 * base.omega);
        }
        // Reproducible from the seed.
        let a = perturb(&base, &mut ChaCha8Rng::seed_from_u64(3), F32_EPS);
        let b = perturb(&base, &mut ChaCha8Rng::seed_from_u64(3), F32_EPS);
        assert_eq!(a, b);
        assert_ne!(a, base);
    }
}
