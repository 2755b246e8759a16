//! From the f32 accumulators an instance left in its state to a [`Metrics`] row, in f64, with
//! the same definitions (and the same NaN where a metric does not apply) as the reference's
//! window finish (MODEL.md section 4); regime and direction via [`crate::metrics`].

use super::layout::{acc, bit, quad, GpuState, STATUS};
use crate::metrics::{finish, FirstHalf, Metrics, WindowSums};
use crate::model::{Drive, Instance, Machine};
use crate::sweep::Timing;

/// Relative rounding of the f32 energies, the residual's floor for a window without power
/// flow (a flight that lasts the window, where dE is rounding alone): measured up to 1.3e-7
/// of the energies on bench.toml's flights (f32's unit roundoff is 6e-8), so that residual
/// stays below 1e-3 (the reference's: 1e-7 and 1e-6).
const ENERGY_ROUNDING: f64 = 1e-3;

/// The Poincare samples a lane kept (`run.poincare`): its last K points, oldest first, from
/// the ring slots n % K where the shader wrote point n (none for a stopped instance).
pub fn poincare_samples(
    inst: &Instance,
    timing: &Timing,
    s: &GpuState,
    m: &Metrics,
    words: &[f32],
) -> Vec<crate::metrics::PoincarePoint> {
    let k = timing.poincare as u64;
    if k == 0 || m.stopped() || words.len() < 5 * k as usize {
        return Vec::new();
    }
    let n = s.n_points as u64;
    let lump = inst.material.is_some();
    (n.saturating_sub(k)..n)
        .map(|j| {
            let w = &words[5 * (j % k) as usize..][..5];
            let or_nan = |v: f32| if lump { v as f64 } else { f64::NAN };
            crate::metrics::PoincarePoint {
                cycle: w[0] as u64,
                gap: or_nan(w[1]),
                slip: or_nan(w[2]),
                machine: w[3] as f64,
                machine_velocity: w[4] as f64,
            }
        })
        .collect()
}

/// The window's first half from the snapshot the shader took at the mid boundary (None when
/// it took none).
fn first_half(inst: &Instance, timing: &Timing, s: &GpuState) -> Option<FirstHalf> {
    // Slots by name, found at compile time.
    macro_rules! a {
        ($name:literal) => {
            s.acc[const { acc($name) }] as f64
        };
    }
    let n = crate::metrics::mid_boundary(timing.t_settle, timing.t_end, inst.frequency)?;
    if inst.material.is_none() || a!("NC_MID") < 1.0 {
        return None;
    }
    Some(FirstHalf {
        t: n as f64 / inst.frequency - timing.t_settle,
        du: (a!("UM_HI") - a!("U0_HI")) + (a!("UM_LO") - a!("U0_LO")),
        n_cycles: a!("NC_MID") as u64,
        sum_x: a!("SX_MID"),
        sum_y: a!("SY_MID"),
    })
}

/// The metrics of one instance: its state, its lag differences and its impact marks (the
/// impacts counted at the window's first cycle boundaries) from the ring buffer.
pub fn metrics(
    inst: &Instance,
    timing: &Timing,
    s: &GpuState,
    max_diff: &[f32],
    marks: &[f32],
) -> Metrics {
    // Status bits and accumulator slots by name, found at compile time (a search by name per
    // row took a third of a short run's finish).
    macro_rules! st {
        ($name:literal) => {
            s.status & const { bit(STATUS, $name) } != 0
        };
    }
    macro_rules! a {
        ($name:literal) => {
            s.acc[const { acc($name) }] as f64
        };
    }
    if st!("GAP_CLOSED") || st!("NONFINITE") || st!("PAINLEVE") || !st!("DONE") {
        // The clock stays where the lane halted: at the start of the trial that stopped it.
        let t = s.cyc as f64 / inst.frequency + s.tau as f64;
        let mut m = Metrics::stopped_at(t, |m| {
            m.gap_closed = st!("GAP_CLOSED");
            m.painleve = st!("PAINLEVE");
            // An instance that did not finish is reported as nonfinite (it cannot be trusted).
            m.nonfinite = st!("NONFINITE") || !st!("DONE");
        });
        m.unresolved_contact = timing.unresolved;
        return m;
    }
    let qw = |q: usize| s.acc[const { acc("QW") } + q] as f64;
    let has_material = inst.material.is_some();
    let em = matches!(inst.drive, Drive::Electromagnetic { .. });
    let lags = (timing.period_max as usize).min(max_diff.len() / 3);
    let sums = WindowSums {
        t_w: timing.t_end - timing.t_settle,
        x: (a!("X_LO"), a!("X_HI")),
        y: (a!("Y_LO"), a!("Y_HI")),
        stroke: if matches!(inst.machine, Machine::TwoMass { .. }) {
            (a!("S_LO"), a!("S_HI"))
        } else {
            (f64::NAN, f64::NAN)
        },
        n_cycles: s.n_cycles as u64,
        sum_x: a!("SUM_X"),
        sum_y: a!("SUM_Y"),
        sum_dir: a!("SUM_DIR"),
        dir_amp: (a!("DA_LO"), a!("DA_HI")),
        max_neg_ay: a!("MAX_NEG_AY"),
        max_lift: a!("MAX_LIFT"),
        peak_n: a!("PEAK_N"),
        phi_max: if em { a!("PHI_MAX") } else { 0.0 },
        t_flight: a!("FL_W"),
        t_slide: a!("SL_W"),
        t_stick: a!("ST_W"),
        impacts: s.impacts as u64,
        impact_marks: marks[..marks
            .len()
            .min(s.n_points as usize)
            .min(timing.period_max.clamp(1, 64) as usize + 1)]
            .iter()
            .map(|&c| c as u64)
            .collect(),
        impacts_last: a!("IMP_LAST") as u64,
        // u is kept relative to the cycle start and summed in two floats.
        du: if has_material {
            (a!("UE_HI") - a!("U0_HI")) + (a!("UE_LO") - a!("U0_LO"))
        } else {
            f64::NAN
        },
        q_drive: qw(quad::DRIVE),
        q_damping: qw(quad::DAMPING),
        q_friction: qw(quad::FRICTION),
        q_contact: qw(quad::CONTACT),
        q_drag: qw(quad::DRAG),
        q_electrical: qw(quad::ELECTRICAL),
        q_copper: qw(quad::COPPER),
        q_drive_abs: qw(quad::DRIVE_ABS),
        impact_friction: a!("IMP_FRIC"),
        impact_contact: a!("IMP_CONT"),
        impact_drive: a!("IMP_DRIVE"),
        impulse_work: a!("IMPULSE_WORK"),
        energy_rounding: ENERGY_ROUNDING,
        e_start: a!("E_START"),
        e_end: a!("E_END"),
        wm_start: a!("WM_START"),
        wm_end: a!("WM_END"),
        n_points: s.n_points as u64,
        max_diff: (0..lags)
            .map(|p| [0, 1, 2].map(|k| max_diff[3 * p + k] as f64))
            .collect(),
        first_half: first_half(inst, timing, s),
    };
    let mut m = finish(inst, &sums);
    m.unresolved_contact = timing.unresolved;
    m
}
