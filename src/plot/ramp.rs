//! Ramp response curves: a metric of the rows of a `[ramp]` run against the ramp key, the up
//! branch solid and the down branch dashed, one colour per value of a second axis (the
//! paper's amplitude-frequency curves, Figs 14-15). The findings of `<csv>.jumps.csv` are
//! drawn on the curves: each jump as an arrow from the value it leaves to the one it lands
//! on, each hysteresis interval as a band behind the curves.

use std::collections::HashMap;
use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::draw::{err, free_corner, head, padded, DrawResult, LINE_COLOURS};
use super::{display_unit, snap, with_unit, AxisView, ImageFormat, PlotKind, PlotOutcome};
use super::{fixed_text, stem_of, PlotRequest, Scale, FONT};
use crate::error::{Error, Result};
use crate::results::{number, short_number, unit_of, Table};

/// The branches a ramp row belongs to, in drawing order.
const BRANCHES: [&str; 2] = ["up", "down"];

/// One curve: a branch of one walk (a value of the facet axis).
struct Curve {
    /// Index of the facet value (the colour).
    line: usize,
    /// 0 up, 1 down.
    branch: usize,
    /// (x coordinate, value) ascending in x.
    points: Vec<(f64, f64)>,
}

/// A jump as drawn: the branch's value at the ramp value it leaves and at the one it reaches.
struct Arrow {
    line: usize,
    from: (f64, f64),
    to: (f64, f64),
}

/// A hysteresis interval as drawn: (line, x from, x to) in plot coordinates.
type Band = (usize, f64, f64);

/// What a ramp figure holds.
struct RampFigure {
    title: String,
    subtitle: String,
    x: AxisView,
    metric_label: String,
    metric_unit: String,
    captions: Vec<String>,
    curves: Vec<Curve>,
    arrows: Vec<Arrow>,
    bands: Vec<Band>,
}

/// Draw `req.metric` of a ramp run's `table` against the ramp key (or `req.x`).
pub fn ramp(table: &Table, req: &PlotRequest, out: &Path) -> Result<PlotOutcome> {
    let format = ImageFormat::of(out)?;
    let fig = gather(table, req)?;
    super::open_image(out)?;
    let size = (1000u32, 700u32);
    let scale = Scale::of(fig.curves.iter().flat_map(|c| c.points.iter().map(|p| p.1)));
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
        kind: PlotKind::Ramp,
        panels: fig.captions.len(),
        scale,
        categories: Vec::new(),
        contour_segments: 0,
        size,
        points: fig.curves.iter().map(|c| c.points.len()).sum(),
        jumps: fig.arrows.len(),
        bands: fig.bands.len(),
    })
}

/// The ramp key of a ramp run's table: the swept column just before `branch` (the sink
/// writes the grid's keys, the ramp key, then the branch).
fn ramp_key(table: &Table, branch_col: usize) -> Option<&str> {
    let k = branch_col.checked_sub(1)?;
    let name = table.columns[k].as_str();
    crate::results::is_swept(name).then_some(name)
}

