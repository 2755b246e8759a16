//! What `check` compares, column by column: the rule and tolerance of every metric column
//! (one table, [`rule`]), point by point for robust instances and against an ensemble's range
//! for sensitive ones. The tolerances, and why each is what it is:
//!
//! - `transport_speed`, and an ensemble's `transport_speed_min` and `_max`: `max(2 % of the
//!   reference, 0.5 mm/s)`.
//! - `speed_ratio`: the speed's tolerance over `amp_x omega`, plus 1 % (the amplitude's).
//! - amplitudes (`amp_x`, `amp_y`, `amp_s`, `amp_x_cycle`, `amp_y_cycle`) and
//!   `max_flight_height`: 1 % of the value, taken of at least `1e-3 A_ref` (a component that
//!   is practically zero, or a lump pressed a few micrometres into its contact).
//! - `throw_number`, `accel_number`: 1 % and 2 %, of at least `1e-3 A_ref omega^2 / (g cos
//!   theta)`: the throw number is amp_y scaled; the peak acceleration of a machine with
//!   dynamics also carries the contact force's peak, sampled at the steps.
//! - `amp_spread`: 0.01 absolute plus 5 %: a period-1 state's spread is rounding (1e-6); a
//!   non-zero spread is a difference of per-cycle amplitudes that each agree within 1 %.
//! - phase fractions (`flight`, `slide`, `stick`): 0.005 absolute, half a percent of the
//!   window: each is a sum of intervals between located events, whose times f32 puts within
//!   ~1e-5 of a cycle; a robust instance's fractions agree far inside it.
//! - `impacts_per_cycle`: one impact over the window's whole cycles, or 2 %, whichever is
//!   larger: both backends count by one rule (MODEL.md section 4), but a touchdown whose speed
//!   lies within rounding of the threshold may count on one side only.
//! - `peak_load_ratio`: 2 % of the value, at least 0.02 (2 % of the weight), plus what the
//!   tray's normal acceleration changes in two steps, `2 amp_y omega^3 dt / (g cos theta)`: a
//!   rigid lump's contact force jumps at a landing and then follows the tray's acceleration,
//!   and one backend takes the peak at the landing, the other at the next grid point (on
//!   default.toml the differences reach one step's change, 0.18 of the weight at 84 Hz).
//! - powers (`drive_power` and the losses, electrical too): 2 % of the value, plus `1e-4 P_ref`
//!   with `P_ref = M (A_ref omega)^2 omega` (M the moving mass: material and machine): a net
//!   power is a small difference of a gross flow of order P_ref, which f32 sums to about
//!   1e-6 of it, so a net power near zero (a stuck lump) is compared on that scale.
//! - `lift_power` (= m_t g sin(theta) transport_speed): the speed's tolerance times m_t g sin.
//! - `energy_residual`: 1e-3 absolute, the f32 backend's floor (the reference's is far below).
//! - `stop_time` (instances that stopped): three steps.
//! - `lyapunov` (1/s): 10 % of the reference plus 0.05 f (0.05 per cycle), 50 % where the
//!   reference has impacts: the f32 backend's twin starts at 1e-4 rather than 1e-7 (which
//!   the reference shows to change nothing) and rounds its state at 2^-24 per step, a finite
//!   window's estimate carries a bounded O(1/T) term, and where the material chatters the
//!   exponent is dominated by its finite-time convergence, which the GPU ends a step early
//!   (MODEL.md section 3): the period-8 chatter of a bouncing lump gave -43 and -63 1/s.
//!   Either way the sign agrees wherever |lyapunov| > 0.1 f; a merged cycle counts the same
//!   ln(1e-16/1e-7) on both. Chaotic instances are sensitive, judged on their range only.
//! - `period`, `regime` (`unsettled` included), `direction`, the flags and an ensemble's
//!   `sensitive`: equal.
//! - basins (`[basins] states = N`): `attractors` equal; `basin_share` within one state plus
//!   three standard errors of the difference of two independent samples of N states,
//!   `1/N + 3 sqrt(2 p (1 - p) / N)` ([`share_tolerance`]): both backends start from the same
//!   draws, but a member whose transient chatters is sensitive to rounding, and near a basin
//!   boundary the f32 members may land as if drawn afresh; a closer agreement than the share's
//!   own sampling error would not mean more. `basin_speed` with the speed's tolerance, where
//!   the reference's largest basin leads the next by more than that share tolerance (else
//!   either could be the largest, and the speed is left out).
//!
//! NaN: both NaN is equal, one NaN is a mismatch. Where either side stopped only the flags
//! (and, both stopped, `stop_time`) are compared. `speed_ratio` is left out where the
//! reference's amp_x is below the amplitude floor (1e-3 A_ref): there amp_x is compared as
//! zero, and the ratio divides by rounding (NaN below 1e-9 A_ref on one side, finite on the
//! other: a vertical machine whose vibration angle is perturbed by 2^-24).
//!
//! Sensitive instances (their ensemble disagrees) are judged against the ensemble's range on
//! the headline quantities only ([`RANGE_COLUMNS`]: transport speed, amplitudes, regime,
//! period, flags): a chaotic run drawn from the members' own spread lands outside the range of
//! n of them with probability 2/(n+1) per quantity, so every further column is another chance
//! to miss. Checked on every column, the reference itself (`check --calibrate --step-noise
//! 6e-8`) lands inside for 8 of two_mass.toml's 12 sensitive instances, below the 90 %.

