//! `check`: the GPU integrator against the f64 reference, on a sample of instances.
//!
//! The reference runs each sampled instance as a small ensemble: the unperturbed run (the
//! reference value) and `ensemble - 1` runs whose parameters and initial state are perturbed by
//! about 2^-24 relative (the scale of f32 rounding; see [`perturb`]). Where every member agrees
//! with the unperturbed run within tolerance the instance is *robust*, and the GPU must match the
//! reference point by point. Elsewhere it is *sensitive* (coexisting attractors, long flights
//! whose landing phase decides the speed), and it is compared statistically: the GPU value must
//! lie inside the ensemble's range widened by the tolerance, and the mean transport speed of each
//! regime must agree.
//!
//! On robust instances every metric column is compared, each by its rule and tolerance
//! ([`compare`]'s table: speeds within `max(2 %, 0.5 mm/s)`, amplitudes within 1 %, phase
//! fractions, impacts, heights, peak load, powers and the residual by tolerances set from the
//! physics and f32; period, regime, direction and flags equal); sensitive ones against their
//! ensemble's range on the headline columns ([`RANGE_COLUMNS`]). NaN: both NaN is equal, one
//! NaN is a mismatch.
//! Where either side stopped (gap closed, nonfinite, Painleve), only the flags and, both
//! stopped, `stop_time` are compared.
//!
//! Verdicts, per sweep (a call of [`check`]): the point-by-point rate on robust instances at
//! least 97 %, the in-range rate on sensitive instances at least 90 %, and per reference regime of the
//! sensitive instances the mean transport speed (GPU vs ensemble mean) within
//! `max(2 %, 0.5 mm/s)` plus the sampling noise that one run per instance carries (without it
//! the reference fails against itself: see [`Tolerances::mean_noise_sigmas`]): the larger of 3
//! standard errors predicted from the ensembles' scatter and the Student-t multiple (same
//! one-sided level, n - 1 degrees of freedom) of the observed standard error of the paired
//! differences. The second is what a paired test uses; it matters in small regime groups, where
//! one instance in another attractor (allowed by the 90 % range verdict) would otherwise decide
//! the mean. A sample drawn with a seed that changes every run is held to the rates less the
//! `margin_sigmas` binomial margin of its size ([`required_passes`]).

mod compare;
pub mod perturb;
pub mod ramp;
pub mod ranges;
mod report;
mod stats;

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::backend::Backend;
use crate::cpu::splitmix;
use crate::cpu::CpuBackend;
use crate::error::{Error, Result};
use crate::metrics::{Metrics, Regime};
use crate::model::Instance;
use crate::sweep::{Sweep, Timing};

pub use compare::{
    point_mismatches, range_mismatches, rule, share_tolerance, RowScales, Rule, RANGE_COLUMNS,
};
pub use perturb::{perturb, F32_EPS};
pub use ranges::{random_candidates, RangeTable};
use stats::median;
pub use stats::{rate_threshold, required_passes, student_t_sigmas};

/// Tolerances and required rates (issue 3, item 5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance of transport_speed (0.02).
    pub speed_rel: f64,
    /// Absolute tolerance of transport_speed, m/s (5e-4).
    pub speed_abs: f64,
    /// Relative tolerance of the tray amplitudes (0.01).
    pub amp_rel: f64,
    /// The amplitude tolerance is `amp_rel` of at least `amp_floor * A_ref` (1e-3).
    pub amp_floor: f64,
    /// Required point-by-point rate on robust instances (0.97).
    pub robust_rate: f64,
    /// Required in-range rate on sensitive instances (0.90).
    pub sensitive_rate: f64,
    /// Standard errors of the sampling noise added to the per-regime mean tolerance (3): the
    /// mean of one run per sensitive instance scatters by the ensembles' spread / sqrt(n),
    /// which at CI sizes exceeds `max(2 %, 0.5 mm/s)` even for the reference against itself.
    pub mean_noise_sigmas: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            speed_rel: 0.02,
            speed_abs: 5e-4,
            amp_rel: 0.01,
            amp_floor: 1e-3,
            robust_rate: 0.97,
            sensitive_rate: 0.90,
            mean_noise_sigmas: 3.0,
        }
    }
}

