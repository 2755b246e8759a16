//! Sweep axes: one key (or several zipped keys) with its values, built and checked from the
//! raw `[[axis]]` tables; `linspace` and `logspace` with inclusive ends.

use std::fmt;

use crate::model::params::{is_integer_key, scalar_key, ScalarKey, SCALAR_KEYS};

use super::file::{AxisFile, ZipEntry};
use super::text::{closest, sig};

/// The most values one axis may have (its values are kept; the grid is not).
pub const MAX_AXIS_LEN: usize = 1 << 24;

/// One axis of the grid: one column, or several that vary together (zipped).
#[derive(Clone)]
pub struct Axis {
    /// Each key with its values; all columns have the same length.
    pub columns: Vec<(&'static ScalarKey, Vec<f64>)>,
    /// Per column: how its values were given (where `run --refine` puts points between them).
    pub spacing: Vec<Spacing>,
}

/// How a column's values were given: the grid 2^L times finer follows it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Spacing {
    /// A list: the finer grid's values between two are evenly spaced.
    Values,
    /// `linspace = [start, end, count]`.
    Lin(f64, f64, usize),
    /// `logspace = [start, end, count]`.
    Log(f64, f64, usize),
}

impl Axis {
    /// Number of points along the axis.
    pub fn len(&self) -> usize {
        self.columns.first().map_or(0, |(_, v)| v.len())
    }

    /// True for an axis without points (never the case for a loaded sweep).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Column `col`'s value at position `q` of the axis 2^`levels` times finer (`run
    /// --refine`): a linspace's or logspace's value of that finer count, so that a refined
    /// point is the very point of a uniform sweep that much finer; a list's evenly between.
    pub fn fine_value(&self, col: usize, q: u64, levels: u32) -> f64 {
        let v = &self.columns[col].1;
        let (j, r) = ((q >> levels) as usize, q & ((1 << levels) - 1));
        if r == 0 {
            return v[j];
        }
        let fine = |n: usize| ((n - 1) << levels) + 1;
        match self.spacing[col] {
            Spacing::Lin(a, b, n) => linspace_at(a, b, fine(n), q as usize),
            Spacing::Log(a, b, n) => logspace_at(a, b, fine(n), q as usize),
            Spacing::Values => v[j] + (v[j + 1] - v[j]) * (r as f64 / (1u64 << levels) as f64),
        }
    }

    /// The dotted keys of the columns, in file order.
    pub fn keys(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.columns.iter().map(|(k, _)| k.key)
    }
}

impl fmt::Debug for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_map()
            .entries(self.columns.iter().map(|(k, v)| (k.key, v)))
            .finish()
    }
}

/// `count` evenly spaced values from `start` to `end`, both included (`count = 1`: `[start]`).
///
/// Value i is `(start (n-1-i) + end i) / (n-1)`, computed exactly where it can be: the ends are
/// read as the decimals they were written as (their shortest round-trip text), the numerator is
/// summed in integers and divided once, so the value is the f64 nearest the exact one and a
/// decimal grid comes out as its decimals (10..100 in 46 gives 62, not 61.99999999999999).
/// Ends with too many digits for that fall back to the same formula in f64.
pub fn linspace(start: f64, end: f64, count: usize) -> Vec<f64> {
    match count {
        0 => Vec::new(),
        1 => vec![start],
        _ => {
            let exact = ExactLin::new(start, end, count - 1);
            (0..count)
                .map(|i| lin_value(start, end, count - 1, exact.as_ref(), i))
                .collect()
        }
    }
}

/// Value `i` of [`linspace`]`(start, end, count)` alone (`count >= 2`).
pub fn linspace_at(start: f64, end: f64, count: usize, i: usize) -> f64 {
    let exact = ExactLin::new(start, end, count - 1);
    lin_value(start, end, count - 1, exact.as_ref(), i)
}

