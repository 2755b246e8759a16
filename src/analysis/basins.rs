//! Basins (MODEL.md section 8, multistability): `[basins] states = N` runs each instance N
//! more times from seeded random initial states (the material released at a height uniform
//! in [0, 4 A_ref] with normal and along-tray velocities uniform in [-A_ref omega, A_ref
//! omega], absolute, the machine at rest), groups the members' rows into attractors
//! ([`group`]), and the row adds `attractors`, `basin_speed` and `basin_share`; the side table
//! `<csv>.attractors.csv` ([`AttractorSink`]) lists every attractor of every instance. Members
//! that reached no attractor, stopped or `unsettled` (lengthen the settling), are a row each
//! of the side table, in the shares, and not counted in `attractors`.
//!
//! A_ref is the kinematic tray's max(ax, ay), known before the run; for a machine with
//! dynamics (whose amplitude is an outcome) it is max(amp_x, amp_y) of the instance's own run,
//! so the members run after it. An instance without material, or whose own run stopped on a
//! machine with dynamics (no amplitude), runs no members: its basin columns are NaN.
//!
//! With `[run] ensemble = k` both analyses run side by side: the ensemble perturbs the
//! instance's own run; the basin members are not perturbed.

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::backend::Precision;
use crate::cpu::splitmix;
use crate::error::Result;
use crate::metrics::{speed_tolerance, Attractor, Metrics, Regime, ATTRACTOR_COLUMNS};
use crate::model::{Initial, Instance, Machine};
use crate::output::csv_sink::format_in;
use crate::output::side::SideTable;
use crate::sweep::file::BasinsFile;
use crate::sweep::Timing;

/// The most random initial states per point (each costs a run).
pub const MAX_STATES: u32 = 4096;

/// Largest seed accepted (whole numbers are exact in f64 up to here).
const MAX_SEED: f64 = 9_007_199_254_740_992.0;

/// The validated `[basins]` table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BasinSpec {
    /// Random initial states per instance (0: no basins).
    pub states: u32,
    /// Seed of the draws (default 0).
    pub seed: u64,
}

impl BasinSpec {
    /// No `[basins]` table.
    pub const NONE: BasinSpec = BasinSpec { states: 0, seed: 0 };

    /// Read and check `[basins]`; the error is the one-line reason.
    pub(crate) fn from_file(f: Option<&BasinsFile>) -> std::result::Result<BasinSpec, String> {
        let Some(f) = f else {
            return Ok(BasinSpec::NONE);
        };
        let states = match f.states {
            Some(n) if n.fract() == 0.0 && (1.0..=MAX_STATES as f64).contains(&n) => n as u32,
            Some(n) => {
                return Err(format!(
                    "basins.states = {n}: must be a whole number of random initial states in \
                     1..={MAX_STATES}"
                ))
            }
            None => {
                return Err(format!(
                    "basins.states: missing; give the random initial states per point (a whole \
                     number in 1..={MAX_STATES}), or remove [basins]"
                ))
            }
        };
        let seed = match f.seed {
            None => 0,
            Some(s) if s.fract() == 0.0 && (0.0..=MAX_SEED).contains(&s) => s as u64,
            Some(s) => {
                return Err(format!(
                    "basins.seed = {s}: must be a whole number in 0..=2^53"
                ))
            }
        };
        Ok(BasinSpec { states, seed })
    }
}

/// A_ref before the run: the kinematic tray's max(ax, ay) (None for a machine with dynamics,
/// or without material: no members).
pub fn known_amplitude(inst: &Instance) -> Option<f64> {
    inst.material?;
    match inst.machine {
        Machine::Kinematic { ax, ay, .. } if ax.max(ay) > 0.0 => Some(ax.max(ay)),
        _ => None,
    }
}

/// A_ref for the members: [`known_amplitude`], else max(amp_x, amp_y) of the instance's own
/// run `own` (None where it has none: no material, or stopped).
pub fn amplitude(inst: &Instance, own: &Metrics) -> Option<f64> {
    if let Some(a) = known_amplitude(inst) {
        return Some(a);
    }
    inst.material?;
    if matches!(inst.machine, Machine::Kinematic { .. }) || own.stopped() {
        return None;
    }
    let a = own.amp_x.max(own.amp_y);
    (a.is_finite() && a > 0.0).then_some(a)
}