impl Tolerances {
    /// Allowed |difference| of transport_speed around a reference value.
    pub fn speed(&self, reference: f64) -> f64 {
        (self.speed_rel * reference.abs()).max(self.speed_abs)
    }
    /// Allowed |difference| of an amplitude around a reference value, `a_ref` = max(amp_x, amp_y).
    pub fn amp(&self, reference: f64, a_ref: f64) -> f64 {
        let a_ref = if a_ref.is_finite() { a_ref } else { 0.0 };
        self.amp_rel * reference.abs().max(self.amp_floor * a_ref)
    }
}

/// The ensemble members' default step noise: f32's unit roundoff 2^-24 = 6e-8, rounded.
pub const MEMBER_STEP_NOISE: f64 = 6e-8;

/// How `check` samples and judges.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CheckOptions {
    /// Instances to sample from a sweep (all of them if the sweep is smaller).
    pub sample: usize,
    /// Seed of the sample and of the ensemble perturbations.
    pub seed: u64,
    /// Ensemble size, the unperturbed run included (>= 2; the issue asks for >= 8). 24 by
    /// default: a run drawn from the members' own spread falls outside the range of n of them
    /// with probability 2/(n+1), so the sensitive threshold of 90 % needs n >= 19 even for an
    /// ideal backend (8 members: 78 %); 24 leaves it 92 % before the tolerance widens the
    /// range, and a larger ensemble also finds weakly chaotic instances that 8 members call
    /// robust. (32 would leave 94 %, at a third more reference work: CI could not afford it.)
    pub ensemble: usize,
    /// Binomial standard deviations taken off the required rates: 0 for a fixed seed, 3 for
    /// a seed that changes every run.
    pub margin_sigmas: f64,
    /// Relative size of the perturbations (2^-24).
    pub perturbation: f64,
    /// Relative state noise after every step of each perturbed member ([`MEMBER_STEP_NOISE`],
    /// f32's unit roundoff, by default; 0: members differ from the reference value by their
    /// inputs only). At the f32 scale it makes the members round as an f32 run does all
    /// along, not once at the start: on chaotic instances whose runs part only late, a single
    /// kick leaves the ensemble agreeing where any f32 run departs (see docs/check.md).
    pub member_step_noise: f64,
    /// Tolerances and required rates.
    pub tolerances: Tolerances,
    /// `[basins]`: random initial states per candidate, run on both sides (the sweep's, by
    /// [`check_sweep`]; none by default).
    pub basins: crate::analysis::basins::BasinSpec,
}

impl Default for CheckOptions {
    fn default() -> Self {
        CheckOptions {
            sample: 1000,
            seed: 0,
            ensemble: 24,
            margin_sigmas: 0.0,
            perturbation: F32_EPS,
            member_step_noise: MEMBER_STEP_NOISE,
            tolerances: Tolerances::default(),
            basins: crate::analysis::basins::BasinSpec::NONE,
        }
    }
}

/// One instance to check.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    /// Its parameters, e.g. `#17 drive.frequency=22 machine.amplitude=0.0013` from a sweep.
    pub label: String,
    /// The derived model.
    pub instance: Instance,
    /// Its timing.
    pub timing: Timing,
}

/// `n` distinct instances of a sweep (all if it has no more), drawn without replacement with
/// a seeded RNG, in index order; each labelled `#index` and its swept values.
pub fn sample_sweep(sweep: &Sweep, n: usize, seed: u64) -> Result<Vec<Candidate>> {
    let count = sweep.instance_count();
    let indices: Vec<u64> = if (n as u64) >= count {
        (0..count).collect()
    } else {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let count = usize::try_from(count)
            .map_err(|_| Error::Usage(format!("{count} instances are too many to sample")))?;
        let mut v: Vec<u64> = rand::seq::index::sample(&mut rng, count, n)
            .into_iter()
            .map(|i| i as u64)
            .collect();
        v.sort_unstable();
        v
    };
    indices
        .into_iter()
        .map(|i| {
            let (instance, timing) = sweep.instance(i)?;
            Ok(Candidate {
                label: format!("#{i} {}", sweep.point(i)),
                instance,
                timing,
            })
        })
        .collect()
}

