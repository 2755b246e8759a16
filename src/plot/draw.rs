//! Drawing a [`Figure`] with plotters on a PNG or SVG backend: map panels with their colour
//! bar or legend, and line plots.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::colour::{category_colour, category_order, Scale, NO_VALUE};
use super::contour::contour;
use super::{snap, Figure, ImageFormat, Panel, FONT};
use crate::results::{number, short_number};

/// What the drawing found (ranges, categories, contour).
pub(crate) struct Drawn {
    pub scale: Option<Scale>,
    pub categories: Vec<(String, usize)>,
    pub contour_segments: usize,
    pub size: (u32, u32),
}

/// A drawing error as text.
pub(crate) type DrawResult<T> = std::result::Result<T, String>;

pub(crate) fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Panels per row and rows for `n` panels.
fn layout(n: usize) -> (usize, usize) {
    let cols = (n as f64).sqrt().ceil().max(1.0) as usize;
    (cols, n.div_ceil(cols))
}

/// Draw the figure to `out` in `format`.
pub(crate) fn figure(fig: &Figure, out: &Path, format: ImageFormat) -> DrawResult<Drawn> {
    let (cols, rows) = if fig.y.is_some() {
        layout(fig.panels.len())
    } else {
        (1, 1)
    };
    let side = 220;
    let size = (
        (cols as u32 * 560 + side).min(4000),
        (rows as u32 * 470 + 80).min(4000),
    );
    match format {
        ImageFormat::Png => {
            let root = BitMapBackend::new(out, size).into_drawing_area();
            let d = draw_on(&root, fig, cols, rows, side, size)?;
            root.present().map_err(err)?;
            Ok(d)
        }
        ImageFormat::Svg => {
            let root = SVGBackend::new(out, size).into_drawing_area();
            let d = draw_on(&root, fig, cols, rows, side, size)?;
            root.present().map_err(err)?;
            Ok(d)
        }
    }
}

fn draw_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    cols: usize,
    rows: usize,
    side: u32,
    size: (u32, u32),
) -> DrawResult<Drawn> {
    let body = head(root, &fig.title, &fig.subtitle, "")?;
    let mut drawn = Drawn {
        scale: None,
        categories: Vec::new(),
        contour_segments: 0,
        size,
    };
    if fig.y.is_none() {
        line_plot(&body, fig, &mut drawn)?;
        return Ok(drawn);
    }
    let (plots, legend) = body.split_horizontally(size.0 - side);
    let cats = categories(fig);
    let scale = if fig.categorical {
        None
    } else {
        Scale::of(fig.panels.iter().flat_map(cell_numbers))
    };
    let areas = plots.split_evenly((rows, cols));
    for (panel, area) in fig.panels.iter().zip(&areas) {
        drawn.contour_segments += map_panel(area, fig, panel, scale.as_ref(), &cats)?;
    }
    let any_nan = fig.panels.iter().any(|p| {
        p.cells
            .iter()
            .any(|c| c.as_deref().is_none_or(|s| number(s).is_nan()))
    });
    if fig.categorical {
        category_legend(&legend, &cats)?;
    } else if let Some(s) = &scale {
        colour_bar(&legend, fig, s, any_nan, drawn.contour_segments > 0)?;
    }
    drawn.scale = scale;
    drawn.categories = cats;
    Ok(drawn)
}

/// The numbers of a panel's cells (NaN for a missing cell).
fn cell_numbers(p: &Panel) -> impl Iterator<Item = f64> + '_ {
    p.cells
        .iter()
        .map(|c| c.as_deref().map_or(f64::NAN, number))
}

/// A categorical figure's categories with their counts, in legend order (none as `NaN`).
fn categories(fig: &Figure) -> Vec<(String, usize)> {
    if !fig.categorical {
        return Vec::new();
    }
    let mut counts: std::collections::BTreeMap<(usize, String), (String, usize)> =
        Default::default();
    for c in fig.panels.iter().flat_map(|p| &p.cells) {
        let name = c.clone().unwrap_or_else(|| "NaN".into());
        counts
            .entry(category_order(&name))
            .or_insert_with(|| (name.clone(), 0))
            .1 += 1;
    }
    counts.into_values().collect()
}

