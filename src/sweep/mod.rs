//! The sweep file (TOML), its validation with one-line key-named errors, and the lazy grid:
//! instance `i` decodes to its parameter point by mixed radix, so the grid is never built.
//!
//! A sweep file holds optional `name` and `output`, a `[run]` section (settle and measure spans
//! in cycles or seconds, `steps_per_cycle` or `dt`, `step_check`, `period_max`), the physical
//! sections `[machine]`, `[drive]`, `[impulse]`, `[tray]`, `[material]` and `[initial]` (or
//! several `[[initial]]` states), and `[[axis]]` tables: a `key` with `values`, `linspace =
//! [start, end, count]` or `logspace = [start, end, count]`, or a `zip` of such entries that vary
//! together. An axis overrides the value its key has in a section.
//!
//! [`Sweep::from_toml`] refuses malformed files (unknown keys, wrong types, bad axes, a grid
//! too large to index) as [`Error::Sweep`]; the physics of each instance is checked by
//! [`Sweep::instance`] and [`Sweep::validate_all`] as [`Error::Instance`].
//!
//! Index mapping (fixed): the initial state is the fastest digit, then the last axis, ..., the
//! first axis is the slowest: `i = ((a0 n1 + a1) n2 + a2) n_init + init`.
//!
//! Dependencies run one way: `text` (message helpers) <- `file` (the serde types and the parse)
//! <- `axis` (the grid's axes) and `run` (the `[run]` section); this module assembles them.

mod axis;
pub(crate) mod file;
mod plots;
mod ramp;
mod run;
mod text;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;
use sha2::{Digest, Sha256};

use crate::error::{Error, Result};
use crate::model::params::InitialParams;
use crate::model::{Instance, ParamError, Params};

pub use axis::{linspace, logspace, Axis, MAX_AXIS_LEN};
pub use file::StepCheck;
pub use plots::PlotDecl;
pub use ramp::{
    flux_flips, kinematic_tray_start, same_structure, Branch, Direction, RampSpec, RampStep,
};
pub use run::{RunSpec, Span, StepSpec, Timing};

/// A loaded and validated sweep: the base parameters, the axes and the initial states.
#[derive(Clone, Debug)]
pub struct Sweep {
    /// The sweep file (for messages).
    pub path: PathBuf,
    /// SHA-256 of the file's bytes, lower-case hex.
    pub source_hash: String,
    /// `name`, if given.
    pub name: Option<String>,
    /// `output`: the CSV path, relative to the current directory, if given.
    pub output: Option<PathBuf>,
    /// `[run]`.
    pub run: RunSpec,
    /// The axes in file order (the first is the slowest).
    pub axes: Vec<Axis>,
    /// `[[plot]]`: the figures a run draws beside its CSV.
    pub plots: Vec<PlotDecl>,
    /// `[ramp]`: each grid point walks this key's values with its state carried.
    pub ramp: Option<RampSpec>,
    /// The sections as written, with the first initial state.
    base: Params,
    /// The initial states (at least one).
    initials: Vec<InitialParams>,
    /// Product of the axis lengths times the number of initial states.
    count: u64,
}

/// What [`Sweep::validate_all`] found.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Summary {
    /// Number of instances.
    pub instances: u64,
    /// Sum over the instances of `t_end / dt`.
    pub total_steps: f64,
    /// Largest `t_end / dt` of one instance.
    pub max_steps: f64,
    /// Instances whose step is coarser than the contact needs (`step_check = "flag"`).
    pub unresolved: u64,
    /// Instances whose step was refined (`step_check = "refine"`).
    pub refined: u64,
    /// The instance with the fewest whole cycles in its measurement window: (index, cycles).
    pub fewest_cycles: Option<(u64, u64)>,
    /// The instance whose settling is shortest against its slowest free decay
    /// ([`Instance::slowest_time_constant`]): (index, t_settle s, time constant s).
    pub shortest_settle: Option<(u64, f64, f64)>,
    /// Instances that are a kinematic tray carrying a lump (material.layers = 1, mass > 0).
    pub kinematic_lump: u64,
    /// Instances actually derived and checked: all of them, or the sample of
    /// [`Sweep::validate_sample`] (then the other counts are estimates).
    pub checked: u64,
}