fn lin_value(start: f64, end: f64, last: usize, exact: Option<&ExactLin>, i: usize) -> f64 {
    if i == 0 {
        start
    } else if i == last {
        end
    } else if let Some(v) = exact.and_then(|e| e.value(i)) {
        v
    } else {
        (start * (last - i) as f64 + end * i as f64) / last as f64
    }
}

/// Largest integer below which every integer is exact in f64.
const EXACT_INT: i128 = 1 << 53;

/// The ends of a linspace as integers over a common power of ten: start = a 10^q, end = b 10^q.
struct ExactLin {
    a: i128,
    b: i128,
    q: i32,
    last: i128,
}

impl ExactLin {
    fn new(start: f64, end: f64, last: usize) -> Option<ExactLin> {
        let (ma, qa) = decimal(start)?;
        let (mb, qb) = decimal(end)?;
        let q = qa.min(qb);
        let scale = |m: i128, e: i32| m.checked_mul(10i128.checked_pow((e - q) as u32)?);
        Some(ExactLin {
            a: scale(ma, qa)?,
            b: scale(mb, qb)?,
            q,
            last: last as i128,
        })
    }

    /// `(a (n-1-i) + b i) 10^q / (n-1)`, correctly rounded, when numerator and denominator are
    /// exact in f64 (one IEEE division of exact operands is correctly rounded).
    fn value(&self, i: usize) -> Option<f64> {
        let i = i as i128;
        let sum = self
            .a
            .checked_mul(self.last - i)?
            .checked_add(self.b.checked_mul(i)?)?;
        let pow = 10i128.checked_pow(self.q.unsigned_abs())?;
        let (num, den) = if self.q >= 0 {
            (sum.checked_mul(pow)?, self.last)
        } else {
            (sum, self.last.checked_mul(pow)?)
        };
        (num.abs() <= EXACT_INT && den <= EXACT_INT).then(|| num as f64 / den as f64)
    }
}

/// A finite f64 as the decimal of its shortest round-trip text: `(m, q)` with x = m 10^q.
fn decimal(x: f64) -> Option<(i128, i32)> {
    if !x.is_finite() {
        return None;
    }
    let text = format!("{x:e}");
    let (mantissa, exp) = text.split_once('e')?;
    let exp: i32 = exp.parse().ok()?;
    let frac_digits = mantissa.split_once('.').map_or(0, |(_, f)| f.len()) as i32;
    let m: i128 = mantissa.replace('.', "").parse().ok()?;
    Some((m, exp - frac_digits))
}

/// `count` geometrically spaced values from `start` to `end` (both > 0), both included:
/// `10^((e_a (n-1-i) + e_b i) / (n-1))` with `e_a = log10 start`, `e_b = log10 end`. A value
/// within 4 ulps of a decimal of at most 12 significant digits is that decimal (the rounding
/// of log10 and pow is no more), so 1e-4..1e-2 gives 1e-3 and 2..8 gives 4 exactly.
pub fn logspace(start: f64, end: f64, count: usize) -> Vec<f64> {
    (0..count)
        .map(|i| logspace_at(start, end, count, i))
        .collect()
}

/// Value `i` of [`logspace`]`(start, end, count)` alone.
pub fn logspace_at(start: f64, end: f64, count: usize, i: usize) -> f64 {
    let (ea, eb) = (start.log10(), end.log10());
    let last = count.saturating_sub(1);
    if i == 0 {
        start
    } else if i == last {
        end
    } else {
        let e = (ea * (last - i) as f64 + eb * i as f64) / last as f64;
        snap_decimal(10f64.powf(e))
    }
}

/// `v`, or the decimal of at most 12 significant digits within 4 ulps of it.
fn snap_decimal(v: f64) -> f64 {
    let Ok(d) = format!("{v:.11e}").parse::<f64>() else {
        return v;
    };
    let ulp = (v.abs() * f64::EPSILON).max(f64::MIN_POSITIVE);
    if (d - v).abs() <= 4.0 * ulp {
        d
    } else {
        v
    }
}

