//! `[ramp]` (MODEL.md section 8, Ramp): one instance walks one scalar key through a list of
//! values with its whole state carried from each value to the next; at each value it settles
//! for `settle_cycles` and measures for `measure_cycles`. This module checks the section and
//! builds each grid point's walk (the instances a backend runs one after the other).
//!
//! The time at each value is whole cycles of that value's frequency: the drive phase then
//! ends every value where it started (phase = integral of omega dt = 2 pi times a whole
//! number), so restarting each value's clock at phase 0 keeps the phase continuous. The only
//! thing whole cycles do not return is the sign of an `ac` electromagnet's supply
//! (cos(omega t / 2) flips every cycle): after an odd number of cycles the backends negate
//! the flux, an exact symmetry of the electromagnet equations (U -> -U, Phi -> -Phi leaves
//! dPhi/dt = U/turns - (R/turns) i consistent and F = Phi^2/(mu0 S), U i unchanged).

use crate::model::params::ScalarKey;
use crate::model::{Instance, Machine};

use super::file::RampFile;
use super::run::{RunSpec, Span, Timing};

/// Which way a ramp walks its values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Increasing values.
    Up,
    /// Decreasing values.
    Down,
    /// Up, then down from the top (the down branch starts from the up branch's last state).
    Both,
}

/// The branch a ramp row belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Branch {
    /// Reached by increasing the value.
    Up,
    /// Reached by decreasing the value.
    Down,
}

impl Branch {
    /// `up` or `down`, as the CSV writes it.
    pub fn as_str(&self) -> &'static str {
        match self {
            Branch::Up => "up",
            Branch::Down => "down",
        }
    }
}

/// One value of a walk.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RampStep {
    /// The ramped key's value.
    pub value: f64,
    /// Its branch.
    pub branch: Branch,
}

/// The validated `[ramp]`.
#[derive(Clone)]
pub struct RampSpec {
    /// The ramped key.
    pub key: &'static ScalarKey,
    /// Its values, increasing, distinct.
    pub values: Vec<f64>,
    /// Up, down or both.
    pub direction: Direction,
    /// Settling cycles at each value.
    pub settle_cycles: u64,
    /// Measured cycles at each value.
    pub measure_cycles: u64,
    /// Settling cycles at the walk's first value (from the initial state).
    pub first_settle_cycles: u64,
}

impl std::fmt::Debug for RampSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RampSpec")
            .field("key", &self.key.key)
            .field("values", &self.values)
            .field("direction", &self.direction)
            .field("settle_cycles", &self.settle_cycles)
            .field("measure_cycles", &self.measure_cycles)
            .field("first_settle_cycles", &self.first_settle_cycles)
            .finish()
    }
}

/// The most values a ramp may have.
pub const MAX_RAMP_VALUES: usize = 100_000;

fn whole(name: &str, v: f64, min: f64) -> Result<u64, String> {
    if v.fract() == 0.0 && v >= min && v <= 1e12 {
        Ok(v as u64)
    } else {
        Err(format!(
            "ramp.{name} = {v}: must be a whole number of cycles >= {min}"
        ))
    }
}

/// `[run]`'s span when it is in cycles (the ramp's default).
fn run_cycles(name: &str, s: Span) -> Result<u64, String> {
    match s {
        Span::Cycles(n) => Ok(n),
        Span::Seconds(t) => Err(format!(
            "ramp.{name}: missing, and [run] gives {t} s rather than cycles; a ramp counts \
             whole cycles at each value (so that the drive phase stays continuous): give \
             ramp.{name}"
        )),
    }
}

