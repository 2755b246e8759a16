//! From a derived [`Instance`] and its [`Timing`] to the f32 parameter block and the initial
//! state the shader starts from (MODEL.md section 3, "Initial state"), computed here in f64.

use super::layout::{acc, bit, slot, GpuParams, GpuState, EMPTY, FLAGS};
use super::shaders::{ContactCode, DriveCode, MachineCode};
use crate::model::{Contact, Drive, Instance, Machine, Supply};
use crate::sweep::Timing;

/// Marks closer than this many steps to a cycle start are on it (the shader's MERGE).
const MERGE: f64 = 1e-4;

/// The (machine, drive, contact) codes of an instance: pipelines are built per such key.
pub fn kinds(inst: &Instance) -> (MachineCode, DriveCode, ContactCode) {
    let m = match inst.machine {
        Machine::Kinematic { .. } => MachineCode::Kinematic,
        Machine::OneMass { .. } => MachineCode::OneMass,
        Machine::TwoMass { .. } => MachineCode::TwoMass,
    };
    let d = match inst.drive {
        Drive::Kinematic => DriveCode::Kinematic,
        Drive::Force { .. } => DriveCode::Force,
        Drive::Electromagnetic {
            supply: Supply::Ac, ..
        } => DriveCode::EmAc,
        Drive::Electromagnetic {
            supply: Supply::HalfWave,
            ..
        } => DriveCode::EmHalfWave,
    };
    let c = match inst.material.map(|m| m.contact) {
        None => ContactCode::None,
        Some(Contact::Compliant { .. }) => ContactCode::Compliant,
        Some(Contact::Rigid { .. }) => ContactCode::Rigid,
    };
    (m, d, c)
}

/// An estimate of how many grid points an instance must step through (as a share of its run),
/// for ordering the lanes of a dispatch: a lane of a SIMD group costs as much as its slowest
/// neighbour, and on a kinematic tray a lump in flight, or stuck on the tray, skips grid points
/// (see the shader's `flight_skip` and `pressed_skip`). From the forces needed to follow the tray
/// over one cycle: 0 for a lump that sticks throughout, 1/throw for one that lifts off (the
/// higher the throw, the longer its flights), 1 + the slipping share of the cycle for one that
/// slides without lifting off. Other machines (stepped throughout): 0.
pub fn work_key(inst: &Instance) -> f64 {
    let (Machine::Kinematic { ax, ay, psi }, Some(mat)) = (inst.machine, inst.material) else {
        return 0.0;
    };
    let om2 = (2.0 * std::f64::consts::PI * inst.frequency).powi(2);
    let throw = ay.abs() * om2 / inst.g_w.abs().max(1e-300);
    if !throw.is_finite() {
        return 0.0;
    }
    if throw >= 1.0 {
        return 1.0 / throw;
    }
    // Per unit mass: N = y'' - g_w, F* = x'' - g_u, x = ax sin(a), y = ay sin(a + psi).
    const PHASES: usize = 64;
    let slipping = (0..PHASES)
        .filter(|&k| {
            let a = std::f64::consts::TAU * k as f64 / PHASES as f64;
            let n = -ay * om2 * (a + psi).sin() - inst.g_w;
            let f = -ax * om2 * a.sin() - inst.g_u;
            mat.f_static * n < f.abs()
        })
        .count();
    if slipping == 0 {
        0.0
    } else {
        1.0 + slipping as f64 / PHASES as f64
    }
}

/// True when a one_mass suspension of the instance has a kink.
pub fn bilinear(inst: &Instance) -> bool {
    matches!(inst.machine, Machine::OneMass { x, y, .. } if x.is_bilinear() || y.is_bilinear())
}

/// A time as (cycle index, seconds into that cycle), snapped to the cycle start when within
/// MERGE steps of it.
fn mark(t: f64, f: f64, dt: f64) -> (u32, f32) {
    let period = 1.0 / f;
    // The shader's time_tol(): MERGE steps, at least a few f32 ulps of the cycle.
    let tol = (MERGE * dt).max(5e-7 * period);
    let mut k = (t * f).floor();
    let mut tau = t - k / f;
    if tau > period - tol {
        k += 1.0;
        tau = 0.0;
    }
    if tau < tol {
        tau = 0.0;
    }
    (k as u32, tau as f32)
}