/// One compared quantity out of tolerance (or out of the ensemble's range).
#[derive(Clone, Debug, PartialEq)]
pub struct Mismatch {
    /// Metric name (`flags` for the flag set).
    pub metric: &'static str,
    /// The GPU's value, as printed.
    pub gpu: String,
    /// The reference value or the ensemble's range, as printed.
    pub reference: String,
    /// What was allowed, as printed.
    pub allowed: String,
}

/// What `check` found for one instance.
#[derive(Clone, Debug)]
pub struct InstanceResult {
    /// The candidate's label.
    pub label: String,
    /// The whole reference ensemble agrees with its unperturbed run within tolerance.
    pub robust: bool,
    /// Robust: the GPU matches point by point; sensitive: the GPU is inside the range.
    pub passed: bool,
    /// The GPU's metrics.
    pub gpu: Metrics,
    /// The unperturbed reference run.
    pub reference: Metrics,
    /// Mean transport speed over the ensemble's finite members (NaN if none).
    pub ensemble_speed_mean: f64,
    /// Least and greatest transport speed of the ensemble's finite members.
    pub ensemble_speed_range: (f64, f64),
    /// Why it did not pass (empty if it did).
    pub mismatches: Vec<Mismatch>,
}

/// The |gpu - reference| statistics of one metric column (reference = unperturbed run).
#[derive(Clone, Debug, PartialEq)]
pub struct MetricDiff {
    /// Column name.
    pub name: &'static str,
    /// Unit.
    pub unit: &'static str,
    /// Numeric column (else a count, flag or category, compared for equality).
    pub real: bool,
    /// Instances where both are finite (real) or compared (others).
    pub n: usize,
    /// Max |difference| over all instances (real) / number unequal (others).
    pub max: f64,
    /// Median |difference| over all instances (real).
    pub median: f64,
    /// Max |difference| over robust instances (real) / number unequal among robust (others).
    pub robust_max: f64,
    /// Median |difference| over robust instances (real).
    pub robust_median: f64,
    /// Instances where exactly one side is NaN.
    pub nan_mismatch: usize,
}

/// One pass/fail judgement.
#[derive(Clone, Debug, PartialEq)]
pub enum Verdict {
    /// A rate over a set of instances.
    Rate {
        /// What is judged.
        name: String,
        /// Instances that passed.
        passes: usize,
        /// Instances judged.
        n: usize,
        /// The required rate before the margin.
        required: f64,
        /// Passes required after the margin ([`required_passes`]).
        min_passes: usize,
    },
    /// A mean transport speed.
    Mean {
        /// What is judged.
        name: String,
        /// Instances averaged.
        n: usize,
        /// Mean over the GPU runs, m/s.
        gpu: f64,
        /// Mean over the reference ensembles, m/s.
        reference: f64,
        /// The stated tolerance `max(2 %, 0.5 mm/s)` of the reference mean, m/s.
        tolerance: f64,
        /// Standard error of `gpu - reference` expected from the ensembles' scatter alone
        /// (each GPU run is one draw from its instance's spread), m/s.
        std_error: f64,
        /// Standard errors added to `tolerance` ([`Tolerances::mean_noise_sigmas`]).
        noise_sigmas: f64,
        /// Standard error of the mean of the paired differences `gpu - ensemble mean` as they
        /// scatter over the sample (NaN below 2 instances), m/s: it also carries the GPU's own
        /// scatter, which can exceed a member's (an f32 run reaching an attractor that no
        /// 2^-24 f64 perturbation reached, as the range verdict allows for 10 %).
        paired_error: f64,
        /// Student-t quantile (n - 1 degrees of freedom) at the one-sided level of
        /// `noise_sigmas` standard normal deviations, applied to `paired_error`.
        paired_sigmas: f64,
    },
}

impl Verdict {
    /// Whether it passed (a rate over no instances passes).
    pub fn passed(&self) -> bool {
        match self {
            Verdict::Rate {
                passes, min_passes, ..
            } => passes >= min_passes,
            Verdict::Mean { gpu, reference, .. } => {
                (gpu - reference).abs() <= self.mean_allowance().unwrap_or(0.0)
            }
        }
    }