/// The seed of member `j` of sweep instance `i`: the same draws whatever the batching.
fn member_seed(seed: u64, i: u64, j: u32) -> u64 {
    splitmix(splitmix(seed) ^ splitmix(i ^ splitmix(u64::from(j) + 1)))
}

/// Member `j` of sweep instance `i` at amplitude scale `a_ref` (m): the instance with its
/// material released from a seeded random state (see the module doc).
pub fn member(inst: &Instance, a_ref: f64, spec: &BasinSpec, i: u64, j: u32) -> Instance {
    let mut rng = ChaCha8Rng::seed_from_u64(member_seed(spec.seed, i, j));
    let v = a_ref * inst.omega;
    let mut m = *inst;
    m.initial = Initial {
        drop_height: Some(rng.gen_range(0.0..=4.0 * a_ref)),
        velocity_w: Some(rng.gen_range(-v..=v)),
        velocity_u: Some(rng.gen_range(-v..=v)),
        ..Initial::default()
    };
    m
}

/// The members of a batch (sweep indices from `first`), `a_ref[n]` the scale of instance n
/// (None: no members); with the number of members of each instance.
pub fn members(
    batch: &[(Instance, Timing)],
    a_ref: &[Option<f64>],
    first: u64,
    spec: &BasinSpec,
) -> (Vec<(Instance, Timing)>, Vec<usize>) {
    let mut out = Vec::new();
    let mut counts = Vec::with_capacity(batch.len());
    for (n, ((inst, timing), a)) in batch.iter().zip(a_ref).enumerate() {
        let Some(a) = *a else {
            counts.push(0);
            continue;
        };
        for j in 0..spec.states {
            out.push((member(inst, a, spec, first + n as u64, j), *timing));
        }
        counts.push(spec.states as usize);
    }
    (out, counts)
}

/// Two values within 1 % of their mean, taken of at least `floor`; both NaN count as equal.
fn close(a: f64, b: f64, floor: f64) -> bool {
    (a.is_nan() && b.is_nan()) || (a - b).abs() <= 0.01 * (0.5 * (a.abs() + b.abs())).max(floor)
}

/// A member that reached no attractor: stopped, or `unsettled` (its transient had not died
/// by the window: MODEL.md section 8, "Settled"); None for one that did.
fn unreached(m: &Metrics) -> Option<Regime> {
    if m.stopped() {
        Some(Regime::Stopped)
    } else if m.regime == Some(Regime::Unsettled) {
        Some(Regime::Unsettled)
    } else {
        None
    }
}

/// Whether two members reached one attractor: equal period and regime, amp_x_cycle and
/// amp_y_cycle within 1 % (of at least 1e-3 A_ref) and transport speeds within max(2 %,
/// 0.5 mm/s) of their mean; or both reached none in the same way (both stopped, or both
/// unsettled: one row each).
fn same_attractor(a: &Metrics, b: &Metrics) -> bool {
    if unreached(a).is_some() || unreached(b).is_some() {
        return unreached(a) == unreached(b);
    }
    let floor = 1e-3 * a.amp_x.max(a.amp_y).max(b.amp_x.max(b.amp_y));
    let (va, vb) = (a.transport_speed, b.transport_speed);
    a.period == b.period
        && a.regime == b.regime
        && close(a.amp_x_cycle, b.amp_x_cycle, floor)
        && close(a.amp_y_cycle, b.amp_y_cycle, floor)
        && ((va.is_nan() && vb.is_nan()) || (va - vb).abs() <= speed_tolerance(0.5 * (va + vb)))
}

/// The mean of values, summed in sorted order (so independent of the members' order).
fn mean_sorted(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.iter().sum::<f64>() / v.len() as f64
}