use crate::metrics::{Cell, Metrics, METRIC_COLUMNS};
use crate::model::{Instance, Machine};
use crate::sweep::Timing;

use super::{Mismatch, Tolerances};

/// The columns a sensitive instance is judged on against its ensemble's range (with the
/// flags); see the module doc.
pub const RANGE_COLUMNS: &[&str] = &[
    "transport_speed",
    "amp_x",
    "amp_y",
    "amp_s",
    "regime",
    "period",
];

/// How one column is compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rule {
    /// `transport_speed`.
    Speed,
    /// `speed_ratio`.
    SpeedRatio,
    /// An amplitude or height.
    Amp,
    /// A dimensionless multiple of the normal amplitude, with its relative tolerance in %.
    Throw(u8),
    /// `amp_spread`.
    Spread,
    /// A time fraction of the window.
    Fraction,
    /// `impacts_per_cycle`.
    Impacts,
    /// `peak_load_ratio`.
    Load,
    /// A power (W).
    Power,
    /// `lift_power`.
    Lift,
    /// `energy_residual`.
    Residual,
    /// `stop_time`.
    StopTime,
    /// `basin_share`.
    Share,
    /// `lyapunov`.
    Lyapunov,
    /// A count, category or flag: equal.
    Equal,
}

/// The rule of a metric column (None for a name that is not a column).
pub fn rule(name: &str) -> Option<Rule> {
    use Rule::*;
    Some(match name {
        "transport_speed" | "transport_speed_min" | "transport_speed_max" | "basin_speed" => Speed,
        "basin_share" => Share,
        "speed_ratio" => SpeedRatio,
        "amp_x" | "amp_y" | "amp_s" | "amp_x_cycle" | "amp_y_cycle" | "max_flight_height" => Amp,
        "throw_number" => Throw(1),
        "accel_number" => Throw(2),
        "amp_spread" => Spread,
        "flight" | "slide" | "stick" => Fraction,
        "impacts_per_cycle" => Impacts,
        "peak_load_ratio" => Load,
        "drive_power" | "damping_loss" | "friction_loss" | "contact_loss" | "drag_loss"
        | "electrical_power" | "copper_loss" => Power,
        "lift_power" => Lift,
        "energy_residual" => Residual,
        "stop_time" => StopTime,
        "lyapunov" => Lyapunov,
        "period" | "regime" | "direction" | "gap_closed" | "nonfinite" | "unresolved_contact"
        | "painleve" | "sensitive" | "attractors" => Equal,
        _ => return None,
    })
}

/// What the tolerances of one instance scale with (from its parameters, not its results).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RowScales {
    /// The step, s.
    pub dt: f64,
    /// Whole cycles in the measurement window.
    pub window_cycles: f64,
    /// 2 pi f.
    pub omega: f64,
    /// g cos(theta).
    pub g_n: f64,
    /// The moving mass: material and machine (kinematic: the material), kg.
    pub mass: f64,
    /// m_t g sin(theta), N: lift_power per transport speed.
    pub lift_force: f64,
}

impl RowScales {
    /// The scales of an instance.
    pub fn of(inst: &Instance, timing: &Timing) -> RowScales {
        let m_t = inst.material.map_or(0.0, |m| m.m_t);
        let machine = match inst.machine {
            Machine::Kinematic { .. } => 0.0,
            Machine::OneMass { m, .. } => m,
            Machine::TwoMass { m1, m2, .. } => m1 + m2,
        };
        RowScales {
            dt: timing.dt,
            window_cycles: ((timing.t_end - timing.t_settle) * inst.frequency)
                .floor()
                .max(1.0),
            omega: inst.omega,
            g_n: -inst.g_w,
            mass: m_t + machine,
            lift_force: -m_t * inst.g_u,
        }
    }
}

fn a_ref(m: &Metrics) -> f64 {
    let a = m.amp_x.max(m.amp_y);
    if a.is_finite() {
        a
    } else {
        0.0
    }
}

