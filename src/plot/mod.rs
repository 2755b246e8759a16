//! Plots of results, downstream of the sink: maps of a metric over two swept axes (a colour
//! map with its colour bar and the transport_speed = 0 contour between forward and reverse
//! transport, or a categorical map of regime or direction with its legend), small multiples
//! over a third axis, line plots over one axis ([`plot`]), and oscillograms of a trace
//! ([`oscillogram`]). PNG or SVG (by the file's extension) through `plotters`; text in the
//! embedded DejaVu Sans (assets/fonts), so a PNG reads the same without system fonts.

pub mod basins;
pub mod bifurcation;
pub mod colour;
pub mod contour;
mod draw;
pub mod oscillogram;
pub mod ramp;

use std::path::{Path, PathBuf};
use std::sync::Once;

use crate::error::{Error, Result};
use crate::results::{short_number, unit_of, GridAxis, Table};

pub use colour::Scale;

/// The embedded font's family name in the plots.
pub const FONT: &str = "DejaVu Sans";

static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Register the embedded font with plotters under its name and the generic families plotters
/// falls back to (once per process).
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for family in [FONT, "sans-serif", "serif", "monospace"] {
            // The bytes are a valid TrueType font (tested); a failure would leave text undrawn.
            let _ = plotters::style::register_font(
                family,
                plotters::style::FontStyle::Normal,
                FONT_BYTES,
            );
        }
    });
}

/// The kinds of results plot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlotKind {
    /// A heatmap over two axes where two vary, else a line plot.
    Auto,
    /// A map over two axes (a colour map, or categories for regime and direction).
    Heatmap,
    /// The metric against one axis (one line per value of a facet axis).
    Line,
    /// Every Poincare sample (`[run] poincare`) against one axis.
    Bifurcation,
    /// A `[ramp]` run's up and down branches against the ramp key, jumps and hysteresis marked.
    Ramp,
    /// Every attractor of `[basins]` (speed and basin share) against one axis.
    Basins,
}

impl PlotKind {
    /// The spellings, for messages.
    pub const NAMES: &'static str = "auto, heatmap, line, bifurcation, ramp, basins";

    /// Parse a kind; None for another word.
    pub fn parse(s: &str) -> Option<PlotKind> {
        match s {
            "auto" => Some(PlotKind::Auto),
            "heatmap" => Some(PlotKind::Heatmap),
            "line" => Some(PlotKind::Line),
            "bifurcation" => Some(PlotKind::Bifurcation),
            "ramp" => Some(PlotKind::Ramp),
            "basins" => Some(PlotKind::Basins),
            _ => None,
        }
    }
}

/// What to plot from a results table.
#[derive(Clone, Debug)]
pub struct PlotRequest {
    /// The metric column.
    pub metric: String,
    /// The kind of plot.
    pub kind: PlotKind,
    /// The horizontal axis (default: the first axis that varies).
    pub x: Option<String>,
    /// The vertical axis of a map (default: the next axis that varies).
    pub y: Option<String>,
    /// A third axis drawn as small multiples (a map) or as one line per value (a line plot).
    pub facet: Option<String>,
    /// `KEY=VALUE` conditions fixing the other axes.
    pub conditions: Vec<String>,
    /// The title (default: the file's stem and the metric).
    pub title: Option<String>,
}

impl PlotRequest {
    /// A request for `metric` with every choice left to its default.
    pub fn new(metric: &str) -> PlotRequest {
        PlotRequest {
            metric: metric.to_string(),
            kind: PlotKind::Auto,
            x: None,
            y: None,
            facet: None,
            conditions: Vec::new(),
            title: None,
        }
    }
}

/// What a plot drew (for the caller's message and for tests).
#[derive(Clone, Debug, PartialEq)]
pub struct PlotOutcome {
    /// The file written.
    pub file: PathBuf,
    /// Heatmap or Line.
    pub kind: PlotKind,
    /// Panels (maps) or lines (line plots).
    pub panels: usize,
    /// A numeric metric's colour scale or value range (the data's finite min and max).
    pub scale: Option<Scale>,
    /// A categorical metric's categories with their counts, in legend order.
    pub categories: Vec<(String, usize)>,
    /// Segments of the transport_speed = 0 contour drawn.
    pub contour_segments: usize,
    /// Image size in pixels.
    pub size: (u32, u32),
    /// Points drawn (a bifurcation diagram's samples, a ramp plot's rows; 0 for the others).
    pub points: usize,
    /// A ramp plot's jumps drawn (arrows; 0 for the other kinds).
    pub jumps: usize,
    /// A ramp plot's hysteresis intervals drawn (bands; 0 for the other kinds).
    pub bands: usize,
}