/// The phases of a kinematic tray that a flight skipping grid points needs (`GpuParams::fly`):
/// x = a_x sin(2 pi f t), y = a_y sin(2 pi f t + psi).
fn fly_phases(ax: f64, ay: f64, psi: f64, sb: f64, cb: f64, f: f64, g_w: f64) -> [f32; 4] {
    use std::f64::consts::TAU;
    let frac = |x: f64| x - x.floor();
    // Maxima of y and of along = x cb + y sb = r sin(2 pi f t + chi), as cycle fractions (a
    // negative amplitude swaps maxima and minima).
    let ph_y = frac(0.25 - psi / TAU + if ay < 0.0 { 0.5 } else { 0.0 });
    let ra = ax * cb + ay * sb * psi.cos();
    let rb = ay * sb * psi.sin();
    let ph_d = frac(0.25 - rb.atan2(ra) / TAU);
    let r_d = ra.hypot(rb);
    // z'' = g_w + |a_y| omega^2 sin(.) > 0 within asin(1/throw) of y's maximum's quarter.
    let throw = ay.abs() * (TAU * f).powi(2) / g_w.abs().max(1e-300);
    let hw = if throw > 1.0 {
        0.25 - (1.0 / throw).asin() / TAU
    } else {
        -1.0
    };
    [ph_y as f32, ph_d as f32, r_d as f32, hw as f32]
}

/// The periodic response of a lump pressed on a kinematic tray (`GpuParams::qs`, `qs_n`).
/// Compliant contact (c, d): r'' + (d/m) r' + (c/m) r = g_w + omega^2 a_y sin(2 pi f t + psi),
/// r = w - y, solved for r = R0 + RS sin + RC cos; N = -c r - d r'. Rigid contact (None):
/// r = 0, N = m (y'' - g_w).
fn pressed_response(
    ay: f64,
    psi: f64,
    f: f64,
    g_w: f64,
    m: f64,
    contact: Option<(f64, f64)>,
) -> ([f32; 4], [f32; 4]) {
    use std::f64::consts::TAU;
    let om = TAU * f;
    let (pf, qf) = (om * om * ay * psi.cos(), om * om * ay * psi.sin());
    let (r0, rs, rc, ns, nc) = match contact {
        Some((c, d)) => {
            let (kappa, beta) = (c / m, d / m);
            let (a, b) = (kappa - om * om, beta * om);
            let det = a * a + b * b;
            let rs = (a * pf + b * qf) / det;
            let rc = (a * qf - b * pf) / det;
            (
                g_w / kappa,
                rs,
                rc,
                -c * rs + d * om * rc,
                -c * rc - d * om * rs,
            )
        }
        None => (0.0, 0.0, 0.0, -m * pf, -m * qf),
    };
    // R sin(x + phi) has its maximum at x = pi/2 - phi, phi = atan2(cos part, sin part).
    let frac = |x: f64| x - x.floor();
    let ph_r = frac(0.25 - rc.atan2(rs) / TAU);
    let ph_n = frac(0.25 - nc.atan2(ns) / TAU);
    (
        [r0 as f32, rs as f32, rc as f32, rs.hypot(rc) as f32],
        [ns as f32, nc as f32, ph_r as f32, ph_n as f32],
    )
}

/// The transient h'' + 2 sigma h' + kappa h = 0 of a pressed compliant contact as RK4 steps of
/// dt propagate it (`GpuParams::tr`): over n steps RK4 multiplies it by R(A dt)^n, with
/// R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24, which shares A's eigenvectors, so it is the exact
/// solution with the eigenvalue mu = -sigma + i omega_d's decay and turn replaced by those of
/// R(mu dt). Zero (not carried in closed form) unless underdamped and RK4-stable.
fn rk4_transient(kappa: f64, sigma: f64, dt: f64) -> [f32; 4] {
    rk4_transient_f64(kappa, sigma, dt).map(|x| x as f32)
}

fn rk4_transient_f64(kappa: f64, sigma: f64, dt: f64) -> [f64; 4] {
    // Written so that NaN parameters fall through to "not carried".
    if kappa.is_nan() || sigma.is_nan() || kappa <= 1.0001 * sigma * sigma {
        return [0.0; 4];
    }
    let wd = (kappa - sigma * sigma).sqrt();
    let mul = |(a, b): (f64, f64), (c, d): (f64, f64)| (a * c - b * d, a * d + b * c);
    let z = (-sigma * dt, wd * dt);
    // Horner: 1 + z (1 + z/2 (1 + z/3 (1 + z/4))).
    let mut r = (1.0, 0.0);
    for k in [4.0, 3.0, 2.0, 1.0] {
        let t = mul(z, r);
        r = (1.0 + t.0 / k, t.1 / k);
    }
    let rho = r.0.hypot(r.1);
    if rho.is_nan() || rho >= 1.0 {
        return [0.0; 4];
    }
    [rho.ln() / dt, r.1.atan2(r.0) / dt, sigma, wd]
}