/// Whole cycles of the excitation inside a measurement window (cycle boundaries at n/f).
pub fn window_cycles(t: &Timing, frequency: f64) -> u64 {
    let first = (t.t_settle * frequency - 1e-9).ceil();
    let last = (t.t_end * frequency + 1e-9).floor();
    (last - first).max(0.0) as u64
}

/// The largest period the period search can find in `cycles` whole cycles (a period p needs
/// 2p + 1 of them): `(cycles - 1) / 2`.
pub fn largest_findable_period(cycles: u64) -> u64 {
    cycles.saturating_sub(1) / 2
}

impl Summary {
    /// Fold one valid instance in.
    fn add(&mut self, index: u64, inst: &Instance, t: &Timing, refined: bool) {
        let steps = t.t_end / t.dt;
        self.instances += 1;
        self.total_steps += steps;
        self.max_steps = self.max_steps.max(steps);
        self.unresolved += u64::from(t.unresolved);
        self.refined += u64::from(refined);
        let cycles = window_cycles(t, inst.frequency);
        if self.fewest_cycles.is_none_or(|(_, c)| cycles < c) {
            self.fewest_cycles = Some((index, cycles));
        }
        if let Some(tau) = inst.slowest_time_constant() {
            let worse = self
                .shortest_settle
                .is_none_or(|(_, ts, tt)| t.t_settle / tau < ts / tt);
            if worse {
                self.shortest_settle = Some((index, t.t_settle, tau));
            }
        }
        let lump = inst.material.is_some_and(|m| m.layers == 1);
        if lump && matches!(inst.machine, crate::model::Machine::Kinematic { .. }) {
            self.kinematic_lump += 1;
        }
    }

    /// Fold a later part in (ties keep the earlier instance).
    fn merge(&mut self, s: Summary) {
        self.instances += s.instances;
        self.total_steps += s.total_steps;
        self.max_steps = self.max_steps.max(s.max_steps);
        self.unresolved += s.unresolved;
        self.refined += s.refined;
        self.kinematic_lump += s.kinematic_lump;
        self.checked += s.checked;
        if let Some((i, c)) = s.fewest_cycles {
            if self.fewest_cycles.is_none_or(|(_, mine)| c < mine) {
                self.fewest_cycles = Some((i, c));
            }
        }
        if let Some((i, ts, tau)) = s.shortest_settle {
            if self
                .shortest_settle
                .is_none_or(|(_, mts, mtau)| ts / tau < mts / mtau)
            {
                self.shortest_settle = Some((i, ts, tau));
            }
        }
    }
}

/// Instances per parallel chunk of [`Sweep::validate_all`] (fixed, so that sums are reproducible).
const VALIDATE_CHUNK: u64 = 4096;

impl Sweep {
    /// Read, parse and validate a sweep file (file-level rules; see [`Self::validate_all`]).
    pub fn load(path: &Path) -> Result<Sweep> {
        // A sweep file that cannot be read is the user's input: exit code 2, like a bad key.
        let bytes = std::fs::read(path).map_err(|cause| Error::Sweep {
            path: path.to_path_buf(),
            reason: format!("cannot read the sweep file: {cause}"),
        })?;
        let text = String::from_utf8(bytes).map_err(|e| Error::Sweep {
            path: path.to_path_buf(),
            reason: format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        })?;
        Sweep::from_toml(&text, path)
    }

