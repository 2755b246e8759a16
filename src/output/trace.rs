//! The time series of one instance (the paper's oscillograms): tray, machine, flux, material
//! layers, contact forces and contact state, one row per step and per event.

use std::io::Write;

use crate::cpu::dynamics::{vw, w, Body, Friction, Phase, MACH, PHI, U, VU};
use crate::cpu::{simulate_observed, Observer, Sample};
use crate::error::{Error, Result};
use crate::metrics::Metrics;
use crate::model::{Drive, Instance};
use crate::output::csv_sink::format_real;
use crate::sweep::Timing;

/// Which optional column groups a trace has.
struct Columns {
    two_mass: bool,
    magnet: bool,
    layers: usize,
}

impl Columns {
    fn header(&self) -> Vec<String> {
        let mut h: Vec<String> = ["t", "x", "y", "vx", "vy", "ax", "ay", "force"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        if self.two_mass {
            h.extend(["s1", "v1", "s2", "v2"].iter().map(|s| s.to_string()));
        }
        if self.magnet {
            h.extend(["phi", "gap"].iter().map(|s| s.to_string()));
        }
        if self.layers > 0 {
            h.extend(["u", "vu", "v_r", "f_t"].iter().map(|s| s.to_string()));
            for j in 1..=self.layers {
                h.push(format!("w{j}"));
                h.push(format!("vw{j}"));
                h.push(format!("n{j}"));
            }
            h.push("contact".to_string());
        }
        h
    }
}

struct TraceWriter<W: Write> {
    out: csv::Writer<W>,
    cols: Columns,
    every: u64,
    seen: u64,
    last_mode: Option<crate::cpu::dynamics::Mode>,
    error: Option<csv::Error>,
    row: Vec<String>,
}

impl<W: Write> Observer for TraceWriter<W> {
    fn sample(&mut self, p: &Sample<'_>) {
        // Keep every `every`-th step, and every sample where the contact mode changed.
        let changed = self.last_mode != Some(*p.mode);
        self.last_mode = Some(*p.mode);
        self.seen += 1;
        if !changed && self.every > 1 && !(self.seen - 1).is_multiple_of(self.every) {
            return;
        }
        if self.error.is_some() {
            return;
        }
        let a = p.aux;
        let s = p.s;
        self.row.clear();
        for v in [p.t, a.x, a.y, a.vx, a.vy, a.ax, a.ay, a.force] {
            self.row.push(format_real(v));
        }
        if self.cols.two_mass {
            for i in 0..4 {
                self.row.push(format_real(s[MACH + i]));
            }
        }
        if self.cols.magnet {
            self.row.push(format_real(s[PHI]));
            self.row.push(format_real(a.gap));
        }
        if self.cols.layers > 0 {
            for v in [s[U], s[VU], s[VU] - a.vx, a.f_t] {
                self.row.push(format_real(v));
            }
            for j in 0..self.cols.layers {
                self.row.push(format_real(s[w(j)]));
                self.row.push(format_real(s[vw(j)]));
                self.row.push(format_real(a.n[j]));
            }
            let loaded = if p.ctx.rigid {
                p.mode.rigid_contact
            } else {
                p.mode.phase[0] == Phase::Pressing
            };
            let state = match (loaded, p.mode.friction) {
                (false, _) | (true, Friction::Free) => "flight",
                (true, Friction::Stick) => "stick",
                (true, Friction::Slide(_)) => "slide",
            };
            self.row.push(state.to_string());
        }
        if let Err(e) = self.out.write_record(&self.row) {
            self.error = Some(e);
        }
    }
}

/// Integrate one instance with the f64 reference and write its trace as CSV to `out`.
/// `every`: keep every n-th step (events are always kept). `label` names `out` in errors.
pub fn write_trace<W: Write>(
    inst: &Instance,
    timing: &Timing,
    out: W,
    every: u64,
    label: &str,
) -> Result<Metrics> {
    let body = crate::cpu::dynamics::Ctx::new(inst).body;
    let cols = Columns {
        two_mass: matches!(body, Body::TwoMass),
        magnet: matches!(inst.drive, Drive::Electromagnetic { .. }),
        layers: inst.material.map(|m| m.layers).unwrap_or(0),
    };
    let csv_err = |cause| Error::Csv {
        path: label.into(),
        cause,
    };
    let mut out = csv::Writer::from_writer(out);
    out.write_record(cols.header()).map_err(csv_err)?;
    let mut tw = TraceWriter {
        out,
        cols,
        every: every.max(1),
        seen: 0,
        last_mode: None,
        error: None,
        row: Vec::new(),
    };
    let m = simulate_observed(inst, timing, &mut tw);
    if let Some(e) = tw.error.take() {
        return Err(csv_err(e));
    }
    tw.out.flush().map_err(|cause| Error::Io {
        path: label.into(),
        cause,
    })?;
    Ok(m)
}
