//! `check` of a sweep with `[ramp]` (MODEL.md section 8): the walks of a sample of grid points
//! on the checked backend and on the reference, every row compared point by point with the
//! rules and tolerances of ordinary rows ([`super::point_mismatches`]). Rows the reference
//! finds aperiodic or unsettled (chaotic: f32 and f64 trajectories part ways) are not
//! compared point by point; a walk without such rows must also find the same jumps. Verdict:
//! at least the robust rate (97 %) of the compared rows agree, and the jumps of every walk
//! without chaotic rows are the same (branch and pair of values).

use std::fmt;
use std::time::Instant;

use super::{point_mismatches, RowScales, Tolerances};
use crate::analysis::ramp::{jumps, run_range, WalkRows};
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::metrics::Regime;
use crate::sweep::Sweep;

/// What the ramp check found.
#[derive(Clone, Debug, Default)]
pub struct RampCheck {
    /// Grid points walked.
    pub walks: usize,
    /// Rows in all (per backend).
    pub rows: usize,
    /// Rows compared point by point.
    pub compared: usize,
    /// Of them, rows that agree in every column.
    pub agreed: usize,
    /// Walks whose jumps were compared, and of them those with the same jumps.
    pub jump_walks: (usize, usize),
    /// Jumps found by the checked backend and by the reference, in all.
    pub jumps: (usize, usize),
    /// The first disagreements, one line each.
    pub examples: Vec<String>,
    /// The required rate.
    pub rate: f64,
    /// The backends' devices and times, s.
    pub devices: (String, String),
    /// See `devices`.
    pub seconds: (f64, f64),
}

impl RampCheck {
    /// Whether the backend passed.
    pub fn passed(&self) -> bool {
        self.compared > 0
            && self.agreed as f64 >= self.rate * self.compared as f64
            && self.jump_walks.0 == self.jump_walks.1
    }
}

impl fmt::Display for RampCheck {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "ramp check: {} walks, {} rows each side",
            self.walks, self.rows
        )?;
        writeln!(
            f,
            "  checked:   {} ({:.2} s)",
            self.devices.0, self.seconds.0
        )?;
        writeln!(
            f,
            "  reference: {} ({:.2} s)",
            self.devices.1, self.seconds.1
        )?;
        writeln!(
            f,
            "  rows point by point: {} of {} agree (need {:.0} %); {} chaotic rows not compared",
            self.agreed,
            self.compared,
            self.rate * 100.0,
            self.rows - self.compared
        )?;
        writeln!(
            f,
            "  jumps: {} checked, {} reference; the same in {} of {} walks without chaotic rows",
            self.jumps.0, self.jumps.1, self.jump_walks.1, self.jump_walks.0
        )?;
        for e in &self.examples {
            writeln!(f, "  mismatch: {e}")?;
        }
        write!(
            f,
            "  verdict: {}",
            if self.passed() { "PASS" } else { "FAIL" }
        )
    }
}

/// Walk `sample` grid points (evenly spread over the grid) on `checked` and `reference`.
pub fn check_ramp(
    sweep: &Sweep,
    checked: &mut dyn Backend,
    reference: &mut dyn Backend,
    sample: usize,
    tol: &Tolerances,
) -> Result<RampCheck> {
    let n = sweep.instance_count();
    let k = (sample as u64).min(n);
    if k == 0 {
        return Err(Error::Usage("check: no ramp walk to check".into()));
    }
    let points: Vec<u64> = (0..k).map(|j| j * n / k).collect();
    let run = |be: &mut dyn Backend| -> Result<(Vec<WalkRows>, f64)> {
        let t0 = Instant::now();
        let mut out = Vec::with_capacity(points.len());
        for &i in &points {
            out.extend(run_range(sweep, be, i..i + 1)?);
        }
        Ok((out, t0.elapsed().as_secs_f64()))
    };
    let (got, t_checked) = run(checked)?;
    let (want, t_reference) = run(reference)?;
    let mut rep = RampCheck {
        walks: points.len(),
        rate: tol.robust_rate,
        devices: (
            format!("{}: {}", checked.name(), checked.device()),
            format!("{}: {}", reference.name(), reference.device()),
        ),
        seconds: (t_checked, t_reference),
        ..RampCheck::default()
    };
    for ((&i, g), r) in points.iter().zip(&got).zip(&want) {
        let walk = sweep.ramp_walk(i)?;
        let mut chaotic = false;
        for (((step, inst, timing), (_, gm)), (_, rm)) in walk.iter().zip(g).zip(r) {
            rep.rows += 1;
            if matches!(rm.regime, Some(Regime::Aperiodic | Regime::Unsettled)) {
                chaotic = true;
                continue;
            }
            rep.compared += 1;
            let bad = point_mismatches(gm, rm, tol, &RowScales::of(inst, timing));
            if bad.is_empty() {
                rep.agreed += 1;
            } else if rep.examples.len() < 10 {
                let what: Vec<String> = bad
                    .iter()
                    .map(|m| format!("{} {} vs {} ({})", m.metric, m.gpu, m.reference, m.allowed))
                    .collect();
                rep.examples.push(format!(
                    "instance {i} ({}) {}={} {}: {}",
                    sweep.point(i),
                    sweep.ramp.as_ref().map_or("", |r| r.key.key),
                    step.value,
                    step.branch.as_str(),
                    what.join("; ")
                ));
            }
        }
        let key = |w: &WalkRows| {
            jumps(w)
                .iter()
                .map(|j| (j.branch, j.from.to_bits(), j.to.to_bits()))
                .collect::<Vec<_>>()
        };
        let (kg, kr) = (key(g), key(r));
        rep.jumps.0 += kg.len();
        rep.jumps.1 += kr.len();
        if !chaotic {
            rep.jump_walks.0 += 1;
            rep.jump_walks.1 += usize::from(kg == kr);
        }
    }
    Ok(rep)
}