/// Split an f64 into two f32 (hi + lo).
fn split(x: f64) -> (f32, f32) {
    let hi = x as f32;
    (hi, (x - hi as f64) as f32)
}

/// The parameter block of one instance.
pub fn params(inst: &Instance, timing: &Timing) -> GpuParams {
    let f = inst.frequency;
    let dt = timing.dt;
    let (sb, cb) = inst.sin_cos_beta();
    let steps = 1.0 / (f * dt);
    let cyc_int = steps.floor();
    let (fh, fl) = split(steps - cyc_int);
    let (settle_k, settle_tau) = mark(timing.t_settle, f, dt);
    let (end_k, end_tau) = mark(timing.t_end, f, dt);
    let mut p = GpuParams {
        dt: dt as f32,
        freq: f as f32,
        period: (1.0 / f) as f32,
        cyc_int: cyc_int as u32,
        cyc_frac_hi: fh,
        cyc_frac_lo: fl,
        period_max: timing.period_max.clamp(1, 64),
        settle_k,
        settle_tau,
        end_k,
        end_tau,
        sb: sb as f32,
        cb: cb as f32,
        g_u: inst.g_u as f32,
        g_w: inst.g_w as f32,
        chatter_t: dt as f32,
        mid_k: crate::metrics::mid_boundary(timing.t_settle, timing.t_end, f)
            .map_or(0, |n| n as u32),
        poincare_k: timing.poincare,
        ..GpuParams::default()
    };
    if let Some(imp) = inst.impulse {
        let (k, tau) = mark(imp.time, f, dt);
        p.imp_k = k;
        p.imp_tau = tau;
        p.imp_j = imp.j as f32;
        p.has_imp = 1;
    }
    let m_tray_inv;
    match inst.machine {
        Machine::Kinematic { ax, ay, psi } => {
            p.mach0 = [ax as f32, ay as f32, psi.sin() as f32, psi.cos() as f32];
            p.fly = fly_phases(ax, ay, psi, sb, cb, f, inst.g_w);
            m_tray_inv = [0.0; 3];
        }
        Machine::OneMass { m, x, y } => {
            p.mach0 = [m as f32, x.c_pos as f32, x.c_neg as f32, x.n as f32];
            p.mach1 = [y.c_pos as f32, y.c_neg as f32, y.n as f32, 0.0];
            m_tray_inv = [1.0 / m, 0.0, 1.0 / m];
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
            p.mach0 = [m1 as f32, m2 as f32, c as f32, n as f32];
            p.mach1 = [c1 as f32, n1 as f32, c2 as f32, n2 as f32];
            m_tray_inv = [cb * cb / m1, sb * cb / m1, sb * sb / m1];
        }
    }
    match inst.drive {
        Drive::Force { f0 } => p.drv = [f0 as f32, 0.0, 0.0, 0.0],
        Drive::Electromagnetic {
            b, c0, k, delta, ..
        } => p.drv = [b as f32, c0 as f32, k as f32, delta as f32],
        Drive::Kinematic => {}
    }
    if let Some(mat) = inst.material {
        p.layers = mat.layers as u32;
        p.m_t = mat.m_t as f32;
        p.m_l = mat.m_layer() as f32;
        p.f_k = mat.f_static as f32;
        p.f_s = mat.f_sliding as f32;
        p.kappa_l = (mat.kappa / mat.layers as f64) as f32;
        match mat.contact {
            Contact::Rigid { e } => {
                p.e = e as f32;
                if let Machine::Kinematic { ay, psi, .. } = inst.machine {
                    (p.qs, p.qs_n) = pressed_response(ay, psi, f, inst.g_w, mat.m_t, None);
                }
            }
            Contact::Compliant {
                c_tray,
                d_tray,
                c_layer,
                d_layer,
                ..
            } => {
                p.c_tray = c_tray as f32;
                p.d_tray = d_tray as f32;
                if let Machine::Kinematic { ay, psi, .. } = inst.machine {
                    (p.qs, p.qs_n) =
                        pressed_response(ay, psi, f, inst.g_w, mat.m_t, Some((c_tray, d_tray)));
                    p.tr = rk4_transient(c_tray / mat.m_t, 0.5 * d_tray / mat.m_t, dt);
                }
                p.c_layer = c_layer as f32;
                p.d_layer = d_layer as f32;
            }
        }
        let inv_mt = 1.0 / mat.m_t;
        p.w00 = (inv_mt + m_tray_inv[0]) as f32;
        p.w01 = m_tray_inv[1] as f32;
        p.w11 = (inv_mt + m_tray_inv[2]) as f32;
    }
    p
}

