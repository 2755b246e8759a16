//! Oscillograms of a trace (the paper's Figs 2, 9, 10, 16-19): a [`TraceSink`] that keeps the
//! samples of chosen cycles ([`TraceRecorder`]), and their drawing: tray x and y, material u
//! and w, velocities, normal and friction force against time, with stick, slide and flight
//! shaded and the measured window marked ([`draw_oscillogram`]); or phase portraits of the
//! tray and of the material relative to it ([`draw_portrait`]). Never runs an integrator.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::draw::{err, DrawResult};
use super::{display_unit, snap, ImageFormat, FONT};
use crate::error::{Error, Result};
use crate::results::short_number;
use crate::trace::{ContactState, TracePoint, TraceShape, TraceSink};

/// The time span of `count` whole cycles from cycle `first` (cycle k spans [k/f, (k+1)/f));
/// `first` None: the run's last `count` cycles. A one-line error when they are not in the run.
pub fn cycle_span(
    frequency: f64,
    t_end: f64,
    first: Option<u64>,
    count: u64,
) -> Result<(f64, f64)> {
    let total = (t_end * frequency + 1e-9).floor() as u64;
    if count == 0 || count > total {
        return Err(Error::Usage(format!(
            "trace: --cycles {count}: must be in 1..={total} (the run's whole cycles)"
        )));
    }
    let first = first.unwrap_or(total - count);
    if first + count > total {
        return Err(Error::Usage(format!(
            "trace: --from-cycle {first} with --cycles {count}: the run has cycles 0..={} ",
            total - 1
        )));
    }
    Ok((first as f64 / frequency, (first + count) as f64 / frequency))
}

/// A sink that keeps the samples inside a time span (and the one just before it, so that
/// the first interval is shaded by its state).
#[derive(Debug)]
pub struct TraceRecorder {
    span: (f64, f64),
    shape: Option<TraceShape>,
    points: Vec<TracePoint>,
    before: Option<TracePoint>,
    window_start: Option<f64>,
}

impl TraceRecorder {
    /// Keep the samples with t in `span` = (start, end), s.
    pub fn new(span: (f64, f64)) -> TraceRecorder {
        TraceRecorder {
            span,
            shape: None,
            points: Vec::new(),
            before: None,
            window_start: None,
        }
    }

    /// The kept samples.
    pub fn points(&self) -> &[TracePoint] {
        &self.points
    }
}

impl TraceSink for TraceRecorder {
    fn start(&mut self, shape: &TraceShape) {
        self.shape = Some(*shape);
    }

    fn point(&mut self, p: &TracePoint) {
        if p.window && self.window_start.is_none() {
            self.window_start = Some(p.t);
        }
        let eps = 1e-12 * self.span.1.abs().max(1.0);
        if p.t < self.span.0 - eps {
            self.before = Some(p.clone());
        } else if p.t <= self.span.1 + eps {
            if self.points.is_empty() {
                if let Some(b) = self.before.take() {
                    self.points.push(b);
                }
            }
            self.points.push(p.clone());
        }
    }
}

/// Hands every sample to two sinks (a trace's CSV and its plot).
pub struct Tee<'a, A: TraceSink, B: TraceSink>(pub &'a mut A, pub &'a mut B);

impl<A: TraceSink, B: TraceSink> TraceSink for Tee<'_, A, B> {
    fn start(&mut self, shape: &TraceShape) {
        self.0.start(shape);
        self.1.start(shape);
    }
    fn point(&mut self, p: &TracePoint) {
        self.0.point(p);
        self.1.point(p);
    }
}

/// The shading of a contact state (light, so the curves stay legible).
fn state_colour(c: ContactState) -> RGBColor {
    match c {
        ContactState::Stick => RGBColor(215, 215, 215),
        ContactState::Slide => RGBColor(198, 219, 239),
        ContactState::Flight => RGBColor(255, 237, 160),
    }
}

/// The colour of a phase portrait's path in a contact state.
fn path_colour(c: ContactState) -> RGBColor {
    match c {
        ContactState::Stick => RGBColor(90, 90, 90),
        ContactState::Slide => RGBColor(33, 102, 172),
        ContactState::Flight => RGBColor(230, 120, 0),
    }
}

