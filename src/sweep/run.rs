//! `[run]`: how long each instance runs and with which step, and the per-instance [`Timing`]
//! a backend receives (cycles turned into seconds, the step checked against the contact).

use crate::model::{Instance, ParamError};

use super::file::{RunFile, StepCheck};
use super::text::sig;

/// A length of time, as the sweep file gives it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Span {
    /// Whole excitation cycles (`n / f` seconds).
    Cycles(u64),
    /// Seconds.
    Seconds(f64),
}

impl Span {
    /// The span in seconds for an excitation frequency in Hz.
    pub fn seconds(&self, frequency: f64) -> f64 {
        match *self {
            Span::Cycles(n) => n as f64 / frequency,
            Span::Seconds(s) => s,
        }
    }
}

/// The nominal integration step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StepSpec {
    /// This many steps per excitation cycle (`dt = 1 / (f n)`).
    PerCycle(u32),
    /// A fixed step, s.
    Fixed(f64),
}

/// The validated `[run]` section (not sweepable).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSpec {
    /// Settling time before the measurement window.
    pub settle: Span,
    /// Length of the measurement window.
    pub measure: Span,
    /// The nominal step.
    pub step: StepSpec,
    /// What to do with a step too coarse for the contact.
    pub step_check: StepCheck,
    /// Largest period searched for (MODEL.md section 4), 1..=64.
    pub period_max: u32,
    /// Perturbed members per instance (MODEL.md section 8, ensemble spread; 0: none).
    pub ensemble: u32,
    /// Poincare points kept per instance for the side table (0: none).
    pub poincare: u32,
    /// `[basins]`: random initial states per point (MODEL.md section 8, basins; 0: none).
    pub basins: crate::analysis::basins::BasinSpec,
    /// Estimate the largest Lyapunov exponent (MODEL.md section 8; a twin per instance).
    pub lyapunov: bool,
}

/// What a backend needs to know about time for one instance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    /// Nominal step, s (already refined under `step_check = "refine"`).
    pub dt: f64,
    /// Start of the measurement window, s.
    pub t_settle: f64,
    /// End of the measurement window (end of the run), s.
    pub t_end: f64,
    /// Largest period searched for.
    pub period_max: u32,
    /// The last Poincare points to keep (`run.poincare`; 0: none).
    pub poincare: u32,
    /// The step is coarser than the contact needs (only under `step_check = "flag"`).
    pub unresolved: bool,
    /// Estimate the largest Lyapunov exponent (`run.lyapunov`).
    pub lyapunov: bool,
}

/// The most ensemble members per instance (each costs a run).
pub const MAX_ENSEMBLE: u32 = 256;

/// The most Poincare points kept per instance.
pub const MAX_POINCARE: u32 = 4096;

/// Relative slack when comparing a step with the contact's largest step.
const STEP_SLACK: f64 = 1e-12;

/// Largest whole number of cycles or steps accepted (exact in f64).
const MAX_WHOLE: f64 = 9_007_199_254_740_992.0;

impl RunSpec {
    /// Read and check `[run]`; the error is the one-line reason.
    pub(crate) fn from_file(r: &RunFile) -> Result<RunSpec, String> {
        let settle = span(
            ("settle_cycles", r.settle_cycles),
            ("settle_time", r.settle_time),
            0.0,
        )?;
        let measure = span(
            ("measure_cycles", r.measure_cycles),
            ("measure_time", r.measure_time),
            1.0,
        )?;
        let step = match (r.steps_per_cycle, r.dt) {
            (Some(n), None) => {
                if !(n.fract() == 0.0 && (4.0..=u32::MAX as f64).contains(&n)) {
                    return Err(format!(
                        "run.steps_per_cycle = {n}: must be a whole number >= 4 (at most {})",
                        u32::MAX
                    ));
                }
                StepSpec::PerCycle(n as u32)
            }
            (None, Some(dt)) => {
                if !(dt.is_finite() && dt > 0.0) {
                    return Err(format!("run.dt = {dt}: must be a finite step > 0 (s)"));
                }
                StepSpec::Fixed(dt)
            }
            (Some(n), Some(dt)) => {
                return Err(format!(
                    "run.steps_per_cycle = {n}, run.dt = {dt}: give exactly one of them"
                ))
            }
            (None, None) => {
                return Err(
                    "run.steps_per_cycle: missing; give run.steps_per_cycle (a whole \
                            number >= 4) or run.dt (s)"
                        .to_string(),
                )
            }
        };
        let period_max = match r.period_max {
            None => 16,
            Some(p) if p.fract() == 0.0 && (1.0..=64.0).contains(&p) => p as u32,
            Some(p) => {
                return Err(format!(
                    "run.period_max = {p}: must be a whole number in 1..=64"
                ))
            }
        };
        let ensemble = match r.ensemble {
            None => 0,
            Some(k) if k.fract() == 0.0 && (0.0..=MAX_ENSEMBLE as f64).contains(&k) => k as u32,
            Some(k) => {
                return Err(format!(
                    "run.ensemble = {k}: must be a whole number of members in 0..={MAX_ENSEMBLE}"
                ))
            }
        };
        let poincare = match r.poincare {
            None => 0,
            Some(k) if k.fract() == 0.0 && (0.0..=MAX_POINCARE as f64).contains(&k) => k as u32,
            Some(k) => {
                return Err(format!(
                    "run.poincare = {k}: must be a whole number of points in 0..={MAX_POINCARE}"
                ))
            }
        };
        Ok(RunSpec {
            settle,
            measure,
            step,
            step_check: r.step_check.unwrap_or_default(),
            period_max,
            ensemble,
            poincare,
            basins: crate::analysis::basins::BasinSpec::NONE,
            lyapunov: r.lyapunov.unwrap_or(false),
        })
    }

