//! A results CSV read back for the consumers downstream of the sink (`plot`, `regions`,
//! `report`): its columns, the swept axes recovered from the rows (grid values sorted, zipped
//! keys folded onto their axis), and each row's position on the grid.
//!
//! A column is a swept key when the sweep file could sweep it ([`crate::model::params::SCALAR_KEYS`])
//! or it is `initial` (several initial states per point); every other column except `instance`
//! is a metric. Units come from the one definition of each: the sweep keys' table and
//! [`crate::metrics::METRIC_COLUMNS`] ([`unit_of`]).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::metrics::{LEVEL_COLUMN, METRIC_COLUMNS};
use crate::model::params::scalar_key;

/// One swept axis of a results table: its key, its sorted distinct values, and the other keys
/// that vary together with it (a zipped axis), with their values at the same positions.
#[derive(Clone, Debug, PartialEq)]
pub struct GridAxis {
    /// The axis's first key (the column it is named by).
    pub key: String,
    /// Distinct values, ascending.
    pub values: Vec<f64>,
    /// Zipped keys and their value at each position of `values`.
    pub zipped: Vec<(String, Vec<f64>)>,
}

impl GridAxis {
    /// Number of positions.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// True without positions.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// The position of `v` (within 1e-9 relative of a grid value).
    pub fn position(&self, v: f64) -> Option<usize> {
        self.values
            .iter()
            .position(|&g| g == v || (g - v).abs() <= 1e-9 * g.abs().max(v.abs()))
    }

    /// True when the values are geometric (at least 3, all > 0, constant ratio within 1e-6)
    /// and span more than a factor 10: a logspace axis, drawn on a log scale.
    pub fn is_geometric(&self) -> bool {
        let v = &self.values;
        if v.len() < 3 || v[0] <= 0.0 || v[v.len() - 1] / v[0] <= 10.0 {
            return false;
        }
        let r = (v[1] / v[0]).ln();
        v.windows(2)
            .all(|w| ((w[1] / w[0]).ln() - r).abs() <= 1e-6 * r.abs())
    }
}

/// A results CSV in memory.
#[derive(Clone, Debug)]
pub struct Table {
    /// The file (for messages).
    pub path: PathBuf,
    /// Column names in file order.
    pub columns: Vec<String>,
    /// The cells, row by row, as text.
    pub rows: Vec<Vec<String>>,
    /// The swept axes (`initial` among them where the file has several initial states), in
    /// column order.
    pub axes: Vec<GridAxis>,
    /// Per row, its position on each axis of `axes`.
    pub positions: Vec<Vec<usize>>,
}

/// The unit of a column: a sweep key's from the parameter table, a metric's from
/// [`METRIC_COLUMNS`], `1` for `initial`; None for a column neither knows.
pub fn unit_of(column: &str) -> Option<&'static str> {
    if let Some(k) = scalar_key(column) {
        return Some(k.unit);
    }
    if column == "initial" {
        return Some("1");
    }
    METRIC_COLUMNS
        .iter()
        .chain([&LEVEL_COLUMN])
        .find(|(n, _, _)| *n == column)
        .map(|(_, u, _)| *u)
}

/// True for a column that holds a swept key or the initial state's number.
pub fn is_swept(column: &str) -> bool {
    scalar_key(column).is_some() || column == "initial"
}

/// The header and rows of a results CSV, as text.
fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>)> {
    let bad = |reason: String| Error::Usage(format!("{}: {reason}", path.display()));
    let mut reader = csv::Reader::from_path(path).map_err(|e| match e.kind() {
        csv::ErrorKind::Io(_) => bad("cannot read the results file".into()),
        _ => bad(format!("not a results CSV: {e}")),
    })?;
    let columns: Vec<String> = reader
        .headers()
        .map_err(|e| bad(format!("not a results CSV: {e}")))?
        .iter()
        .map(str::to_string)
        .collect();
    let mut rows = Vec::new();
    for (i, rec) in reader.records().enumerate() {
        let rec = rec.map_err(|e| bad(format!("row {}: {e}", i + 1)))?;
        rows.push(rec.iter().map(str::to_string).collect::<Vec<_>>());
    }
    Ok((columns, rows))
}

/// True for a file that starts with Parquet's magic bytes.
fn is_parquet(path: &Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 4];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .is_ok()
        && &magic == b"PAR1"
}