/// The curves, arrows and bands of the rows the request selects.
fn gather(table: &Table, req: &PlotRequest) -> Result<RampFigure> {
    let usage = |m: String| Error::Usage(format!("{}: {m}", table.path.display()));
    let branch_col = table.column("branch").ok_or_else(|| {
        usage(
            "a ramp plot draws the rows of a sweep with [ramp] (no `branch` column here); \
             use --kind line or heatmap"
                .into(),
        )
    })?;
    if req.y.is_some() {
        return Err(usage(
            "a ramp plot has one axis (--x, default the ramp key); --facet draws a line per value"
                .into(),
        ));
    }
    let metric_col = table.metric(&req.metric)?;
    if !table.is_numeric(metric_col) {
        return Err(usage(format!(
            "--metric {}: a ramp plot draws a numeric metric (amp_y, transport_speed, ...); \
             the regime changes along a walk are the jumps of its .jumps.csv",
            req.metric
        )));
    }
    let fixed = table.conditions(&req.conditions)?;
    let is_fixed = |a: usize| fixed.iter().any(|(b, _)| *b == a);
    let x = match (&req.x, ramp_key(table, branch_col)) {
        (Some(key), _) => table.axis(key)?,
        (None, Some(key)) => table.axis(key)?,
        (None, None) => return Err(usage("no ramp key before the `branch` column".into())),
    };
    let facet = match &req.facet {
        Some(key) => Some(table.axis(key)?),
        None => (0..table.axes.len()).find(|&a| a != x && !is_fixed(a) && table.axes[a].len() > 1),
    };
    if let Some(a) = (0..table.axes.len())
        .find(|&a| a != x && Some(a) != facet && !is_fixed(a) && table.axes[a].len() > 1)
    {
        let axis = &table.axes[a];
        return Err(usage(format!(
            "axis {} has {} values: fix it with --where {}=VALUE (one of {}) or draw it as lines \
             with --facet {}",
            axis.key,
            axis.len(),
            axis.key,
            crate::results::value_list(&axis.values),
            axis.key
        )));
    }
    let view = AxisView::of(&table.axes[x]);
    let n_lines = facet.map_or(1, |a| table.axes[a].len());
    // (line, branch) -> x position -> value; instance -> line.
    let mut values: HashMap<(usize, usize), HashMap<usize, f64>> = HashMap::new();
    let mut line_of: HashMap<u64, usize> = HashMap::new();
    for (r, row) in table.rows.iter().enumerate() {
        let pos = &table.positions[r];
        if !fixed.iter().all(|&(a, p)| pos[a] == p) {
            continue;
        }
        let Some(b) = BRANCHES.iter().position(|b| *b == row[branch_col]) else {
            continue;
        };
        let line = facet.map_or(0, |a| pos[a]);
        if let Ok(i) = row[0].parse::<u64>() {
            line_of.insert(i, line);
        }
        values
            .entry((line, b))
            .or_default()
            .insert(pos[x], number(&row[metric_col]));
    }
    if values.is_empty() {
        return Err(usage("no ramp rows match the --where conditions".into()));
    }
    let mut curves: Vec<Curve> = values
        .iter()
        .map(|(&(line, branch), v)| {
            let mut points: Vec<(f64, f64)> =
                v.iter().map(|(&p, &y)| (view.coords[p], y)).collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            Curve {
                line,
                branch,
                points,
            }
        })
        .collect();
    curves.sort_by_key(|c| (c.line, c.branch));
    let (arrows, bands) = findings(table, &view, x, &values, &line_of)?;
    let captions = (0..n_lines)
        .map(|k| match facet {
            Some(a) => super::axis_value_text(&table.axes[a], k),
            None => String::new(),
        })
        .collect();
    let stem = stem_of(table);
    let subtitle = fixed_text(table, &fixed);
    Ok(RampFigure {
        title: req
            .title
            .clone()
            .unwrap_or_else(|| format!("{stem}: {} along {}", req.metric, table.axes[x].key)),
        subtitle,
        x: view,
        metric_label: req.metric.clone(),
        metric_unit: unit_of(&req.metric).unwrap_or("?").to_string(),
        captions,
        curves,
        arrows,
        bands,
    })
}