/// One curve: its name and value per sample.
type Curve<'a> = (&'a str, RGBColor, Box<dyn Fn(&TracePoint) -> f64 + 'a>);

/// The panels of an oscillogram: title, unit, curves.
fn panels(shape: &TraceShape, u0: f64) -> Vec<(&'static str, &'static str, Vec<Curve<'static>>)> {
    let blue = RGBColor(31, 119, 180);
    let red = RGBColor(214, 39, 40);
    let green = RGBColor(44, 160, 44);
    let purple = RGBColor(148, 103, 189);
    let material = shape.layers > 0;
    let mut out: Vec<(&str, &str, Vec<Curve>)> = Vec::new();
    let mut along: Vec<Curve> = vec![("tray x", blue, Box::new(|p: &TracePoint| p.x))];
    let mut normal: Vec<Curve> = vec![("tray y", blue, Box::new(|p: &TracePoint| p.y))];
    let mut vel: Vec<Curve> = vec![
        ("tray x'", blue, Box::new(|p: &TracePoint| p.vx)),
        ("tray y'", purple, Box::new(|p: &TracePoint| p.vy)),
    ];
    if material {
        along.push((
            "material u - u(start)",
            red,
            Box::new(move |p: &TracePoint| p.u - u0),
        ));
        normal.push(("layer 1 w", red, Box::new(|p: &TracePoint| p.layers[0].w)));
        if shape.layers > 1 {
            let top = shape.layers - 1;
            normal.push((
                "top layer w",
                green,
                Box::new(move |p: &TracePoint| p.layers[top].w),
            ));
        }
        vel.push(("material u'", red, Box::new(|p: &TracePoint| p.vu)));
        vel.push((
            "layer 1 w'",
            green,
            Box::new(|p: &TracePoint| p.layers[0].vw),
        ));
    }
    out.push(("displacement along the tray", "m", along));
    out.push(("displacement normal to the tray", "m", normal));
    out.push(("velocities", "m/s", vel));
    if material {
        out.push((
            "forces on the material",
            "N",
            vec![
                (
                    "normal force N1",
                    blue,
                    Box::new(|p: &TracePoint| p.layers[0].n),
                ),
                ("friction force F_t", red, Box::new(|p: &TracePoint| p.f_t)),
            ],
        ));
    } else {
        out.push((
            "drive force",
            "N",
            vec![("F", blue, Box::new(|p: &TracePoint| p.force))],
        ));
    }
    out
}

/// Draw the recorded cycles as an oscillogram (`portrait` false) or as phase portraits, to a
/// `.png` or `.svg` file.
pub fn draw_trace(rec: &TraceRecorder, title: &str, portrait: bool, out: &Path) -> Result<()> {
    let format = ImageFormat::of(out)?;
    if rec.points.len() < 2 {
        return Err(Error::Usage(format!(
            "{}: the cycles asked for hold {} samples; nothing to draw",
            out.display(),
            rec.points.len()
        )));
    }
    super::register_font();
    let size = if portrait { (1200, 620) } else { (1100, 1250) };
    let run =
        |r: DrawResult<()>| r.map_err(|e| Error::Run(format!("{}: drawing: {e}", out.display())));
    match format {
        ImageFormat::Png => {
            let root = BitMapBackend::new(out, size).into_drawing_area();
            run(draw_on(&root, rec, title, portrait))?;
            run(root.present().map_err(err))
        }
        ImageFormat::Svg => {
            let root = SVGBackend::new(out, size).into_drawing_area();
            run(draw_on(&root, rec, title, portrait))?;
            run(root.present().map_err(err))
        }
    }
}