/// A column as written, checked but not yet expanded.
struct ColumnSpec {
    key: &'static ScalarKey,
    gen: Gen,
}

/// How a column's values are given.
enum Gen {
    Values(Vec<f64>),
    Lin(f64, f64, usize),
    Log(f64, f64, usize),
}

impl Gen {
    fn len(&self) -> usize {
        match self {
            Gen::Values(v) => v.len(),
            Gen::Lin(_, _, n) | Gen::Log(_, _, n) => *n,
        }
    }
    fn expand(self) -> Vec<f64> {
        match self {
            Gen::Values(v) => v,
            Gen::Lin(a, b, n) => linspace(a, b, n),
            Gen::Log(a, b, n) => logspace(a, b, n),
        }
    }
}

/// Build and check every axis; returns the axes and the instance count (axes x initial states).
pub(crate) fn build(raw: &[AxisFile], initials: usize) -> Result<(Vec<Axis>, u64), String> {
    let mut specs: Vec<Vec<ColumnSpec>> = Vec::with_capacity(raw.len());
    let mut seen: Vec<(&'static str, usize)> = Vec::new();
    for (i, a) in raw.iter().enumerate() {
        let label = format!("axis {}", i + 1);
        let has_gen = a.values.is_some() || a.linspace.is_some() || a.logspace.is_some();
        let entries: Vec<ZipEntryRef> = match &a.zip {
            Some(zip) => {
                if a.key.is_some() || has_gen {
                    return Err(format!(
                        "{label}: give key with values, linspace or logspace, or zip, not both"
                    ));
                }
                if zip.is_empty() {
                    return Err(format!("{label}: zip = []: needs at least one entry"));
                }
                zip.iter().map(ZipEntryRef::from).collect()
            }
            None => vec![ZipEntryRef {
                key: a.key.as_deref(),
                values: a.values.as_deref(),
                linspace: a.linspace.as_deref(),
                logspace: a.logspace.as_deref(),
            }],
        };
        let zipped = a.zip.is_some();
        let mut cols = Vec::with_capacity(entries.len());
        for (j, e) in entries.iter().enumerate() {
            let where_ = if zipped {
                format!("{label} zip entry {}", j + 1)
            } else {
                label.clone()
            };
            let col = column(&where_, e, initials)?;
            if let Some(&(_, other)) = seen.iter().find(|(k, _)| *k == col.key.key) {
                return Err(if other == i + 1 {
                    format!("{label} ({}): key given twice in this zip", col.key.key)
                } else {
                    format!(
                        "{label} ({}): key already swept by axis {other}; a key may be in one axis only",
                        col.key.key
                    )
                });
            }
            seen.push((col.key.key, i + 1));
            if let Some(first) = cols.first() {
                let first: &ColumnSpec = first;
                if first.gen.len() != col.gen.len() {
                    return Err(format!(
                        "{label} ({}): length {}, but {} has length {}: zipped entries must have equal lengths",
                        col.key.key,
                        col.gen.len(),
                        first.key.key,
                        first.gen.len()
                    ));
                }
            }
            cols.push(col);
        }
        specs.push(cols);
    }

    // Count before expanding, so that a huge grid is refused without allocating its axes.
    let mut count: u64 = 1;
    for (i, cols) in specs.iter().enumerate() {
        let n = cols[0].gen.len() as u64;
        count = count.checked_mul(n).ok_or_else(|| {
            format!(
                "axis {} ({}): its {n} values make more instances than the index can address \
                 (at most {} in all)",
                i + 1,
                cols[0].key.key,
                u64::MAX
            )
        })?;
    }
    let count = count.checked_mul(initials as u64).ok_or_else(|| {
        format!(
            "initial: {initials} states make more instances than the index can address (at most {} in all)",
            u64::MAX
        )
    })?;

    let mut axes = Vec::with_capacity(specs.len());
    for (i, cols) in specs.into_iter().enumerate() {
        let mut columns = Vec::with_capacity(cols.len());
        let mut spacing = Vec::with_capacity(cols.len());
        for c in cols {
            spacing.push(match c.gen {
                Gen::Values(_) => Spacing::Values,
                Gen::Lin(a, b, n) => Spacing::Lin(a, b, n),
                Gen::Log(a, b, n) => Spacing::Log(a, b, n),
            });
            let values = c.gen.expand();
            if is_integer_key(c.key.key) {
                if let Some(v) = values.iter().find(|v| v.fract() != 0.0) {
                    return Err(format!(
                        "axis {} ({}): value {}: must be a whole number (the key counts something)",
                        i + 1,
                        c.key.key,
                        v
                    ));
                }
            }
            columns.push((c.key, values));
        }
        axes.push(Axis { columns, spacing });
    }
    Ok((axes, count))
}

/// An axis's single column or one zip entry, borrowed.
struct ZipEntryRef<'a> {
    key: Option<&'a str>,
    values: Option<&'a [f64]>,
    linspace: Option<&'a [f64]>,
    logspace: Option<&'a [f64]>,
}

