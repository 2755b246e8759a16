//! Ramps (MODEL.md section 8): quasi-static continuation, the up/down amplitude-frequency
//! response. Each grid point is one walk through the `[ramp]` values with its state carried
//! (the backends' [`crate::backend::Backend::run_walks`]); this module writes one row per
//! (grid point, value, branch) and finds the jumps and hysteresis intervals.
//!
//! The amplitude "along the vibration direction" is `sqrt(amp_x^2 + amp_y^2)`: the tray's
//! amplitude along its line of motion, which is the vibration direction for a two_mass
//! machine, a kinematic tray with psi = 0 and a one_mass machine with equal x and y tuning
//! (an elliptical motion gives the ellipse's half-diagonal extent).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::backend::{Backend, Precision};
use crate::error::{Error, Result};
use crate::metrics::{speed_tolerance, Metrics, METRIC_COLUMNS};
use crate::model::Instance;
use crate::output::csv_sink::{push_cell, push_real};
use crate::sweep::{Branch, RampStep, Sweep, Timing};

/// Relative amplitude change between adjacent values that makes a jump (factor 1.25).
pub const JUMP_FACTOR: f64 = 1.25;
/// Relative difference of the branches' amplitudes that makes a hysteresis value (2 %).
pub const HYSTERESIS_AMP: f64 = 0.02;

/// The amplitude of a row along the vibration direction (see the module's documentation).
pub fn amplitude(m: &Metrics) -> f64 {
    m.amp_x.hypot(m.amp_y)
}

/// One walk's rows: the step and its metrics, in the order visited.
pub type WalkRows = Vec<(RampStep, Metrics)>;

/// A jump or a hysteresis interval of one grid point.
#[derive(Clone, Debug, PartialEq)]
pub struct Finding {
    /// `jump` or `hysteresis`.
    pub kind: &'static str,
    /// `up` or `down` for a jump, `up-down` for an interval.
    pub branch: &'static str,
    /// Jump: the value before and after; interval: its lowest and highest value.
    pub from: f64,
    /// See `from`.
    pub to: f64,
    /// Interval: the value where the branches' amplitudes differ most (NaN for a jump).
    pub at: f64,
    /// Jump: amplitude before and after; interval: up and down branch at `at`, m.
    pub amp: (f64, f64),
    /// The same for transport_speed, m/s.
    pub speed: (f64, f64),
    /// The same for the regime.
    pub regime: (&'static str, &'static str),
}

fn regime(m: &Metrics) -> &'static str {
    m.regime.map_or("NaN", |r| r.as_str())
}

/// Jumps along each branch: adjacent values whose amplitude changes by more than a factor
/// [`JUMP_FACTOR`] or whose regime differs.
pub fn jumps(rows: &WalkRows) -> Vec<Finding> {
    let mut out = Vec::new();
    for w in rows.windows(2) {
        let ((sa, a), (sb, b)) = (&w[0], &w[1]);
        if sa.branch != sb.branch {
            continue;
        }
        let (xa, xb) = (amplitude(a), amplitude(b));
        let ratio = xa.max(xb) / xa.min(xb);
        let amp_jump = ratio > JUMP_FACTOR || (xa.is_nan() != xb.is_nan());
        if amp_jump || a.regime != b.regime {
            out.push(Finding {
                kind: "jump",
                branch: sa.branch.as_str(),
                from: sa.value,
                to: sb.value,
                at: f64::NAN,
                amp: (xa, xb),
                speed: (a.transport_speed, b.transport_speed),
                regime: (regime(a), regime(b)),
            });
        }
    }
    out
}

/// Whether the up and down rows at one value differ: amplitude by more than 2 % of their
/// mean, or transport speed by more than max(2 %, 0.5 mm/s), or one stopped and not the other.
fn branches_differ(u: &Metrics, d: &Metrics) -> bool {
    let (a, b) = (amplitude(u), amplitude(d));
    let amp = (a - b).abs() > HYSTERESIS_AMP * 0.5 * (a + b);
    let (s, t) = (u.transport_speed, d.transport_speed);
    let speed = s.is_finite() && t.is_finite() && (s - t).abs() > speed_tolerance(0.5 * (s + t));
    amp || speed || u.stopped() != d.stopped()
}