/// The allowed |difference| of a real column around the value `v`, the reference row `r`
/// giving the scales.
fn tolerance(rule: Rule, v: f64, r: &Metrics, tol: &Tolerances, sc: &RowScales) -> f64 {
    let a = a_ref(r);
    let finite = |x: f64| if x.is_finite() { x } else { 0.0 };
    match rule {
        Rule::Speed => tol.speed(v),
        Rule::SpeedRatio => {
            let scale = finite(r.amp_x) * sc.omega;
            if scale > 0.0 {
                tol.speed(finite(r.transport_speed)) / scale + tol.amp_rel * v.abs()
            } else {
                f64::INFINITY
            }
        }
        Rule::Amp => tol.amp(v, a),
        Rule::Throw(pct) => {
            0.01 * pct as f64
                * v.abs()
                    .max(tol.amp_floor * a * sc.omega * sc.omega / sc.g_n)
        }
        Rule::Spread => 0.01 + 0.05 * v.abs(),
        Rule::Fraction => 0.005,
        Rule::Impacts => (1.0 / sc.window_cycles).max(0.02 * v.abs()),
        Rule::Load => {
            let jerk = finite(r.amp_y) * sc.omega.powi(3) / sc.g_n;
            (0.02 * v.abs()).max(0.02) + 2.0 * jerk * sc.dt
        }
        Rule::Power => {
            let p_ref = sc.mass * (a * sc.omega).powi(2) * sc.omega;
            0.02 * v.abs() + 1e-4 * p_ref
        }
        Rule::Lift => sc.lift_force.abs() * tol.speed(finite(r.transport_speed)),
        Rule::Residual => 1e-3,
        Rule::StopTime => 3.0 * sc.dt,
        Rule::Share => share_tolerance(v, basin_states(r)),
        Rule::Lyapunov => {
            let rel = if r.impacts_per_cycle > 0.0 { 0.5 } else { 0.1 };
            rel * v.abs() + 0.05 * sc.omega / std::f64::consts::TAU
        }
        Rule::Equal => 0.0,
    }
}

/// The random initial states of a row's basins (0 without).
fn basin_states(r: &Metrics) -> u32 {
    r.attractor_list.iter().map(|a| a.states).sum()
}

/// How far two backends' shares of a basin around `p` of `n` states may differ: one state
/// plus three standard errors of the difference of two independent samples (module doc).
pub fn share_tolerance(p: f64, n: u32) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let n = n as f64;
    let p = p.clamp(0.0, 1.0);
    1.0 / n + 3.0 * (2.0 * p * (1.0 - p) / n).sqrt()
}

/// Whether the reference's largest basin leads the next one by more than the share's
/// tolerance (so that `basin_speed` names one attractor on both backends).
fn largest_basin_is_clear(r: &Metrics) -> bool {
    let n = basin_states(r);
    let live: Vec<f64> = r
        .attractor_list
        .iter()
        .filter(|a| crate::analysis::basins::is_attractor(a))
        .map(|a| a.share)
        .collect();
    match live[..] {
        [] => true,
        [_] => true,
        [a, b, ..] => a - b > share_tolerance(a, n),
    }
}

fn g(x: f64) -> String {
    format!("{x:.6e}")
}

fn cell_text(c: &Cell) -> String {
    match c {
        Cell::Real(v) => g(*v),
        Cell::Int(v) => v.to_string(),
        Cell::Flag(f) => u8::from(*f).to_string(),
        Cell::Text(t) => t.unwrap_or("NaN").to_string(),
    }
}

/// The four flags, in a fixed order.
fn flags(m: &Metrics) -> [bool; 4] {
    [m.gap_closed, m.nonfinite, m.painleve, m.unresolved_contact]
}

fn flags_str(m: &Metrics) -> String {
    let names = ["gap_closed", "nonfinite", "painleve", "unresolved_contact"];
    let set: Vec<&str> = names
        .iter()
        .zip(flags(m))
        .filter(|(_, f)| *f)
        .map(|(n, _)| *n)
        .collect();
    if set.is_empty() {
        "none".to_string()
    } else {
        set.join("+")
    }
}

/// Whether a column takes part when either row stopped: the flags, and `stop_time` when both
/// stopped.
fn compared_when_stopped(name: &str, both: bool) -> bool {
    name == "stop_time" && both
}

fn is_flag(name: &str) -> bool {
    matches!(
        name,
        "gap_closed" | "nonfinite" | "painleve" | "unresolved_contact"
    )
}