impl<'a> From<&'a ZipEntry> for ZipEntryRef<'a> {
    fn from(e: &'a ZipEntry) -> Self {
        ZipEntryRef {
            key: e.key.as_deref(),
            values: e.values.as_deref(),
            linspace: e.linspace.as_deref(),
            logspace: e.logspace.as_deref(),
        }
    }
}

/// Check one column: its key, and exactly one well-formed generator.
fn column(where_: &str, e: &ZipEntryRef, initials: usize) -> Result<ColumnSpec, String> {
    let Some(name) = e.key else {
        return Err(format!(
            "{where_}: key missing; give key = \"section.name\" with values, linspace or logspace{}",
            if where_.contains("zip") { "" } else { ", or zip = [...]" }
        ));
    };
    let key = scalar_key(name).ok_or_else(|| unknown_key(where_, name))?;
    let label = format!("{where_} ({name})");
    if initials > 1 && name.starts_with("initial.") {
        return Err(format!(
            "{label}: cannot sweep an initial-state key when [[initial]] lists {initials} states; \
             write each state as its own [[initial]] table instead"
        ));
    }
    let given: Vec<&str> = [
        ("values", e.values),
        ("linspace", e.linspace),
        ("logspace", e.logspace),
    ]
    .iter()
    .filter(|(_, v)| v.is_some())
    .map(|(n, _)| *n)
    .collect();
    if given.len() != 1 {
        return Err(if given.is_empty() {
            format!("{label}: no values; give one of values, linspace or logspace")
        } else {
            format!(
                "{label}: {} given; give only one of values, linspace, logspace",
                given.join(" and ")
            )
        });
    }
    let gen = if let Some(v) = e.values {
        if v.is_empty() {
            return Err(format!("{label}: values = []: needs at least one value"));
        }
        if v.len() > MAX_AXIS_LEN {
            return Err(format!(
                "{label}: {} values: at most {MAX_AXIS_LEN} per axis",
                v.len()
            ));
        }
        if let Some((k, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(format!(
                "{label}: values element {} = {x}: must be a finite number",
                k + 1
            ));
        }
        Gen::Values(v.to_vec())
    } else if let Some(v) = e.linspace {
        let (a, b, n) = triple(&label, "linspace", v)?;
        Gen::Lin(a, b, n)
    } else {
        let v = e.logspace.unwrap_or_default();
        let (a, b, n) = triple(&label, "logspace", v)?;
        if a <= 0.0 || b <= 0.0 {
            return Err(format!(
                "{label}: logspace = {}: start and end must be > 0",
                list(v)
            ));
        }
        Gen::Log(a, b, n)
    };
    Ok(ColumnSpec { key, gen })
}

/// `[start, end, count]` with finite ends and a whole count in 1..=MAX_AXIS_LEN.
fn triple(label: &str, what: &str, v: &[f64]) -> Result<(f64, f64, usize), String> {
    let &[a, b, n] = v else {
        return Err(format!(
            "{label}: {what} = {}: must be [start, end, count]",
            list(v)
        ));
    };
    if !(a.is_finite() && b.is_finite()) {
        return Err(format!(
            "{label}: {what} = {}: start and end must be finite numbers",
            list(v)
        ));
    }
    if !(n.fract() == 0.0 && n >= 1.0) {
        return Err(format!(
            "{label}: {what} count = {n}: must be a whole number >= 1"
        ));
    }
    if n > MAX_AXIS_LEN as f64 {
        return Err(format!(
            "{label}: {what} count = {n}: at most {MAX_AXIS_LEN} values per axis"
        ));
    }
    Ok((a, b, n as usize))
}

/// A list of numbers as TOML writes it.
fn list(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter().map(|x| sig(*x)).collect::<Vec<_>>().join(", ")
    )
}

