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

/// Which instances have a column.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Group {
    /// Every trace.
    Always,
    /// two_mass machines.
    TwoMass,
    /// Electromagnetic drives.
    Magnet,
    /// With material on the tray.
    Material,
    /// With material, once per layer j = 1..K (`{j}` in the name is the layer number).
    PerLayer,
}

/// Every trace column in order: name, unit, meaning, which instances have it. The one list the
/// header and `trace --help` are made from (a new column is one more line here and one more
/// value in [`TraceWriter::sample`]).
pub const TRACE_COLUMNS: &[(&str, &str, &str, Group)] = &[
    ("t", "s", "time", Group::Always),
    ("x", "m", "tray displacement along the tray", Group::Always),
    (
        "y",
        "m",
        "tray displacement normal to the tray",
        Group::Always,
    ),
    ("vx", "m/s", "tray velocity along the tray", Group::Always),
    (
        "vy",
        "m/s",
        "tray velocity normal to the tray",
        Group::Always,
    ),
    (
        "ax",
        "m/s^2",
        "tray acceleration along the tray",
        Group::Always,
    ),
    (
        "ay",
        "m/s^2",
        "tray acceleration normal to the tray",
        Group::Always,
    ),
    (
        "force",
        "N",
        "drive force F along the vibration direction (0 for a kinematic tray)",
        Group::Always,
    ),
    (
        "s1",
        "m",
        "active mass displacement along the vibration direction",
        Group::TwoMass,
    ),
    ("v1", "m/s", "active mass velocity", Group::TwoMass),
    ("s2", "m", "reactive mass displacement", Group::TwoMass),
    ("v2", "m/s", "reactive mass velocity", Group::TwoMass),
    ("phi", "Wb", "magnetic flux Phi", Group::Magnet),
    ("gap", "m", "air gap delta - s", Group::Magnet),
    (
        "u",
        "m",
        "material position along the tray",
        Group::Material,
    ),
    (
        "vu",
        "m/s",
        "material velocity along the tray",
        Group::Material,
    ),
    ("v_r", "m/s", "slip velocity u' - x'", Group::Material),
    (
        "f_t",
        "N",
        "tangential force of the tray on the material",
        Group::Material,
    ),
    ("w{j}", "m", "normal position of layer j", Group::PerLayer),
    (
        "vw{j}",
        "m/s",
        "normal velocity of layer j",
        Group::PerLayer,
    ),
    ("n{j}", "N", "normal force under layer j", Group::PerLayer),
    (
        "contact",
        "-",
        "state of the bottom layer: flight | stick | slide",
        Group::Material,
    ),
    (
        "window",
        "-",
        "0 while settling, 1 in the measurement window (t >= the settling time)",
        Group::Always,
    ),
];

/// The column table as text for `trace --help`.
pub fn columns_help() -> String {
    let mut s = String::from(
        "Columns (one row per kept step and per contact change; j = 1..K is the layer):\n",
    );
    for (name, unit, doc, group) in TRACE_COLUMNS {
        let when = match group {
            Group::Always => "",
            Group::TwoMass => " [two_mass]",
            Group::Magnet => " [electromagnetic drive]",
            Group::Material | Group::PerLayer => " [with material]",
        };
        s.push_str(&format!("  {name:<8} {unit:<6} {doc}{when}\n"));
    }
    s
}

/// Which optional column groups a trace has.
struct Columns {
    two_mass: bool,
    magnet: bool,
    layers: usize,
}

impl Columns {
    fn has(&self, g: Group) -> bool {
        match g {
            Group::Always => true,
            Group::TwoMass => self.two_mass,
            Group::Magnet => self.magnet,
            Group::Material | Group::PerLayer => self.layers > 0,
        }
    }

    fn header(&self) -> Vec<String> {
        let mut h = Vec::new();
        let mut i = 0;
        while i < TRACE_COLUMNS.len() {
            let (name, _, _, g) = TRACE_COLUMNS[i];
            if g == Group::PerLayer {
                // A run of per-layer columns repeats as a block per layer: w1, vw1, n1, w2, ...
                let block: Vec<&str> = TRACE_COLUMNS[i..]
                    .iter()
                    .take_while(|c| c.3 == Group::PerLayer)
                    .map(|c| c.0)
                    .collect();
                if self.has(g) {
                    for j in 1..=self.layers {
                        h.extend(block.iter().map(|n| n.replace("{j}", &j.to_string())));
                    }
                }
                i += block.len();
                continue;
            }
            if self.has(g) {
                h.push(name.to_string());
            }
            i += 1;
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
    t_settle: f64,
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
        self.row
            .push((if p.t >= self.t_settle { "1" } else { "0" }).to_string());
        if let Err(e) = self.out.write_record(&self.row) {
            self.error = Some(e);
        }
    }
}

/// True when writing failed because the reader went away (`trace ... | head`): not an error
/// for the user, the trace just ends.
pub fn is_broken_pipe(e: &Error) -> bool {
    let io = match e {
        Error::Io { cause, .. } => Some(cause.kind()),
        Error::Csv { cause, .. } => match cause.kind() {
            csv::ErrorKind::Io(io) => Some(io.kind()),
            _ => None,
        },
        _ => None,
    };
    io == Some(std::io::ErrorKind::BrokenPipe)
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
        t_settle: timing.t_settle,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_follows_the_table() {
        let c = Columns {
            two_mass: false,
            magnet: true,
            layers: 2,
        };
        assert_eq!(
            c.header().join(","),
            "t,x,y,vx,vy,ax,ay,force,phi,gap,u,vu,v_r,f_t,w1,vw1,n1,w2,vw2,n2,contact,window"
        );
        let help = columns_help();
        for (name, unit, _, _) in TRACE_COLUMNS {
            assert!(help
                .lines()
                .any(|l| l.trim_start().starts_with(name) && l.contains(unit)));
        }
    }
}