fn draw_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rec: &TraceRecorder,
    title: &str,
    portrait: bool,
) -> DrawResult<()> {
    root.fill(&WHITE).map_err(err)?;
    let (head, body) = root.split_vertically(60);
    head.draw(&Text::new(
        title.to_string(),
        (16, 10),
        (FONT, 22).into_font(),
    ))
    .map_err(err)?;
    let swatch = if portrait { path_colour } else { state_colour };
    let mut x = 16;
    // Without material there is no contact state to show.
    let material = rec.shape.is_some_and(|s| s.layers > 0);
    for (name, c) in [
        ("stick", ContactState::Stick),
        ("slide", ContactState::Slide),
        ("flight", ContactState::Flight),
    ] {
        if !material {
            break;
        }
        head.draw(&Rectangle::new([(x, 38), (x + 18, 54)], swatch(c).filled()))
            .map_err(err)?;
        head.draw(&Text::new(name, (x + 24, 38), (FONT, 15).into_font()))
            .map_err(err)?;
        x += 100;
    }
    if !material {
        head.draw(&Text::new("no material", (x, 38), (FONT, 15).into_font()))
            .map_err(err)?;
        x += 110;
    }
    let measured = match rec.window_start {
        Some(t) if t <= rec.span.0 => "all in the measured window".to_string(),
        Some(t) => format!(
            "dashed line: the measured window starts (t = {} s); hatched: settling",
            short_number(t)
        ),
        None => "settling only (no measured window here)".to_string(),
    };
    head.draw(&Text::new(measured, (x + 10, 38), (FONT, 15).into_font()))
        .map_err(err)?;
    if portrait {
        portrait_panels(&body, rec)
    } else {
        oscillogram_panels(&body, rec)
    }
}