/// Hysteresis intervals: maximal runs of adjacent values where the branches differ.
pub fn hysteresis(rows: &WalkRows) -> Vec<Finding> {
    let find = |branch: Branch, v: f64| {
        rows.iter()
            .find(|(s, _)| s.branch == branch && s.value == v)
            .map(|(_, m)| m)
    };
    let mut values: Vec<f64> = rows.iter().map(|(s, _)| s.value).collect();
    values.sort_by(f64::total_cmp);
    values.dedup();
    let mut out: Vec<Finding> = Vec::new();
    let mut open: Option<(f64, f64, f64, f64)> = None; // (from, to, at, widest)
    let close = |open: &mut Option<(f64, f64, f64, f64)>, out: &mut Vec<Finding>| {
        if let Some((from, to, at, _)) = open.take() {
            let (u, d) = (
                find(Branch::Up, at).unwrap(),
                find(Branch::Down, at).unwrap(),
            );
            out.push(Finding {
                kind: "hysteresis",
                branch: "up-down",
                from,
                to,
                at,
                amp: (amplitude(u), amplitude(d)),
                speed: (u.transport_speed, d.transport_speed),
                regime: (regime(u), regime(d)),
            });
        }
    };
    for &v in &values {
        let (Some(u), Some(d)) = (find(Branch::Up, v), find(Branch::Down, v)) else {
            close(&mut open, &mut out);
            continue;
        };
        if !branches_differ(u, d) {
            close(&mut open, &mut out);
            continue;
        }
        let (a, b) = (amplitude(u), amplitude(d));
        let wide = (a - b).abs() / (0.5 * (a + b));
        let wide = if wide.is_finite() { wide } else { 0.0 };
        open = Some(match open {
            None => (v, v, v, wide),
            Some((f, _, at, w)) if w >= wide => (f, v, at, w),
            Some((f, _, _, _)) => (f, v, v, wide),
        });
    }
    close(&mut open, &mut out);
    out
}

/// The side table of the findings beside a ramp CSV.
pub fn jumps_path(csv: &Path) -> PathBuf {
    let mut s = csv.as_os_str().to_owned();
    s.push(".jumps.csv");
    PathBuf::from(s)
}

/// Writes a ramp's rows: `instance`, the swept columns, the ramped key, `branch`, every
/// metric; and the findings: `instance`, the swept columns, `kind`, `branch`, `from`, `to`,
/// `at`, `amp_from`, `amp_to`, `speed_from`, `speed_to`, `regime_from`, `regime_to`.
pub struct RampSink {
    rows: csv::Writer<std::fs::File>,
    jumps: csv::Writer<std::fs::File>,
    path: PathBuf,
    line: Vec<String>,
}

fn csv_err(path: &Path, e: csv::Error) -> Error {
    Error::Output {
        path: path.to_path_buf(),
        cause: std::io::Error::other(e.to_string()),
    }
}

impl RampSink {
    /// Create both files and write their headers.
    pub fn create(path: &Path, swept: &[String], key: &str) -> Result<RampSink> {
        let open = |p: &Path| csv::Writer::from_path(p).map_err(|e| csv_err(p, e));
        let mut rows = open(path)?;
        let mut head: Vec<String> = vec!["instance".into()];
        head.extend(swept.iter().cloned());
        head.push(key.to_string());
        head.push("branch".into());
        head.extend(METRIC_COLUMNS.iter().map(|c| c.0.to_string()));
        rows.write_record(&head).map_err(|e| csv_err(path, e))?;
        let jp = jumps_path(path);
        let mut jumps = open(&jp)?;
        let mut head: Vec<String> = vec!["instance".into()];
        head.extend(swept.iter().cloned());
        for c in [
            "kind",
            "branch",
            "from",
            "to",
            "at",
            "amp_from",
            "amp_to",
            "speed_from",
            "speed_to",
            "regime_from",
            "regime_to",
        ] {
            head.push(c.into());
        }
        jumps.write_record(&head).map_err(|e| csv_err(&jp, e))?;
        Ok(RampSink {
            rows,
            jumps,
            path: path.to_path_buf(),
            line: Vec::new(),
        })
    }