/// The attractors of the members' rows: the connected sets of members linked by
/// [`same_attractor`] (single linkage, so the grouping depends on the set of rows and not on
/// their order), largest basin first (ties: shorter period, regime, slower, smaller), then the members
/// that reached none: `unsettled`, then `stopped`.
pub fn group(rows: &[Metrics]) -> Vec<Attractor> {
    let n = rows.len();
    let mut root: Vec<usize> = (0..n).collect();
    fn find(root: &mut [usize], mut i: usize) -> usize {
        while root[i] != i {
            root[i] = root[root[i]];
            i = root[i];
        }
        i
    }
    for i in 0..n {
        for j in i + 1..n {
            if same_attractor(&rows[i], &rows[j]) {
                let (a, b) = (find(&mut root, i), find(&mut root, j));
                root[a.max(b)] = a.min(b);
            }
        }
    }
    let mut sets: Vec<Vec<usize>> = vec![Vec::new(); n];
    for i in 0..n {
        let r = find(&mut root, i);
        sets[r].push(i);
    }
    let mut out: Vec<Attractor> = sets
        .into_iter()
        .filter(|s| !s.is_empty())
        .map(|s| {
            let m = &rows[s[0]];
            let mean =
                |f: fn(&Metrics) -> f64| mean_sorted(s.iter().map(|&i| f(&rows[i])).collect());
            Attractor {
                transport_speed: mean(|r| r.transport_speed),
                period: m.period,
                regime: unreached(m).or(m.regime),
                amp_x_cycle: mean(|r| r.amp_x_cycle),
                amp_y_cycle: mean(|r| r.amp_y_cycle),
                states: s.len() as u32,
                share: s.len() as f64 / n as f64,
            }
        })
        .collect();
    let name = |a: &Attractor| a.regime.map_or("", |r| r.as_str());
    out.sort_by(|a, b| {
        let rank = |a: &Attractor| match a.regime {
            Some(Regime::Unsettled) => 1,
            Some(Regime::Stopped) => 2,
            _ => 0,
        };
        rank(a)
            .cmp(&rank(b))
            .then(b.states.cmp(&a.states))
            .then(a.period.cmp(&b.period))
            .then(name(a).cmp(name(b)))
            .then(a.transport_speed.total_cmp(&b.transport_speed))
            .then(a.amp_x_cycle.total_cmp(&b.amp_x_cycle))
            .then(a.amp_y_cycle.total_cmp(&b.amp_y_cycle))
    });
    out
}

/// Whether a row of [`group`] is an attractor (not the members that stopped or were unsettled).
pub fn is_attractor(a: &Attractor) -> bool {
    !matches!(a.regime, Some(Regime::Stopped | Regime::Unsettled))
}

/// The row `own` with the basin columns from its members' rows (none: NaN columns).
pub fn reduce(own: &mut Metrics, members: &[Metrics]) {
    if members.is_empty() {
        return;
    }
    let list = group(members);
    let live: Vec<&Attractor> = list.iter().filter(|a| is_attractor(a)).collect();
    own.attractors = live.len() as f64;
    if let Some(a) = live.first() {
        own.basin_speed = a.transport_speed;
        own.basin_share = a.share;
    }
    own.attractor_list = list;
}

/// The side table's path beside the results CSV.
pub fn side_path(csv: &Path) -> PathBuf {
    crate::output::side::side_path(csv, ".attractors.csv")
}

/// Writes the attractor side table.
pub struct AttractorSink(SideTable);

impl AttractorSink {
    /// Create (or overwrite) the side table of the results CSV `csv`, with its header.
    pub fn create(csv: &Path) -> Result<AttractorSink> {
        Ok(AttractorSink(SideTable::create(
            side_path(csv),
            ATTRACTOR_COLUMNS,
        )?))
    }