    /// Parse and validate a sweep from its text; `path` is used in messages only.
    pub fn from_toml(text: &str, path: &Path) -> Result<Sweep> {
        let fail = |reason: String| Error::Sweep {
            path: path.to_path_buf(),
            reason,
        };
        let mut raw = file::parse(text).map_err(fail)?;
        if let Some(r) = &raw.ramp {
            // [run]'s spans default to the ramp's per-value spans (a ramp uses its own).
            // A value the ramp refuses is left for its own message (as ramp.<key>).
            let whole = |v: f64, min: f64| if v.fract() == 0.0 && v >= min { v } else { min };
            let settle = r.settle_cycles.map(|v| whole(v, 0.0));
            let measure = r.measure_cycles.map(|v| whole(v, 1.0));
            let run = &mut raw.run;
            if run.settle_cycles.is_none() && run.settle_time.is_none() {
                run.settle_cycles = settle;
            }
            if run.measure_cycles.is_none() && run.measure_time.is_none() {
                run.measure_cycles = measure;
            }
        }
        let mut run = RunSpec::from_file(&raw.run).map_err(fail)?;
        run.basins =
            crate::analysis::basins::BasinSpec::from_file(raw.basins.as_ref()).map_err(fail)?;
        let initials = match raw.initial {
            None => vec![InitialParams::default()],
            Some(file::Initials(v)) if v.is_empty() => {
                return Err(fail(
                    "initial = []: give at least one initial state".to_string(),
                ))
            }
            Some(file::Initials(v)) => v,
        };
        let (axes, count) = axis::build(&raw.axis, initials.len()).map_err(fail)?;
        let plots = plots::build(&raw.plot, &axes).map_err(fail)?;
        if let Some(k) = plots.iter().position(|p| p.kind == "bifurcation") {
            if run.poincare == 0 {
                return Err(fail(format!(
                    "plot {}.kind = \"bifurcation\": it draws the Poincare samples; give [run] \
                     poincare = K (K > 0, e.g. 32)",
                    k + 1
                )));
            }
        }
        if let Some(k) = plots.iter().position(|p| p.kind == "basins") {
            if run.basins.states == 0 {
                return Err(fail(format!(
                    "plot {}.kind = \"basins\": it draws the attractors of random initial \
                     states; give [basins] states = N (N > 0, e.g. 32)",
                    k + 1
                )));
            }
        }
        let axis_keys: Vec<&str> = axes.iter().flat_map(|a| a.keys()).collect();
        let ramp = match &raw.ramp {
            Some(r) => Some(RampSpec::from_file(r, &run, &axis_keys).map_err(fail)?),
            None => None,
        };
        // A ramp's rows are walks (an up and a down branch per value), drawn as ramp plots
        // only; a ramp plot needs the walks.
        for (k, p) in plots.iter().enumerate() {
            let ramp_kind = matches!(p.kind.as_str(), "ramp" | "auto");
            if ramp.is_some() && !ramp_kind {
                return Err(fail(format!(
                    "plot {}.kind = {:?}: the rows of a sweep with [ramp] are walks with an up and \
                     a down branch: give kind = \"ramp\"",
                    k + 1,
                    p.kind
                )));
            }
            if ramp.is_none() && p.kind == "ramp" {
                return Err(fail(format!(
                    "plot {}.kind = \"ramp\": it draws the branches of a [ramp]; this sweep has \
                     none (allowed here: auto, heatmap, line, bifurcation)",
                    k + 1
                )));
            }
        }
        let output = match raw.output {
            Some(o) if o.trim().is_empty() => {
                return Err(fail(format!("output = {o:?}: must be a file path")))
            }
            o => o.map(PathBuf::from),
        };
        let base = Params {
            machine: raw.machine,
            drive: raw.drive,
            impulse: raw.impulse,
            tray: raw.tray,
            material: raw.material,
            initial: initials[0].clone(),
        };
        Ok(Sweep {
            path: path.to_path_buf(),
            source_hash: hex(&Sha256::digest(text.as_bytes())),
            name: raw.name,
            output,
            run,
            axes,
            plots,
            ramp,
            base,
            initials,
            count,
        })
    }

    /// Number of instances: the product of the axis lengths times the initial states.
    pub fn instance_count(&self) -> u64 {
        self.count
    }

    /// Number of initial states per grid point (1 unless `[[initial]]` lists several).
    pub fn initial_count(&self) -> usize {
        self.initials.len()
    }