    /// A mean verdict's allowed |difference|: the tolerance plus the larger of the two noise
    /// terms, `noise_sigmas x std_error` (the ensembles' scatter) and `paired_sigmas x
    /// paired_error` (the observed scatter of the differences); None for a rate.
    pub fn mean_allowance(&self) -> Option<f64> {
        match self {
            Verdict::Rate { .. } => None,
            Verdict::Mean {
                tolerance,
                std_error,
                noise_sigmas,
                paired_error,
                paired_sigmas,
                ..
            } => Some(stats::mean_allowance(
                *tolerance,
                *std_error,
                *noise_sigmas,
                *paired_error,
                *paired_sigmas,
            )),
        }
    }
}

/// Everything `check` found; [`std::fmt::Display`] prints the report.
#[derive(Clone, Debug)]
pub struct CheckReport {
    /// The checked backend's device.
    pub gpu_device: String,
    /// The reference backend's device.
    pub reference_device: String,
    /// The options used.
    pub options: CheckOptions,
    /// Per instance, in candidate order.
    pub instances: Vec<InstanceResult>,
    /// Per metric column.
    pub diffs: Vec<MetricDiff>,
    /// The verdicts.
    pub verdicts: Vec<Verdict>,
    /// Wall time of the checked backend, s.
    pub gpu_seconds: f64,
    /// Wall time of the reference ensembles, s.
    pub reference_seconds: f64,
}

impl CheckReport {
    /// Every verdict passed.
    pub fn passed(&self) -> bool {
        self.verdicts.iter().all(Verdict::passed)
    }
    /// Number of robust instances.
    pub fn robust_count(&self) -> usize {
        self.instances.iter().filter(|r| r.robust).count()
    }
    /// Fraction of robust instances (NaN for none checked).
    pub fn robust_fraction(&self) -> f64 {
        self.robust_count() as f64 / self.instances.len() as f64
    }
    /// The verdicts that failed.
    pub fn failed_verdicts(&self) -> Vec<&Verdict> {
        self.verdicts.iter().filter(|v| !v.passed()).collect()
    }
}

/// The reference ensemble of every candidate: member 0 unperturbed, then `ensemble - 1`
/// perturbed ones; `out[c * ensemble + m]`.
pub fn ensemble_inputs(cands: &[Candidate], opts: &CheckOptions) -> Vec<(Instance, Timing)> {
    let e = opts.ensemble;
    let mut v = Vec::with_capacity(cands.len() * e);
    for (c, cand) in cands.iter().enumerate() {
        v.push((cand.instance, cand.timing));
        for m in 1..e {
            let key = splitmix(opts.seed ^ splitmix(((c as u64) << 16) | m as u64));
            let mut rng = ChaCha8Rng::seed_from_u64(key);
            v.push((
                perturb(&cand.instance, &mut rng, opts.perturbation),
                cand.timing,
            ));
        }
    }
    v
}

/// A backend's results on instances perturbed like the ensemble members, with seeds of their
/// own: with the reference inside, a stand-in for an ideal f32 backend, one that differs from
/// the reference by rounding-sized changes alone. `check` against it (`vibrosweep check
/// --calibrate`) measures what the thresholds ask of any backend on a given sweep.
pub struct Perturbed<B: Backend> {
    inner: B,
    seed: u64,
    eps: f64,
    done: u64,
}

impl<B: Backend> Perturbed<B> {
    /// Wrap `inner`; `seed` keeps its perturbations apart from the ensembles'.
    pub fn new(inner: B, seed: u64, eps: f64) -> Perturbed<B> {
        Perturbed {
            inner,
            seed,
            eps,
            done: 0,
        }
    }
}