/// One axis as drawn: its label with the unit shown, its positions in plot coordinates
/// (log10 for a geometric axis), and the factor from the value to the unit shown.
#[derive(Clone, Debug)]
pub(crate) struct AxisView {
    pub label: String,
    pub coords: Vec<f64>,
    pub log: bool,
    pub factor: f64,
}

impl AxisView {
    pub(crate) fn of(axis: &GridAxis) -> AxisView {
        let log = axis.is_geometric();
        let max = axis.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let (factor, unit) = display_unit(unit_of(&axis.key).unwrap_or("?"), max);
        let mut label = with_unit(&axis.key, &unit);
        for (k, _) in &axis.zipped {
            label.push_str(&format!(" with {k}"));
        }
        AxisView {
            label,
            coords: axis
                .values
                .iter()
                .map(|&v| if log { v.log10() } else { v })
                .collect(),
            log,
            factor,
        }
    }

    /// The tick label of a plot coordinate.
    pub fn tick(&self, c: f64) -> String {
        let span = self.coords.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let v = if self.log {
            10f64.powf(c)
        } else {
            snap(c, span)
        };
        short_number(v * self.factor)
    }
}

/// `name (unit)`, or the name alone for a dimensionless quantity or a category.
pub fn with_unit(name: &str, unit: &str) -> String {
    match unit {
        "1" | "-" | "" => name.to_string(),
        u => format!("{name} ({u})"),
    }
}

/// A tick value within rounding (1e-9) of zero on an axis spanning `span`: zero (plotters'
/// ticks are multiples of a step computed in floating point: -3.4e-18 for 0).
pub fn snap(v: f64, span: f64) -> f64 {
    if v.abs() <= 1e-9 * span.abs() {
        0.0
    } else {
        v
    }
}

/// Units that take an SI prefix on a plot, and the prefix for values up to `max_abs`:
/// (factor, unit shown): `m` of 3e-3 shows as 3 `mm`.
pub fn display_unit(unit: &str, max_abs: f64) -> (f64, String) {
    const PREFIXED: [&str; 8] = ["m", "m/s", "m/s^2", "s", "W", "N", "N s", "V"];
    if !PREFIXED.contains(&unit) || max_abs.is_nan() || max_abs <= 0.0 || max_abs >= 1.0 {
        return (1.0, unit.to_string());
    }
    if max_abs >= 1e-3 {
        (1e3, format!("m{unit}"))
    } else {
        (1e6, format!("\u{b5}{unit}"))
    }
}

/// One panel: its caption and, per cell (`j * nx + i`), the metric's cell and the transport
/// speed where the transport has a sense (forward or reverse; NaN elsewhere).
#[derive(Clone, Debug)]
pub(crate) struct Panel {
    pub caption: String,
    pub cells: Vec<Option<String>>,
    pub speed: Vec<f64>,
}

/// A figure ready to draw.
#[derive(Clone, Debug)]
pub(crate) struct Figure {
    pub title: String,
    pub subtitle: String,
    pub metric_label: String,
    pub metric_factor: f64,
    pub categorical: bool,
    pub x: AxisView,
    pub y: Option<AxisView>,
    pub panels: Vec<Panel>,
}