    /// The mixed-radix digits of an instance: (initial state, a position on each axis).
    fn decode(&self, index: u64, mut each_axis: impl FnMut(&Axis, usize)) -> usize {
        assert!(
            index < self.count,
            "instance {index} out of range (the sweep has {})",
            self.count
        );
        let n_init = self.initials.len() as u64;
        let init = (index % n_init) as usize;
        let mut rest = index / n_init;
        for a in self.axes.iter().rev() {
            let n = a.len() as u64;
            each_axis(a, (rest % n) as usize);
            rest /= n;
        }
        init
    }

    /// The raw parameters of an instance: the sections, its axis values, its initial state.
    ///
    /// # Panics
    /// If `index >= self.instance_count()`.
    pub fn params(&self, index: u64) -> Params {
        let mut p = self.base.clone();
        let init = self.decode(index, |a, k| {
            for (key, values) in &a.columns {
                (key.set)(&mut p, values[k]);
            }
        });
        if self.initials.len() > 1 {
            // No axis sweeps initial.* when there are several states (refused at load).
            p.initial = self.initials[init].clone();
        }
        if let Some(r) = &self.ramp {
            // A ramp's grid point, as one instance, is its walk's first value.
            if let Some(first) = r.steps().first() {
                (r.key.set)(&mut p, first.value);
            }
        }
        p
    }

    /// Derive and check one instance and its timing.
    ///
    /// # Panics
    /// If `index >= self.instance_count()`.
    pub fn instance(&self, index: u64) -> Result<(Instance, Timing)> {
        self.instance_detail(index).map(|(inst, t, _)| (inst, t))
    }

    /// [`Self::instance`], and whether the step was refined.
    fn instance_detail(&self, index: u64) -> Result<(Instance, Timing, bool)> {
        let p = self.params(index);
        Instance::from_params(&p)
            .and_then(|inst| {
                self.run
                    .timing_detail(&inst)
                    .map(|(t, refined)| (inst, t, refined))
            })
            .map_err(|problem: ParamError| Error::Instance {
                path: self.path.clone(),
                instance: index,
                point: self.point(index),
                problem: Box::new(problem),
            })
    }

    /// The instance at swept values off the grid (`run --refine`'s points between grid
    /// points): the sections with every axis column set from `values` ([`Self::columns`]
    /// order, one initial state); `instance` numbers it in errors.
    pub fn instance_at(&self, values: &[f64], instance: u64) -> Result<(Instance, Timing)> {
        let mut p = self.base.clone();
        let keys = self
            .axes
            .iter()
            .flat_map(|a| a.columns.iter().map(|(k, _)| *k));
        for (key, &v) in keys.zip(values) {
            (key.set)(&mut p, v);
        }
        let point = self
            .columns()
            .iter()
            .zip(values)
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(" ");
        Instance::from_params(&p)
            .and_then(|inst| self.run.timing_detail(&inst).map(|(t, _)| (inst, t)))
            .map_err(|problem: ParamError| Error::Instance {
                path: self.path.clone(),
                instance,
                point,
                problem: Box::new(problem),
            })
    }

    /// The walk of grid point `index` under `[ramp]`: each value's instance and timing, in
    /// the order visited; refused when a value changes the state's layout.
    ///
    /// # Panics
    /// If the sweep has no `[ramp]` or `index >= self.instance_count()`.
    pub fn ramp_walk(&self, index: u64) -> Result<Vec<(RampStep, Instance, Timing)>> {
        let ramp = self.ramp.as_ref().expect("a sweep with [ramp]");
        let base = self.params(index);
        let mut out: Vec<(RampStep, Instance, Timing)> = Vec::new();
        for (n, step) in ramp.steps().into_iter().enumerate() {
            let mut p = base.clone();
            (ramp.key.set)(&mut p, step.value);
            let fail = |problem: ParamError| Error::Instance {
                path: self.path.clone(),
                instance: index,
                point: format!("{} {}={}", self.point(index), ramp.key.key, step.value),
                problem: Box::new(problem),
            };
            let inst = Instance::from_params(&p).map_err(fail)?;
            let (timing, _) = ramp.timing(&self.run, &inst, n == 0).map_err(fail)?;
            if inst.impulse.is_some() {
                return Err(Error::Sweep {
                    path: self.path.clone(),
                    reason: "ramp: [impulse] is given; a ramp restarts each value's clock, so                              it takes no impulse (remove [impulse])"
                        .to_string(),
                });
            }
            if let Some((_, first, _)) = out.first() {
                if !same_structure(first, &inst) {
                    return Err(Error::Sweep {
                        path: self.path.clone(),
                        reason: format!(
                            "ramp ({}): value {} changes the machine, drive, contact or layer                              kind of instance {index}, so its state cannot be carried",
                            ramp.key.key, step.value
                        ),
                    });
                }
            }
            out.push((step, inst, timing));
        }
        Ok(out)
    }