impl<B: Backend> Backend for Perturbed<B> {
    fn name(&self) -> &'static str {
        "perturbed"
    }

    fn device(&self) -> String {
        format!(
            "{}, inputs perturbed by {:.1e}",
            self.inner.device(),
            self.eps
        )
    }

    fn run_batch(&mut self, batch: &[(Instance, Timing)]) -> Result<Vec<Metrics>> {
        let inputs: Vec<(Instance, Timing)> = batch
            .iter()
            .enumerate()
            .map(|(i, (inst, timing))| {
                // A key space of its own: the ensembles use splitmix(seed ^ splitmix(c << 16 | m)).
                let key = splitmix(!self.seed ^ splitmix(self.done + i as u64 + (1 << 62)));
                let mut rng = ChaCha8Rng::seed_from_u64(key);
                (perturb(inst, &mut rng, self.eps), *timing)
            })
            .collect();
        self.done += batch.len() as u64;
        self.inner.run_batch(&inputs)
    }

    fn preferred_batch(&self) -> usize {
        self.inner.preferred_batch()
    }
}

/// Run `inputs` through a backend in chunks of its preferred batch size.
fn run_chunked(backend: &mut dyn Backend, inputs: &[(Instance, Timing)]) -> Result<Vec<Metrics>> {
    let chunk = backend.preferred_batch().max(1);
    let mut out = Vec::with_capacity(inputs.len());
    for part in inputs.chunks(chunk) {
        let m = backend.run_batch(part)?;
        if m.len() != part.len() {
            return Err(Error::Run(format!(
                "{} returned {} rows for a batch of {}",
                backend.name(),
                m.len(),
                part.len()
            )));
        }
        out.extend(m);
    }
    Ok(out)
}

/// Run the candidates on `gpu` and as ensembles on `reference`, and judge (see the module doc).
pub fn check(
    cands: &[Candidate],
    gpu: &mut dyn Backend,
    reference: &mut CpuBackend,
    opts: &CheckOptions,
) -> Result<CheckReport> {
    if cands.is_empty() {
        return Err(Error::Usage("check: no instance to check".into()));
    }
    if opts.ensemble < 2 {
        return Err(Error::Usage(format!(
            "check: an ensemble of {} cannot tell robust from sensitive instances; use >= 2 (24 by default)",
            opts.ensemble
        )));
    }
    let t0 = Instant::now();
    let plain: Vec<(Instance, Timing)> = cands.iter().map(|c| (c.instance, c.timing)).collect();
    let gpu_out = run_chunked(gpu, &plain)?;
    let gpu_seconds = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let mut ens = run_ensembles(reference, &ensemble_inputs(cands, opts), opts)?;
    let reference_seconds = t1.elapsed().as_secs_f64();
    let mut gpu_out = gpu_out;
    if opts.basins.states > 0 {
        basins_of_both(cands, gpu, &mut gpu_out, reference, &mut ens, opts)?;
    }
    let mut report = judge(cands, &gpu_out, &ens, opts);
    report.gpu_device = format!("{}: {}", gpu.name(), gpu.device());
    report.reference_device = format!("{}: {}", reference.name(), reference.device());
    report.gpu_seconds = gpu_seconds;
    report.reference_seconds = reference_seconds;
    Ok(report)
}

/// `[basins]` on both sides: each candidate's members (drawn at the reference's amplitude, so
/// the draws are the same) on `gpu` and on the reference, their basin columns set on the GPU
/// row and on every member of the reference's ensemble (the ensemble decides whether the
/// instance is robust; only then are the basin columns compared, point by point).
fn basins_of_both(
    cands: &[Candidate],
    gpu: &mut dyn Backend,
    gpu_out: &mut [Metrics],
    reference: &mut CpuBackend,
    ens: &mut [Metrics],
    opts: &CheckOptions,
) -> Result<()> {
    use crate::analysis::basins;
    let e = opts.ensemble;
    let batch: Vec<(Instance, Timing)> = cands.iter().map(|c| (c.instance, c.timing)).collect();
    let a_ref: Vec<Option<f64>> = batch
        .iter()
        .enumerate()
        .map(|(c, (inst, _))| basins::amplitude(inst, &ens[c * e]))
        .collect();
    let (members, counts) = basins::members(&batch, &a_ref, 0, &opts.basins);
    let g = run_chunked(gpu, &members)?;
    let r = run_chunked(reference, &members)?;
    let mut at = 0;
    for (c, n) in counts.into_iter().enumerate() {
        basins::reduce(&mut gpu_out[c], &g[at..at + n]);
        let mut own = ens[c * e].clone();
        basins::reduce(&mut own, &r[at..at + n]);
        for m in &mut ens[c * e..(c + 1) * e] {
            m.attractors = own.attractors;
            m.basin_speed = own.basin_speed;
            m.basin_share = own.basin_share;
            m.attractor_list = own.attractor_list.clone();
        }
        at += n;
    }
    Ok(())
}

