//! `[[plot]]` tables: the figures a sweep file declares, drawn by `run` beside its CSV. Each
//! names a `kind` (auto, heatmap, line, bifurcation: the Poincare samples of `[run] poincare`
//! against one axis; ramp: a `[ramp]` run's branches against its key; basins: the attractors
//! of `[basins]` against one axis), a `metric` (a bifurcation's: a Poincare component or `auto`), optionally the `axes` (x, then y of a
//! heatmap), a `facet` axis, `where = { key = value }` fixing other axes, a `title`, and the
//! `file` (.png or .svg, relative to the CSV's folder; default `<csv stem>-<metric>.png`).

use std::path::{Component, Path, PathBuf};

use super::axis::Axis;
use super::file::PlotFile;
use super::text::closest;
use crate::metrics::METRIC_COLUMNS;

/// The figure kinds a `[[plot]]` may name (`crate::plot::PlotKind` draws them).
pub const PLOT_KINDS: [&str; 6] = ["auto", "heatmap", "line", "bifurcation", "ramp", "basins"];

/// One declared figure, checked against the sweep's axes.
#[derive(Clone, Debug, PartialEq)]
pub struct PlotDecl {
    /// One of [`PLOT_KINDS`].
    pub kind: String,
    /// The metric column.
    pub metric: String,
    /// The x axis (and a heatmap's y), as swept keys; empty: the defaults.
    pub axes: Vec<String>,
    /// An axis drawn as small multiples (or one line per value).
    pub facet: Option<String>,
    /// Axes fixed at one of their values.
    pub conditions: Vec<(String, f64)>,
    /// The title (None: the default).
    pub title: Option<String>,
    /// The image file, relative to the CSV's folder (None: `<csv stem>-<metric>.png`).
    pub file: Option<PathBuf>,
}

/// Check every `[[plot]]`; the error names the table (from 1), the key, the value and what
/// is allowed.
pub(crate) fn build(raw: &[PlotFile], axes: &[Axis]) -> Result<Vec<PlotDecl>, String> {
    raw.iter()
        .enumerate()
        .map(|(i, p)| one(i + 1, p, axes))
        .collect()
}

fn one(n: usize, p: &PlotFile, axes: &[Axis]) -> Result<PlotDecl, String> {
    let at = |key: &str| format!("plot {n}.{key}");
    let swept: Vec<&str> = axes.iter().flat_map(|a| a.keys()).collect();
    let axis_of = |k: &str| axes.iter().position(|a| a.keys().any(|x| x == k));
    let check_key = |key: &str, k: &str| -> Result<usize, String> {
        axis_of(k).ok_or_else(|| {
            let mut m = format!(
                "{} = {k:?}: not a swept key of this sweep; its axes: {}",
                at(key),
                if swept.is_empty() {
                    "none".to_string()
                } else {
                    swept.join(", ")
                }
            );
            let close = closest(k, swept.iter().copied());
            if !close.is_empty() {
                m.push_str(&format!(" (did you mean {}?)", close.join(" or ")));
            }
            m
        })
    };
    let kind = p.kind.clone().unwrap_or_else(|| "auto".into());
    if !PLOT_KINDS.contains(&kind.as_str()) {
        return Err(format!(
            "{} = {kind:?}: allowed: {}",
            at("kind"),
            PLOT_KINDS.join(", ")
        ));
    }
    // Both draw a side table against one axis.
    let side_diagram = kind == "bifurcation" || kind == "basins";
    let metric = if kind == "basins" {
        match &p.metric {
            None => "basin_share".to_string(),
            Some(m) => {
                return Err(format!(
                    "{} = {m:?}: a basin diagram draws the attractors of [basins] (speed and \
                     share); leave metric out",
                    at("metric")
                ))
            }
        }
    } else {
        metric_of(n, p.metric.clone(), kind == "bifurcation")?
    };
    let given = p.axes.clone().unwrap_or_default();
    if kind == "ramp" && !given.is_empty() {
        return Err(format!(
            "{} = {given:?}: a ramp plot's x is the ramp key; draw a grid axis as lines with \
             facet or fix it with where",
            at("axes")
        ));
    }
    let most = if kind == "line" || side_diagram { 1 } else { 2 };
    if given.len() > most || (kind == "heatmap" && given.len() == 1) {
        return Err(format!(
            "{} = {given:?}: a {kind} plot takes {} (x{})",
            at("axes"),
            if kind == "line" || side_diagram {
                "one axis"
            } else if kind == "heatmap" {
                "two axes"
            } else {
                "one or two axes"
            },
            if kind == "line" || side_diagram {
                ""
            } else {
                ", y"
            }
        ));
    }
    let mut used = Vec::new();
    for k in &given {
        used.push(check_key("axes", k)?);
    }
    if let Some(f) = &p.facet {
        if side_diagram {
            return Err(format!(
                "{} = {f:?}: a {kind} diagram has one axis; fix the others with where",
                at("facet")
            ));
        }
        used.push(check_key("facet", f)?);
    }
    let mut conditions = Vec::new();
    for (k, v) in p.conditions.iter().flatten() {
        let a = check_key(&format!("where.{k}"), k)?;
        let value = v
            .as_float()
            .or_else(|| v.as_integer().map(|i| i as f64))
            .ok_or_else(|| {
                format!(
                    "{} = {v}: must be a number (one of the axis's values)",
                    at(&format!("where.{k}"))
                )
            })?;
        let values = &axes[a]
            .columns
            .iter()
            .find(|(c, _)| c.key == k)
            .expect("found")
            .1;
        if !values
            .iter()
            .any(|&g| g == value || (g - value).abs() <= 1e-9 * g.abs().max(value.abs()))
        {
            return Err(format!(
                "{} = {value}: not a value of the axis; it takes: {}",
                at(&format!("where.{k}")),
                crate::results::value_list(values)
            ));
        }
        used.push(a);
        conditions.push((k.clone(), value));
    }
    let mut sorted = used.clone();
    sorted.sort_unstable();
    sorted.dedup();
    if sorted.len() != used.len() {
        return Err(format!(
            "plot {n}: one axis is named twice among axes, facet and where"
        ));
    }
    let file = match &p.file {
        None => None,
        Some(f) => Some(check_file(&at("file"), f)?),
    };
    Ok(PlotDecl {
        kind,
        metric,
        axes: given,
        facet: p.facet.clone(),
        conditions,
        title: p.title.clone(),
        file,
    })
}