    /// The attractors of instance `i`, numbered from 1.
    pub fn write(&mut self, i: u64, m: &Metrics, precision: Precision) -> Result<()> {
        let r = |v: f64| format_in(v, precision);
        for (k, a) in m.attractor_list.iter().enumerate() {
            self.0.line(format_args!(
                "{i},{},{},{},{},{},{},{},{}",
                k + 1,
                a.states,
                crate::output::csv_sink::format_real(a.share),
                r(a.transport_speed),
                a.period,
                a.regime.map_or("NaN", |g| g.as_str()),
                r(a.amp_x_cycle),
                r(a.amp_y_cycle)
            ))?;
        }
        Ok(())
    }

    /// Flush what was written.
    pub fn flush(&mut self) -> Result<()> {
        self.0.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(v: f64, period: u32, amp: f64) -> Metrics {
        Metrics {
            transport_speed: v,
            period,
            regime: Some(if period > 0 {
                Regime::Hop
            } else {
                Regime::Aperiodic
            }),
            amp_x: amp,
            amp_y: amp,
            amp_x_cycle: amp,
            amp_y_cycle: amp,
            ..Metrics::nan()
        }
    }

    #[test]
    fn members_group_by_period_regime_amplitude_and_speed() {
        let rows = [
            row(0.100, 1, 1e-3),
            row(0.050, 2, 1e-3),
            row(0.1015, 1, 1e-3),   // within 2 % of 0.1: the first attractor
            row(0.100, 1, 1.02e-3), // amplitude 2 % off: its own
            row(0.050, 2, 1e-3),
            row(0.1, 1, 1e-3),
            Metrics::stopped_at(0.1, |m| m.painleve = true),
            Metrics {
                regime: Some(Regime::Unsettled),
                period: 0,
                ..row(0.03, 0, 1e-3)
            },
            Metrics {
                regime: Some(Regime::Unsettled),
                period: 0,
                ..row(0.3, 0, 1e-3)
            },
        ];
        let g = group(&rows);
        let states: Vec<u32> = g.iter().map(|a| a.states).collect();
        assert_eq!(states, [3, 2, 1, 2, 1]);
        assert_eq!(g[0].period, 1);
        assert!((g[0].transport_speed - (0.2015 + 0.1) / 3.0).abs() < 1e-15);
        assert_eq!(g[1].period, 2);
        assert_eq!(g[3].regime, Some(Regime::Unsettled));
        assert_eq!(g[4].regime, Some(Regime::Stopped));
        assert!((g.iter().map(|a| a.share).sum::<f64>() - 1.0).abs() < 1e-15);
        let mut own = row(0.1, 1, 1e-3);
        reduce(&mut own, &rows);
        assert_eq!((own.attractors, own.basin_share), (3.0, 3.0 / 9.0));
        // The speed's floor: 0.5 mm/s apart at 1 mm/s is one speed, 0.6 mm/s is not.
        assert_eq!(group(&[row(0.001, 1, 1e-3), row(0.0015, 1, 1e-3)]).len(), 1);
        assert_eq!(group(&[row(0.001, 1, 1e-3), row(0.0016, 1, 1e-3)]).len(), 2);
    }

    #[test]
    fn the_grouping_does_not_depend_on_the_members_order() {
        // A chain: 0.100 - 0.1019 - 0.1038 links through the middle one whatever the order.
        let rows = vec![
            row(0.100, 1, 1e-3),
            row(0.1038, 1, 1e-3),
            row(0.2, 3, 1e-3),
            row(0.1019, 1, 1e-3),
            row(0.2, 3, 1e-3),
        ];
        let want = group(&rows);
        assert_eq!(want.len(), 2);
        let mut perm = rows.clone();
        for k in 0..rows.len() {
            perm.rotate_left(1);
            if k % 2 == 0 {
                perm.swap(0, 3);
            }
            assert_eq!(group(&perm), want);
        }
    }

    #[test]
    fn members_are_seeded_per_seed_instance_and_member() {
        assert_ne!(member_seed(1, 0, 0), member_seed(1, 0, 1));
        assert_ne!(member_seed(1, 0, 1), member_seed(1, 1, 0));
        assert_ne!(member_seed(1, 0, 0), member_seed(2, 0, 0));
        assert_eq!(member_seed(1, 7, 3), member_seed(1, 7, 3));
    }
}