/// The jumps (as arrows on their branch's curve) and hysteresis intervals (as bands) of the
/// side table `<csv>.jumps.csv`, for the walks drawn. A missing side table draws none.
fn findings(
    table: &Table,
    view: &AxisView,
    x: usize,
    values: &HashMap<(usize, usize), HashMap<usize, f64>>,
    line_of: &HashMap<u64, usize>,
) -> Result<(Vec<Arrow>, Vec<Band>)> {
    let path = crate::analysis::ramp::jumps_path(&table.path);
    // A run's findings are drawn where its side table is; without it, none.
    if !path.is_file() {
        return Ok((Vec::new(), Vec::new()));
    }
    let (rows, c) = super::read_side(
        &path,
        "no ramp findings table",
        "a ramp findings table",
        &["kind", "branch", "from", "to"],
    )?;
    let (kind, branch, from, to) = (c[0], c[1], c[2], c[3]);
    let axis = &table.axes[x];
    let (mut arrows, mut bands) = (Vec::new(), Vec::new());
    for (i, rec) in rows {
        let Some(&line) = line_of.get(&i) else {
            continue;
        };
        let (Some(pf), Some(pt)) = (
            axis.position(number(&rec[from])),
            axis.position(number(&rec[to])),
        ) else {
            continue;
        };
        match &rec[kind] {
            "jump" => {
                let Some(b) = BRANCHES.iter().position(|b| *b == &rec[branch]) else {
                    continue;
                };
                let v = &values[&(line, b)];
                if let (Some(&yf), Some(&yt)) = (v.get(&pf), v.get(&pt)) {
                    arrows.push(Arrow {
                        line,
                        from: (view.coords[pf], yf),
                        to: (view.coords[pt], yt),
                    });
                }
            }
            "hysteresis" => bands.push((line, view.coords[pf], view.coords[pt])),
            _ => {}
        }
    }
    Ok((arrows, bands))
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &RampFigure,
    scale: Option<&Scale>,
) -> DrawResult<()> {
    let body = head(
        root,
        &fig.title,
        &fig.subtitle,
        "up branch solid, down branch dashed; arrows: jumps; bands: hysteresis",
    )?;
    let (lo, hi) = padded(scale, 0.05);
    let (factor, shown) = display_unit(&fig.metric_unit, lo.abs().max(hi.abs()));
    let c = &fig.x.coords;
    let (x0, x1) = (c[0].min(c[c.len() - 1]), c[0].max(c[c.len() - 1]));
    // The step between ramp values: a band of one value is drawn one step wide.
    let step = if c.len() > 1 {
        (x1 - x0) / (c.len() - 1) as f64
    } else {
        1.0
    };
    let pad = if x1 > x0 { 0.02 * (x1 - x0) } else { 0.5 };
    let mut chart = ChartBuilder::on(&body)
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(90)
        .build_cartesian_2d(x0 - pad..x1 + pad, lo..hi)
        .map_err(err)?;
    let fx = |v: &f64| fig.x.tick(*v);
    let fy = |v: &f64| short_number(snap(*v, lo.abs().max(hi.abs())) * factor);
    chart
        .configure_mesh()
        .x_desc(fig.x.label.clone())
        .y_desc(with_unit(&fig.metric_label, &shown))
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(244, 244, 244))
        .draw()
        .map_err(err)?;
    let colour = |line: usize| LINE_COLOURS[line % LINE_COLOURS.len()];
    chart
        .draw_series(fig.bands.iter().map(|&(line, a, b)| {
            let (a, b) = (a.min(b) - 0.5 * step, a.max(b) + 0.5 * step);
            Rectangle::new([(a, lo), (b, hi)], colour(line).mix(0.12).filled())
        }))
        .map_err(err)?;
    for curve in &fig.curves {
        let ink = colour(curve.line);
        // NaN breaks the curve.
        for run in curve
            .points
            .split(|p| !p.1.is_finite())
            .filter(|r| !r.is_empty())
        {
            let pts = run.iter().copied();
            if curve.branch == 0 {
                chart
                    .draw_series(LineSeries::new(pts, ink.stroke_width(2)))
                    .map_err(err)?;
            } else {
                chart
                    .draw_series(DashedLineSeries::new(pts, 6, 4, ink.stroke_width(2)))
                    .map_err(err)?;
            }
        }
        let marks = curve.points.iter().filter(|p| p.1.is_finite());
        if curve.branch == 0 {
            chart
                .draw_series(marks.map(|&p| Circle::new(p, 3, ink.filled())))
                .map_err(err)?;
        } else {
            chart
                .draw_series(marks.map(|&p| Circle::new(p, 3, ink.stroke_width(1))))
                .map_err(err)?;
        }
    }
    for a in &fig.arrows {
        let ink = colour(a.line);
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![a.from, a.to],
                BLACK.stroke_width(2),
            )))
            .map_err(err)?;
        // The head: a triangle at the landing point, pointing up or down with the jump.
        let size = if a.to.1 >= a.from.1 { 7 } else { -7 };
        chart
            .draw_series(std::iter::once(
                EmptyElement::at(a.to)
                    + Polygon::new(vec![(0, 0), (-6, size * 2), (6, size * 2)], ink.filled())
                    + PathElement::new(vec![(0, 0), (-6, size * 2), (6, size * 2), (0, 0)], BLACK),
            ))
            .map_err(err)?;
    }
    let corner = free_corner(
        fig.curves.iter().flat_map(|c| c.points.iter().copied()),
        (x0 - pad, x1 + pad),
        (lo, hi),
        fig.captions.iter().filter(|c| !c.is_empty()).count() + 2,
    );
    legend(&mut chart, fig, corner)
}

/// The legend: one entry per line colour (when several), then the branch styles.
fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    fig: &RampFigure,
    corner: SeriesLabelPosition,
) -> DrawResult<()> {
    let colour = |line: usize| LINE_COLOURS[line % LINE_COLOURS.len()];
    for (k, caption) in fig
        .captions
        .iter()
        .enumerate()
        .filter(|(_, c)| !c.is_empty())
    {
        let ink = colour(k);
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(err)?
            .label(caption.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], ink.stroke_width(2)));
    }
    let grey = RGBColor(90, 90, 90);
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
        .map_err(err)?
        .label("up")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(2)));
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
        .map_err(err)?
        .label("down")
        .legend(move |(x, y)| {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(0, 0), (6, 0)], grey.stroke_width(2))
                + PathElement::new(vec![(10, 0), (16, 0)], grey.stroke_width(2))
        });
    chart
        .configure_series_labels()
        .position(corner)
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    Ok(())
}