/// The header and rows of a Parquet results file (`run --format parquet`), each cell as the
/// CSV writes it: counts as integers, flags 0/1, a null category `NaN`, reals as the shortest
/// text of the stored double.
fn read_parquet(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>)> {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::Field;
    let bad = |reason: String| Error::Usage(format!("{}: {reason}", path.display()));
    let file = std::fs::File::open(path).map_err(|_| bad("cannot read the results file".into()))?;
    let reader =
        SerializedFileReader::new(file).map_err(|e| bad(format!("not a Parquet file: {e}")))?;
    let columns: Vec<String> = reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.name().to_string())
        .collect();
    let mut rows = Vec::new();
    let iter = reader
        .get_row_iter(None)
        .map_err(|e| bad(format!("not a results file: {e}")))?;
    for (i, row) in iter.enumerate() {
        let row = row.map_err(|e| bad(format!("row {}: {e}", i + 1)))?;
        rows.push(
            row.get_column_iter()
                .map(|(_, f)| match f {
                    Field::Null => "NaN".to_string(),
                    Field::Bool(b) => if *b { "1" } else { "0" }.to_string(),
                    Field::Long(v) => v.to_string(),
                    Field::Int(v) => v.to_string(),
                    Field::Double(v) => crate::output::csv_sink::format_real(*v),
                    Field::Float(v) => crate::output::csv_sink::format_real(*v as f64),
                    Field::Str(s) => s.clone(),
                    other => other.to_string(),
                })
                .collect(),
        );
    }
    Ok((columns, rows))
}

/// A cell as a number: NaN for `NaN`, an empty cell or a word.
pub fn number(cell: &str) -> f64 {
    cell.trim().parse().unwrap_or(f64::NAN)
}

impl Table {
    /// Read a results file (CSV, or Parquet by its magic bytes): every row, the axes and each
    /// row's grid position.
    pub fn load(path: &Path) -> Result<Table> {
        let bad = |reason: String| Error::Usage(format!("{}: {reason}", path.display()));
        let (columns, rows) = if is_parquet(path) {
            read_parquet(path)?
        } else {
            read_csv(path)?
        };
        if columns.first().map(String::as_str) != Some("instance") {
            return Err(bad(
                "not a results file of `vibrosweep run` (its first column is not `instance`)"
                    .into(),
            ));
        }
        if rows.is_empty() {
            return Err(bad("the results file has no rows".into()));
        }
        let rows = match columns.iter().position(|c| c == LEVEL_COLUMN.0) {
            Some(level) => rasterise(path, &columns, rows, level)?,
            None => rows,
        };
        let (axes, positions) = grid_of(&columns, &rows);
        Ok(Table {
            path: path.to_path_buf(),
            columns,
            rows,
            axes,
            positions,
        })
    }

    /// The index of a column.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// The metric columns (neither `instance` nor swept nor `initial`).
    pub fn metric_columns(&self) -> Vec<&str> {
        self.columns
            .iter()
            .skip(1)
            .filter(|c| !is_swept(c))
            .map(String::as_str)
            .collect()
    }

    /// The index of a metric column, or a one-line error listing the metrics this file has.
    pub fn metric(&self, name: &str) -> Result<usize> {
        match self.column(name) {
            Some(k) if self.metric_columns().contains(&name) => Ok(k),
            _ => Err(Error::Usage(format!(
                "{}: unknown metric {name:?}; this file has: {}",
                self.path.display(),
                self.metric_columns().join(", ")
            ))),
        }
    }

    /// The index in `axes` of an axis by any of its keys, or a one-line error naming the axes.
    pub fn axis(&self, key: &str) -> Result<usize> {
        self.axes
            .iter()
            .position(|a| a.key == key || a.zipped.iter().any(|(k, _)| k == key))
            .ok_or_else(|| {
                Error::Usage(format!(
                    "{}: {key:?} is not a swept axis of this file; its axes: {}",
                    self.path.display(),
                    self.axis_names()
                ))
            })
    }

