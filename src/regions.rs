//! Unstable regions of a results table (MODEL.md section 8): connected sets of grid points
//! (neighbours differ by one step of one axis) where any chosen criterion holds, as parameter
//! boxes; and the robust operating windows that reach a target speed, ranked by their
//! distance in grid steps to the nearest unstable point.
//!
//! A criterion reads columns of the table; one whose column the file lacks (a run without
//! ensembles has no `sensitive`, one without basins no `attractors`) is skipped and said so.
//! Several initial states per point (`initial`) are one grid point: unstable when any is.

use std::collections::VecDeque;
use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};
use crate::results::{number, short_number, unit_of, Table};

/// One criterion of an unstable point: its name, the columns it reads, and the test on their
/// cells (in that order).
pub struct Criterion {
    /// The name (in `--criteria` and in the output).
    pub name: &'static str,
    /// The columns it needs (all of them).
    pub columns: &'static [&'static str],
    /// What it means.
    pub doc: &'static str,
    /// True when a row meets it.
    pub test: fn(&[&str]) -> bool,
}

/// Every criterion of MODEL.md section 8, in the order they are listed.
pub const CRITERIA: &[Criterion] = &[
    Criterion {
        name: "period",
        columns: &["period"],
        doc: "period != 1 (0: none found; p > 1: cycle skipping)",
        test: |c| number(c[0]).is_finite() && number(c[0]) != 1.0,
    },
    Criterion {
        name: "aperiodic",
        columns: &["regime"],
        doc: "regime aperiodic",
        test: |c| c[0] == "aperiodic",
    },
    Criterion {
        name: "unsettled",
        columns: &["regime"],
        doc: "regime unsettled (the transient has not died)",
        test: |c| c[0] == "unsettled",
    },
    Criterion {
        name: "attractors",
        columns: &["attractors"],
        doc: "more than one attractor (multistable)",
        test: |c| number(c[0]) > 1.0,
    },
    Criterion {
        name: "sensitive",
        columns: &["sensitive"],
        doc: "sensitive: the ensemble's speeds differ beyond max(2 %, 0.5 mm/s)",
        test: |c| number(c[0]) == 1.0,
    },
    Criterion {
        name: "lyapunov",
        columns: &["lyapunov"],
        doc: "largest Lyapunov exponent > 0",
        test: |c| number(c[0]) > 0.0,
    },
    Criterion {
        name: "jump",
        columns: &["jump"],
        doc: "a jump of a ramp",
        test: |c| number(c[0]) == 1.0,
    },
    Criterion {
        name: "hysteresis",
        columns: &["hysteresis"],
        doc: "inside a ramp's hysteresis interval",
        test: |c| number(c[0]) == 1.0,
    },
    Criterion {
        name: "stopped",
        columns: &["gap_closed", "painleve"],
        doc: "a stopped instance (gap_closed or painleve)",
        test: |c| number(c[0]) == 1.0 || number(c[1]) == 1.0,
    },
    Criterion {
        name: "amp_spread",
        columns: &["amp_spread"],
        doc: "amp_spread > 0.05 (an unstable amplitude)",
        test: |c| number(c[0]) > 0.05,
    },
];

/// One unstable region.
#[derive(Clone, Debug, PartialEq)]
pub struct Region {
    /// Its number, from 1, largest first.
    pub id: usize,
    /// Grid points in it.
    pub points: usize,
    /// Per grid axis, the smallest and largest value it covers.
    pub lo: Vec<f64>,
    /// See `lo`.
    pub hi: Vec<f64>,
    /// The criteria its points meet, with the number of points meeting each.
    pub criteria: Vec<(&'static str, usize)>,
}

/// A robust operating window reaching the target speed.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// Its rank, from 1 (the farthest from instability first).
    pub rank: usize,
    /// Grid points in it.
    pub points: usize,
    /// Per grid axis, the smallest and largest value it covers.
    pub lo: Vec<f64>,
    /// See `lo`.
    pub hi: Vec<f64>,
    /// Grid steps from its best point to the nearest unstable point (None: none anywhere).
    pub margin: Option<usize>,
    /// Its best point (the farthest from instability): the value on each axis.
    pub best: Vec<f64>,
    /// The transport speed there, m/s.
    pub best_speed: f64,
}

