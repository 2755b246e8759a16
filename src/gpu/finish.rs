//! From the f32 accumulators an instance left in its state to a [`Metrics`] row, in f64, with
//! the same definitions (and the same NaN where a metric does not apply) as the reference's
//! window finish (MODEL.md section 4); regime and direction via [`crate::metrics`].

use super::layout::{acc, bit, quad, GpuState, EMPTY, STATUS};
use crate::metrics::{classify_direction, classify_regime, Metrics};
use crate::model::{Drive, Instance, Machine};
use crate::sweep::Timing;

fn half(lo: f32, hi: f32) -> f64 {
    if hi >= lo && lo < EMPTY {
        0.5 * (hi as f64 - lo as f64)
    } else {
        f64::NAN
    }
}

/// The period from the per-lag largest differences of the Poincare points.
fn period(max_diff: &[f32], n_points: u32, period_max: u32, scale: [f64; 3]) -> u32 {
    let cycles = n_points.saturating_sub(1) as u64;
    for p in 1..=period_max as usize {
        if cycles < 2 * p as u64 + 1 || 3 * p > max_diff.len() {
            break;
        }
        let d = &max_diff[3 * (p - 1)..3 * p];
        if (0..3).all(|k| (d[k] as f64) <= 1e-4 * scale[k]) {
            return p as u32;
        }
    }
    0
}

/// The metrics of one instance.
pub fn metrics(inst: &Instance, timing: &Timing, s: &GpuState, max_diff: &[f32]) -> Metrics {
    let st = |name: &str| s.status & bit(STATUS, name) != 0;
    let mut m = Metrics::nan();
    m.unresolved_contact = timing.unresolved;
    if st("GAP_CLOSED") || st("NONFINITE") || st("PAINLEVE") || !st("DONE") {
        m.gap_closed = st("GAP_CLOSED");
        m.painleve = st("PAINLEVE");
        // An instance that did not finish is reported as nonfinite (it cannot be trusted).
        m.nonfinite = st("NONFINITE") || !st("DONE");
        return m;
    }
    let a = |name: &str| s.acc[acc(name)] as f64;
    let qw = |q: usize| s.acc[acc("QW") + q] as f64;
    let tw = timing.t_end - timing.t_settle;
    let omega = inst.omega;
    let g_n = -inst.g_w;
    m.amp_x = half(s.acc[acc("X_LO")], s.acc[acc("X_HI")]);
    m.amp_y = half(s.acc[acc("Y_LO")], s.acc[acc("Y_HI")]);
    let kinematic = matches!(inst.machine, Machine::Kinematic { .. });
    if let Machine::TwoMass { .. } = inst.machine {
        m.amp_s = half(s.acc[acc("S_LO")], s.acc[acc("S_HI")]);
    }
    let a_ref = m.amp_x.max(m.amp_y);
    if s.n_cycles > 0 {
        let n = s.n_cycles as f64;
        m.amp_x_cycle = a("SUM_X") / n;
        m.amp_y_cycle = a("SUM_Y") / n;
        let mean = a("SUM_DIR") / n;
        m.amp_spread = if mean > 0.0 {
            (a("DA_HI") - a("DA_LO")) / mean
        } else {
            0.0
        };
    }
    m.throw_number = m.amp_y * omega * omega / g_n;
    m.accel_number = a("MAX_NEG_AY") / g_n;
    let em = matches!(inst.drive, Drive::Electromagnetic { .. });
    let phi_max = if em { a("PHI_MAX") } else { 0.0 };
    m.period = period(
        max_diff,
        s.n_points,
        timing.period_max,
        [a_ref, a_ref * omega, phi_max],
    );

    let drive = qw(quad::DRIVE) / tw + (a("IMP_DRIVE") + a("IMPULSE_WORK")) / tw;
    m.drive_power = drive;
    let damping = if kinematic {
        f64::NAN
    } else {
        qw(quad::DAMPING) / tw
    };
    m.damping_loss = damping;
    let d_e = (a("E_END") - a("E_START")) / tw;
    let mut losses = if damping.is_nan() { 0.0 } else { damping };
    let mut abs_terms = losses.abs() + d_e.abs();
    if let Some(mat) = inst.material {
        let du = (a("UE_HI") - a("U0_HI")) + (a("UE_LO") - a("U0_LO"));
        m.transport_speed = du / tw;
        m.speed_ratio = if m.amp_x > 0.0 && m.amp_x >= 1e-9 * a_ref {
            m.transport_speed / (m.amp_x * omega)
        } else {
            f64::NAN
        };
        m.flight = a("FL_W") / tw;
        m.slide = a("SL_W") / tw;
        m.stick = a("ST_W") / tw;
        m.impacts_per_cycle = s.impacts as f64 / (tw * inst.frequency);
        m.max_flight_height = a("MAX_LIFT");
        m.peak_load_ratio = a("PEAK_N") / (mat.m_t * g_n);
        m.friction_loss = qw(quad::FRICTION) / tw + a("IMP_FRIC") / tw;
        m.contact_loss = qw(quad::CONTACT) / tw + a("IMP_CONT") / tw;
        m.drag_loss = qw(quad::DRAG) / tw;
        m.lift_power = -mat.m_t * inst.g_u * m.transport_speed;
        for v in [m.friction_loss, m.contact_loss, m.drag_loss, m.lift_power] {
            losses += v;
            abs_terms += v.abs();
        }
        m.regime = classify_regime(m.flight, m.slide, m.period);
        m.direction = classify_direction(m.transport_speed, a_ref * omega);
    }
    let scale = drive.abs().max(abs_terms);
    let mut residual = if scale > 0.0 {
        (drive - losses - d_e) / scale
    } else {
        0.0
    };
    if em {
        m.electrical_power = qw(quad::ELECTRICAL) / tw;
        m.copper_loss = qw(quad::COPPER) / tw;
        let d_wm = (a("WM_END") - a("WM_START")) / tw;
        let fs = qw(quad::DRIVE) / tw;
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
