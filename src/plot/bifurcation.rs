//! Bifurcation diagrams: every Poincare sample of each instance (the side table
//! `<csv>.poincare.csv` of `[run] poincare = K`) against one swept axis, so that period-1
//! states read as one point per parameter value, period-2 as two, and chaos as a band.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::draw::{err, head, padded, DrawResult};
use super::{display_unit, snap, with_unit, AxisView, ImageFormat, PlotKind, PlotOutcome};
use super::{one_axis, stem_of, OneAxis, PlotRequest, Scale, FONT};
use crate::error::{Error, Result};
use crate::metrics::POINCARE_COLUMNS;
use crate::results::{short_number, Table};

/// The Poincare components a diagram can draw (every side-table column but `cycle`).
pub fn components() -> impl Iterator<Item = (&'static str, &'static str)> {
    POINCARE_COLUMNS
        .iter()
        .copied()
        .filter(|(n, _)| *n != "cycle")
}

/// `metric` of a bifurcation request that picks the component with the most distinct values.
pub const AUTO: &str = "auto";

/// The points of a diagram: x in the axis's plot coordinates, y in the component's unit.
struct Points {
    x: AxisView,
    component: String,
    unit: String,
    xy: Vec<(f64, f64)>,
    subtitle: String,
}

/// Draw the bifurcation diagram of `req.metric` (a Poincare component, or [`AUTO`]) over
/// `req.x` (default: the axis that varies) from the results `table` and its side table.
pub fn bifurcation(table: &Table, req: &PlotRequest, out: &Path) -> Result<PlotOutcome> {
    let format = ImageFormat::of(out)?;
    let pts = gather(table, req)?;
    super::open_image(out)?;
    let stem = stem_of(table);
    let title = req
        .title
        .clone()
        .unwrap_or_else(|| format!("{stem}: Poincare samples of {}", pts.component));
    let size = (1000u32, 700u32);
    let scale = Scale::of(pts.xy.iter().map(|p| p.1));
    let drawn = match format {
        ImageFormat::Png => {
            let root = BitMapBackend::new(out, size).into_drawing_area();
            draw(&root, &pts, &title, scale.as_ref()).and_then(|_| root.present().map_err(err))
        }
        ImageFormat::Svg => {
            let root = SVGBackend::new(out, size).into_drawing_area();
            draw(&root, &pts, &title, scale.as_ref()).and_then(|_| root.present().map_err(err))
        }
    };
    drawn.map_err(|e| Error::Run(format!("{}: drawing the plot: {e}", out.display())))?;
    Ok(PlotOutcome {
        file: out.to_path_buf(),
        kind: PlotKind::Bifurcation,
        panels: 1,
        scale,
        categories: Vec::new(),
        contour_segments: 0,
        size,
        points: pts.xy.len(),
        jumps: 0,
        bands: 0,
    })
}

/// The side table's samples of the rows the request selects, against its x axis.
fn gather(table: &Table, req: &PlotRequest) -> Result<Points> {
    let usage = |m: String| Error::Usage(format!("{}: {m}", table.path.display()));
    let OneAxis {
        x,
        position: per_instance,
        subtitle,
    } = one_axis(table, req, "bifurcation diagram")?;
    let side = crate::analysis::poincare::side_path(&table.path);
    let samples = read_samples(&side)?;
    let component = match req.metric.as_str() {
        AUTO => most_varied(&samples),
        m => components().position(|(n, _)| n == m).ok_or_else(|| {
            let names: Vec<&str> = components().map(|(n, _)| n).collect();
            usage(format!(
                "--metric {m}: a bifurcation diagram draws a Poincare component: {} or {AUTO}",
                names.join(", ")
            ))
        })?,
    };
    let (name, unit) = components().nth(component).expect("a component");
    let view = AxisView::of(&table.axes[x]);
    let xy: Vec<(f64, f64)> = samples
        .iter()
        .filter_map(|(i, v)| per_instance.get(i).map(|&p| (view.coords[p], v[component])))
        .filter(|(_, y)| y.is_finite())
        .collect();
    if xy.is_empty() {
        return Err(usage(format!(
            "{}: no Poincare samples of the rows drawn",
            side.display()
        )));
    }
    Ok(Points {
        x: view,
        component: name.to_string(),
        unit: unit.to_string(),
        xy,
        subtitle,
    })
}

/// `(instance, [w1_minus_y, vu_minus_vx, machine, machine_velocity])` per row of a side table.
fn read_samples(path: &Path) -> Result<Vec<(u64, [f64; 4])>> {
    let names: Vec<&str> = components().map(|(n, _)| n).collect();
    let (rows, cols) = super::read_side(
        path,
        "no Poincare samples to draw: run the sweep with [run] poincare = K (K > 0)",
        "a Poincare side table",
        &names,
    )?;
    Ok(rows
        .into_iter()
        .map(|(i, rec)| {
            let mut v = [f64::NAN; 4];
            for (j, &c) in cols.iter().enumerate() {
                v[j] = crate::results::number(&rec[c]);
            }
            (i, v)
        })
        .collect())
}

/// The component with the most distinct values, to a millionth of its largest magnitude: the
/// one that shows the branches (a vertical tray's slip is 0 throughout, a resting lump's gap
/// is rounding). A component under a nanometre (or nm/s) everywhere counts as constant.
fn most_varied(samples: &[(u64, [f64; 4])]) -> usize {
    (0..4)
        .max_by_key(|&j| {
            let max = samples
                .iter()
                .map(|s| s.1[j].abs())
                .filter(|v| v.is_finite())
                .fold(0.0, f64::max);
            if max < 1e-9 {
                return (0usize, std::cmp::Reverse(j));
            }
            let mut q: Vec<i64> = samples
                .iter()
                .filter(|s| s.1[j].is_finite())
                .map(|s| (s.1[j] / max * 1e6).round() as i64)
                .collect();
            q.sort_unstable();
            q.dedup();
            (q.len(), std::cmp::Reverse(j))
        })
        .unwrap_or(0)
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    pts: &Points,
    title: &str,
    scale: Option<&Scale>,
) -> DrawResult<()> {
    let body = head(root, title, &pts.subtitle, "")?;
    let (lo, hi) = padded(scale, 0.05);
    let (factor, shown) = display_unit(&pts.unit, lo.abs().max(hi.abs()));
    let c = &pts.x.coords;
    let (x0, x1) = (c[0].min(c[c.len() - 1]), c[0].max(c[c.len() - 1]));
    let pad = if x1 > x0 { 0.02 * (x1 - x0) } else { 0.5 };
    let mut chart = ChartBuilder::on(&body)
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(90)
        .build_cartesian_2d(x0 - pad..x1 + pad, lo..hi)
        .map_err(err)?;
    let fx = |v: &f64| pts.x.tick(*v);
    let fy = |v: &f64| short_number(snap(*v, lo.abs().max(hi.abs())) * factor);
    chart
        .configure_mesh()
        .x_desc(pts.x.label.clone())
        .y_desc(with_unit(&pts.component, &shown))
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(244, 244, 244))
        .draw()
        .map_err(err)?;
    let ink = RGBColor(31, 119, 180).mix(0.7);
    chart
        .draw_series(
            pts.xy
                .iter()
                .map(|&(x, y)| Circle::new((x, y), 2, ink.filled())),
        )
        .map_err(err)?;
    Ok(())
}