    /// Write one walk's rows and findings.
    pub fn write(
        &mut self,
        instance: u64,
        swept: &[f64],
        rows: &WalkRows,
        found: &[Finding],
        precision: Precision,
    ) -> Result<()> {
        let real = |v: f64| {
            let mut s = String::new();
            push_real(&mut s, v);
            s
        };
        for (step, m) in rows {
            self.line.clear();
            self.line.push(instance.to_string());
            self.line.extend(swept.iter().map(|&v| real(v)));
            self.line.push(real(step.value));
            self.line.push(step.branch.as_str().into());
            for c in m.cells() {
                let mut s = String::new();
                push_cell(&mut s, &c, precision);
                self.line.push(s);
            }
            self.rows
                .write_record(&self.line)
                .map_err(|e| csv_err(&self.path, e))?;
        }
        for f in found {
            self.line.clear();
            self.line.push(instance.to_string());
            self.line.extend(swept.iter().map(|&v| real(v)));
            self.line.push(f.kind.into());
            self.line.push(f.branch.into());
            for v in [f.from, f.to, f.at, f.amp.0, f.amp.1, f.speed.0, f.speed.1] {
                self.line.push(real(v));
            }
            self.line.push(f.regime.0.into());
            self.line.push(f.regime.1.into());
            let jp = jumps_path(&self.path);
            self.jumps
                .write_record(&self.line)
                .map_err(|e| csv_err(&jp, e))?;
        }
        Ok(())
    }

    /// Flush both files.
    pub fn flush(&mut self) -> Result<()> {
        let io = |p: PathBuf| move |cause| Error::Output { path: p, cause };
        self.rows.flush().map_err(io(self.path.clone()))?;
        self.jumps.flush().map_err(io(jumps_path(&self.path)))
    }
}

/// One line of the end-of-run summary for a finding of grid point `instance` (`point`: its
/// swept values), with the ramped key's name and unit.
pub fn describe(instance: u64, point: &str, key: &str, unit: &str, f: &Finding) -> String {
    let mm = |v: f64| v * 1e3;
    let mut s = format!("ramp instance {instance} ({point}): ");
    if f.kind == "jump" {
        let _ = write!(
            s,
            "jump on the {} branch, {key} {} -> {} {unit}: amplitude {:.4} -> {:.4} mm, \
             regime {} -> {}, speed {:.2} -> {:.2} mm/s",
            f.branch,
            f.from,
            f.to,
            mm(f.amp.0),
            mm(f.amp.1),
            f.regime.0,
            f.regime.1,
            mm(f.speed.0),
            mm(f.speed.1)
        );
    } else {
        let _ = write!(
            s,
            "hysteresis interval {key} {} .. {} {unit}: widest at {}: amplitude up {:.4} / \
             down {:.4} mm, speed up {:.2} / down {:.2} mm/s",
            f.from,
            f.to,
            f.at,
            mm(f.amp.0),
            mm(f.amp.1),
            mm(f.speed.0),
            mm(f.speed.1)
        );
    }
    s
}

/// The walks of a range of grid points, as the backend takes them.
pub fn walks_of(
    sw: &Sweep,
    range: std::ops::Range<u64>,
) -> Result<Vec<Vec<(RampStep, Instance, Timing)>>> {
    range.map(|i| sw.ramp_walk(i)).collect()
}

/// Run the walks of grid points `range` on `backend`: their rows, in order, per grid point.
pub fn run_range(
    sw: &Sweep,
    backend: &mut dyn Backend,
    range: std::ops::Range<u64>,
) -> Result<Vec<WalkRows>> {
    let walks = walks_of(sw, range)?;
    let plain: Vec<Vec<(Instance, Timing)>> = walks
        .iter()
        .map(|w| w.iter().map(|(_, i, t)| (*i, *t)).collect())
        .collect();
    let rows = backend.run_walks(&plain)?;
    Ok(walks
        .iter()
        .zip(rows)
        .map(|(w, r)| w.iter().map(|(s, _, _)| *s).zip(r).collect())
        .collect())
}

/// What a ramp run did: rows and findings written, and the time.
#[derive(Clone, Debug, Default)]
pub struct RampOutcome {
    /// Rows written (grid points times values visited).
    pub rows: u64,
    /// Grid points walked.
    pub walks: u64,
    /// Nominal steps integrated, in all.
    pub steps: f64,
    /// Stopped rows.
    pub stopped: u64,
    /// Summary lines of every finding, in grid order.
    pub findings: Vec<String>,
    /// Wall time, s.
    pub wall_s: f64,
    /// Rows per regime and flag.
    pub tally: crate::runner::RunReport,
}