/// The state at t = 0: machine at its (loaded) static equilibrium, material resting on the
/// tray at its static compression and moving with it, or dropped from rest.
pub fn initial_state(inst: &Instance) -> GpuState {
    let mut s = GpuState::zeroed_state();
    let g_u = inst.g_u;
    let g_w = inst.g_w;
    let (sb, cb) = inst.sin_cos_beta();
    let omega = inst.omega;
    let dropped = inst.initial.drop_height;
    let m_t = inst.material.map_or(0.0, |m| m.m_t);
    let load = if dropped.is_none() { m_t } else { 0.0 };
    let y = &mut s.y;
    let (x0, y0, vx0, vy0) = match inst.machine {
        Machine::Kinematic { ax, ay, psi } => {
            (0.0, ay * psi.sin(), ax * omega, ay * omega * psi.cos())
        }
        Machine::OneMass { x, y: sy, .. } => {
            let x0 = x.displacement(load * g_u) + inst.initial.nudge.machine;
            let y0 = sy.displacement(load * g_w);
            y[slot::M] = x0 as f32;
            y[slot::M + 2] = y0 as f32;
            (x0, y0, 0.0, 0.0)
        }
        Machine::TwoMass { c, c1, c2, .. } => {
            // Static equilibrium along the vibration direction under the weight component.
            let wb = load * (g_u * cb + g_w * sb);
            let det = (c + c1) * (c + c2) - c * c;
            let (mut s1, s2) = if wb == 0.0 || det <= 0.0 {
                (0.0, 0.0)
            } else {
                ((c + c2) * wb / det, c * wb / det)
            };
            s1 += inst.initial.nudge.machine;
            y[slot::M] = s1 as f32;
            y[slot::M + 2] = s2 as f32;
            (s1 * cb, s1 * sb, 0.0, 0.0)
        }
    };
    // Flags and slots by name, found at compile time (per lane, a search costs).
    macro_rules! fl {
        ($name:literal) => {
            const { bit(FLAGS, $name) }
        };
    }
    s.flags = fl!("CYCLE_START");
    s.fric = 0;
    s.sigma = 1.0;
    s.kink_x = if x0 >= 0.0 { 1.0 } else { -1.0 };
    s.kink_y = if y0 >= 0.0 { 1.0 } else { -1.0 };
    s.i_next = 1;
    if let Some(mat) = inst.material {
        let k = mat.layers;
        let rigid = matches!(mat.contact, Contact::Rigid { .. });
        let (c_tray, c_layer) = match mat.contact {
            Contact::Compliant {
                c_tray, c_layer, ..
            } => (c_tray, c_layer),
            Contact::Rigid { .. } => (f64::INFINITY, f64::INFINITY),
        };
        let m_l = mat.m_layer();
        let nudge = inst.initial.nudge;
        let mut contact = false;
        let vu;
        match dropped {
            None => {
                vu = inst.initial.velocity_u.unwrap_or(vx0);
                // Relative positions: each contact compressed by the weight above it.
                let mut r = 0.0;
                for j in 0..k {
                    if !rigid {
                        let c = if j == 0 { c_tray } else { c_layer };
                        r -= (k - j) as f64 * m_l * (-g_w) / c;
                        s.phase[j] = 1;
                    }
                    y[slot::R + j] = (r + nudge.w) as f32;
                    y[slot::RV + j] = nudge.vw as f32;
                }
                contact = true;
                if rigid {
                    s.flags |= fl!("RIGID_CONTACT");
                }
            }
            Some(h) => {
                vu = inst.initial.velocity_u.unwrap_or(0.0);
                let vw = inst.initial.velocity_w.unwrap_or(0.0);
                for j in 0..k {
                    y[slot::R + j] = (h + nudge.w) as f32;
                    y[slot::RV + j] = (vw - vy0 + nudge.vw) as f32;
                    // Stacked layers touch at zero force; the bottom one is apart unless h = 0.
                    s.phase[j] = if j == 0 && h > 0.0 { 0 } else { 1 };
                }
                if h == 0.0 {
                    contact = true;
                    if rigid {
                        s.flags |= fl!("RIGID_CONTACT");
                    }
                }
            }
        }
        let vu = vu + nudge.vu;
        y[slot::VU] = vu as f32;
        if contact {
            s.flags |= fl!("NEED_SETTLE");
            if vu - vx0 == 0.0 {
                s.flags |= fl!("INIT_STUCK");
            }
        }
    }
    let _ = y0;
    s
}