/// Cell edges from plot coordinates: midpoints between positions, half a step beyond the ends.
fn edges(c: &[f64]) -> Vec<f64> {
    match c.len() {
        0 => vec![0.0, 1.0],
        1 => vec![c[0] - 0.5, c[0] + 0.5],
        n => {
            let mut e = vec![c[0] - 0.5 * (c[1] - c[0])];
            e.extend(c.windows(2).map(|w| 0.5 * (w[0] + w[1])));
            e.push(c[n - 1] + 0.5 * (c[n - 1] - c[n - 2]));
            e
        }
    }
}

/// A fractional grid index as a plot coordinate (linear between positions).
fn at(c: &[f64], f: f64) -> f64 {
    let k = (f.floor() as usize).min(c.len().saturating_sub(2));
    if c.len() < 2 {
        return c.first().copied().unwrap_or(0.0);
    }
    c[k] + (f - k as f64) * (c[k + 1] - c[k])
}

/// One map panel: cells, axes, and the transport_speed = 0 contour; returns its segments.
fn map_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    fig: &Figure,
    panel: &Panel,
    scale: Option<&Scale>,
    cats: &[(String, usize)],
) -> DrawResult<usize> {
    let (xv, yv) = (&fig.x, fig.y.as_ref().expect("a map has a y axis"));
    let (xe, ye) = (edges(&xv.coords), edges(&yv.coords));
    let (nx, ny) = (xv.coords.len(), yv.coords.len());
    let mut chart = ChartBuilder::on(area)
        .caption(panel.caption.clone(), (FONT, 17))
        .margin(10)
        .x_label_area_size(50)
        .y_label_area_size(75)
        .build_cartesian_2d(xe[0]..xe[nx], ye[0]..ye[ny])
        .map_err(err)?;
    let fx = |c: &f64| xv.tick(*c);
    let fy = |c: &f64| yv.tick(*c);
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(xv.label.clone())
        .y_desc(yv.label.clone())
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .draw()
        .map_err(err)?;
    let colour_of = |cell: &Option<String>| -> RGBColor {
        match (scale, cell) {
            (Some(s), Some(t)) => s.colour(number(t)),
            (None, _) => {
                let name = cell.clone().unwrap_or_else(|| "NaN".into());
                let rank = cats.iter().position(|(n, _)| *n == name).unwrap_or(0);
                category_colour(&name, rank)
            }
            (Some(_), None) => NO_VALUE,
        }
    };
    chart
        .draw_series(
            (0..ny)
                .flat_map(|j| (0..nx).map(move |i| (i, j)))
                .map(|(i, j)| {
                    Rectangle::new(
                        [(xe[i], ye[j]), (xe[i + 1], ye[j + 1])],
                        colour_of(&panel.cells[j * nx + i]).filled(),
                    )
                }),
        )
        .map_err(err)?;
    let segments = contour(&panel.speed, nx, ny, 0.0);
    chart
        .draw_series(segments.iter().map(|s| {
            PathElement::new(
                vec![
                    (at(&xv.coords, s[0].0), at(&yv.coords, s[0].1)),
                    (at(&xv.coords, s[1].0), at(&yv.coords, s[1].1)),
                ],
                BLACK.stroke_width(3),
            )
        }))
        .map_err(err)?;
    Ok(segments.len())
}