    /// `key (n values), ...` of every axis.
    pub fn axis_names(&self) -> String {
        if self.axes.is_empty() {
            return "none".into();
        }
        self.axes
            .iter()
            .map(|a| format!("{} ({} values)", a.key, a.len()))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// A numeric column's values, row by row (NaN for words and `NaN`).
    pub fn numbers(&self, col: usize) -> Vec<f64> {
        self.rows.iter().map(|r| number(&r[col])).collect()
    }

    /// True when every non-`NaN` cell of a column is a number (a category column is not).
    pub fn is_numeric(&self, col: usize) -> bool {
        self.rows
            .iter()
            .all(|r| r[col] == "NaN" || r[col].is_empty() || r[col].parse::<f64>().is_ok())
    }

    /// `KEY=VALUE` conditions parsed and checked against the axes: (axis index, position).
    /// A one-line error names the key or value and what this file allows.
    pub fn conditions(&self, given: &[String]) -> Result<Vec<(usize, usize)>> {
        let mut out = Vec::new();
        for cond in given {
            let Some((key, value)) = cond.split_once('=') else {
                return Err(Error::Usage(format!(
                    "--where {cond:?}: must be KEY=VALUE (a swept key and one of its values)"
                )));
            };
            let (key, value) = (key.trim(), value.trim());
            let a = self
                .axis(key)
                .map_err(|e| Error::Usage(format!("--where {cond}: {e}")))?;
            let axis = &self.axes[a];
            let vals = if axis.key == key {
                &axis.values
            } else {
                &axis
                    .zipped
                    .iter()
                    .find(|(k, _)| k == key)
                    .expect("found above")
                    .1
            };
            let pos = value.parse::<f64>().ok().and_then(|v| {
                vals.iter()
                    .position(|&g| g == v || (g - v).abs() <= 1e-9 * g.abs().max(v.abs()))
            });
            match pos {
                Some(p) => out.push((a, p)),
                None => {
                    return Err(Error::Usage(format!(
                        "--where {cond}: {value:?} is not a value of {key}; it takes: {}",
                        value_list(vals)
                    )))
                }
            }
        }
        Ok(out)
    }
}

/// The most nodes a refined run is rasterised onto ([`rasterise`]): its rows are copied per
/// node, about 2.5 kB each.
pub const MAX_RASTER_NODES: u64 = 1 << 20;

/// A refined run's rows (`run --refine`, a `level` column) as rows of the grid 2^L times
/// finer, L its deepest level: each node takes the row of the finest point that covers it
/// (a level-k point covers the box of half a level-k cell around it on every axis; where two
/// of one level touch, the later row), with the node's own swept values. Each row's place on
/// the fine grid is found from the base rows' values: between two of them, at the fraction
/// nearest a multiple of 2^-L in even or geometric spacing, whichever fits.
fn rasterise(
    path: &Path,
    columns: &[String],
    rows: Vec<Vec<String>>,
    level_col: usize,
) -> Result<Vec<Vec<String>>> {
    let bad = |reason: String| Error::Usage(format!("{}: {reason}", path.display()));
    let level: Vec<u32> = rows
        .iter()
        .enumerate()
        .map(|(i, r)| {
            r[level_col]
                .parse::<u32>()
                .ok()
                .filter(|&l| l <= crate::refine::MAX_LEVELS)
                .ok_or_else(|| {
                    bad(format!(
                        "row {}: level {:?}: not 0 to 8",
                        i + 1,
                        r[level_col]
                    ))
                })
        })
        .collect::<Result<_>>()?;
    let deepest = level.iter().copied().max().unwrap_or(0);
    let base: Vec<Vec<String>> = rows
        .iter()
        .zip(&level)
        .filter(|(_, &l)| l == 0)
        .map(|(r, _)| r.clone())
        .collect();
    if deepest == 0 || base.is_empty() {
        return Ok(rows);
    }
    let (axes, _) = grid_of(columns, &base);
    let step = 1u64 << deepest;
    let dims: Vec<u64> = axes
        .iter()
        .map(|a| ((a.len() as u64 - 1) << deepest) + 1)
        .collect();
    let nodes = dims.iter().try_fold(1u64, |acc, &d| acc.checked_mul(d));
    let nodes = match nodes {
        Some(n) if n <= MAX_RASTER_NODES => n as usize,
        _ => {
            return Err(bad(format!(
                "a refined run of {deepest} levels: its grid {step} times finer has over {}                  nodes, more than plot and regions rasterise",
                crate::output::human::grouped(MAX_RASTER_NODES)
            )))
        }
    };
    let key_cols: Vec<usize> = axes
        .iter()
        .map(|a| {
            columns
                .iter()
                .position(|c| *c == a.key)
                .expect("an axis is a column")
        })
        .collect();
    // Each row's fine coordinates; per axis, votes for geometric spacing.
    let mut geometric = vec![0i64; axes.len()];
    let mut coords = Vec::with_capacity(rows.len());
    for (i, r) in rows.iter().enumerate() {
        let mut c = Vec::with_capacity(axes.len());
        for (a, axis) in axes.iter().enumerate() {
            let (q, log) = fine_position(&axis.values, number(&r[key_cols[a]]), step)
                .ok_or_else(|| bad(format!("row {}: {} is off the base grid", i + 1, axis.key)))?;
            geometric[a] += log;
            c.push(q);
        }
        coords.push(c);
    }
    // Paint coarse to fine: a node's owner is the finest row covering it.
    let mut order: Vec<usize> = (0..rows.len()).collect();
    order.sort_by_key(|&i| level[i]);
    let mut owner = vec![usize::MAX; nodes];
    for &i in &order {
        let half = if level[i] < deepest {
            1u64 << (deepest - level[i] - 1)
        } else {
            0
        };
        let lo: Vec<u64> = coords[i].iter().map(|&q| q.saturating_sub(half)).collect();
        let hi: Vec<u64> = coords[i]
            .iter()
            .zip(&dims)
            .map(|(&q, &d)| (q + half).min(d - 1))
            .collect();
        let mut at = lo.clone();
        'paint: loop {
            let k = at.iter().zip(&dims).fold(0u64, |acc, (&x, &d)| acc * d + x);
            owner[k as usize] = i;
            for a in (0..at.len()).rev() {
                if at[a] < hi[a] {
                    at[a] += 1;
                    continue 'paint;
                }
                at[a] = lo[a];
            }
            break;
        }
    }
    let swept_values = fine_values(columns, &rows, &axes, &coords, &geometric, deepest);
    let mut out = Vec::with_capacity(nodes);
    for (k, &i) in owner.iter().enumerate() {
        if i == usize::MAX {
            continue;
        }
        let mut row = rows[i].clone();
        let mut rest = k as u64;
        for a in (0..axes.len()).rev() {
            let q = (rest % dims[a]) as usize;
            rest /= dims[a];
            for (col, text) in &swept_values[a] {
                row[*col] = text[q].clone();
            }
        }
        out.push(row);
    }
    Ok(out)
}