impl RampSpec {
    /// Read and check `[ramp]` against `[run]` and the axes' keys.
    pub(crate) fn from_file(
        r: &RampFile,
        run: &RunSpec,
        axis_keys: &[&str],
    ) -> Result<RampSpec, String> {
        let (key, mut values) = super::axis::ramp_column(
            r.key.as_deref(),
            r.values.as_deref(),
            r.linspace.as_deref(),
            r.logspace.as_deref(),
        )?;
        let k = key.key;
        if axis_keys.contains(&k) {
            return Err(format!(
                "ramp.key = {k:?}: also swept by an [[axis]]; a key is either ramped or swept"
            ));
        }
        if k.starts_with("initial.") || k.starts_with("impulse.") {
            return Err(format!(
                "ramp.key = {k:?}: a ramp carries the state from value to value, so initial \
                 and impulse keys cannot be ramped; ramp a machine, drive, tray or material key"
            ));
        }
        if k == "material.layers" {
            return Err(format!(
                "ramp.key = {k:?}: the layer count changes the state's size and cannot be carried"
            ));
        }
        if values.len() > MAX_RAMP_VALUES {
            return Err(format!(
                "ramp ({k}): {} values: at most {MAX_RAMP_VALUES}",
                values.len()
            ));
        }
        values.sort_by(f64::total_cmp);
        if let Some(w) = values.windows(2).find(|w| w[0] == w[1]) {
            return Err(format!(
                "ramp ({k}): value {} given twice: the values must be distinct",
                w[0]
            ));
        }
        let direction = match r.direction.as_deref() {
            None | Some("both") => Direction::Both,
            Some("up") => Direction::Up,
            Some("down") => Direction::Down,
            Some(o) => {
                return Err(format!(
                    "ramp.direction = {o:?}: must be \"up\", \"down\" or \"both\""
                ))
            }
        };
        let settle_cycles = match r.settle_cycles {
            Some(v) => whole("settle_cycles", v, 0.0)?,
            None => run_cycles("settle_cycles", run.settle)?,
        };
        let measure_cycles = match r.measure_cycles {
            Some(v) => whole("measure_cycles", v, 1.0)?,
            None => run_cycles("measure_cycles", run.measure)?,
        };
        let first_settle_cycles = match r.first_settle_cycles {
            Some(v) => whole("first_settle_cycles", v, 0.0)?,
            None => settle_cycles,
        };
        if run.ensemble > 0 || run.poincare > 0 {
            return Err(format!(
                "ramp: [run] ensemble = {}, poincare = {}: a ramp writes one row per value and \
                 branch and takes neither; remove them from [run]",
                run.ensemble, run.poincare
            ));
        }
        if run.lyapunov || run.basins.states > 0 {
            return Err(format!(
                "ramp: [run] lyapunov = {}, [basins] states = {}: a ramp's walk carries one state \
                 from value to value and takes neither twins nor basin states; remove them",
                run.lyapunov, run.basins.states
            ));
        }
        Ok(RampSpec {
            key,
            values,
            direction,
            settle_cycles,
            measure_cycles,
            first_settle_cycles,
        })
    }

    /// The values in the order a walk visits them.
    pub fn steps(&self) -> Vec<RampStep> {
        let up = self.values.iter().map(|&value| RampStep {
            value,
            branch: Branch::Up,
        });
        let down = self.values.iter().rev().map(|&value| RampStep {
            value,
            branch: Branch::Down,
        });
        match self.direction {
            Direction::Up => up.collect(),
            Direction::Down => down.collect(),
            Direction::Both => up.chain(down).collect(),
        }
    }

    /// The timing at one value: whole cycles of settling (`first`: the walk's first value)
    /// and measurement at the instance's frequency.
    pub fn timing(
        &self,
        run: &RunSpec,
        inst: &Instance,
        first: bool,
    ) -> Result<(Timing, bool), crate::model::ParamError> {
        let settle = if first {
            self.first_settle_cycles
        } else {
            self.settle_cycles
        };
        let r = RunSpec {
            settle: Span::Cycles(settle),
            measure: Span::Cycles(self.measure_cycles),
            ..*run
        };
        r.timing_detail(inst)
    }

    /// Cycles of one value (settling and measurement) after the first.
    pub fn cycles_per_value(&self, first: bool) -> u64 {
        let s = if first {
            self.first_settle_cycles
        } else {
            self.settle_cycles
        };
        s + self.measure_cycles
    }
}

/// Whether two instances of one walk have the same state layout (machine kind, drive kind,
/// material presence, layer count, contact kind), so that the state carries over.
pub fn same_structure(a: &Instance, b: &Instance) -> bool {
    use std::mem::discriminant as d;
    let mat = |i: &Instance| i.material.map(|m| (m.layers, d(&m.contact)));
    let kin = |i: &Instance| matches!(i.machine, Machine::Kinematic { .. });
    d(&a.machine) == d(&b.machine)
        && kin(a) == kin(b)
        && d(&a.drive) == d(&b.drive)
        && mat(a) == mat(b)
        && a.impulse.is_none() == b.impulse.is_none()
        && supply(a) == supply(b)
}

fn supply(i: &Instance) -> Option<crate::model::Supply> {
    match i.drive {
        crate::model::Drive::Electromagnetic { supply, .. } => Some(supply),
        _ => None,
    }
}

/// Whether the flux changes sign on the way to the next value: an `ac` electromagnet after an
/// odd number of cycles (see the module's documentation).
pub fn flux_flips(inst: &Instance, timing: &Timing) -> bool {
    let cycles = (timing.t_end * inst.frequency).round() as u64;
    supply(inst) == Some(crate::model::Supply::Ac) && cycles % 2 == 1
}

/// A kinematic tray's (x, y, x', y') at drive phase 0, where every value of a ramp starts;
/// None for a machine with dynamics (its tray is part of the carried state). Across a value
/// change the material keeps its position and velocity relative to this tray.
pub fn kinematic_tray_start(inst: &Instance) -> Option<[f64; 4]> {
    match inst.machine {
        Machine::Kinematic { ax, ay, psi } => Some([
            0.0,
            ay * psi.sin(),
            ax * inst.omega,
            ay * inst.omega * psi.cos(),
        ]),
        _ => None,
    }
}