/// An unknown axis key, with the closest sweepable keys.
fn unknown_key(where_: &str, name: &str) -> String {
    let mut msg = format!("{where_} ({name}): unknown key");
    if name.starts_with("run.") || name == "run" {
        msg.push_str("; the run section is not sweepable");
        return msg;
    }
    let close = closest(name, SCALAR_KEYS.iter().map(|k| k.key));
    if close.is_empty() {
        msg.push_str(
            "; sweepable keys are the numbers of machine, drive, impulse, tray, material, initial",
        );
    } else {
        msg.push_str(&format!("; did you mean {}?", close.join(" or ")));
    }
    msg
}

/// The ramp's key and values (`[ramp]`, MODEL.md section 8), checked as an axis column is.
pub(crate) fn ramp_column(
    key: Option<&str>,
    values: Option<&[f64]>,
    linspace: Option<&[f64]>,
    logspace: Option<&[f64]>,
) -> Result<(&'static ScalarKey, Vec<f64>), String> {
    let e = ZipEntryRef {
        key,
        values,
        linspace,
        logspace,
    };
    let c = column("ramp", &e, 1)?;
    let values = c.gen.expand();
    if is_integer_key(c.key.key) {
        if let Some(v) = values.iter().find(|v| v.fract() != 0.0) {
            return Err(format!(
                "ramp ({}): value {v}: must be a whole number (the key counts something)",
                c.key.key
            ));
        }
    }
    Ok((c.key, values))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::text::edit_distance;

    #[test]
    fn linspace_has_inclusive_ends_and_count() {
        let v = linspace(10.0, 100.0, 16);
        assert_eq!(v.len(), 16);
        assert_eq!(v[0], 10.0);
        assert_eq!(v[15], 100.0);
        assert!((v[1] - 16.0).abs() < 1e-12);
        assert_eq!(linspace(3.0, 7.0, 1), vec![3.0]);
        assert_eq!(linspace(1.0, 4.0, 4), vec![1.0, 2.0, 3.0, 4.0]);
        assert_eq!(linspace(5.0, 1.0, 3), vec![5.0, 3.0, 1.0]);
    }

    #[test]
    fn logspace_is_geometric_with_inclusive_ends() {
        let v = logspace(1e-4, 1e-2, 5);
        assert_eq!(v.len(), 5);
        assert_eq!(v[0], 1e-4);
        assert_eq!(v[4], 1e-2);
        for w in v.windows(2) {
            assert!((w[1] / w[0] - 10f64.sqrt()).abs() < 1e-12);
        }
        assert_eq!(logspace(2.0, 8.0, 1), vec![2.0]);
    }

    /// The decimal a grid point should be, parsed from its text (the f64 nearest that decimal).
    fn dec(text: String) -> f64 {
        text.parse().unwrap()
    }

    #[test]
    fn linspace_of_decimals_gives_the_decimals() {
        // default.toml's axes: frequency 10..100 in 46 (step 2), amplitude 0.05e-3..3e-3 in 60.
        let f = linspace(10.0, 100.0, 46);
        for (i, v) in f.iter().enumerate() {
            assert_eq!(*v, (10 + 2 * i) as f64, "frequency {i}");
        }
        assert_eq!(f[26], 62.0);
        let a = linspace(0.05e-3, 3.0e-3, 60);
        for (i, v) in a.iter().enumerate() {
            assert_eq!(*v, dec(format!("{}e-5", 5 * (i + 1))), "amplitude {i}: {v}");
        }
        // bench.toml's zipped friction and its amplitude axis.
        for (i, v) in linspace(0.2, 0.8, 4).iter().enumerate() {
            assert_eq!(*v, dec(format!("0.{}", 2 + 2 * i)), "sliding {i}");
        }
        for (i, v) in linspace(0.24, 0.96, 4).iter().enumerate() {
            assert_eq!(*v, dec(format!("{}e-2", 24 + 24 * i)), "static {i}");
        }
        for (i, v) in linspace(0.1e-3, 3.1e-3, 16).iter().enumerate() {
            assert_eq!(*v, dec(format!("{}e-5", 10 + 20 * i)), "amplitude {i}");
        }
        // Not decimals (bench.toml's amplitude, step 2.9e-3/15): the f64 nearest the exact
        // rational (10 (15-i) + 300 i) 1e-5 / 15.
        for (i, v) in linspace(0.1e-3, 3.0e-3, 16).iter().enumerate() {
            let exact = (10 * (15 - i) + 300 * i) as f64 / 1.5e6;
            assert_eq!(*v, exact, "amplitude {i}");
        }
        for (i, v) in linspace(-1.5, 1.5, 31).iter().enumerate() {
            assert_eq!(*v, dec(format!("{}e-1", -15 + i as i64)), "signed {i}");
        }
        // A third is not a decimal: the nearest f64 of the exact value.
        assert_eq!(linspace(0.0, 1.0, 4)[1], 1.0 / 3.0);
        // Ends with many digits fall back to the formula in f64; ends stay exact.
        let v = linspace(39478417.60435743, 1e-300, 5);
        assert_eq!((v[0], v[4]), (39478417.60435743, 1e-300));
        assert!((v[2] / (39478417.60435743 / 2.0) - 1.0).abs() < 1e-15);
        let big = linspace(1e300, 2e300, 3);
        assert_eq!(big[1], 1.5e300);
    }

    #[test]
    fn logspace_of_decades_gives_the_decimals() {
        let v = logspace(1e-4, 1e-2, 5);
        assert_eq!(v[2], 1e-3);
        let d = logspace(1e-3, 1e3, 7);
        for (i, x) in d.iter().enumerate() {
            assert_eq!(*x, dec(format!("1e{}", i as i32 - 3)), "decade {i}");
        }
        assert_eq!(logspace(2.0, 8.0, 3), vec![2.0, 4.0, 8.0]);
        assert_eq!(logspace(1.0, 100.0, 5)[1], 10f64.sqrt());
    }

    #[test]
    fn closest_keys_by_prefix_suffix_and_distance() {
        let keys = || SCALAR_KEYS.iter().map(|k| k.key);
        assert_eq!(closest("drive.frequncy", keys())[0], "drive.frequency");
        assert!(closest("drive.freq", keys()).contains(&"drive.frequency"));
        assert!(closest("frequency", keys()).contains(&"drive.frequency"));
        assert!(closest("zzzzzzzz.qqqq", keys()).is_empty());
    }

    #[test]
    fn edit_distance_counts_edits() {
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("same", "same"), 0);
    }
}
