//! Adaptive grid refinement (`run --refine L`): the cells of a sweep's grid whose corners
//! differ in regime or in transport speed are split, level by level, so that a map's
//! boundaries come out as on a grid 2^L times finer at a fraction of its instances.
//!
//! Points are named by their coordinates on the finest grid (2^L times finer on every axis):
//! base grid point `p` is at `p 2^L`; a level-k point's coordinates are multiples of
//! 2^(L-k). A level-k cell spans 2^(L-k) fine steps on every axis.

use std::collections::{BTreeSet, HashMap};

use crate::backend::Precision;
use crate::error::{Error, Result};
use crate::metrics::{Metrics, Regime};
use crate::output::RowSink;
use crate::sweep::Sweep;

/// The most levels `--refine` takes: 2^8 = 256 times finer on every axis.
pub const MAX_LEVELS: u32 = 8;

/// The default `--refine-tol` as a fraction of the base grid's transport-speed range.
pub const DEFAULT_TOL_FRACTION: f64 = 0.05;

/// What a corner of a cell contributes to the split test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Corner {
    /// The row's regime (None: no material, written NaN).
    pub regime: Option<Regime>,
    /// The row's transport speed, m/s.
    pub speed: f64,
}

impl Corner {
    /// The corner of a computed row.
    pub fn of(m: &Metrics) -> Corner {
        Corner {
            regime: m.regime,
            speed: m.transport_speed,
        }
    }
}

/// True when a cell's corners differ in regime, in whether a speed exists, or in speed by
/// more than `tol` m/s.
pub fn corners_differ(corners: &[Corner], tol: f64) -> bool {
    let Some(first) = corners.first() else {
        return false;
    };
    if corners.iter().any(|c| c.regime != first.regime) {
        return true;
    }
    let finite: Vec<f64> = corners
        .iter()
        .map(|c| c.speed)
        .filter(|v| v.is_finite())
        .collect();
    if !finite.is_empty() && finite.len() < corners.len() {
        return true;
    }
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    hi - lo > tol
}

