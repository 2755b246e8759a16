//! Basin diagrams: every attractor of each point (the side table `<csv>.attractors.csv` of
//! `[basins] states = N`) against one swept axis. Above, each attractor's transport speed as
//! a dot whose area is its basin share; below, the shares stacked to 1, slowest attractor at
//! the bottom. Both colour an attractor by its kind: regime and period (`hop p1`, `hop p2`,
//! `aperiodic`), and the members that reached none (`unsettled`, `stopped`).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::colour::category_colour;
use super::draw::{err, head, padded, DrawResult};
use super::{display_unit, snap, with_unit, AxisView, ImageFormat, PlotKind, PlotOutcome};
use super::{one_axis, stem_of, OneAxis, PlotRequest, Scale, FONT};
use crate::error::{Error, Result};
use crate::results::{number, short_number, Table};

/// One attractor of one point as drawn.
struct Dot {
    /// The point's x in plot coordinates.
    x: f64,
    share: f64,
    speed: f64,
    /// Index into the figure's kinds.
    kind: usize,
}

/// What a basin figure holds.
struct BasinFigure {
    title: String,
    subtitle: String,
    x: AxisView,
    /// Kinds in legend order, with the number of attractors of each.
    kinds: Vec<(String, usize)>,
    /// Per point (ascending x), its attractors slowest first.
    points: Vec<Vec<Dot>>,
}

/// Draw the basins of `table`'s rows against `req.x` (default: the axis that varies).
pub fn basins(table: &Table, req: &PlotRequest, out: &Path) -> Result<PlotOutcome> {
    let format = ImageFormat::of(out)?;
    let fig = gather(table, req)?;
    super::open_image(out)?;
    let size = (1000u32, 860u32);
    let scale = Scale::of(fig.points.iter().flatten().map(|d| d.speed));
    let drawn = match format {
        ImageFormat::Png => {
            let root = BitMapBackend::new(out, size).into_drawing_area();
            draw(&root, &fig, scale.as_ref()).and_then(|_| root.present().map_err(err))
        }
        ImageFormat::Svg => {
            let root = SVGBackend::new(out, size).into_drawing_area();
            draw(&root, &fig, scale.as_ref()).and_then(|_| root.present().map_err(err))
        }
    };
    drawn.map_err(|e| Error::Run(format!("{}: drawing the plot: {e}", out.display())))?;
    Ok(PlotOutcome {
        file: out.to_path_buf(),
        kind: PlotKind::Basins,
        panels: 2,
        scale,
        categories: fig.kinds.clone(),
        contour_segments: 0,
        size,
        points: fig.points.iter().map(Vec::len).sum(),
        jumps: 0,
        bands: 0,
    })
}

/// An attractor's kind as a legend entry: `regime pP` for a periodic one, else the regime.
fn kind_name(regime: &str, period: f64) -> String {
    match regime {
        "aperiodic" | "unsettled" | "stopped" => regime.to_string(),
        r if period.is_finite() && period >= 1.0 => format!("{r} p{}", period as u64),
        r => r.to_string(),
    }
}

/// The legend order: periodic kinds by period then regime, then aperiodic, unsettled, stopped.
fn kind_order(name: &str) -> (usize, u64, String) {
    match name {
        "aperiodic" => (1, 0, String::new()),
        "unsettled" => (2, 0, String::new()),
        "stopped" => (3, 0, String::new()),
        n => {
            let p = n
                .rsplit_once(" p")
                .and_then(|(_, p)| p.parse().ok())
                .unwrap_or(0);
            (0, p, n.to_string())
        }
    }
}

/// Colours of the periodic kinds, by rank: none near the regime colours of aperiodic (red),
/// unsettled (light orange) and stopped (black).
const PERIODIC: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(188, 189, 34),
];

/// The colour of kind `k` of `kinds` (periodic kinds first, in legend order): the regime
/// colours for the words, else one of [`PERIODIC`] by rank.
fn kind_colour(kinds: &[(String, usize)], k: usize) -> RGBColor {
    let name = kinds[k].0.as_str();
    match name {
        "aperiodic" | "unsettled" | "stopped" => category_colour(name, k),
        _ => PERIODIC[k % PERIODIC.len()],
    }
}

/// The attractors of the rows the request selects, per position of its x axis.
fn gather(table: &Table, req: &PlotRequest) -> Result<BasinFigure> {
    let usage = |m: String| Error::Usage(format!("{}: {m}", table.path.display()));
    let OneAxis {
        x,
        position,
        subtitle,
    } = one_axis(table, req, "basin diagram")?;
    let view = AxisView::of(&table.axes[x]);
    let side = crate::analysis::basins::side_path(&table.path);
    let rows = read_attractors(&side)?;
    let mut kinds: Vec<(String, usize)> = Vec::new();
    let mut per: Vec<Vec<(f64, f64, String)>> = vec![Vec::new(); view.coords.len()];
    for (i, share, speed, kind) in rows {
        if let Some(&p) = position.get(&i) {
            match kinds.iter_mut().find(|(n, _)| *n == kind) {
                Some(k) => k.1 += 1,
                None => kinds.push((kind.clone(), 1)),
            }
            per[p].push((share, speed, kind));
        }
    }
    if kinds.is_empty() {
        return Err(usage(format!(
            "{}: no attractors of the rows drawn",
            side.display()
        )));
    }
    kinds.sort_by_key(|(n, _)| kind_order(n));
    let points = per
        .into_iter()
        .enumerate()
        .map(|(p, list)| {
            let mut dots: Vec<Dot> = list
                .into_iter()
                .map(|(share, speed, kind)| Dot {
                    x: view.coords[p],
                    share,
                    speed,
                    kind: kinds.iter().position(|(n, _)| *n == kind).expect("listed"),
                })
                .collect();
            // Slowest at the bottom of the stack; members without an attractor on top.
            dots.sort_by(|a, b| {
                (kind_order(&kinds[a.kind].0).0 >= 2)
                    .cmp(&(kind_order(&kinds[b.kind].0).0 >= 2))
                    .then(a.speed.total_cmp(&b.speed))
            });
            dots
        })
        .collect();
    let stem = stem_of(table);
    Ok(BasinFigure {
        title: req
            .title
            .clone()
            .unwrap_or_else(|| format!("{stem}: attractors and basin shares")),
        subtitle,
        x: view,
        kinds,
        points,
    })
}