/// The ensembles' runs (`inputs` as [`ensemble_inputs`] lays them out): member 0 on the
/// reference itself, the perturbed members with `opts.member_step_noise` where it is set.
fn run_ensembles(
    reference: &mut CpuBackend,
    inputs: &[(Instance, Timing)],
    opts: &CheckOptions,
) -> Result<Vec<Metrics>> {
    let eps = opts.member_step_noise;
    if eps <= 0.0 {
        return run_chunked(reference, inputs);
    }
    let e = opts.ensemble;
    let plain: Vec<_> = inputs.iter().step_by(e).copied().collect();
    let perturbed: Vec<_> = inputs
        .chunks(e)
        .flat_map(|members| &members[1..])
        .copied()
        .collect();
    let values = run_chunked(reference, &plain)?;
    let own = reference.step_noise();
    reference.set_step_noise(eps);
    let members = run_chunked(reference, &perturbed);
    reference.set_step_noise(own);
    let mut members = members?.into_iter();
    let mut out = Vec::with_capacity(inputs.len());
    for v in values {
        out.push(v);
        out.extend(members.by_ref().take(e - 1));
    }
    Ok(out)
}

/// `check` on a sample of a sweep: [`sample_sweep`] then [`check`] (what `vibrosweep check`
/// runs; exit code 1 when `!report.passed()`).
pub fn check_sweep(
    sweep: &Sweep,
    gpu: &mut dyn Backend,
    reference: &mut CpuBackend,
    opts: &CheckOptions,
) -> Result<CheckReport> {
    if opts.sample == 0 {
        return Err(Error::Usage(
            "check: --sample 0 checks nothing and would pass; give --sample N with N >= 1".into(),
        ));
    }
    let cands = sample_sweep(sweep, opts.sample, opts.seed)?;
    let opts = CheckOptions {
        basins: if opts.basins.states > 0 {
            opts.basins
        } else {
            sweep.run.basins
        },
        ..*opts
    };
    check(&cands, gpu, reference, &opts)
}

fn metric_diffs(results: &[InstanceResult]) -> Vec<MetricDiff> {
    use crate::metrics::{Cell, METRIC_COLUMNS};
    let cells: Vec<(Vec<Cell>, Vec<Cell>, bool)> = results
        .iter()
        .map(|r| (r.gpu.cells(), r.reference.cells(), r.robust))
        .collect();
    METRIC_COLUMNS
        .iter()
        .enumerate()
        .map(|(k, &(name, unit, _))| {
            let real = cells
                .first()
                .is_none_or(|(a, _, _)| matches!(a[k], Cell::Real(_)));
            let mut all = Vec::new();
            let mut rob = Vec::new();
            let (mut n, mut unequal, mut unequal_rob, mut nan_mismatch) = (0, 0, 0, 0);
            for (a, b, robust) in &cells {
                match (a[k], b[k]) {
                    (Cell::Real(x), Cell::Real(y)) => {
                        if x.is_finite() && y.is_finite() {
                            all.push((x - y).abs());
                            if *robust {
                                rob.push((x - y).abs());
                            }
                        } else if x.is_nan() != y.is_nan() {
                            nan_mismatch += 1;
                        }
                    }
                    (x, y) => {
                        n += 1;
                        if x != y {
                            unequal += 1;
                            unequal_rob += usize::from(*robust);
                        }
                    }
                }
            }
            if real {
                MetricDiff {
                    name,
                    unit,
                    real,
                    n: all.len(),
                    max: all.iter().copied().fold(f64::NAN, f64::max),
                    median: median(&mut all),
                    robust_max: rob.iter().copied().fold(f64::NAN, f64::max),
                    robust_median: median(&mut rob),
                    nan_mismatch,
                }
            } else {
                MetricDiff {
                    name,
                    unit,
                    real,
                    n,
                    max: unequal as f64,
                    median: f64::NAN,
                    robust_max: unequal_rob as f64,
                    robust_median: f64::NAN,
                    nan_mismatch: 0,
                }
            }
        })
        .collect()
}