    /// The swept values of an instance as `key=value` separated by spaces (`single point`
    /// for a sweep without axes or initial states).
    pub fn point(&self, index: u64) -> String {
        if self.axes.is_empty() && self.initials.len() == 1 {
            return "single point".to_string();
        }
        self.columns()
            .iter()
            .zip(self.column_values(index))
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// The swept columns in order: each axis's keys (zipped: each key), then `initial` if
    /// there are several initial states.
    pub fn columns(&self) -> Vec<String> {
        let mut cols: Vec<String> = self
            .axes
            .iter()
            .flat_map(|a| a.keys().map(str::to_string))
            .collect();
        if self.initials.len() > 1 {
            cols.push("initial".to_string());
        }
        cols
    }

    /// The values of [`Self::columns`] for an instance (the initial state as its index 0, 1, ...).
    ///
    /// # Panics
    /// If `index >= self.instance_count()`.
    pub fn column_values(&self, index: u64) -> Vec<f64> {
        let mut digits = vec![0usize; self.axes.len()];
        let mut slot = self.axes.len();
        let init = self.decode(index, |_, k| {
            slot -= 1;
            digits[slot] = k;
        });
        let mut out: Vec<f64> = self
            .axes
            .iter()
            .zip(&digits)
            .flat_map(|(a, &k)| a.columns.iter().map(move |(_, v)| v[k]))
            .collect();
        if self.initials.len() > 1 {
            out.push(init as f64);
        }
        out
    }

    /// Derive every instance (in parallel) and sum up their steps; the error is the one at
    /// the lowest failing index, whatever the thread count.
    pub fn validate_all(&self) -> Result<Summary> {
        self.validate_range(0..self.count)
    }

    /// [`Self::validate_all`] for the instances `range` only (a shard). Memory stays bounded
    /// whatever the range's length: chunks are validated in groups, folded in order.
    pub fn validate_range(&self, range: std::ops::Range<u64>) -> Result<Summary> {
        const GROUP: u64 = 256;
        let end = range.end.min(self.count);
        let chunks = end.saturating_sub(range.start).div_ceil(VALIDATE_CHUNK);
        let first_fail = AtomicU64::new(u64::MAX);
        let mut total = Summary::default();
        let mut group = 0;
        while group < chunks {
            let parts: Vec<std::result::Result<Summary, (u64, Error)>> = (group
                ..(group + GROUP).min(chunks))
                .into_par_iter()
                .map(|c| {
                    let start = range.start + c * VALIDATE_CHUNK;
                    let stop = (start + VALIDATE_CHUNK).min(end);
                    let mut s = Summary::default();
                    for i in start..stop {
                        if i > first_fail.load(Ordering::Relaxed) {
                            // A lower index already failed: this chunk cannot hold the first error.
                            break;
                        }
                        if self.ramp.is_some() {
                            // A ramp's grid point is its walk: every value is derived.
                            match self.ramp_walk(i) {
                                Ok(w) => w.iter().for_each(|(_, inst, t)| s.add(i, inst, t, false)),
                                Err(e) => {
                                    first_fail.fetch_min(i, Ordering::Relaxed);
                                    return Err((i, e));
                                }
                            }
                            continue;
                        }
                        match self.instance_detail(i) {
                            Ok((inst, t, refined)) => s.add(i, &inst, &t, refined),
                            Err(e) => {
                                first_fail.fetch_min(i, Ordering::Relaxed);
                                return Err((i, e));
                            }
                        }
                    }
                    Ok(s)
                })
                .collect();
            let mut failure: Option<(u64, Error)> = None;
            for part in parts {
                match part {
                    Ok(s) => total.merge(s),
                    Err((i, e)) => {
                        if failure.as_ref().is_none_or(|(j, _)| i < *j) {
                            failure = Some((i, e));
                        }
                    }
                }
            }
            if let Some((_, e)) = failure {
                return Err(e);
            }
            group += GROUP;
        }
        total.checked = total.instances;
        Ok(total)
    }

    /// Validate `k` instances spread evenly over the grid (the first and the last among them)
    /// and estimate the whole grid from them: `instances` is the grid's count, `checked` is
    /// `k`, and the sums and counts are scaled up by `instances / k`. For grids too large to
    /// check one by one; a run still checks every instance it computes.
    pub fn validate_sample(&self, k: u64) -> Result<Summary> {
        let n = self.count;
        let k = k.clamp(1, n.max(1)).min(n);
        let mut s = Summary::default();
        for j in 0..k {
            let i = if k > 1 {
                (j as u128 * (n - 1) as u128 / (k - 1) as u128) as u64
            } else {
                0
            };
            let (inst, t, refined) = self.instance_detail(i)?;
            s.add(i, &inst, &t, refined);
        }
        let scale = n as f64 / k.max(1) as f64;
        let up = |c: u64| (c as f64 * scale).round() as u64;
        s.checked = k;
        s.instances = n;
        s.total_steps *= scale;
        s.unresolved = up(s.unresolved);
        s.refined = up(s.refined);
        s.kinematic_lump = up(s.kinematic_lump);
        Ok(s)
    }
}

/// Lower-case hex of bytes.
fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = r#"
[run]
settle_cycles = 10
measure_cycles = 10
steps_per_cycle = 200
[machine]
kind = "kinematic"
vibration_angle = 30.0
amplitude = 1e-3
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.0
[material.friction]
static = 0.5
sliding = 0.4
"#;