/// A `[[plot]]`'s metric: a metric column, or for a bifurcation diagram a Poincare component
/// (default `auto`).
fn metric_of(n: usize, given: Option<String>, bifurcation: bool) -> Result<String, String> {
    let at = |key: &str| format!("plot {n}.{key}");
    let metric = match given {
        Some(m) => m,
        None if bifurcation => crate::plot::bifurcation::AUTO.to_string(),
        None => {
            return Err(format!(
                "plot {n}: give metric = \"...\" (a metric column, e.g. transport_speed)"
            ))
        }
    };
    if bifurcation {
        let names: Vec<&str> = crate::plot::bifurcation::components()
            .map(|(n, _)| n)
            .chain([crate::plot::bifurcation::AUTO])
            .collect();
        if !names.contains(&metric.as_str()) {
            return Err(format!(
                "{} = {metric:?}: a bifurcation diagram draws a Poincare component: {}",
                at("metric"),
                names.join(", ")
            ));
        }
    } else if !METRIC_COLUMNS.iter().any(|(m, _, _)| *m == metric) {
        let names: Vec<&str> = METRIC_COLUMNS.iter().map(|(m, _, _)| *m).collect();
        let close = closest(&metric, names.iter().copied());
        let hint = if close.is_empty() {
            String::new()
        } else {
            format!(" (did you mean {}?)", close.join(" or "))
        };
        return Err(format!(
            "{} = {metric:?}: not a metric column{hint}; see `vibrosweep metrics`",
            at("metric")
        ));
    }
    Ok(metric)
}

/// A figure's file: relative, inside the CSV's folder, `.png` or `.svg`.
fn check_file(at: &str, f: &str) -> Result<PathBuf, String> {
    let path = Path::new(f);
    let inside = path.components().all(|c| matches!(c, Component::Normal(_)));
    if f.trim().is_empty() || !inside {
        return Err(format!(
            "{at} = {f:?}: must be a relative path inside the CSV's folder (no `..`, not absolute)"
        ));
    }
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
    {
        Some(e) if e == "png" || e == "svg" => Ok(path.to_path_buf()),
        _ => Err(format!("{at} = {f:?}: must end in .png or .svg")),
    }
}
