//! The time series of one instance (the paper's oscillograms): tray, machine, flux, material
//! layers, contact forces and contact state, one row per step and per event. Only formats and
//! writes the samples an integrator hands over (`crate::trace`); it runs nothing.

use std::io::Write;

use crate::error::{Error, Result};
use crate::output::csv_sink::format_real;
use crate::trace::{TracePoint, TraceShape, TraceSink};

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
        "event",
        "-",
        "what happened since the row before, several joined by + (empty: nothing): touchdown (the \
         bottom layer lands), impact (a touchdown that counts as an impact by MODEL.md section 4, \
         or a chatter taken as plastic whose rebounds count), lift_off (the bottom layer stops \
         carrying load), stick, slip (sliding after sticking), window_start, window_end; rows \
         with an event are always kept",
        Group::Always,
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
        "Columns (one row per kept step, per contact change and per event; j = 1..K is the layer):\n",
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

/// A [`TraceSink`] that writes CSV: the header from the shape, then one row per sample.
/// Writing errors are kept and returned by [`TraceCsv::finish`] (the samples after one are
/// dropped).
pub struct TraceCsv<W: Write> {
    out: csv::Writer<W>,
    cols: Columns,
    label: String,
    error: Option<csv::Error>,
    row: Vec<String>,
}

impl<W: Write> TraceCsv<W> {
    /// A trace to `out`; `label` names it in errors.
    pub fn new(out: W, label: &str) -> TraceCsv<W> {
        TraceCsv {
            out: csv::Writer::from_writer(out),
            cols: Columns {
                two_mass: false,
                magnet: false,
                layers: 0,
            },
            label: label.into(),
            error: None,
            row: Vec::new(),
        }
    }

    /// Flush, and report the first writing error.
    pub fn finish(mut self) -> Result<()> {
        let label = self.label.clone();
        if let Some(cause) = self.error.take() {
            return Err(Error::Csv {
                path: label.into(),
                cause,
            });
        }
        self.out.flush().map_err(|cause| Error::Io {
            path: label.into(),
            cause,
        })
    }

    fn write_row(&mut self) {
        if self.error.is_none() {
            if let Err(e) = self.out.write_record(&self.row) {
                self.error = Some(e);
            }
        }
    }
}

impl<W: Write> TraceSink for TraceCsv<W> {
    fn start(&mut self, shape: &TraceShape) {
        self.cols = Columns {
            two_mass: shape.two_mass,
            magnet: shape.magnet,
            layers: shape.layers,
        };
        self.row = self.cols.header();
        self.write_row();
    }

    fn point(&mut self, p: &TracePoint) {
        if self.error.is_some() {
            return;
        }
        self.row.clear();
        for v in [p.t, p.x, p.y, p.vx, p.vy, p.ax, p.ay, p.force] {
            self.row.push(format_real(v));
        }
        if self.cols.two_mass {
            for v in p.masses {
                self.row.push(format_real(v));
            }
        }
        if self.cols.magnet {
            self.row.push(format_real(p.phi));
            self.row.push(format_real(p.gap));
        }
        if self.cols.layers > 0 {
            for v in [p.u, p.vu, p.v_r, p.f_t] {
                self.row.push(format_real(v));
            }
            for l in &p.layers {
                self.row.push(format_real(l.w));
                self.row.push(format_real(l.vw));
                self.row.push(format_real(l.n));
            }
            self.row.push(p.contact.as_str().to_string());
        }
        self.row.push(p.events.names());
        self.row
            .push((if p.window { "1" } else { "0" }).to_string());
        self.write_row();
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
            "t,x,y,vx,vy,ax,ay,force,phi,gap,u,vu,v_r,f_t,w1,vw1,n1,w2,vw2,n2,contact,event,window"
        );
        let help = columns_help();
        for (name, unit, _, _) in TRACE_COLUMNS {
            assert!(help
                .lines()
                .any(|l| l.trim_start().starts_with(name) && l.contains(unit)));
        }
    }
}