/// The time panels, one above the other, sharing the time axis.
fn oscillogram_panels<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    rec: &TraceRecorder,
) -> DrawResult<()> {
    let shape = rec.shape.unwrap_or(TraceShape {
        two_mass: false,
        magnet: false,
        layers: 0,
    });
    let pts = &rec.points;
    let u0 = pts[0].u;
    let list = panels(&shape, u0);
    let areas = area.split_evenly((list.len(), 1));
    let (t0, t1) = (pts[0].t.max(rec.span.0), pts[pts.len() - 1].t);
    let (tf, tu) = display_unit("s", t1.abs());
    for ((name, unit, curves), a) in list.iter().zip(&areas) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for c in curves {
            for p in pts {
                let v = (c.2)(p);
                if v.is_finite() {
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
        }
        if hi <= lo {
            // A constant curve (no force in flight): one unit either side of it.
            let m = if lo.is_finite() && lo != 0.0 {
                0.1 * lo.abs()
            } else {
                1.0
            };
            let c = if lo.is_finite() { lo } else { 0.0 };
            (lo, hi) = (c - m, c + m);
        }
        let pad = 0.08 * (hi - lo);
        let (vf, vu) = display_unit(unit, lo.abs().max(hi.abs()));
        let mut chart = ChartBuilder::on(a)
            .caption(*name, (FONT, 16))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(t0..t1, (lo - pad)..(hi + pad))
            .map_err(err)?;
        let fx = |t: &f64| short_number(t * tf);
        let span = lo.abs().max(hi.abs());
        let fy = |v: &f64| short_number(snap(*v, span) * vf);
        chart
            .configure_mesh()
            .x_desc(format!("t ({tu})"))
            .y_desc(vu)
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()
            .map_err(err)?;
        // Shade each interval by the contact state at its start (with material); settling
        // hatched in grey.
        if shape.layers > 0 {
            chart
                .draw_series(pts.windows(2).map(|w| {
                    Rectangle::new(
                        [(w[0].t.max(t0), lo - pad), (w[1].t, hi + pad)],
                        state_colour(w[1].contact).filled(),
                    )
                }))
                .map_err(err)?;
        }
        if let Some(ws) = rec.window_start.filter(|&t| t > t0 && t <= t1) {
            chart
                .draw_series((0..40).map(|k| {
                    let x = t0 + (ws - t0) * k as f64 / 40.0;
                    PathElement::new(
                        vec![(x, lo - pad), (x + (ws - t0) / 40.0, hi + pad)],
                        RGBColor(150, 150, 150).stroke_width(1),
                    )
                }))
                .map_err(err)?;
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(ws, lo - pad), (ws, hi + pad)],
                    8,
                    5,
                    BLACK.stroke_width(2),
                ))
                .map_err(err)?;
        }
        for c in curves {
            let colour = c.1;
            let values: Vec<(f64, f64)> = pts.iter().map(|p| (p.t, (c.2)(p))).collect();
            // Runs between events, each event's step a segment of its own: the joins of a
            // wide polyline at a jump (a velocity reversed by an impact) draw spikes.
            let mut runs: Vec<&[(f64, f64)]> = Vec::new();
            let mut start = 0;
            for i in 1..pts.len() {
                if !pts[i].events.is_empty() {
                    runs.push(&values[start..i]);
                    runs.push(&values[i - 1..=i]);
                    start = i;
                }
            }
            runs.push(&values[start..]);
            for run in runs.into_iter().filter(|r| r.len() > 1) {
                chart
                    .draw_series(LineSeries::new(run.iter().copied(), colour.stroke_width(2)))
                    .map_err(err)?;
            }
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                .map_err(err)?
                .label(c.0)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

/// Phase portraits: the tray (y, y') and, with material, the bottom layer relative to the
/// tray (w1 - y, w1' - y'), each path coloured by the contact state.
fn portrait_panels<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    rec: &TraceRecorder,
) -> DrawResult<()> {
    let material = rec.shape.is_some_and(|s| s.layers > 0);
    type Pair = fn(&TracePoint) -> (f64, f64);
    let mut list: Vec<(&str, &str, &str, Pair)> =
        vec![("tray, normal to it", "y", "y'", |p| (p.y, p.vy))];
    if material {
        list.push(("layer 1 relative to the tray", "w1 - y", "w1' - y'", |p| {
            (p.layers[0].w - p.y, p.layers[0].vw - p.vy)
        }));
    }
    let areas = area.split_evenly((1, list.len()));
    // Each panel spans at least 2 % of the tray's ranges, so that a layer resting on the
    // tray (relative motion of rounding size) shows as the point it is.
    let mut least = (0.0, 0.0);
    for (n, ((name, xl, yl, f), a)) in list.iter().zip(&areas).enumerate() {
        let pts: Vec<(f64, f64)> = rec.points.iter().map(f).collect();
        let range = |k: usize, least: f64| {
            let v = pts
                .iter()
                .map(|p| if k == 0 { p.0 } else { p.1 })
                .filter(|v| v.is_finite());
            let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
                (l.min(x), h.max(x))
            });
            let mid = 0.5 * (lo + hi);
            let half = (0.5 * (hi - lo))
                .max(least)
                .max(1e-12 * mid.abs())
                .max(1e-15);
            (mid - 1.08 * half, mid + 1.08 * half)
        };
        let ((x0, x1), (y0, y1)) = (range(0, least.0), range(1, least.1));
        if n == 0 {
            least = (0.01 * (x1 - x0), 0.01 * (y1 - y0));
        }
        let (xf, xu) = display_unit("m", x0.abs().max(x1.abs()));
        let (yf, yu) = display_unit("m/s", y0.abs().max(y1.abs()));
        let mut chart = ChartBuilder::on(a)
            .caption(*name, (FONT, 16))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        let (xs, ys) = (x0.abs().max(x1.abs()), y0.abs().max(y1.abs()));
        let fx = |v: &f64| short_number(snap(*v, xs) * xf);
        let fy = |v: &f64| short_number(snap(*v, ys) * yf);
        chart
            .configure_mesh()
            .x_desc(format!("{xl} ({xu})"))
            .y_desc(format!("{yl} ({yu})"))
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(rec.points.windows(2).zip(pts.windows(2)).map(|(w, q)| {
                PathElement::new(vec![q[0], q[1]], path_colour(w[1].contact).stroke_width(2))
            }))
            .map_err(err)?;
        // A state without relative motion (a layer resting on the tray) is a point.
        chart
            .draw_series(
                rec.points
                    .iter()
                    .zip(&pts)
                    .map(|(p, &q)| Circle::new(q, 2, path_colour(p.contact).filled())),
            )
            .map_err(err)?;
    }
    Ok(())
}