/// The colour bar: the data's range top to bottom, labelled with the metric and its unit.
fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    fig: &Figure,
    s: &Scale,
    any_nan: bool,
    contour: bool,
) -> DrawResult<()> {
    let (lo, hi) = if s.max > s.min {
        (s.min, s.max)
    } else {
        (
            s.min - 0.5 * s.min.abs().max(1e-30),
            s.max + 0.5 * s.max.abs().max(1e-30),
        )
    };
    let (bar, notes) = area.split_vertically(area.dim_in_pixel().1.saturating_sub(90));
    let mut chart = ChartBuilder::on(&bar)
        .margin_top(20)
        .margin_bottom(40)
        .margin_right(75)
        .y_label_area_size(105)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(err)?;
    let steps = 256;
    chart
        .draw_series((0..steps).map(|k| {
            let a = lo + (hi - lo) * k as f64 / steps as f64;
            let b = lo + (hi - lo) * (k + 1) as f64 / steps as f64;
            Rectangle::new([(0.0, a), (1.0, b)], s.colour(0.5 * (a + b)).filled())
        }))
        .map_err(err)?;
    // The labels after the bar, so that it never covers them.
    let factor = fig.metric_factor;
    let span = lo.abs().max(hi.abs());
    let fy = |v: &f64| short_number(snap(*v, span) * factor);
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(fig.metric_label.clone())
        .y_label_formatter(&fy)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .draw()
        .map_err(err)?;
    let mut y = 5;
    let note = (FONT, 14).into_font();
    if contour {
        notes
            .draw(&PathElement::new(
                vec![(8, y + 8), (30, y + 8)],
                BLACK.stroke_width(3),
            ))
            .map_err(err)?;
        notes
            .draw(&Text::new("transport_speed = 0", (36, y), note.clone()))
            .map_err(err)?;
        y += 22;
    }
    if any_nan {
        notes
            .draw(&Rectangle::new([(8, y), (30, y + 16)], NO_VALUE.filled()))
            .map_err(err)?;
        notes
            .draw(&Text::new("NaN / none", (36, y), note))
            .map_err(err)?;
    }
    Ok(())
}

/// A legend of categories: a swatch, the name and the count of cells.
fn category_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    cats: &[(String, usize)],
) -> DrawResult<()> {
    let font = (FONT, 16).into_font();
    for (k, (name, count)) in cats.iter().enumerate() {
        let y = 40 + 28 * k as i32;
        area.draw(&Rectangle::new(
            [(10, y), (32, y + 20)],
            category_colour(name, k).filled(),
        ))
        .map_err(err)?;
        area.draw(&Rectangle::new(
            [(10, y), (32, y + 20)],
            BLACK.stroke_width(1),
        ))
        .map_err(err)?;
        let shown = if name == "NaN" { "none (NaN)" } else { name };
        area.draw(&Text::new(
            format!("{shown} ({count})"),
            (40, y + 2),
            font.clone(),
        ))
        .map_err(err)?;
    }
    Ok(())
}

/// A figure's white page and header: the title, and below it `where <fixed axes>` and a
/// `note` on how to read the figure, as far as each is given. Returns the area under it.
pub(crate) fn head<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    fixed: &str,
    note: &str,
) -> DrawResult<DrawingArea<DB, Shift>> {
    root.fill(&WHITE).map_err(err)?;
    let (head, body) = root.split_vertically(70);
    head.draw(&Text::new(
        title.to_string(),
        (16, 10),
        (FONT, 24).into_font(),
    ))
    .map_err(err)?;
    let line = match (fixed.is_empty(), note.is_empty()) {
        (true, _) => note.to_string(),
        (false, true) => format!("where {fixed}"),
        (false, false) => format!("where {fixed}; {note}"),
    };
    if !line.is_empty() {
        head.draw(&Text::new(line, (16, 42), (FONT, 16).into_font()))
            .map_err(err)?;
    }
    Ok(body)
}

/// The value axis of a scale's data padded by `pad` of its span either side (a constant: half
/// its magnitude; no data: 0 to 1).
pub(crate) fn padded(scale: Option<&Scale>, pad: f64) -> (f64, f64) {
    match scale {
        Some(s) if s.max > s.min => {
            let p = pad * (s.max - s.min);
            (s.min - p, s.max + p)
        }
        Some(s) => (
            s.min - 0.5 * s.min.abs().max(1e-30),
            s.max + 0.5 * s.max.abs().max(1e-30),
        ),
        None => (0.0, 1.0),
    }
}

/// The corner a legend of `entries` lines covers least of `points` (in the chart's x range `x`
/// and value range `y`): its box taken as 35 % of the width and 7 % of the height a line (at
/// least 15 %); ties go to the upper left, then upper right.
pub(crate) fn free_corner(
    points: impl Iterator<Item = (f64, f64)>,
    x: (f64, f64),
    y: (f64, f64),
    entries: usize,
) -> SeriesLabelPosition {
    let (w, h) = (0.35, (0.07 * entries as f64).max(0.15));
    let corners = [
        (SeriesLabelPosition::UpperLeft, 0.0, 1.0 - h),
        (SeriesLabelPosition::UpperRight, 1.0 - w, 1.0 - h),
        (SeriesLabelPosition::LowerLeft, 0.0, 0.0),
        (SeriesLabelPosition::LowerRight, 1.0 - w, 0.0),
    ];
    let mut count = [0usize; 4];
    for (px, py) in points.filter(|p| p.1.is_finite()) {
        let fx = (px - x.0) / (x.1 - x.0);
        let fy = (py - y.0) / (y.1 - y.0);
        for (k, (_, cx, cy)) in corners.iter().enumerate() {
            if (*cx..=cx + w).contains(&fx) && (*cy..=cy + h).contains(&fy) {
                count[k] += 1;
            }
        }
    }
    let best = (0..4).min_by_key(|&k| (count[k], k)).unwrap_or(0);
    corners[best].0.clone()
}