/// Point-by-point mismatches of `a` against the reference `r` (see the module doc).
pub fn point_mismatches(
    a: &Metrics,
    r: &Metrics,
    tol: &Tolerances,
    sc: &RowScales,
) -> Vec<Mismatch> {
    let mut out = Vec::new();
    if flags(a) != flags(r) {
        out.push(Mismatch {
            metric: "flags",
            gpu: flags_str(a),
            reference: flags_str(r),
            allowed: "equal".into(),
        });
    }
    let stopped = a.stopped() || r.stopped();
    let both = a.stopped() && r.stopped();
    let (ca, cr) = (a.cells(), r.cells());
    for (k, &(name, _, _)) in METRIC_COLUMNS.iter().enumerate() {
        if is_flag(name) || (stopped && !compared_when_stopped(name, both)) {
            continue;
        }
        let rule = rule(name).unwrap_or(Rule::Equal);
        // amp_x NaN or below the floor: the ratio divides by rounding.
        let amp_x_resolved = r.amp_x >= tol.amp_floor * a_ref(r);
        if rule == Rule::SpeedRatio && !amp_x_resolved {
            continue;
        }
        if name == "basin_speed" && !largest_basin_is_clear(r) {
            continue;
        }
        let ok = match (ca[k], cr[k]) {
            (Cell::Real(x), Cell::Real(y)) => match (x.is_nan(), y.is_nan()) {
                (true, true) => true,
                (false, false) => (x - y).abs() <= tolerance(rule, y, r, tol, sc),
                _ => false,
            },
            (x, y) => x == y,
        };
        if !ok {
            let allowed = match cr[k] {
                Cell::Real(y) => format!("+-{}", g(tolerance(rule, y, r, tol, sc))),
                _ => "equal".into(),
            };
            out.push(Mismatch {
                metric: name,
                gpu: cell_text(&ca[k]),
                reference: cell_text(&cr[k]),
                allowed,
            });
        }
    }
    out
}

/// Mismatches of `a` against the range of an ensemble (the ensemble's values, each widened by
/// its tolerance; counts, categories and flags must equal one member's).
pub fn range_mismatches(
    a: &Metrics,
    members: &[Metrics],
    tol: &Tolerances,
    sc: &RowScales,
) -> Vec<Mismatch> {
    let mut out = Vec::new();
    let joined = |v: Vec<String>| {
        let mut v = v;
        v.sort();
        v.dedup();
        v.join(" | ")
    };
    if !members.iter().any(|m| flags(m) == flags(a)) {
        out.push(Mismatch {
            metric: "flags",
            gpu: flags_str(a),
            reference: joined(members.iter().map(flags_str).collect()),
            allowed: "one of the ensemble's".into(),
        });
    }
    let running: Vec<&Metrics> = members.iter().filter(|m| !m.stopped()).collect();
    if a.stopped() || running.is_empty() {
        return out;
    }
    let r0 = running[0];
    let ca = a.cells();
    let cm: Vec<Vec<Cell>> = running.iter().map(|m| m.cells()).collect();
    for (k, &(name, _, _)) in METRIC_COLUMNS.iter().enumerate() {
        if !RANGE_COLUMNS.contains(&name) {
            continue;
        }
        let rule = rule(name).unwrap_or(Rule::Equal);
        match ca[k] {
            Cell::Real(x) => {
                let vals: Vec<f64> = cm
                    .iter()
                    .map(|c| match c[k] {
                        Cell::Real(v) => v,
                        _ => f64::NAN,
                    })
                    .collect();
                let finite: Vec<f64> = vals.iter().copied().filter(|v| !v.is_nan()).collect();
                let any_nan = finite.len() < vals.len();
                let (lo, hi) = finite
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                        (lo.min(v), hi.max(v))
                    });
                let (lo_w, hi_w) = if finite.is_empty() {
                    (f64::NAN, f64::NAN)
                } else {
                    (
                        lo - tolerance(rule, lo, r0, tol, sc),
                        hi + tolerance(rule, hi, r0, tol, sc),
                    )
                };
                let ok = if x.is_nan() {
                    any_nan
                } else {
                    !finite.is_empty() && lo_w <= x && x <= hi_w
                };
                if !ok {
                    out.push(Mismatch {
                        metric: name,
                        gpu: g(x),
                        reference: format!(
                            "[{}, {}]{}",
                            g(lo),
                            g(hi),
                            if any_nan { " and NaN" } else { "" }
                        ),
                        allowed: format!("[{}, {}]", g(lo_w), g(hi_w)),
                    });
                }
            }
            c => {
                if !cm.iter().any(|m| m[k] == c) {
                    out.push(Mismatch {
                        metric: name,
                        gpu: cell_text(&c),
                        reference: joined(cm.iter().map(|m| cell_text(&m[k])).collect()),
                        allowed: "one of the ensemble's".into(),
                    });
                }
            }
        }
    }
    out
}