/// `(instance, share, transport_speed, kind)` per row of an attractor side table.
fn read_attractors(path: &Path) -> Result<Vec<(u64, f64, f64, String)>> {
    let (rows, c) = super::read_side(
        path,
        "no attractors to draw: run the sweep with [basins] states = N (N > 0)",
        "an attractor side table",
        &["share", "transport_speed", "period", "regime"],
    )?;
    Ok(rows
        .into_iter()
        .map(|(i, rec)| {
            (
                i,
                number(&rec[c[0]]),
                number(&rec[c[1]]),
                kind_name(&rec[c[3]], number(&rec[c[2]])),
            )
        })
        .collect())
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &BasinFigure,
    scale: Option<&Scale>,
) -> DrawResult<()> {
    let body = head(
        root,
        &fig.title,
        &fig.subtitle,
        "above: each attractor's speed, dot area = basin share; below: the shares",
    )?;
    let (plots, legend) = body.split_horizontally(body.dim_in_pixel().0 - 190);
    let (upper, lower) = plots.split_vertically(plots.dim_in_pixel().1 * 3 / 5);
    let c = &fig.x.coords;
    let (x0, x1) = (c[0].min(c[c.len() - 1]), c[0].max(c[c.len() - 1]));
    let step = if c.len() > 1 {
        (x1 - x0) / (c.len() - 1) as f64
    } else {
        1.0
    };
    let pad = 0.6 * step;
    let fx = |v: &f64| fig.x.tick(*v);
    // Speeds.
    let (lo, hi) = padded(scale, 0.08);
    let (factor, shown) = display_unit("m/s", lo.abs().max(hi.abs()));
    let fy = |v: &f64| short_number(snap(*v, lo.abs().max(hi.abs())) * factor);
    let mut chart = ChartBuilder::on(&upper)
        .margin(16)
        .x_label_area_size(30)
        .y_label_area_size(90)
        .build_cartesian_2d(x0 - pad..x1 + pad, lo..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .y_desc(with_unit("transport_speed", &shown))
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(244, 244, 244))
        .draw()
        .map_err(err)?;
    // Dot area proportional to the share: radius 14 px for a whole basin.
    let radius = |share: f64| (14.0 * share.clamp(0.0, 1.0).sqrt()).max(2.0) as i32;
    for dot in fig.points.iter().flatten().filter(|d| d.speed.is_finite()) {
        let ink = kind_colour(&fig.kinds, dot.kind);
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((dot.x, dot.speed))
                    + Circle::new((0, 0), radius(dot.share), ink.mix(0.75).filled())
                    + Circle::new((0, 0), radius(dot.share), BLACK.stroke_width(1)),
            ))
            .map_err(err)?;
    }
    // Shares.
    let mut chart = ChartBuilder::on(&lower)
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(90)
        .build_cartesian_2d(x0 - pad..x1 + pad, 0.0..1.0)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(fig.x.label.clone())
        .y_desc("basin share")
        .x_label_formatter(&fx)
        .y_label_formatter(&|v: &f64| short_number(snap(*v, 1.0)))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(244, 244, 244))
        .draw()
        .map_err(err)?;
    let half = 0.4 * step;
    for dots in &fig.points {
        let mut base = 0.0;
        for dot in dots {
            let top = (base + dot.share).min(1.0);
            let ink = kind_colour(&fig.kinds, dot.kind);
            chart
                .draw_series([
                    Rectangle::new([(dot.x - half, base), (dot.x + half, top)], ink.filled()),
                    Rectangle::new(
                        [(dot.x - half, base), (dot.x + half, top)],
                        WHITE.stroke_width(1),
                    ),
                ])
                .map_err(err)?;
            base = top;
        }
    }
    // Legend: each kind with its count of attractors.
    let font = (FONT, 15).into_font();
    legend
        .draw(&Text::new("attractors", (10, 24), font.clone()))
        .map_err(err)?;
    for (k, (name, count)) in fig.kinds.iter().enumerate() {
        let y = 56 + 28 * k as i32;
        let ink = kind_colour(&fig.kinds, k);
        legend
            .draw(&Rectangle::new([(10, y), (32, y + 20)], ink.filled()))
            .map_err(err)?;
        legend
            .draw(&Rectangle::new(
                [(10, y), (32, y + 20)],
                BLACK.stroke_width(1),
            ))
            .map_err(err)?;
        legend
            .draw(&Text::new(
                format!("{name} ({count})"),
                (40, y + 2),
                font.clone(),
            ))
            .map_err(err)?;
    }
    Ok(())
}