/// The default tolerance: [`DEFAULT_TOL_FRACTION`] of the finite speeds' range.
pub fn default_tolerance(base: &[Corner]) -> f64 {
    let finite = base.iter().map(|c| c.speed).filter(|v| v.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if hi >= lo {
        DEFAULT_TOL_FRACTION * (hi - lo)
    } else {
        0.0
    }
}

/// Refuse a sweep or a level count `--refine` does not take; `None`: fine.
pub fn refusal(sw: &Sweep, levels: u32) -> Option<String> {
    let why = if levels == 0 || levels > MAX_LEVELS {
        format!("--refine {levels}: must be 1 to {MAX_LEVELS} (levels of halving)")
    } else if sw.ramp.is_some() {
        "--refine: a sweep with [ramp] is not refined (its rows are walks, not grid points)".into()
    } else if sw.axes.iter().all(|a| a.len() < 2) {
        "--refine: the sweep has no axis of two or more values: no cell to refine".into()
    } else if sw.initial_count() > 1 {
        "--refine: several [[initial]] states per point are not refined (give one)".into()
    } else if sw.run.poincare > 0 || sw.run.basins.states > 0 {
        "--refine: [run] poincare and [basins] write side tables that are not refined; \
         remove them"
            .into()
    } else if let Some(k) = sw
        .axes
        .iter()
        .flat_map(|a| a.keys())
        .find(|k| crate::model::params::is_integer_key(k))
    {
        format!("--refine: axis {k} counts something: it has no values between its values")
    } else {
        return None;
    };
    Some(format!("{}: {why}", sw.path.display()))
}

/// The sweep's grid 2^L times finer: coordinates, their linear index and their values.
pub struct FineGrid {
    levels: u32,
    /// Base points per axis.
    base: Vec<u64>,
    /// Fine points per axis: (base - 1) 2^L + 1.
    dims: Vec<u64>,
}

impl FineGrid {
    /// The fine grid of `sw` at `levels`, refused where its index would not fit 64 bits.
    pub fn new(sw: &Sweep, levels: u32) -> Result<FineGrid> {
        let base: Vec<u64> = sw.axes.iter().map(|a| a.len() as u64).collect();
        let dims: Vec<u64> = base.iter().map(|&m| ((m - 1) << levels) + 1).collect();
        if dims
            .iter()
            .try_fold(1u64, |acc, &d| acc.checked_mul(d))
            .is_none()
        {
            return Err(Error::Usage(format!(
                "{}: --refine {levels}: the grid {} times finer has more points than a 64-bit \
                 index holds; give fewer levels",
                sw.path.display(),
                1u64 << levels
            )));
        }
        Ok(FineGrid { levels, base, dims })
    }

    /// Points of the whole fine grid (a uniform run 2^L times finer).
    pub fn point_count(&self) -> u64 {
        self.dims.iter().product()
    }

    /// Fine coordinates of base instance `i` (first axis slowest).
    pub fn of_base(&self, mut i: u64) -> Vec<u64> {
        let mut c = vec![0; self.base.len()];
        for a in (0..self.base.len()).rev() {
            c[a] = (i % self.base[a]) << self.levels;
            i /= self.base[a];
        }
        c
    }

    /// The linear index of fine coordinates (first axis slowest).
    pub fn linear(&self, c: &[u64]) -> u64 {
        c.iter()
            .zip(&self.dims)
            .fold(0, |acc, (&x, &d)| acc * d + x)
    }

    /// The fine coordinates of a linear index.
    pub fn coords(&self, mut k: u64) -> Vec<u64> {
        let mut c = vec![0; self.dims.len()];
        for a in (0..self.dims.len()).rev() {
            c[a] = k % self.dims[a];
            k /= self.dims[a];
        }
        c
    }

    /// The base instance at fine coordinates, when they are a base grid point.
    fn base_index(&self, c: &[u64]) -> Option<u64> {
        let step = 1u64 << self.levels;
        c.iter().all(|&x| x % step == 0).then(|| {
            c.iter()
                .zip(&self.base)
                .fold(0, |acc, (&x, &m)| acc * m + x / step)
        })
    }

    /// The swept columns' values at fine coordinates ([`Sweep::columns`] order).
    pub fn values(&self, sw: &Sweep, c: &[u64]) -> Vec<f64> {
        let mut out = Vec::new();
        for (axis, &x) in sw.axes.iter().zip(c) {
            for col in 0..axis.columns.len() {
                out.push(axis.fine_value(col, x, self.levels));
            }
        }
        out
    }
}

/// The refinement of one run: the corners computed so far and the cells left to examine.
pub struct Refinement {
    /// The fine grid.
    pub grid: FineGrid,
    /// `--refine-tol`, m/s.
    pub tol: f64,
    /// The level of the cells in `cells` (0: the base grid's, all of them).
    level: u32,
    base: Vec<Corner>,
    fine: HashMap<u64, Corner>,
    /// Origins (linear fine index) of the cells of `level` to examine; unused at level 0.
    cells: Vec<u64>,
}

impl Refinement {
    /// A refinement over `grid` once the base rows' corners are known (instance order).
    pub fn new(grid: FineGrid, base: Vec<Corner>, tol: f64) -> Refinement {
        Refinement {
            grid,
            tol,
            level: 0,
            base,
            fine: HashMap::new(),
            cells: Vec::new(),
        }
    }

    /// The computed corner at fine coordinates, if any.
    fn corner(&self, c: &[u64]) -> Option<Corner> {
        match self.grid.base_index(c) {
            Some(i) => self.base.get(i as usize).copied(),
            None => self.fine.get(&self.grid.linear(c)).copied(),
        }
    }

    /// Every point of the box at `origin` with `n + 1` points of spacing `step` per axis
    /// (`n` = 1: the cell's corners; 2: with its midpoints), clipped to the grid.
    fn box_points(&self, origin: &[u64], step: u64, n: u64) -> Vec<Vec<u64>> {
        let d = origin.len();
        let mut out = vec![origin.to_vec()];
        for a in 0..d {
            out = out
                .into_iter()
                .flat_map(|p| {
                    (0..=n).map(move |k| {
                        let mut q = p.clone();
                        q[a] += k * step;
                        q
                    })
                })
                .filter(|q| q[a] < self.grid.dims[a])
                .collect();
        }
        out
    }

    /// The origins of the cells of the current level.
    fn current_cells(&self) -> Vec<Vec<u64>> {
        if self.level > 0 {
            return self.cells.iter().map(|&k| self.grid.coords(k)).collect();
        }
        let last: Vec<u64> = self.grid.dims.iter().map(|&d| d - 1).collect();
        (0..self.base.len() as u64)
            .map(|i| self.grid.of_base(i))
            // A swept axis of one value has no cell along it: its coordinate stays 0.
            .filter(|c| c.iter().zip(&last).all(|(&x, &l)| x < l || l == 0))
            .collect()
    }

    /// Split the current level's cells whose corners differ; returns the next level's new
    /// points (linear fine index, ascending: first axis slowest), to be computed and handed
    /// to [`Self::record`]. Empty when nothing is split or the last level is done.
    pub fn next_level(&mut self) -> Vec<u64> {
        if self.level >= self.grid.levels {
            return Vec::new();
        }
        let size = 1u64 << (self.grid.levels - self.level);
        let half = size / 2;
        let mut points = BTreeSet::new();
        let mut children = Vec::new();
        for origin in self.current_cells() {
            let corners: Vec<Corner> = self
                .box_points(&origin, size, 1)
                .iter()
                .filter_map(|c| self.corner(c))
                .collect();
            if !corners_differ(&corners, self.tol) {
                continue;
            }
            for p in self.box_points(&origin, half, 2) {
                if self.corner(&p).is_none() {
                    points.insert(self.grid.linear(&p));
                }
            }
            for child in self.box_points(&origin, half, 1) {
                // A child cell starts below the cell's far corner on every axis it spans.
                let inside = child
                    .iter()
                    .zip(&origin)
                    .zip(&self.grid.dims)
                    .all(|((&x, &o), &d)| x < o + size || d == 1);
                if inside {
                    children.push(self.grid.linear(&child));
                }
            }
        }
        children.sort_unstable();
        children.dedup();
        self.cells = children;
        self.level += 1;
        points.into_iter().collect()
    }

    /// The corners of the points [`Self::next_level`] returned, computed, in its order.
    pub fn record(&mut self, points: &[u64], corners: &[Corner]) {
        for (&k, &c) in points.iter().zip(corners) {
            self.fine.insert(k, c);
        }
    }

    /// The level the points of the last [`Self::next_level`] belong to.
    pub fn level(&self) -> u32 {
        self.level
    }
}

/// A sink that passes every row on and keeps its [`Corner`] (when `keep`), for the split
/// test of the cells the rows are corners of.
pub struct Recorder<'a> {
    sink: &'a mut dyn RowSink,
    keep: bool,
    corners: Vec<Corner>,
}