/// Line colours of a line plot's series.
pub(crate) const LINE_COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// The metric against x, one line per panel (facet value); a category as its rank.
fn line_plot<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    fig: &Figure,
    drawn: &mut Drawn,
) -> DrawResult<()> {
    let cats = categories(fig);
    let value = |c: &Option<String>| -> f64 {
        match c {
            Some(t) if fig.categorical => cats
                .iter()
                .position(|(n, _)| n == t)
                .map_or(f64::NAN, |k| k as f64),
            Some(t) => number(t),
            None => f64::NAN,
        }
    };
    let scale = Scale::of(fig.panels.iter().flat_map(|p| p.cells.iter().map(value)));
    let (lo, hi) = if fig.categorical {
        (-0.5, cats.len().max(1) as f64 - 0.5)
    } else {
        padded(scale.as_ref(), 0.05)
    };
    let xe = edges(&fig.x.coords);
    let (x0, x1) = if fig.x.coords.len() > 1 {
        (fig.x.coords[0], fig.x.coords[fig.x.coords.len() - 1])
    } else {
        (xe[0], xe[1])
    };
    let mut chart = ChartBuilder::on(area)
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(if fig.categorical { 100 } else { 80 })
        .build_cartesian_2d(x0..x1, lo..hi)
        .map_err(err)?;
    let fx = |c: &f64| fig.x.tick(*c);
    let factor = fig.metric_factor;
    let fy = |v: &f64| {
        if fig.categorical {
            let k = v.round();
            if (v - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < cats.len() {
                cats[k as usize].0.clone()
            } else {
                String::new()
            }
        } else {
            short_number(snap(*v, lo.abs().max(hi.abs())) * factor)
        }
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(fig.x.label.clone())
        .y_desc(fig.metric_label.clone())
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(244, 244, 244));
    if fig.categorical {
        mesh.y_labels(cats.len().max(1) * 4 + 1);
    }
    mesh.draw().map_err(err)?;
    if !fig.categorical && lo < 0.0 && hi > 0.0 {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x0, 0.0), (x1, 0.0)],
                RGBColor(120, 120, 120).stroke_width(1),
            )))
            .map_err(err)?;
    }
    for (k, panel) in fig.panels.iter().enumerate() {
        let colour = LINE_COLOURS[k % LINE_COLOURS.len()];
        let points: Vec<(f64, f64)> = fig
            .x
            .coords
            .iter()
            .zip(&panel.cells)
            .map(|(&x, c)| (x, value(c)))
            .collect();
        // NaN breaks the line.
        for run in points.split(|p| !p.1.is_finite()).filter(|r| !r.is_empty()) {
            chart
                .draw_series(LineSeries::new(run.iter().copied(), colour.stroke_width(2)))
                .map_err(err)?;
        }
        let series = chart
            .draw_series(
                points
                    .iter()
                    .filter(|p| p.1.is_finite())
                    .map(|&p| Circle::new(p, 3, colour.filled())),
            )
            .map_err(err)?;
        if !panel.caption.is_empty() {
            series.label(panel.caption.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        }
    }
    if fig.panels.len() > 1 {
        let all = fig.panels.iter().flat_map(|p| {
            fig.x
                .coords
                .iter()
                .zip(&p.cells)
                .map(|(&x, c)| (x, value(c)))
        });
        chart
            .configure_series_labels()
            .position(free_corner(
                all,
                (x0.min(x1), x0.max(x1)),
                (lo, hi),
                fig.panels.len(),
            ))
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    drawn.scale = if fig.categorical { None } else { scale };
    drawn.categories = cats;
    Ok(())
}