impl GpuState {
    /// Zero state with every range empty and every running maximum at its floor.
    pub fn zeroed_state() -> GpuState {
        // The same for every lane: built once (it looks the accumulators up by name).
        static ZEROED: std::sync::OnceLock<GpuState> = std::sync::OnceLock::new();
        *ZEROED.get_or_init(|| {
            let mut s: GpuState = bytemuck::Zeroable::zeroed();
            for name in ["X", "Y", "S", "CX", "CY", "CD", "DA", "TD_X", "TD_Y"] {
                s.acc[acc(&format!("{name}_LO"))] = EMPTY;
                s.acc[acc(&format!("{name}_HI"))] = -EMPTY;
            }
            s.acc[const { acc("MAX_NEG_AY") }] = -EMPTY;
            s.acc[const { acc("MAX_LIFT") }] = -EMPTY;
            s.acc[const { acc("TD_AMP") }] = -1.0;
            s
        })
    }
}

#[cfg(test)]
mod tests {
    use super::{rk4_transient, rk4_transient_f64};

    /// The closed form with RK4's decay and turn reproduces RK4 steps of the transient (a
    /// compliant contact of 1 kHz, damping ratio 0.2155, the bench's step) after n steps, and
    /// differs from the exact solution by RK4's own error.
    #[test]
    fn rk4_transient_is_what_rk4_steps_give() {
        let (kappa, zeta, dt) = ((std::f64::consts::TAU * 1000.0).powi(2), 0.2155, 2e-5);
        let sigma = zeta * kappa.sqrt();
        let tr = rk4_transient_f64(kappa, sigma, dt);
        let (sg, wd) = (tr[2], tr[3]);
        let f = |y: [f64; 2]| [y[1], -kappa * y[0] - 2.0 * sigma * y[1]];
        let (h0, v0) = (1e-5, -0.3);
        let mut y = [h0, v0];
        for n in 1..=400 {
            let k1 = f(y);
            let k2 = f([y[0] + 0.5 * dt * k1[0], y[1] + 0.5 * dt * k1[1]]);
            let k3 = f([y[0] + 0.5 * dt * k2[0], y[1] + 0.5 * dt * k2[1]]);
            let k4 = f([y[0] + dt * k3[0], y[1] + dt * k3[1]]);
            for i in 0..2 {
                y[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            let t = n as f64 * dt;
            let form = |decay: f64, turn: f64| {
                let (ex, c, s) = ((decay * t).exp(), (turn * t).cos(), (turn * t).sin());
                [
                    ex * (h0 * c + (v0 + sg * h0) / wd * s),
                    ex * (v0 * c - (sg * v0 + kappa * h0) / wd * s),
                ]
            };
            let rk = form(tr[0], tr[1]);
            let exact = form(-sigma, wd);
            // Scale: the transient's size then (its energy never grows).
            let size = transient_size(y, kappa).max(1e-300);
            // f64 rounding over n steps, on the scale of the transient then.
            let tol = 1e-11 * size;
            assert!(
                (rk[0] - y[0]).abs() * kappa.sqrt() <= tol && (rk[1] - y[1]).abs() <= tol,
                "step {n}: closed form {rk:?}, RK4 {y:?}"
            );
            if n == 100 {
                // The exact solution is off by RK4's error, ~ n (omega dt)^5 / 120 relative.
                let off = (exact[1] - y[1]).abs() / size;
                assert!(
                    off > 1e-6 && off < 1e-3,
                    "exact vs RK4 after 100 steps: {off:e}"
                );
            }
        }
    }

    fn transient_size(y: [f64; 2], kappa: f64) -> f64 {
        (y[1] * y[1] + kappa * y[0] * y[0]).sqrt()
    }

    #[test]
    fn overdamped_or_unstable_transients_are_not_carried() {
        let kappa = 1e6;
        assert_eq!(rk4_transient(kappa, 1.0001 * kappa.sqrt(), 1e-5), [0.0; 4]);
        // omega dt = 3: beyond RK4's stability on the imaginary axis (2.83).
        assert_eq!(rk4_transient(kappa, 1.0, 3e-3), [0.0; 4]);
        assert!(rk4_transient(kappa, 100.0, 1e-5)[3] > 0.0);
    }
}