    fn sweep(extra: &str) -> Sweep {
        Sweep::from_toml(&format!("{BASE}{extra}"), Path::new("t.toml")).unwrap()
    }

    #[test]
    fn no_axes_is_one_instance_of_the_base() {
        let s = sweep("");
        assert_eq!(s.instance_count(), 1);
        assert!(s.columns().is_empty());
        assert_eq!(s.params(0).drive.frequency, Some(50.0));
        assert_eq!(s.source_hash.len(), 64);
    }

    #[test]
    fn mixed_radix_first_axis_slowest_initials_fastest() {
        let s = sweep(
            r#"
[[initial]]
velocity_u = 0.0
[[initial]]
velocity_u = 0.1
[[axis]]
key = "drive.frequency"
values = [20.0, 30.0, 40.0]
[[axis]]
key = "machine.amplitude"
linspace = [1e-3, 2e-3, 2]
"#,
        );
        assert_eq!(s.instance_count(), 3 * 2 * 2);
        assert_eq!(s.initial_count(), 2);
        assert_eq!(
            s.columns(),
            ["drive.frequency", "machine.amplitude", "initial"]
        );
        for a0 in 0..3u64 {
            for a1 in 0..2u64 {
                for init in 0..2u64 {
                    let i = (a0 * 2 + a1) * 2 + init;
                    let p = s.params(i);
                    let f = [20.0, 30.0, 40.0][a0 as usize];
                    let a = [1e-3, 2e-3][a1 as usize];
                    assert_eq!(p.drive.frequency, Some(f));
                    assert_eq!(p.machine.amplitude, Some(a));
                    assert_eq!(p.initial.velocity_u, Some([0.0, 0.1][init as usize]));
                    assert_eq!(s.column_values(i), vec![f, a, init as f64]);
                }
            }
        }
        assert_eq!(
            s.point(5),
            "drive.frequency=30 machine.amplitude=0.001 initial=1"
        );
    }