/// Plot a metric of a results table to `out` (`.png` or `.svg`).
pub fn plot(table: &Table, req: &PlotRequest, out: &Path) -> Result<PlotOutcome> {
    let ramp_rows = table.column("branch").is_some();
    match req.kind {
        PlotKind::Bifurcation => return bifurcation::bifurcation(table, req, out),
        PlotKind::Ramp => return ramp::ramp(table, req, out),
        PlotKind::Basins if !ramp_rows => return basins::basins(table, req, out),
        PlotKind::Auto if ramp_rows => return ramp::ramp(table, req, out),
        PlotKind::Heatmap | PlotKind::Line | PlotKind::Basins if ramp_rows => {
            return Err(Error::Usage(format!(
                "{}: the rows of a [ramp] run hold an up and a down branch per value: draw them \
                 with --kind ramp",
                table.path.display()
            )))
        }
        _ => {}
    }
    let format = ImageFormat::of(out)?;
    let fig = select(table, req)?;
    open_image(out)?;
    let drawn = draw::figure(&fig, out, format)
        .map_err(|e| Error::Run(format!("{}: drawing the plot: {e}", out.display())))?;
    Ok(PlotOutcome {
        file: out.to_path_buf(),
        kind: if fig.y.is_some() {
            PlotKind::Heatmap
        } else {
            PlotKind::Line
        },
        panels: fig.panels.len(),
        scale: drawn.scale,
        categories: drawn.categories,
        contour_segments: drawn.contour_segments,
        size: drawn.size,
        points: 0,
        jumps: 0,
        bands: 0,
    })
}

/// `key = value unit` of position `k` of an axis (a facet's caption; no unit when
/// dimensionless).
pub(crate) fn axis_value_text(axis: &GridAxis, k: usize) -> String {
    let v = axis.values[k];
    let (f, u) = display_unit(unit_of(&axis.key).unwrap_or("?"), v.abs());
    match u.as_str() {
        "1" | "-" | "" => format!("{} = {}", axis.key, short_number(v * f)),
        u => format!("{} = {} {u}", axis.key, short_number(v * f)),
    }
}

/// The rows of a side table, each with its instance.
pub(crate) type SideRows = Vec<(u64, csv::StringRecord)>;

/// A side table read back for a figure (`<csv>.poincare.csv`, `.attractors.csv`,
/// `.jumps.csv`): its rows, each with its `instance` parsed, and the position of each of
/// `names` in its header. A missing file is `missing` (how to make one); a table without one of
/// the columns, or a bad row, is named as not `what`.
pub(crate) fn read_side(
    path: &Path,
    missing: &str,
    what: &str,
    names: &[&str],
) -> Result<(SideRows, Vec<usize>)> {
    let bad = |m: String| Error::Usage(format!("{}: {m}", path.display()));
    let mut reader = csv::Reader::from_path(path).map_err(|_| bad(missing.to_string()))?;
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| bad(format!("not {what}: {e}")))?
        .iter()
        .map(str::to_string)
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| bad(format!("not {what}: no `{name}` column")))
    };
    let inst = col("instance")?;
    let cols = names.iter().map(|n| col(n)).collect::<Result<Vec<_>>>()?;
    let mut rows = Vec::new();
    for (k, rec) in reader.records().enumerate() {
        let rec = rec.map_err(|e| bad(format!("row {}: {e}", k + 1)))?;
        let i = rec[inst]
            .parse::<u64>()
            .map_err(|_| bad(format!("row {}: instance {:?}", k + 1, &rec[inst])))?;
        rows.push((i, rec));
    }
    Ok((rows, cols))
}

/// Ready an image's place: its folder created, the embedded font registered.
pub(crate) fn open_image(out: &Path) -> Result<()> {
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|cause| Error::Io {
            path: dir.to_path_buf(),
            cause,
        })?;
    }
    register_font();
    Ok(())
}