/// Run every walk of `sw` into `out` (and its `.jumps.csv`), `batch` grid points at a time.
pub fn run_all(
    sw: &Sweep,
    backend: &mut dyn Backend,
    out: &Path,
    batch: u64,
) -> Result<RampOutcome> {
    let ramp = sw.ramp.as_ref().expect("a sweep with [ramp]");
    let started = Instant::now();
    let mut sink = RampSink::create(out, &sw.columns(), ramp.key.key)?;
    let n = sw.instance_count();
    let mut outcome = RampOutcome::default();
    let mut first = 0;
    while first < n {
        let last = (first + batch.max(1)).min(n);
        let walks = run_range(sw, backend, first..last)?;
        for (k, rows) in walks.iter().enumerate() {
            let i = first + k as u64;
            let mut found = jumps(rows);
            found.extend(hysteresis(rows));
            sink.write(i, &sw.column_values(i), rows, &found, backend.precision())?;
            outcome.rows += rows.len() as u64;
            outcome.stopped += rows.iter().filter(|(_, m)| m.stopped()).count() as u64;
            rows.iter().for_each(|(_, m)| outcome.tally.tally(m));
            for f in &found {
                outcome
                    .findings
                    .push(describe(i, &sw.point(i), ramp.key.key, ramp.key.unit, f));
            }
        }
        sink.flush()?;
        outcome.walks += last - first;
        first = last;
    }
    for i in 0..n {
        for (_, _, t) in sw.ramp_walk(i)? {
            outcome.steps += t.t_end / t.dt;
        }
    }
    outcome.wall_s = started.elapsed().as_secs_f64();
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::Regime;

    fn row(v: f64, branch: Branch, amp: f64, speed: f64, regime: Regime) -> (RampStep, Metrics) {
        let m = Metrics {
            amp_x: 0.0,
            amp_y: amp,
            transport_speed: speed,
            regime: Some(regime),
            ..Metrics::nan()
        };
        (RampStep { value: v, branch }, m)
    }

    #[test]
    fn a_jump_is_a_factor_1_25_or_a_regime_change_between_neighbours_of_one_branch() {
        use Branch::{Down, Up};
        let h = Regime::Hop;
        let rows = vec![
            row(1.0, Up, 1.0, 0.0, h),
            row(2.0, Up, 1.24, 0.0, h),              // x1.24: no jump
            row(3.0, Up, 1.56, 0.0, h),              // x1.258: a jump
            row(4.0, Up, 1.56, 0.0, Regime::Stick),  // regime: a jump
            row(4.0, Down, 5.0, 0.0, Regime::Stick), // across branches: never
            row(3.0, Down, 4.1, 0.0, Regime::Stick), // 5/4.1 = 1.22: none
        ];
        let j = jumps(&rows);
        let pairs: Vec<(f64, f64)> = j.iter().map(|f| (f.from, f.to)).collect();
        assert_eq!(pairs, vec![(2.0, 3.0), (3.0, 4.0)]);
        assert_eq!(j[1].regime, ("hop", "stick"));
    }

    #[test]
    fn hysteresis_is_2_percent_in_amplitude_or_the_speed_tolerance_over_adjacent_values() {
        use Branch::{Down, Up};
        let h = Regime::Hop;
        let up = [
            (1.0, 1.0, 0.010),
            (2.0, 1.0, 0.010),
            (3.0, 1.0, 0.010),
            (4.0, 1.0, 0.010),
        ];
        let down = [
            (4.0, 1.019, 0.010), // 1.9 %: the same
            (3.0, 1.03, 0.010),  // 3 %: differs
            (2.0, 1.0, 0.0106),  // 0.6 mm/s > 0.5 mm/s: differs
            (1.0, 1.0, 0.0104),  // 0.4 mm/s: the same
        ];
        let mut rows: Vec<_> = up.iter().map(|&(v, a, s)| row(v, Up, a, s, h)).collect();
        rows.extend(down.iter().map(|&(v, a, s)| row(v, Down, a, s, h)));
        let found = hysteresis(&rows);
        assert_eq!(found.len(), 1, "{found:?}");
        assert_eq!((found[0].from, found[0].to, found[0].at), (2.0, 3.0, 3.0));
        assert_eq!(found[0].amp, (1.0, 1.03));
    }
}