    #[test]
    fn ten_million_instances_are_decoded_lazily() {
        let s = sweep(
            r#"
[[axis]]
key = "drive.frequency"
linspace = [10.0, 100.0, 1000]
[[axis]]
key = "machine.amplitude"
logspace = [1e-4, 1e-2, 100]
[[axis]]
key = "tray.inclination"
linspace = [-5.0, 5.0, 100]
"#,
        );
        assert_eq!(s.instance_count(), 10_000_000);
        let last = s.params(9_999_999);
        assert_eq!(last.drive.frequency, Some(100.0));
        assert_eq!(last.machine.amplitude, Some(1e-2));
        assert_eq!(last.tray.inclination, Some(5.0));
        assert_eq!(
            s.column_values(100 * 100 + 1),
            vec![10.0 + 90.0 / 999.0, 1e-4, -5.0 + 10.0 / 99.0]
        );
    }

    #[test]
    fn zipped_axis_varies_its_keys_together() {
        let s = sweep(
            r#"
[[axis]]
zip = [
  { key = "drive.frequency", values = [25.0, 50.0] },
  { key = "machine.amplitude", linspace = [1e-3, 2e-3, 2] },
]
[[axis]]
key = "tray.inclination"
values = [0.0, 5.0, 10.0]
"#,
        );
        assert_eq!(s.axes.len(), 2);
        assert_eq!(s.axes[0].len(), 2);
        assert_eq!(s.instance_count(), 6);
        assert_eq!(
            s.columns(),
            ["drive.frequency", "machine.amplitude", "tray.inclination"]
        );
        assert_eq!(s.column_values(4), vec![50.0, 2e-3, 5.0]);
        let p = s.params(4);
        assert_eq!(
            (p.drive.frequency, p.machine.amplitude),
            (Some(50.0), Some(2e-3))
        );
        assert_eq!(p.tray.inclination, Some(5.0));
    }

    #[test]
    fn axis_overrides_the_section_value() {
        let s = sweep("[[axis]]\nkey = \"material.mass\"\nvalues = [2.0]\n");
        assert_eq!(s.params(0).material.mass, Some(2.0));
    }

    #[test]
    fn timing_converts_cycles_to_seconds() {
        let s = sweep("[[axis]]\nkey = \"drive.frequency\"\nvalues = [25.0, 50.0]\n");
        let (_, t) = s.instance(0).unwrap();
        assert!((t.dt - 1.0 / (25.0 * 200.0)).abs() < 1e-18);
        assert!((t.t_settle - 0.4).abs() < 1e-15);
        assert!((t.t_end - 0.8).abs() < 1e-15);
        assert_eq!(t.period_max, 16);
        assert!(!t.unresolved);
        let sum = s.validate_all().unwrap();
        assert_eq!(sum.instances, 2);
        assert!((sum.total_steps - 8000.0).abs() < 1e-6);
        assert!((sum.max_steps - 4000.0).abs() < 1e-6);
    }

    #[test]
    fn timing_in_seconds_and_fixed_step() {
        let text = BASE.replace(
            "settle_cycles = 10\nmeasure_cycles = 10\nsteps_per_cycle = 200",
            "settle_time = 0.1\nmeasure_time = 0.3\ndt = 1e-4\nperiod_max = 4",
        );
        let s = Sweep::from_toml(&text, Path::new("t.toml")).unwrap();
        let (_, t) = s.instance(0).unwrap();
        assert_eq!(
            t,
            Timing {
                dt: 1e-4,
                t_settle: 0.1,
                t_end: 0.1 + 0.3,
                period_max: 4,
                poincare: 0,
                unresolved: false,
                lyapunov: false
            }
        );
    }

    /// Contact stiffness 1e6 N/m on 1 kg (kinematic tray): period 2 pi / 1000 s, hmax = pi/1e4.
    fn hmax() -> f64 {
        std::f64::consts::PI / 1e4
    }