/// The fine coordinate of `v` between the sorted base `values` (2^L = `step` fine steps a
/// base step), and how it was placed: 0 on a base value, 1 by geometric spacing, -1 by even
/// spacing (None: outside them).
fn fine_position(values: &[f64], v: f64, step: u64) -> Option<(u64, i64)> {
    let j = values.partition_point(|&g| g < v);
    let same = |g: f64| g == v || (g - v).abs() <= 1e-12 * v.abs();
    if j < values.len() && same(values[j]) {
        return Some((j as u64 * step, 0));
    }
    if j > 0 && same(values[j - 1]) {
        return Some(((j as u64 - 1) * step, 0));
    }
    if j == 0 || j == values.len() {
        return None;
    }
    let (a, b) = (values[j - 1], values[j]);
    let lin = (v - a) / (b - a) * step as f64;
    let log = if a > 0.0 && v > 0.0 {
        (v / a).ln() / (b / a).ln() * step as f64
    } else {
        f64::NAN
    };
    let off = |t: f64| (t - t.round()).abs();
    let geometric = off(log) < off(lin);
    let t = if geometric { log } else { lin };
    let r = (t.round() as u64).clamp(1, step - 1);
    Some(((j as u64 - 1) * step + r, if geometric { 1 } else { -1 }))
}