/// Judge GPU rows against reference ensembles (`ens[c * ensemble + m]`, member 0 unperturbed).
pub fn judge(
    cands: &[Candidate],
    gpu: &[Metrics],
    ens: &[Metrics],
    opts: &CheckOptions,
) -> CheckReport {
    let e = opts.ensemble;
    let tol = &opts.tolerances;
    assert_eq!(gpu.len(), cands.len());
    assert_eq!(ens.len(), cands.len() * e);
    let instances: Vec<InstanceResult> = cands
        .iter()
        .enumerate()
        .map(|(c, cand)| {
            let members = &ens[c * e..(c + 1) * e];
            let r0 = &members[0];
            let sc = RowScales::of(&cand.instance, &cand.timing);
            let robust = members[1..]
                .iter()
                .all(|m| point_mismatches(m, r0, tol, &sc).is_empty());
            let mismatches = if robust {
                point_mismatches(&gpu[c], r0, tol, &sc)
            } else {
                range_mismatches(&gpu[c], members, tol, &sc)
            };
            let speeds: Vec<f64> = members
                .iter()
                .map(|m| m.transport_speed)
                .filter(|v| v.is_finite())
                .collect();
            let mean = speeds.iter().sum::<f64>() / speeds.len() as f64;
            let range = speeds
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                    (lo.min(v), hi.max(v))
                });
            InstanceResult {
                label: cand.label.clone(),
                robust,
                passed: mismatches.is_empty(),
                gpu: gpu[c].clone(),
                reference: r0.clone(),
                ensemble_speed_mean: mean,
                ensemble_speed_range: range,
                mismatches,
            }
        })
        .collect();

    let mut verdicts = Vec::new();
    for (robust, required, name) in [
        (
            true,
            tol.robust_rate,
            "robust instances match point by point",
        ),
        (
            false,
            tol.sensitive_rate,
            "sensitive instances inside the ensemble range",
        ),
    ] {
        let set: Vec<&InstanceResult> = instances.iter().filter(|r| r.robust == robust).collect();
        verdicts.push(Verdict::Rate {
            name: name.to_string(),
            passes: set.iter().filter(|r| r.passed).count(),
            n: set.len(),
            required,
            min_passes: required_passes(required, set.len(), opts.margin_sigmas),
        });
    }
    for regime in Regime::ALL.into_iter().filter(|r| *r != Regime::Stopped) {
        let mut pairs = Vec::new();
        for (c, r) in instances.iter().enumerate() {
            if r.robust || r.reference.regime != Some(regime) {
                continue;
            }
            if !(r.gpu.transport_speed.is_finite() && r.ensemble_speed_mean.is_finite()) {
                continue;
            }
            let members: Vec<f64> = ens[c * e..(c + 1) * e]
                .iter()
                .map(|m| m.transport_speed)
                .filter(|v| v.is_finite())
                .collect();
            pairs.push(stats::Paired {
                gpu: r.gpu.transport_speed,
                ensemble_mean: r.ensemble_speed_mean,
                member_variance: stats::sample_variance(&members, r.ensemble_speed_mean),
            });
        }
        let Some(d) = stats::MeanDifference::of(&pairs, e) else {
            continue;
        };
        verdicts.push(Verdict::Mean {
            name: format!(
                "sensitive {} instances: mean transport speed",
                regime.as_str()
            ),
            n: d.n,
            gpu: d.gpu,
            reference: d.reference,
            tolerance: tol.speed(d.reference),
            std_error: d.std_error,
            noise_sigmas: tol.mean_noise_sigmas,
            paired_error: d.paired_error,
            paired_sigmas: student_t_sigmas(tol.mean_noise_sigmas, d.n - 1),
        });
    }
    let diffs = metric_diffs(&instances);
    CheckReport {
        gpu_device: String::new(),
        reference_device: String::new(),
        options: *opts,
        instances,
        diffs,
        verdicts,
        gpu_seconds: 0.0,
        reference_seconds: 0.0,
    }
}