    #[test]
    fn coarse_step_is_refused_by_default() {
        // 1e8 N/m: hmax = pi / 1e5 = 31.4 us, coarser than 200 steps per cycle at 50 Hz (100 us).
        let text = BASE.replace(
            "contact = \"rigid\"\nrestitution = 0.0",
            "contact = \"compliant\"\nrestitution = 0.5\nstiffness = 1e8",
        );
        let s = Sweep::from_toml(&text, Path::new("t.toml")).unwrap();
        let Err(Error::Instance {
            instance,
            problem: source,
            ..
        }) = s.instance(0)
        else {
            panic!("not refused")
        };
        assert_eq!(instance, 0);
        assert_eq!(source.key, "run.steps_per_cycle");
        assert_eq!(source.value, "200");
        assert!(
            source.allowed.contains("step 1e-4 s is coarser"),
            "{}",
            source.allowed
        );
        assert!(
            source.allowed.contains("use steps_per_cycle >= 637"),
            "{}",
            source.allowed
        );
        assert!(s.validate_all().is_err());
        // The unchanged kinematic rigid base is not checked at all.
        assert!(sweep("").instance(0).is_ok());
    }

    #[test]
    fn coarse_step_is_refined_or_flagged() {
        // 4 steps per cycle at 50 Hz = 5 ms, far above hmax = 0.31 ms.
        let coarse = |check: &str| {
            let text = BASE
                .replace(
                    "contact = \"rigid\"\nrestitution = 0.0",
                    "contact = \"compliant\"\nrestitution = 0.5\nstiffness = 1e6",
                )
                .replace(
                    "steps_per_cycle = 200",
                    &format!("steps_per_cycle = 4\nstep_check = \"{check}\""),
                );
            Sweep::from_toml(&text, Path::new("t.toml")).unwrap()
        };
        let s = coarse("refuse");
        let err = s.instance(0).unwrap_err().to_string();
        assert!(err.contains("use steps_per_cycle >= 64"), "{err}");

        let s = coarse("refine");
        let (_, t) = s.instance(0).unwrap();
        assert!((t.dt - 1.0 / (50.0 * 64.0)).abs() < 1e-15, "{}", t.dt);
        assert!(t.dt <= hmax());
        assert!(!t.unresolved);
        let sum = s.validate_all().unwrap();
        assert_eq!((sum.refined, sum.unresolved), (1, 0));

        let s = coarse("flag");
        let (_, t) = s.instance(0).unwrap();
        assert_eq!(t.dt, 1.0 / 200.0);
        assert!(t.unresolved);
        let sum = s.validate_all().unwrap();
        assert_eq!((sum.refined, sum.unresolved), (0, 1));
    }

    #[test]
    fn fixed_step_refines_to_a_whole_fraction() {
        let text = BASE
            .replace(
                "contact = \"rigid\"\nrestitution = 0.0",
                "contact = \"compliant\"\nrestitution = 0.5\nstiffness = 1e6",
            )
            .replace(
                "steps_per_cycle = 200",
                "dt = 1e-3\nstep_check = \"refine\"",
            );
        let s = Sweep::from_toml(&text, Path::new("t.toml")).unwrap();
        let (_, t) = s.instance(0).unwrap();
        // 1e-3 / hmax = 3.18 -> k = 4.
        assert!((t.dt - 0.25e-3).abs() < 1e-18, "{}", t.dt);
        let text = text.replace("step_check = \"refine\"", "");
        let err = Sweep::from_toml(&text, Path::new("t.toml"))
            .unwrap()
            .instance(0)
            .unwrap_err();
        let Error::Instance {
            problem: source, ..
        } = err
        else {
            panic!()
        };
        assert_eq!(source.key, "run.dt");
        assert!(
            source.allowed.contains("use dt <= 3.142e-4"),
            "{}",
            source.allowed
        );
    }

    #[test]
    fn validate_all_reports_the_lowest_failing_index() {
        // Restitution > 1 from index 5000 on (two chunks fail; the lower one is reported).
        let s = sweep("[[axis]]\nkey = \"material.restitution\"\nlinspace = [0.0, 2.0, 10000]\n");
        let first_bad = (0..s.instance_count())
            .find(|&i| s.instance(i).is_err())
            .unwrap();
        let Err(Error::Instance { instance, .. }) = s.validate_all() else {
            panic!()
        };
        assert_eq!(instance, first_bad);
    }
}