    /// The step before any refinement, s, at an excitation frequency in Hz.
    pub fn nominal_dt(&self, frequency: f64) -> f64 {
        match self.step {
            StepSpec::PerCycle(n) => 1.0 / (frequency * n as f64),
            StepSpec::Fixed(dt) => dt,
        }
    }

    /// The timing of one instance: spans in seconds, the step checked against the contact.
    ///
    /// A step coarser than [`Instance::max_contact_step`] is refused, refined or flagged as
    /// `step_check` says; a refused one names `run.steps_per_cycle` or `run.dt`.
    pub fn timing(&self, inst: &Instance) -> Result<Timing, ParamError> {
        self.timing_detail(inst).map(|(t, _)| t)
    }

    /// [`Self::timing`], and whether the step was refined.
    pub(crate) fn timing_detail(&self, inst: &Instance) -> Result<(Timing, bool), ParamError> {
        let f = inst.frequency;
        let t_settle = self.settle.seconds(f);
        let mut timing = Timing {
            dt: self.nominal_dt(f),
            t_settle,
            t_end: t_settle + self.measure.seconds(f),
            period_max: self.period_max,
            poincare: self.poincare,
            unresolved: false,
            lyapunov: self.lyapunov,
        };
        let Some(hmax) = inst.max_contact_step() else {
            return Ok((timing, false));
        };
        let fits = |dt: f64| dt <= hmax * (1.0 + STEP_SLACK);
        if fits(timing.dt) {
            return Ok((timing, false));
        }
        // The finer step that would do: whole steps per cycle, or the fixed step split in k.
        // The first guess fits but for rounding; a few bumps at most (bounded: past 2^53 a
        // bump of one is lost, and a NaN bound never fits). `resolvable`: it fits within
        // u32::MAX steps per cycle or splits of the fixed step.
        let bump = |x: f64| (x + 1.0).max(x * (1.0 + 4.0 * f64::EPSILON));
        let settle = |mut x: f64, step: &dyn Fn(f64) -> f64| {
            for _ in 0..16 {
                if fits(step(x)) {
                    break;
                }
                x = bump(x);
            }
            (x, fits(step(x)) && x <= u32::MAX as f64)
        };
        let (key, value, finer, resolvable) = match self.step {
            StepSpec::PerCycle(n) => {
                let m0 = (1.0 / (f * hmax)).ceil().max(n as f64 + 1.0);
                let (m, ok) = settle(m0, &|m| 1.0 / (f * m));
                ("run.steps_per_cycle", n.to_string(), Finer::PerCycle(m), ok)
            }
            StepSpec::Fixed(dt) => {
                let (k, ok) = settle((dt / hmax).ceil().max(2.0), &|k| dt / k);
                ("run.dt", sig(dt), Finer::Fixed(dt / k), ok)
            }
        };
        let refuse = |advice: String| {
            ParamError {
            key: key.to_string(),
            value: value.clone(),
            allowed: format!(
                "step {} s is coarser than the contact needs (<= {} s = contact period / 20): {advice}",
                sig(timing.dt),
                sig(hmax)
            ),
        }
        };
        let advice = match finer {
            Finer::PerCycle(m) if m < 1e15 => format!("use steps_per_cycle >= {m}"),
            Finer::PerCycle(m) => format!("use steps_per_cycle >= {}", sig(m)),
            Finer::Fixed(_) => format!("use dt <= {}", sig(hmax)),
        };
        match self.step_check {
            StepCheck::Refuse => Err(refuse(format!("{advice}, or run.step_check = \"refine\""))),
            StepCheck::Flag => {
                timing.unresolved = true;
                Ok((timing, false))
            }
            StepCheck::Refine => {
                if !resolvable {
                    return Err(refuse(format!(
                        "refining needs more than {} steps per cycle (or splits of run.dt)",
                        u32::MAX
                    )));
                }
                timing.dt = match finer {
                    Finer::PerCycle(m) => 1.0 / (f * m),
                    Finer::Fixed(dt) => dt,
                };
                Ok((timing, true))
            }
        }
    }
}

/// A resolving step: whole steps per cycle, or a fixed step.
enum Finer {
    PerCycle(f64),
    Fixed(f64),
}

/// One of `<what>_cycles` (whole, >= `min_cycles`) or `<what>_time` (s).
fn span(
    cycles: (&str, Option<f64>),
    time: (&str, Option<f64>),
    min_cycles: f64,
) -> Result<Span, String> {
    let positive = min_cycles > 0.0;
    match (cycles.1, time.1) {
        (Some(n), None) => {
            if n.fract() == 0.0 && n >= min_cycles && n <= MAX_WHOLE {
                Ok(Span::Cycles(n as u64))
            } else {
                Err(format!(
                    "run.{} = {n}: must be a whole number of cycles >= {min_cycles}",
                    cycles.0
                ))
            }
        }
        (None, Some(t)) => {
            if t.is_finite() && (t > 0.0 || (!positive && t == 0.0)) {
                Ok(Span::Seconds(t))
            } else {
                let bound = if positive { "> 0" } else { ">= 0" };
                Err(format!(
                    "run.{} = {t}: must be a finite time {bound} (s)",
                    time.0
                ))
            }
        }
        (Some(n), Some(t)) => Err(format!(
            "run.{} = {n}, run.{} = {t}: give exactly one of them",
            cycles.0, time.0
        )),
        (None, None) => Err(format!(
            "run.{}: missing; give run.{} (whole cycles) or run.{} (s)",
            cycles.0, cycles.0, time.0
        )),
    }
}