impl<'a> Recorder<'a> {
    /// Pass rows on to `sink`, keeping their corners when `keep`.
    pub fn new(sink: &'a mut dyn RowSink, keep: bool) -> Recorder<'a> {
        Recorder {
            sink,
            keep,
            corners: Vec::new(),
        }
    }

    /// The corners kept since the last call, in row order.
    pub fn take(&mut self) -> Vec<Corner> {
        std::mem::take(&mut self.corners)
    }

    /// The sink rows went to.
    pub fn into_inner(self) -> &'a mut dyn RowSink {
        self.sink
    }
}

impl RowSink for Recorder<'_> {
    fn write(&mut self, i: u64, swept: &[f64], m: &Metrics, p: Precision) -> Result<()> {
        if self.keep {
            self.corners.push(Corner::of(m));
        }
        self.sink.write(i, swept, m, p)
    }
    fn write_rows(
        &mut self,
        first: u64,
        rows: &[Metrics],
        swept: &[Vec<f64>],
        p: Precision,
    ) -> Result<()> {
        if self.keep {
            self.corners.extend(rows.iter().map(Corner::of));
        }
        self.sink.write_rows(first, rows, swept, p)
    }
    fn commit(&mut self) -> Result<u64> {
        self.sink.commit()
    }
    fn finish(&mut self) -> Result<u64> {
        self.sink.finish()
    }
    fn clean_up(&mut self) -> Result<()> {
        self.sink.clean_up()
    }
    fn committed(&self) -> u64 {
        self.sink.committed()
    }
    fn rows(&self) -> u64 {
        self.sink.rows()
    }
    fn path(&self) -> &std::path::Path {
        self.sink.path()
    }
    fn set_level(&mut self, level: u32) {
        self.sink.set_level(level)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(regime: Option<Regime>, speed: f64) -> Corner {
        Corner { regime, speed }
    }

    #[test]
    fn corners_differ_in_regime_speed_or_presence() {
        let hop = Some(Regime::Hop);
        assert!(!corners_differ(&[c(hop, 0.1), c(hop, 0.105)], 0.01));
        assert!(corners_differ(&[c(hop, 0.1), c(hop, 0.12)], 0.01));
        assert!(corners_differ(
            &[c(hop, 0.1), c(Some(Regime::Slide), 0.1)],
            0.01
        ));
        assert!(corners_differ(&[c(hop, 0.1), c(hop, f64::NAN)], 0.01));
        assert!(!corners_differ(
            &[c(None, f64::NAN), c(None, f64::NAN)],
            0.01
        ));
    }
}