/// Per axis, each of its columns (the key's, the zipped keys') and its text at every fine
/// position: a row's own text where a row lies there, else evenly (or geometrically, where
/// most of the axis's rows were) between the base values.
fn fine_values(
    columns: &[String],
    rows: &[Vec<String>],
    axes: &[GridAxis],
    coords: &[Vec<u64>],
    geometric: &[i64],
    deepest: u32,
) -> Vec<Vec<(usize, Vec<String>)>> {
    let step = 1u64 << deepest;
    axes.iter()
        .enumerate()
        .map(|(a, axis)| {
            let n = ((axis.len() - 1) << deepest) + 1;
            let base = std::iter::once((&axis.key, &axis.values))
                .chain(axis.zipped.iter().map(|(k, v)| (k, v)));
            base.map(|(key, values)| {
                let col = columns.iter().position(|c| c == key).expect("a column");
                let mut text: Vec<Option<String>> = vec![None; n];
                for (r, c) in rows.iter().zip(coords) {
                    text[c[a] as usize].get_or_insert_with(|| r[col].clone());
                }
                let text = text
                    .into_iter()
                    .enumerate()
                    .map(|(q, t)| {
                        t.unwrap_or_else(|| {
                            let (j, r) = (q / step as usize, (q % step as usize) as f64);
                            let (lo, hi) = (values[j], values[j + 1]);
                            let t = r / step as f64;
                            let v = if geometric[a] > 0 && lo > 0.0 && hi > 0.0 {
                                lo * (hi / lo).powf(t)
                            } else {
                                lo + (hi - lo) * t
                            };
                            crate::output::csv_sink::format_real(v)
                        })
                    })
                    .collect();
                (col, text)
            })
            .collect()
        })
        .collect()
}

/// At most 12 values, shortest text, `...` between when there are more.
pub fn value_list(v: &[f64]) -> String {
    let f = |x: &f64| crate::output::csv_sink::format_real(*x);
    if v.len() <= 12 {
        v.iter().map(f).collect::<Vec<_>>().join(", ")
    } else {
        let head: Vec<String> = v[..6].iter().map(f).collect();
        let tail: Vec<String> = v[v.len() - 3..].iter().map(f).collect();
        format!(
            "{}, ..., {} ({} values)",
            head.join(", "),
            tail.join(", "),
            v.len()
        )
    }
}

/// The axes of the swept columns and each row's position: distinct sorted values per column;
/// a column whose positions are a one-to-one image of an earlier axis's is zipped onto it.
fn grid_of(columns: &[String], rows: &[Vec<String>]) -> (Vec<GridAxis>, Vec<Vec<usize>>) {
    let mut axes: Vec<GridAxis> = Vec::new();
    let mut pos: Vec<Vec<usize>> = Vec::new(); // per axis, per row
    for (c, name) in columns.iter().enumerate() {
        if !is_swept(name) {
            continue;
        }
        let vals: Vec<f64> = rows.iter().map(|r| number(&r[c])).collect();
        let mut distinct: Vec<f64> = vals.iter().copied().filter(|v| v.is_finite()).collect();
        distinct.sort_by(f64::total_cmp);
        distinct.dedup();
        let p: Vec<usize> = vals
            .iter()
            .map(|v| distinct.partition_point(|g| g < v))
            .collect();
        let zipped_onto = axes.iter().enumerate().find_map(|(a, axis)| {
            (axis.len() == distinct.len() && one_to_one(&pos[a], &p, distinct.len())).then_some(a)
        });
        match zipped_onto {
            Some(a) => {
                // Values at the axis's positions (the zipped key need not ascend with it).
                let mut at = vec![f64::NAN; distinct.len()];
                for (row, &k) in pos[a].iter().enumerate() {
                    at[k] = vals[row];
                }
                axes[a].zipped.push((name.clone(), at));
            }
            None => {
                axes.push(GridAxis {
                    key: name.clone(),
                    values: distinct,
                    zipped: Vec::new(),
                });
                pos.push(p);
            }
        }
    }
    let positions = (0..rows.len())
        .map(|r| pos.iter().map(|p| p[r]).collect())
        .collect();
    (axes, positions)
}

/// True when positions `b` are a one-to-one function of positions `a` over the rows.
fn one_to_one(a: &[usize], b: &[usize], n: usize) -> bool {
    let mut fwd: HashMap<usize, usize> = HashMap::with_capacity(n);
    let mut back: HashMap<usize, usize> = HashMap::with_capacity(n);
    a.iter()
        .zip(b)
        .all(|(&x, &y)| *fwd.entry(x).or_insert(y) == y && *back.entry(y).or_insert(x) == x)
}

/// The value shown for a number on a plot axis or in a table: up to 4 significant digits,
/// shortest text.
pub fn short_number(x: f64) -> String {
    if !x.is_finite() {
        return crate::output::csv_sink::format_real(x);
    }
    let rounded: f64 = format!("{x:.3e}").parse().unwrap_or(x);
    crate::output::csv_sink::format_real(rounded)
}