/// The file stem of a results table (for default titles).
pub(crate) fn stem_of(table: &Table) -> String {
    table
        .path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// `key = value, ...` of the axes a request fixes (a figure's subtitle).
pub(crate) fn fixed_text(table: &Table, fixed: &[(usize, usize)]) -> String {
    fixed
        .iter()
        .map(|&(a, p)| {
            format!(
                "{} = {}",
                table.axes[a].key,
                short_number(table.axes[a].values[p])
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The rows a one-axis diagram of a side table draws (bifurcation, basins): its x axis
/// (`req.x`, default the axis that varies), every other axis that varies fixed by `--where`,
/// and each selected instance's position on x.
pub(crate) struct OneAxis {
    pub x: usize,
    pub position: std::collections::HashMap<u64, usize>,
    pub subtitle: String,
}

/// [`OneAxis`] of a request for a `what` ("bifurcation diagram", ...).
pub(crate) fn one_axis(table: &Table, req: &PlotRequest, what: &str) -> Result<OneAxis> {
    let usage = |m: String| Error::Usage(format!("{}: {m}", table.path.display()));
    if req.y.is_some() || req.facet.is_some() {
        return Err(usage(format!(
            "a {what} has one axis (--x); fix the others with --where"
        )));
    }
    let fixed = table.conditions(&req.conditions)?;
    let is_fixed = |a: usize| fixed.iter().any(|(b, _)| *b == a);
    let varying: Vec<usize> = (0..table.axes.len())
        .filter(|&a| !is_fixed(a) && table.axes[a].len() > 1)
        .collect();
    let x = match &req.x {
        Some(key) => table.axis(key)?,
        None => *varying.first().ok_or_else(|| {
            usage(format!(
                "nothing to plot against: no axis left that varies (axes: {})",
                table.axis_names()
            ))
        })?,
    };
    if let Some(&a) = varying.iter().find(|&&a| a != x) {
        let axis = &table.axes[a];
        return Err(usage(format!(
            "axis {} has {} values: fix it with --where {}=VALUE (one of {})",
            axis.key,
            axis.len(),
            axis.key,
            crate::results::value_list(&axis.values)
        )));
    }
    let mut position = std::collections::HashMap::new();
    for (r, row) in table.rows.iter().enumerate() {
        if fixed.iter().all(|&(a, p)| table.positions[r][a] == p) {
            // `instance` is the first column (Table::load checks it).
            if let Ok(i) = row[0].parse::<u64>() {
                position.insert(i, table.positions[r][x]);
            }
        }
    }
    Ok(OneAxis {
        x,
        position,
        subtitle: fixed_text(table, &fixed),
    })
}

/// The image formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ImageFormat {
    Png,
    Svg,
}

impl ImageFormat {
    /// By the file's extension; a one-line error for another.
    pub fn of(path: &Path) -> Result<ImageFormat> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
        {
            Some(e) if e == "png" => Ok(ImageFormat::Png),
            Some(e) if e == "svg" => Ok(ImageFormat::Svg),
            _ => Err(Error::Usage(format!(
                "{}: a plot is written as .png or .svg (by the file's extension)",
                path.display()
            ))),
        }
    }
}

/// Choose the axes (x, y, facet), check that every other axis is fixed, and gather the cells.
fn select(table: &Table, req: &PlotRequest) -> Result<Figure> {
    let metric_col = table.metric(&req.metric)?;
    let fixed = table.conditions(&req.conditions)?;
    let is_fixed = |a: usize| fixed.iter().any(|(b, _)| *b == a);
    let usage = |m: String| Error::Usage(format!("{}: {m}", table.path.display()));
    let pick = |given: &Option<String>, flag: &str, taken: &[usize]| -> Result<Option<usize>> {
        let Some(key) = given else { return Ok(None) };
        let a = table.axis(key)?;
        if is_fixed(a) {
            return Err(usage(format!(
                "--{flag} {key}: it is also fixed by --where"
            )));
        }
        if taken.contains(&a) {
            return Err(usage(format!("--{flag} {key}: that axis is already drawn")));
        }
        Ok(Some(a))
    };
    let facet = pick(&req.facet, "facet", &[])?;
    let x_given = pick(&req.x, "x", facet.as_slice())?;
    let mut taken: Vec<usize> = facet.into_iter().chain(x_given).collect();
    let y_given = pick(&req.y, "y", &taken)?;
    taken.extend(y_given);
    let mut free = (0..table.axes.len())
        .filter(|&a| !is_fixed(a) && table.axes[a].len() > 1 && !taken.contains(&a));
    let x = match x_given {
        Some(a) => a,
        None => free.next().ok_or_else(|| {
            usage(format!(
                "nothing to plot against: no axis left that varies (axes: {})",
                table.axis_names()
            ))
        })?,
    };
    let y = match (req.kind, y_given) {
        (PlotKind::Line, Some(_)) => {
            return Err(usage(
                "--y is for a heatmap; a line plot has one axis (--x)".into(),
            ))
        }
        (PlotKind::Line, None) => None,
        (_, Some(a)) => Some(a),
        (PlotKind::Heatmap, None) => Some(free.next().ok_or_else(|| {
            usage("a heatmap needs a second axis that varies; use --kind line".into())
        })?),
        (PlotKind::Auto, None) => free.next(),
        (PlotKind::Bifurcation | PlotKind::Ramp | PlotKind::Basins, None) => {
            unreachable!("drawn by plot::bifurcation, plot::ramp and plot::basins")
        }
    };
    if let Some(a) = free.next() {
        let axis = &table.axes[a];
        return Err(usage(format!(
            "axis {} has {} values: fix it with --where {}=VALUE (one of {}) or draw it as panels with --facet {}",
            axis.key,
            axis.len(),
            axis.key,
            crate::results::value_list(&axis.values),
            axis.key
        )));
    }
    let panels = gather(table, metric_col, &fixed, x, y, facet);
    let unit = unit_of(&req.metric).unwrap_or("?");
    let categorical = !table.is_numeric(metric_col);
    let max = table
        .numbers(metric_col)
        .iter()
        .filter(|v| v.is_finite())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let (metric_factor, shown) = if categorical {
        (1.0, unit.to_string())
    } else {
        display_unit(unit, max)
    };
    let stem = stem_of(table);
    let subtitle = fixed_text(table, &fixed);
    Ok(Figure {
        title: req
            .title
            .clone()
            .unwrap_or_else(|| format!("{stem}: {}", req.metric)),
        subtitle,
        metric_label: with_unit(&req.metric, &shown),
        metric_factor,
        categorical,
        x: AxisView::of(&table.axes[x]),
        y: y.map(|a| AxisView::of(&table.axes[a])),
        panels,
    })
}

/// The cells of each panel (one per facet value) over x (and y).
fn gather(
    table: &Table,
    metric_col: usize,
    fixed: &[(usize, usize)],
    x: usize,
    y: Option<usize>,
    facet: Option<usize>,
) -> Vec<Panel> {
    let nx = table.axes[x].len();
    let ny = y.map_or(1, |a| table.axes[a].len());
    let n_panels = facet.map_or(1, |a| table.axes[a].len());
    let mut panels: Vec<Panel> = (0..n_panels)
        .map(|k| Panel {
            caption: facet.map_or(String::new(), |a| axis_value_text(&table.axes[a], k)),
            cells: vec![None; nx * ny],
            speed: vec![f64::NAN; nx * ny],
        })
        .collect();
    let speed_col = table.column("transport_speed");
    let dir_col = table.column("direction");
    for (r, row) in table.rows.iter().enumerate() {
        let pos = &table.positions[r];
        if !fixed.iter().all(|&(a, p)| pos[a] == p) {
            continue;
        }
        let k = facet.map_or(0, |a| pos[a]);
        let cell = y.map_or(0, |a| pos[a]) * nx + pos[x];
        panels[k].cells[cell] = Some(row[metric_col].clone());
        if let (Some(s), Some(d)) = (speed_col, dir_col) {
            if matches!(row[d].as_str(), "forward" | "reverse") {
                panels[k].speed[cell] = crate::results::number(&row[s]);
            }
        }
    }
    panels
}

/// Check an image path's extension before anything runs.
pub struct ImageFormatCheck;

impl ImageFormatCheck {
    /// Ok for `.png` and `.svg`; else the one-line error naming the file.
    pub fn check(path: &Path) -> Result<()> {
        ImageFormat::of(path).map(|_| ())
    }
}

impl PlotOutcome {
    /// One line: what was drawn where.
    pub fn describe(&self) -> String {
        let what = match (&self.scale, self.categories.is_empty()) {
            (Some(s), _) => format!("range {} to {}", short_number(s.min), short_number(s.max)),
            (None, false) => format!(
                "categories {}",
                self.categories
                    .iter()
                    .map(|(n, k)| format!("{n} {k}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            (None, true) => "no values".into(),
        };
        if self.kind == PlotKind::Ramp {
            return format!(
                "ramp plot of {} rows in {} line(s), {what}, {} jumps, {} hysteresis intervals -> {}",
                self.points,
                self.panels,
                self.jumps,
                self.bands,
                self.file.display()
            );
        }
        if self.kind == PlotKind::Basins {
            return format!(
                "basin diagram of {} attractors (kinds {}) -> {}",
                self.points,
                self.categories
                    .iter()
                    .map(|(n, k)| format!("{n} {k}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                self.file.display()
            );
        }
        if self.kind == PlotKind::Bifurcation {
            return format!(
                "bifurcation diagram of {} Poincare samples, {what} -> {}",
                self.points,
                self.file.display()
            );
        }
        let kind = if self.kind == PlotKind::Line {
            "line plot"
        } else {
            "map"
        };
        let contour = if self.contour_segments > 0 {
            format!(
                ", transport_speed = 0 contour of {} segments",
                self.contour_segments
            )
        } else {
            String::new()
        };
        format!(
            "{kind} of {} panel(s), {what}{contour} -> {}",
            self.panels,
            self.file.display()
        )
    }
}

/// The request a `[[plot]]` table makes.
pub fn request_of(d: &crate::sweep::PlotDecl) -> PlotRequest {
    PlotRequest {
        metric: d.metric.clone(),
        kind: PlotKind::parse(&d.kind).unwrap_or(PlotKind::Auto),
        x: d.axes.first().cloned(),
        y: d.axes.get(1).cloned(),
        facet: d.facet.clone(),
        conditions: d
            .conditions
            .iter()
            .map(|(k, v)| format!("{k}={}", crate::output::csv_sink::format_real(*v)))
            .collect(),
        title: d.title.clone(),
    }
}

/// Where a declared figure of the results `csv` goes: its `file` in the CSV's folder, else
/// `<csv stem>-<metric>.png` there.
pub fn figure_path(d: &crate::sweep::PlotDecl, csv: &Path) -> PathBuf {
    let dir = csv.parent().unwrap_or(Path::new(""));
    match &d.file {
        Some(f) => dir.join(f),
        None => {
            let stem = csv
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "results".into());
            let what = match d.kind.as_str() {
                "bifurcation" | "basins" => &d.kind,
                _ => &d.metric,
            };
            dir.join(format!("{stem}-{what}.png"))
        }
    }
}

/// Draw every declared figure of a finished run from its CSV (overwriting: they belong to
/// the rows just written).
pub fn draw_declared(decls: &[crate::sweep::PlotDecl], csv: &Path) -> Result<Vec<PlotOutcome>> {
    if decls.is_empty() {
        return Ok(Vec::new());
    }
    let table = Table::load(csv)?;
    decls
        .iter()
        .map(|d| plot(&table, &request_of(d), &figure_path(d, csv)))
        .collect()
}

/// A request that draws `metric` over a whole table: the first two axes that vary as x and
/// y, a third as panels (up to 16 values), every further one fixed at its first value. For
/// the rows of a `[ramp]` run: the ramp plot of the metric, one line per value of the first
/// other axis that varies (up to 8), every further one fixed.
pub fn overview_request(table: &Table, metric: &str) -> PlotRequest {
    let mut req = PlotRequest::new(metric);
    if let Some(b) = table.column("branch") {
        req.kind = PlotKind::Ramp;
        let key = b.checked_sub(1).map(|k| table.columns[k].as_str());
        let others = table
            .axes
            .iter()
            .filter(|a| a.len() > 1 && Some(a.key.as_str()) != key);
        for (k, a) in others.enumerate() {
            if k == 0 && a.len() <= 8 {
                req.facet = Some(a.key.clone());
            } else {
                req.conditions.push(format!(
                    "{}={}",
                    a.key,
                    crate::output::csv_sink::format_real(a.values[0])
                ));
            }
        }
        return req;
    }
    let free: Vec<&GridAxis> = table.axes.iter().filter(|a| a.len() > 1).collect();
    for (k, a) in free.iter().enumerate() {
        match k {
            0 => req.x = Some(a.key.clone()),
            1 => req.y = Some(a.key.clone()),
            2 if a.len() <= 16 => req.facet = Some(a.key.clone()),
            _ => req.conditions.push(format!(
                "{}={}",
                a.key,
                crate::output::csv_sink::format_real(a.values[0])
            )),
        }
    }
    req
}