/// What [`find`] found.
#[derive(Clone, Debug)]
pub struct Regions {
    /// The grid's axes (without `initial`): key and number of values.
    pub axes: Vec<(String, usize)>,
    /// Criteria used.
    pub used: Vec<&'static str>,
    /// Criteria asked for but skipped, with the column the file lacks.
    pub skipped: Vec<(&'static str, &'static str)>,
    /// Grid points with rows.
    pub grid_points: usize,
    /// Of them, unstable.
    pub unstable_points: usize,
    /// The regions, largest first.
    pub regions: Vec<Region>,
    /// Per grid point (mixed radix, first axis slowest): the bits of the criteria met (bit k:
    /// `used[k]`), None where the table has no row.
    flags: Vec<Option<u32>>,
    /// The axes' positions in the table (indices into `Table::axes`).
    axis_index: Vec<usize>,
}

/// The criterion names, for messages.
pub fn criterion_names() -> String {
    CRITERIA
        .iter()
        .map(|c| c.name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Parse `--criteria a,b,...` (None or empty: all); a one-line error for an unknown name.
pub fn parse_criteria(list: Option<&str>) -> Result<Vec<&'static Criterion>> {
    let Some(list) = list.filter(|l| !l.trim().is_empty()) else {
        return Ok(CRITERIA.iter().collect());
    };
    list.split(',')
        .map(str::trim)
        .map(|name| {
            CRITERIA.iter().find(|c| c.name == name).ok_or_else(|| {
                Error::Usage(format!(
                    "--criteria {list}: unknown criterion {name:?}; allowed: {}",
                    criterion_names()
                ))
            })
        })
        .collect()
}

/// Mixed-radix index of a row's grid point over `axis_index` (first axis slowest).
fn point_of(table: &Table, row: usize, axis_index: &[usize]) -> usize {
    axis_index.iter().fold(0, |acc, &a| {
        acc * table.axes[a].len() + table.positions[row][a]
    })
}

/// The positions of a grid point on each axis.
fn digits(mut p: usize, dims: &[usize]) -> Vec<usize> {
    let mut d = vec![0; dims.len()];
    for k in (0..dims.len()).rev() {
        d[k] = p % dims[k];
        p /= dims[k];
    }
    d
}

/// The neighbours of a grid point: one step along one axis.
fn neighbours(p: usize, dims: &[usize]) -> Vec<usize> {
    let d = digits(p, dims);
    let mut out = Vec::new();
    let mut stride = 1;
    for k in (0..dims.len()).rev() {
        if d[k] > 0 {
            out.push(p - stride);
        }
        if d[k] + 1 < dims[k] {
            out.push(p + stride);
        }
        stride *= dims[k];
    }
    out
}

/// Connected components of the points where `member` holds, each as its sorted points.
fn components(n: usize, dims: &[usize], member: impl Fn(usize) -> bool) -> Vec<Vec<usize>> {
    let mut seen = vec![false; n];
    let mut out = Vec::new();
    for start in 0..n {
        if seen[start] || !member(start) {
            continue;
        }
        seen[start] = true;
        let mut comp = vec![start];
        let mut queue = VecDeque::from([start]);
        while let Some(p) = queue.pop_front() {
            for q in neighbours(p, dims) {
                if !seen[q] && member(q) {
                    seen[q] = true;
                    comp.push(q);
                    queue.push_back(q);
                }
            }
        }
        comp.sort_unstable();
        out.push(comp);
    }
    // Largest first; ties by their first point.
    out.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    out
}

/// The unstable regions of a table under `criteria`.
pub fn find(table: &Table, criteria: &[&'static Criterion]) -> Regions {
    let axis_index: Vec<usize> = (0..table.axes.len())
        .filter(|&a| table.axes[a].key != "initial")
        .collect();
    let dims: Vec<usize> = axis_index.iter().map(|&a| table.axes[a].len()).collect();
    let n: usize = dims.iter().product();
    let mut used = Vec::new();
    let mut skipped = Vec::new();
    let mut tests: Vec<(&Criterion, Vec<usize>)> = Vec::new();
    for c in criteria {
        let cols: Option<Vec<usize>> = c.columns.iter().map(|k| table.column(k)).collect();
        match cols {
            Some(cols) => {
                used.push(c.name);
                tests.push((c, cols));
            }
            None => {
                let missing = c
                    .columns
                    .iter()
                    .find(|k| table.column(k).is_none())
                    .expect("one is missing");
                skipped.push((c.name, *missing));
            }
        }
    }
    let mut flags: Vec<Option<u32>> = vec![None; n];
    for (r, row) in table.rows.iter().enumerate() {
        let p = point_of(table, r, &axis_index);
        let mut bits = flags[p].unwrap_or(0);
        for (k, (c, cols)) in tests.iter().enumerate() {
            let cells: Vec<&str> = cols.iter().map(|&i| row[i].as_str()).collect();
            if (c.test)(&cells) {
                bits |= 1 << k;
            }
        }
        flags[p] = Some(bits);
    }
    let unstable = |p: usize| flags[p].is_some_and(|b| b != 0);
    let comps = components(n, &dims, unstable);
    let regions = comps
        .iter()
        .enumerate()
        .map(|(i, comp)| {
            let (lo, hi) = bounds(table, &axis_index, &dims, comp);
            let criteria = used
                .iter()
                .enumerate()
                .map(|(k, name)| {
                    (
                        *name,
                        comp.iter()
                            .filter(|&&p| flags[p].unwrap_or(0) & (1 << k) != 0)
                            .count(),
                    )
                })
                .filter(|(_, c)| *c > 0)
                .collect();
            Region {
                id: i + 1,
                points: comp.len(),
                lo,
                hi,
                criteria,
            }
        })
        .collect();
    Regions {
        axes: axis_index
            .iter()
            .map(|&a| (table.axes[a].key.clone(), table.axes[a].len()))
            .collect(),
        used,
        skipped,
        grid_points: flags.iter().filter(|f| f.is_some()).count(),
        unstable_points: (0..n).filter(|&p| unstable(p)).count(),
        regions,
        flags,
        axis_index,
    }
}

/// The box of a set of grid points: per axis the smallest and largest value.
fn bounds(
    table: &Table,
    axis_index: &[usize],
    dims: &[usize],
    points: &[usize],
) -> (Vec<f64>, Vec<f64>) {
    let mut lo = vec![usize::MAX; dims.len()];
    let mut hi = vec![0; dims.len()];
    for &p in points {
        for (k, d) in digits(p, dims).into_iter().enumerate() {
            lo[k] = lo[k].min(d);
            hi[k] = hi[k].max(d);
        }
    }
    let value = |k: usize, d: usize| table.axes[axis_index[k]].values[d];
    (
        (0..dims.len()).map(|k| value(k, lo[k])).collect(),
        (0..dims.len()).map(|k| value(k, hi[k])).collect(),
    )
}

/// The robust operating windows reaching `target` m/s (at least it when positive, at most it
/// when negative): connected sets of grid points whose every row is period 1, not stopped,
/// not sensitive, in no jump or hysteresis, meets none of the region criteria, and reaches
/// the target. Ranked by their margin: the largest distance, over their points, in grid steps
/// (one step of one axis at a time) to the nearest unstable point.
pub fn windows(table: &Table, regions: &Regions, target: f64) -> Result<Vec<Window>> {
    let need = |k: &str| {
        table.column(k).ok_or_else(|| {
            Error::Usage(format!(
                "{}: --target-speed needs the column {k}",
                table.path.display()
            ))
        })
    };
    let (speed, period) = (need("transport_speed")?, need("period")?);
    let optional: Vec<usize> = ["sensitive", "jump", "hysteresis", "gap_closed", "painleve"]
        .iter()
        .filter_map(|k| table.column(k))
        .collect();
    let dims: Vec<usize> = regions.axes.iter().map(|(_, n)| *n).collect();
    let n = regions.flags.len();
    let mut robust = vec![true; n];
    let mut speed_at = vec![f64::NAN; n];
    for (r, row) in table.rows.iter().enumerate() {
        let p = point_of(table, r, &regions.axis_index);
        let v = number(&row[speed]);
        let reaches = if target >= 0.0 {
            v >= target
        } else {
            v <= target
        };
        let ok = reaches
            && number(&row[period]) == 1.0
            && optional.iter().all(|&c| number(&row[c]) != 1.0);
        robust[p] &= ok;
        speed_at[p] = if speed_at[p].is_nan() {
            v
        } else if target >= 0.0 {
            speed_at[p].min(v)
        } else {
            speed_at[p].max(v)
        };
    }
    let member = |p: usize| regions.flags[p] == Some(0) && robust[p];
    let dist = distances(n, &dims, |p| regions.flags[p].is_some_and(|b| b != 0));
    let mut out: Vec<Window> = components(n, &dims, member)
        .into_iter()
        .map(|comp| {
            let best = *comp
                .iter()
                .max_by(|&&a, &&b| dist[a].cmp(&dist[b]).then(b.cmp(&a)))
                .expect("a component has a point");
            let (lo, hi) = bounds(table, &regions.axis_index, &dims, &comp);
            let d = digits(best, &dims);
            Window {
                rank: 0,
                points: comp.len(),
                lo,
                hi,
                margin: (dist[best] != usize::MAX).then_some(dist[best]),
                best: d
                    .iter()
                    .enumerate()
                    .map(|(k, &i)| table.axes[regions.axis_index[k]].values[i])
                    .collect(),
                best_speed: speed_at[best],
            }
        })
        .collect();
    out.sort_by(|a, b| {
        let m = |w: &Window| w.margin.unwrap_or(usize::MAX);
        m(b).cmp(&m(a)).then(b.points.cmp(&a.points))
    });
    for (i, w) in out.iter_mut().enumerate() {
        w.rank = i + 1;
    }
    Ok(out)
}

/// Grid-step distance of every point to the nearest source point (usize::MAX: no source).
fn distances(n: usize, dims: &[usize], source: impl Fn(usize) -> bool) -> Vec<usize> {
    let mut dist = vec![usize::MAX; n];
    let mut queue = VecDeque::new();
    for p in (0..n).filter(|&p| source(p)) {
        dist[p] = 0;
        queue.push_back(p);
    }
    while let Some(p) = queue.pop_front() {
        for q in neighbours(p, dims) {
            if dist[q] == usize::MAX {
                dist[q] = dist[p] + 1;
                queue.push_back(q);
            }
        }
    }
    dist
}

/// `criteria` of a region as written in the CSV: `name count` joined by `; `.
pub fn criteria_text(c: &[(&str, usize)]) -> String {
    c.iter()
        .map(|(n, k)| format!("{n} {k}"))
        .collect::<Vec<_>>()
        .join("; ")
}

/// The regions as CSV records, the header first: `region,points,criteria`, then
/// `<axis>_min,<axis>_max` per axis (what [`write_csv`] writes and the report shows).
pub fn csv_records(r: &Regions) -> Vec<Vec<String>> {
    let mut header = vec!["region".to_string(), "points".into(), "criteria".into()];
    for (k, _) in &r.axes {
        header.push(format!("{k}_min"));
        header.push(format!("{k}_max"));
    }
    let mut out = vec![header];
    for g in &r.regions {
        let mut rec = vec![
            g.id.to_string(),
            g.points.to_string(),
            criteria_text(&g.criteria),
        ];
        for (lo, hi) in g.lo.iter().zip(&g.hi) {
            rec.push(crate::output::csv_sink::format_real(*lo));
            rec.push(crate::output::csv_sink::format_real(*hi));
        }
        out.push(rec);
    }
    out
}

/// Write [`csv_records`] to `path`.
pub fn write_csv(r: &Regions, path: &Path) -> Result<()> {
    let csv_err = |cause| Error::Csv {
        path: path.to_path_buf(),
        cause,
    };
    let mut w = csv::Writer::from_path(path).map_err(csv_err)?;
    for rec in csv_records(r) {
        w.write_record(&rec).map_err(csv_err)?;
    }
    w.flush().map_err(|cause| Error::Io {
        path: path.to_path_buf(),
        cause,
    })
}

/// A box as text: `key lo..hi unit` per axis (one value where lo = hi), joined by `, `.
pub fn box_text(axes: &[(String, usize)], lo: &[f64], hi: &[f64]) -> String {
    axes.iter()
        .zip(lo.iter().zip(hi))
        .map(|((k, _), (&a, &b))| {
            let max = a.abs().max(b.abs());
            let (f, u) = crate::plot::display_unit(unit_of(k).unwrap_or(""), max);
            let u = if u == "1" || u.is_empty() {
                String::new()
            } else {
                format!(" {u}")
            };
            if a == b {
                format!("{k} {}{u}", short_number(a * f))
            } else {
                format!("{k} {}..{}{u}", short_number(a * f), short_number(b * f))
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The human summary of the regions (and windows), as `regions` prints it.
pub fn print_summary(
    out: &mut dyn Write,
    table: &Table,
    r: &Regions,
    windows: Option<(f64, &[Window])>,
) -> std::io::Result<()> {
    let axes = r
        .axes
        .iter()
        .map(|(k, n)| format!("{k} ({n})"))
        .collect::<Vec<_>>()
        .join(" x ");
    writeln!(
        out,
        "{}: {} grid points over {}",
        table.path.display(),
        r.grid_points,
        if axes.is_empty() {
            "no axis".into()
        } else {
            axes
        }
    )?;
    writeln!(
        out,
        "criteria: {}",
        if r.used.is_empty() {
            "none".into()
        } else {
            r.used.join(", ")
        }
    )?;
    for (name, col) in &r.skipped {
        writeln!(
            out,
            "note: criterion {name} skipped: the file has no column {col}"
        )?;
    }
    writeln!(
        out,
        "{} unstable points in {} regions",
        r.unstable_points,
        r.regions.len()
    )?;
    for g in &r.regions {
        writeln!(
            out,
            "region {}: {} points; {}; {}",
            g.id,
            g.points,
            box_text(&r.axes, &g.lo, &g.hi),
            criteria_text(&g.criteria)
        )?;
    }
    if let Some((target, ws)) = windows {
        let (f, u) = crate::plot::display_unit("m/s", target.abs());
        writeln!(out, "{} robust windows reaching {} {u} (period 1, not sensitive, no jump or hysteresis, no criterion met):", ws.len(), short_number(target * f))?;
        for w in ws {
            let margin = w
                .margin
                .map_or("no unstable point on the grid".to_string(), |m| {
                    format!("{m} grid steps from the nearest unstable point")
                });
            let best: Vec<String> = r
                .axes
                .iter()
                .zip(&w.best)
                .map(|((k, _), v)| format!("{k}={}", short_number(*v)))
                .collect();
            writeln!(
                out,
                "window {}: {} points; {}; best point {} ({margin}; transport_speed {} m/s)",
                w.rank,
                w.points,
                box_text(&r.axes, &w.lo, &w.hi),
                best.join(" "),
                short_number(w.best_speed)
            )?;
        }
    }
    Ok(())
}
