//! The `check` machinery (issue 3, items 5 and 6) without a GPU: the reference against itself,
//! deliberately biased backends, the binomial margin, sampling, and the random-parameter table.

use std::path::{Path, PathBuf};

use vibrosweep::backend::Backend;
use vibrosweep::check::{
    check, judge, point_mismatches, random_candidates, range_mismatches, rate_threshold,
    required_passes, sample_sweep, Candidate, CheckOptions, Perturbed, RangeTable, RowScales,
    Tolerances, Verdict, F32_EPS,
};
use vibrosweep::metrics::{Metrics, Regime};
use vibrosweep::model::{Contact, Drive, Machine, MachineKind, Supply};
use vibrosweep::sweep::{Sweep, Timing};
use vibrosweep::CpuBackend;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn table() -> RangeTable {
    RangeTable::load(&root().join("tests/data/parameter_ranges.toml"))
        .unwrap_or_else(|e| panic!("{e}"))
}

fn bench() -> Sweep {
    Sweep::load(&root().join("sweeps/bench.toml")).unwrap_or_else(|e| panic!("{e}"))
}

const KINDS: [MachineKind; 3] = [
    MachineKind::Kinematic,
    MachineKind::OneMass,
    MachineKind::TwoMass,
];

/// A backend that runs the CPU reference and then distorts its rows.
struct Distorted {
    inner: CpuBackend,
    distort: fn(&mut Metrics),
}

impl Backend for Distorted {
    fn name(&self) -> &'static str {
        "distorted"
    }
    fn device(&self) -> String {
        format!("distorted {}", self.inner.device())
    }
    fn run_batch(
        &mut self,
        batch: &[(vibrosweep::model::Instance, Timing)],
    ) -> vibrosweep::Result<Vec<Metrics>> {
        let mut out = self.inner.run_batch(batch)?;
        out.iter_mut().for_each(self.distort);
        Ok(out)
    }
    fn preferred_batch(&self) -> usize {
        self.inner.preferred_batch()
    }
}

fn cpu() -> CpuBackend {
    CpuBackend::new(None).unwrap()
}

/// A small mixed set: bench instances and a few random ones of every kind.
fn small_set() -> Vec<Candidate> {
    let mut c = sample_sweep(&bench(), 24, 11).unwrap();
    let t = table();
    for kind in KINDS {
        c.extend(random_candidates(&t, kind, 8, 11).unwrap());
    }
    c
}

fn rate(v: &Verdict) -> (usize, usize) {
    match v {
        Verdict::Rate { passes, n, .. } => (*passes, *n),
        Verdict::Mean { .. } => panic!("not a rate"),
    }
}

#[test]
fn reference_checked_against_itself_passes_with_full_robust_agreement() {
    let cands = small_set();
    let opts = CheckOptions::default();
    let report = check(&cands, &mut cpu(), &mut cpu(), &opts).unwrap();
    println!("{report}");
    assert!(report.passed(), "{report}");
    let (passes, n) = rate(&report.verdicts[0]);
    assert_eq!(passes, n, "robust agreement must be 100 %");
    let (passes, n) = rate(&report.verdicts[1]);
    assert_eq!(
        passes, n,
        "the unperturbed run is inside its own ensemble's range"
    );
    assert!(report.instances.iter().all(|r| r.mismatches.is_empty()));
    for d in report.diffs.iter().filter(|d| d.real) {
        assert!(d.n == 0 || d.max == 0.0, "{}: {}", d.name, d.max);
    }
    assert!(report.to_string().contains("check PASSED"));
}

#[test]
fn perturbed_reference_calibrates_the_thresholds() {
    // `check --calibrate`: the reference on inputs perturbed at the f32 scale (seeds of its
    // own) stands in for an ideal f32 backend. Robust instances must match it point by point;
    // it must really be perturbed (not the unperturbed member 0 again) and be reproducible.
    let cands = small_set();
    let opts = CheckOptions::default();
    let mut a = Perturbed::new(cpu(), 5, F32_EPS);
    let report = check(&cands, &mut a, &mut cpu(), &opts).unwrap();
    println!("{report}");
    let (passes, n) = rate(&report.verdicts[0]);
    assert!(n > 10 && passes == n, "robust agreement {passes}/{n}");
    let inputs: Vec<_> = cands.iter().map(|c| (c.instance, c.timing)).collect();
    let plain = cpu().run_batch(&inputs).unwrap();
    let once = Perturbed::new(cpu(), 5, F32_EPS)
        .run_batch(&inputs)
        .unwrap();
    let twice = Perturbed::new(cpu(), 5, F32_EPS)
        .run_batch(&inputs)
        .unwrap();
    assert_eq!(
        format!("{once:?}"),
        format!("{twice:?}"),
        "not reproducible"
    );
    let moved = plain
        .iter()
        .zip(&once)
        .filter(|(p, q)| p.transport_speed.to_bits() != q.transport_speed.to_bits())
        .count();
    assert!(
        moved > cands.len() / 2,
        "only {moved} rows moved: not perturbed"
    );
}

#[test]
fn step_noise_stands_in_for_per_step_rounding() {
    // `check --calibrate --step-noise EPS`: the reference with every state component multiplied
    // by 1 + EPS r after every step. At 0 it is the reference bit for bit; otherwise it moves
    // the rows, the same way on every run (seeded by the instance), and by an amount that grows
    // with EPS.
    let cands = small_set();
    let inputs: Vec<_> = cands.iter().map(|c| (c.instance, c.timing)).collect();
    let plain = cpu().run_batch(&inputs).unwrap();
    let quiet = cpu().with_step_noise(0.0).run_batch(&inputs).unwrap();
    assert_eq!(
        format!("{plain:?}"),
        format!("{quiet:?}"),
        "zero noise changed rows"
    );
    let run = |eps: f64| cpu().with_step_noise(eps).run_batch(&inputs).unwrap();
    let once = run(F32_EPS);
    assert_eq!(
        format!("{once:?}"),
        format!("{:?}", run(F32_EPS)),
        "not reproducible"
    );
    assert!(cpu()
        .with_step_noise(F32_EPS)
        .device()
        .contains("step noise 6.0e-8"));
    // Relative speed change per row, over the rows whose speed is not tiny.
    let moved = |rows: &[Metrics]| -> Vec<f64> {
        let mut d: Vec<f64> = plain
            .iter()
            .zip(rows)
            .filter(|(p, _)| p.transport_speed.abs() > 1e-3)
            .map(|(p, q)| ((q.transport_speed - p.transport_speed) / p.transport_speed).abs())
            .collect();
        d.sort_by(f64::total_cmp);
        d
    };
    let (tiny, f32) = (moved(&run(1e-12)), moved(&once));
    let n = tiny.len();
    assert!(n > 20, "{n} moving rows");
    let moved_rows = f32.iter().filter(|d| **d > 0.0).count();
    assert!(moved_rows > n / 2, "only {moved_rows} of {n} rows moved");
    // Noise 6e4 times smaller moves the median row over 1000 times less, and a quarter of the
    // rows by under 1e-6 (measured: 1.3e-9 against 7.8e-5 at the median, 4.8e-11 at the
    // quartile).
    let (m_tiny, m_f32) = (tiny[n / 2], f32[n / 2]);
    println!(
        "{n} rows, {moved_rows} moved; median relative speed change {m_tiny:e} at 1e-12, \
         {m_f32:e} at 2^-24; lower quartile {:e}, {:e}",
        tiny[n / 4],
        f32[n / 4]
    );
    assert!(
        m_f32 > 0.0 && m_tiny < m_f32 / 1000.0,
        "median relative speed change {m_tiny:e} at 1e-12, {m_f32:e} at 2^-24"
    );
    assert!(
        tiny[n / 4] < 1e-6,
        "a quarter of the rows moved by {:e} at 1e-12",
        tiny[n / 4]
    );
}

#[test]
fn members_with_step_noise_round_all_along() {
    // `check --member-step-noise EPS`: the perturbed members also carry state noise after every
    // step. Member 0 stays the reference value; the members spread at least as far as without
    // it, so no instance turns robust that was sensitive; and a backend that rounds every step
    // (the reference with step noise on inputs of its own) then matches every robust instance.
    let cands = small_set();
    let noisy = CheckOptions {
        member_step_noise: F32_EPS,
        ..CheckOptions::default()
    };
    let rounding = || Perturbed::new(cpu().with_step_noise(F32_EPS), 5, F32_EPS);
    let plain = check(
        &cands,
        &mut rounding(),
        &mut cpu(),
        &CheckOptions::default(),
    )
    .unwrap();
    let report = check(&cands, &mut rounding(), &mut cpu(), &noisy).unwrap();
    println!("{report}");
    assert!(report.to_string().contains("with step noise 6.0e-8"));
    let mut widened = 0;
    for (a, b) in plain.instances.iter().zip(&report.instances) {
        assert_eq!(
            format!("{:?}", a.reference),
            format!("{:?}", b.reference),
            "{}: member 0 changed",
            a.label
        );
        assert!(a.robust || !b.robust, "{}: turned robust", a.label);
        widened += usize::from(a.robust && !b.robust);
        let (lo, hi) = (a.ensemble_speed_range, b.ensemble_speed_range);
        assert!(
            hi.1 - hi.0 >= 0.5 * (lo.1 - lo.0),
            "{}: the noisy members spread {:e}, the plain ones {:e}",
            a.label,
            hi.1 - hi.0,
            lo.1 - lo.0
        );
    }
    println!("{widened} instances turned sensitive");
    let (passes, n) = rate(&report.verdicts[0]);
    assert!(n > 10 && passes == n, "robust agreement {passes}/{n}");
}

#[test]
fn biased_backends_fail_the_right_verdicts() {
    let cands = sample_sweep(&bench(), 32, 3).unwrap();
    let opts = CheckOptions::default();
    // 5 % faster transport: robust instances fail on transport_speed only.
    let mut fast = Distorted {
        inner: cpu(),
        distort: |m| m.transport_speed *= 1.05,
    };
    let report = check(&cands, &mut fast, &mut cpu(), &opts).unwrap();
    println!("{report}");
    assert!(!report.passed());
    let robust_fails: Vec<_> = report
        .instances
        .iter()
        .filter(|r| r.robust && !r.passed)
        .collect();
    assert!(!robust_fails.is_empty());
    for r in &robust_fails {
        assert!(
            r.mismatches.iter().all(|m| m.metric == "transport_speed"),
            "{:?}",
            r.mismatches
        );
        // Only where 5 % exceeds the tolerance: |v| > 0.5 mm/s / 3 %.
        assert!(r.reference.transport_speed.abs() * 0.05 > 5e-4);
    }
    assert!(!report.verdicts[0].passed(), "{}", report.verdicts[0]);
    let text = report.to_string();
    assert!(
        text.contains("FAIL robust instances match point by point"),
        "{text}"
    );
    assert!(
        text.contains(&robust_fails[0].label),
        "every failure is listed with its parameters"
    );
    assert!(text.contains("check FAILED"));

    // Hopping reported as aperiodic: the regime verdicts fail, the speeds do not.
    let mut flip = Distorted {
        inner: cpu(),
        distort: |m| {
            if m.regime == Some(Regime::Hop) {
                m.regime = Some(Regime::Aperiodic);
            }
        },
    };
    let report = check(&cands, &mut flip, &mut cpu(), &opts).unwrap();
    let bad: Vec<_> = report.instances.iter().filter(|r| !r.passed).collect();
    assert!(!bad.is_empty(), "the bench sample has hopping instances");
    for r in bad {
        assert!(
            r.mismatches.iter().all(|m| m.metric == "regime"),
            "{:?}",
            r.mismatches
        );
    }
    assert!(!report.passed());
    for v in &report.verdicts {
        if let Verdict::Mean { .. } = v {
            assert!(v.passed(), "{v}");
        }
    }
}

#[test]
fn sensitive_instances_are_judged_by_range_and_regime_means() {
    // Hand-made ensembles: judge() without running anything.
    let mut base = Metrics::nan();
    base.transport_speed = 0.1;
    base.amp_x = 1e-3;
    base.amp_y = 0.5e-3;
    base.period = 0;
    base.regime = Some(Regime::Aperiodic);
    let speeds = [0.1, 0.08, 0.12, 0.1, 0.09, 0.11, 0.1, 0.1];
    let ens: Vec<Metrics> = speeds
        .iter()
        .map(|&v| Metrics {
            transport_speed: v,
            ..base.clone()
        })
        .collect();
    let cands: Vec<Candidate> = sample_sweep(&bench(), 1, 0).unwrap();
    let opts = CheckOptions {
        ensemble: ens.len(),
        ..CheckOptions::default()
    };
    let with = |gpu_speed: f64| {
        let gpu = Metrics {
            transport_speed: gpu_speed,
            ..base.clone()
        };
        judge(&cands, &[gpu], &ens, &opts)
    };
    let r = with(0.121);
    assert!(!r.instances[0].robust);
    assert!(
        r.instances[0].passed,
        "inside [0.08, 0.12] widened by 2 %: {:?}",
        r.instances[0].mismatches
    );
    assert!(r.verdicts[1].passed());
    // The mean of the ensembles is 0.1; 0.121 is 21 % off, but one instance of this scatter
    // (sd 0.0126) cannot tell: it passes within 3 standard errors, and fails without them.
    let mean = r
        .verdicts
        .iter()
        .find(|v| matches!(v, Verdict::Mean { .. }))
        .unwrap();
    assert!(mean.passed(), "{mean}");
    assert!(
        mean.to_string().contains("beyond max(2 %, 0.5 mm/s) alone"),
        "{mean}"
    );
    let mut strict = opts;
    strict.tolerances.mean_noise_sigmas = 0.0;
    let gpu = Metrics {
        transport_speed: 0.121,
        ..base.clone()
    };
    let r = judge(&cands, &[gpu], &ens, &strict);
    let mean = r
        .verdicts
        .iter()
        .find(|v| matches!(v, Verdict::Mean { .. }))
        .unwrap();
    assert!(!mean.passed(), "{mean}");
    let Verdict::Mean { std_error, .. } = mean else {
        panic!()
    };
    // Sample sd of the speeds times sqrt(1 + 1/8).
    let sd = (speeds.iter().map(|v| (v - 0.1f64).powi(2)).sum::<f64>() / 7.0).sqrt();
    assert!((std_error - sd * (1.0f64 + 1.0 / 8.0).sqrt()).abs() < 1e-12);
    let r = with(0.1223);
    assert!(r.instances[0].passed, "0.12 + 2 % = 0.1224 > 0.1223");
    let r = with(0.1225);
    assert!(!r.instances[0].passed);
    assert!(!r.verdicts[1].passed());
    let r = with(0.1);
    assert!(r.passed(), "{r}");
}

#[test]
fn one_instance_in_another_attractor_does_not_decide_a_small_regime_mean_but_a_shared_bias_does() {
    // What a changing-seed CI run met: six sensitive hop instances, each ensemble within a few
    // mm/s, and the GPU on one of them in an attractor 0.07 m/s away that no member reached
    // (the 90 % range verdict allows such instances). The ensembles' scatter alone (SE 1.3e-3)
    // would call that mean 0.012 m/s off; the paired differences' own scatter says it is one
    // instance. The same 0.012 m/s shared by all six is a bias, and it fails.
    let e = 24;
    let centres = [-0.116, -0.13, -0.10, -0.12, -0.11, -0.12];
    let mut ens = Vec::new();
    for &c in &centres {
        for j in 0..e {
            let mut m = Metrics::nan();
            m.transport_speed = c + 3e-3 * ((j as f64 / (e - 1) as f64) - 0.5) * 2.0;
            m.amp_x = 1e-3;
            m.amp_y = 0.5e-3;
            m.period = 1;
            m.regime = Some(Regime::Hop);
            ens.push(m);
        }
    }
    let cands: Vec<Candidate> = sample_sweep(&bench(), centres.len(), 0).unwrap();
    assert_eq!(cands.len(), centres.len());
    let opts = CheckOptions {
        ensemble: e,
        ..CheckOptions::default()
    };
    let mean_of = |offsets: &[f64]| {
        let gpu: Vec<Metrics> = centres
            .iter()
            .zip(offsets)
            .enumerate()
            .map(|(i, (&c, &o))| {
                let mut m = ens[i * e].clone();
                m.transport_speed = c + o;
                m
            })
            .collect();
        let r = judge(&cands, &gpu, &ens, &opts);
        assert!(r.instances.iter().all(|x| !x.robust));
        r.verdicts
            .iter()
            .find(|v| matches!(v, Verdict::Mean { .. }))
            .unwrap()
            .clone()
    };
    let outlier = mean_of(&[0.0, 0.0, 0.0, 0.0, 0.0, -0.0714]);
    assert!(outlier.passed(), "{outlier}");
    let Verdict::Mean {
        n,
        gpu,
        reference,
        tolerance,
        std_error,
        noise_sigmas,
        paired_error,
        paired_sigmas,
        ..
    } = outlier.clone()
    else {
        panic!()
    };
    assert_eq!(n, 6);
    let d = (gpu - reference).abs();
    assert!(
        d > tolerance + noise_sigmas * std_error,
        "the ensembles' scatter alone would fail it: {outlier}"
    );
    // One outlier x among n: mean x/n, paired SE about x/n, so it sits near one paired SE.
    assert!(
        (paired_error - 0.0714 / 6.0).abs() < 0.1 * 0.0714 / 6.0,
        "{outlier}"
    );
    assert!(
        paired_sigmas > noise_sigmas,
        "5 degrees of freedom: {paired_sigmas}"
    );
    assert!(
        outlier.to_string().contains("scatter of the differences"),
        "{outlier}"
    );
    let bias = mean_of(&[-0.0119; 6]);
    assert!(!bias.passed(), "{bias}");
    // A bias within the tolerance passes, as before.
    let small = mean_of(&[-0.001; 6]);
    assert!(small.passed(), "{small}");
}

#[test]
fn student_t_sigmas_match_closed_forms() {
    use vibrosweep::check::student_t_sigmas;
    let tail = 0.5 * statrs_free_erfc(3.0 / std::f64::consts::SQRT_2);
    let p = 1.0 - tail;
    // dof 1 is Cauchy: F(x) = 1/2 + atan(x)/pi.
    let t1 = (std::f64::consts::PI * (p - 0.5)).tan();
    assert!((student_t_sigmas(3.0, 1) - t1).abs() < 1e-6 * t1, "{t1}");
    // dof 2: F(x) = 1/2 + x / (2 sqrt(2 + x^2)), so x = a sqrt(2 / (1 - a^2)), a = 2p - 1.
    let a = 2.0 * p - 1.0;
    let t2 = a * (2.0 / (1.0 - a * a)).sqrt();
    assert!((student_t_sigmas(3.0, 2) - t2).abs() < 1e-6 * t2, "{t2}");
    // Many degrees of freedom: the normal 3 sigma.
    assert!((student_t_sigmas(3.0, 100_000) - 3.0).abs() < 1e-3);
    assert!(student_t_sigmas(3.0, 0).is_nan());
}

/// erfc by its series, for the test's own closed forms (independent of the library's).
fn statrs_free_erfc(x: f64) -> f64 {
    // erf(x) = 2/sqrt(pi) sum (-1)^n x^(2n+1) / (n! (2n+1)); fine for x ~ 2.
    let mut term = x;
    let mut sum = x;
    for n in 1..200 {
        term *= -x * x / n as f64;
        sum += term / (2 * n + 1) as f64;
    }
    1.0 - 2.0 / std::f64::consts::PI.sqrt() * sum
}

/// Scales of a 50 Hz instance with a 1 kg lump on a level tray, 20 cycles measured.
fn scales() -> RowScales {
    RowScales {
        dt: 5e-5,
        window_cycles: 20.0,
        omega: 2.0 * std::f64::consts::PI * 50.0,
        g_n: 9.81,
        mass: 1.0,
        lift_force: 0.0,
    }
}

#[test]
fn nan_and_stopped_instances_compare_as_documented() {
    let tol = Tolerances::default();
    let sc = scales();
    let mut a = Metrics::nan();
    a.transport_speed = 0.05;
    a.amp_x = 1e-3;
    a.amp_y = 1e-3;
    a.regime = Some(Regime::Hop);
    a.period = 1;
    let b = a.clone();
    // amp_s NaN on both: equal.
    assert!(point_mismatches(&a, &b, &tol, &sc).is_empty());
    let mut c = a.clone();
    c.amp_s = 1e-3;
    let mm = point_mismatches(&c, &b, &tol, &sc);
    assert_eq!(mm.len(), 1);
    assert_eq!(mm[0].metric, "amp_s");
    // Within max(2 %, 0.5 mm/s).
    let mut c = a.clone();
    c.transport_speed = 0.05 + 0.99e-3;
    assert!(point_mismatches(&c, &b, &tol, &sc).is_empty());
    c.transport_speed = 0.05 + 1.01e-3;
    assert_eq!(
        point_mismatches(&c, &b, &tol, &sc)[0].metric,
        "transport_speed"
    );
    let mut slow = a.clone();
    slow.transport_speed = 1e-4;
    let mut c = slow.clone();
    c.transport_speed = 5.9e-4;
    assert!(
        point_mismatches(&c, &slow, &tol, &sc).is_empty(),
        "the 0.5 mm/s floor"
    );
    // An amplitude that is practically zero: 1 % of 1e-3 A_ref.
    let mut z = a.clone();
    z.amp_x = 0.0;
    let mut c = z.clone();
    c.amp_x = 0.9e-8;
    assert!(point_mismatches(&c, &z, &tol, &sc).is_empty());
    c.amp_x = 1.1e-8;
    assert_eq!(point_mismatches(&c, &z, &tol, &sc)[0].metric, "amp_x");
    // Stopped: flags only.
    let mut s1 = Metrics::nan();
    s1.gap_closed = true;
    let s2 = s1.clone();
    assert!(point_mismatches(&s1, &s2, &tol, &sc).is_empty());
    let mm = point_mismatches(&s1, &a, &tol, &sc);
    assert_eq!(mm.len(), 1);
    assert_eq!(mm[0].metric, "flags");
    // Range: a stopped GPU run is in range when an ensemble member stopped the same way.
    assert!(range_mismatches(&s1, &[a.clone(), s2.clone()], &tol, &sc).is_empty());
    assert!(!range_mismatches(&s1, &[a.clone(), a.clone()], &tol, &sc).is_empty());
    assert!(range_mismatches(&a, &[a.clone(), s2], &tol, &sc).is_empty());
}

/// P(X < k) for X ~ Binomial(n, p), by summing the pmf in logs.
fn binomial_cdf_below(n: usize, p: f64, k: usize) -> f64 {
    let mut lg = vec![0.0f64; n + 1];
    for i in 1..=n {
        lg[i] = lg[i - 1] + (i as f64).ln();
    }
    (0..k.min(n + 1))
        .map(|i| {
            (lg[n] - lg[i] - lg[n - i] + i as f64 * p.ln() + (n - i) as f64 * (1.0 - p).ln()).exp()
        })
        .sum()
}

#[test]
fn binomial_margin_is_three_sigma_and_fails_a_true_rate_rarely() {
    assert_eq!(rate_threshold(0.97, 2000, 0.0), 0.97);
    assert_eq!(rate_threshold(0.97, 0, 3.0), 0.97);
    let t = rate_threshold(0.97, 2000, 3.0);
    assert!((t - (0.97 - 3.0 * (0.97f64 * 0.03 / 2000.0).sqrt())).abs() < 1e-15);
    assert!((t - 0.958556).abs() < 1e-6, "{t}");
    assert!((rate_threshold(0.90, 400, 3.0) - 0.855).abs() < 1e-12);
    // No margin: the plain rate.
    assert_eq!(required_passes(0.97, 2000, 0.0), 1940);
    assert_eq!(required_passes(0.90, 7, 0.0), 7);
    assert_eq!(required_passes(0.97, 0, 3.0), 0);
    // The exact margin: a true rate at the threshold fails under 0.2 % of runs (at most
    // Phi(-3) = 0.135 %) at every size, and it is the 3-sigma normal margin at large sizes.
    for p in [0.97, 0.90] {
        for n in [1usize, 5, 10, 30, 100, 300, 500, 1000, 2000, 3000] {
            let k = required_passes(p, n, 3.0);
            let fail = binomial_cdf_below(n, p, k);
            let normal_k = (rate_threshold(p, n, 3.0) * n as f64 - 1e-9).ceil() as usize;
            let normal_fail = binomial_cdf_below(n, p, normal_k);
            println!(
                "p0 {p}, n {n}: exact {k} passes ({:.4} % false failures), normal {normal_k} ({:.4} %)",
                100.0 * fail,
                100.0 * normal_fail
            );
            assert!(fail <= 0.00135 * (1.0 + 1e-6), "p0 {p} n {n}: {fail}");
            // The largest such k: one more would fail too often.
            if k < (p * n as f64).ceil() as usize {
                assert!(binomial_cdf_below(n, p, k + 1) > 0.00135);
            }
            if n >= 1000 {
                assert!(
                    k.abs_diff(normal_k) <= 3,
                    "n {n}: exact {k}, normal {normal_k}"
                );
            }
        }
    }
}

#[test]
fn sampling_is_deterministic_and_without_replacement() {
    let s = bench();
    let a = sample_sweep(&s, 200, 42).unwrap();
    let b = sample_sweep(&s, 200, 42).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.len(), 200);
    let mut labels: Vec<&str> = a.iter().map(|c| c.label.as_str()).collect();
    let idx: Vec<u64> = labels
        .iter()
        .map(|l| l[1..].split(' ').next().unwrap().parse().unwrap())
        .collect();
    assert!(
        idx.windows(2).all(|w| w[0] < w[1]),
        "distinct, in index order"
    );
    labels.dedup();
    assert_eq!(labels.len(), 200);
    let c = sample_sweep(&s, 200, 43).unwrap();
    assert_ne!(a, c);
    // The label is the sweep's point: it rebuilds the instance.
    let (inst, t) = s.instance(idx[7]).unwrap();
    assert_eq!((a[7].instance, a[7].timing), (inst, t));
    assert!(a[7].label.contains("drive.frequency="), "{}", a[7].label);
    // More than the sweep has: all of it.
    let one = Sweep::from_toml(
        &std::fs::read_to_string(root().join("sweeps/bench.toml"))
            .unwrap()
            .replace("linspace = [10.0, 60.0, 8]", "values = [30.0]"),
        Path::new("b.toml"),
    )
    .unwrap();
    assert_eq!(
        sample_sweep(&one, 5000, 1).unwrap().len(),
        one.instance_count() as usize
    );
    // Random candidates are reproducible and independent of how many are drawn.
    let t = table();
    let r1 = random_candidates(&t, MachineKind::OneMass, 50, 9).unwrap();
    let r2 = random_candidates(&t, MachineKind::OneMass, 20, 9).unwrap();
    assert_eq!(&r1[..20], &r2[..]);
}

#[test]
fn every_drawn_random_candidate_validates_and_the_table_covers_every_option() {
    let t = table();
    let (mut max_steps, mut total_steps, mut n) = (0.0f64, 0.0f64, 0usize);
    let mut seen = std::collections::BTreeMap::<&str, usize>::new();
    let mut see = |k: &'static str, b: bool| *seen.entry(k).or_default() += usize::from(b);
    for seed in [0u64, 1, 0xC0FFEE] {
        for kind in KINDS {
            let cands = random_candidates(&t, kind, 2000, seed).unwrap_or_else(|e| panic!("{e}"));
            for c in &cands {
                let i = &c.instance;
                let steps = c.timing.t_end / c.timing.dt;
                max_steps = max_steps.max(steps);
                total_steps += steps;
                n += 1;
                if let Some(h) = i.max_contact_step() {
                    assert!(c.timing.dt <= h * (1.0 + 1e-12), "{}", c.label);
                }
                assert!(!c.timing.unresolved);
                see("kinematic", matches!(i.machine, Machine::Kinematic { .. }));
                see("one_mass", matches!(i.machine, Machine::OneMass { .. }));
                see("two_mass", matches!(i.machine, Machine::TwoMass { .. }));
                see(
                    "phase lead",
                    matches!(i.machine, Machine::Kinematic { psi, .. } if psi != 0.0),
                );
                see("negative vibration angle", i.beta < 0.0);
                see(
                    "bilinear",
                    matches!(i.machine, Machine::OneMass { x, y, .. } if x.is_bilinear() || y.is_bilinear()),
                );
                see("force drive", matches!(i.drive, Drive::Force { .. }));
                see(
                    "ac",
                    matches!(
                        i.drive,
                        Drive::Electromagnetic {
                            supply: Supply::Ac,
                            ..
                        }
                    ),
                );
                see(
                    "half_wave",
                    matches!(
                        i.drive,
                        Drive::Electromagnetic {
                            supply: Supply::HalfWave,
                            ..
                        }
                    ),
                );
                see("impulse", i.impulse.is_some());
                see("uphill", i.theta > 0.0);
                see("downhill", i.theta < 0.0);
                see("horizontal", i.theta == 0.0);
                see("empty tray", i.material.is_none());
                see("drop height", i.initial.drop_height.is_some());
                see("initial velocity_w", i.initial.velocity_w.is_some());
                see("initial velocity_u", i.initial.velocity_u.is_some());
                if let Some(m) = i.material {
                    see("lump", m.layers == 1);
                    see("bulk", m.layers > 1);
                    see("8 layers", m.layers == 8);
                    see("rigid", matches!(m.contact, Contact::Rigid { .. }));
                    see(
                        "plastic rigid",
                        matches!(m.contact, Contact::Rigid { e } if e == 0.0),
                    );
                    see("compliant", matches!(m.contact, Contact::Compliant { .. }));
                    see(
                        "own layer stiffness",
                        matches!(m.contact, Contact::Compliant { c_tray, c_layer, .. } if c_tray != c_layer),
                    );
                    see("sliding < static", m.f_sliding < m.f_static);
                    see("drag", m.kappa > 0.0);
                }
                let l = &c.label;
                see("throw_number key", l.contains("machine.throw_number="));
                see("natural_frequency keys", l.contains("natural_frequency"));
                see("stiffness keys", l.contains(".stiffness="));
                see("paper-form electromagnet", l.contains("drive.b="));
                see("physical electromagnet", l.contains("drive.turns="));
                see(
                    "compliant by damping_ratio",
                    l.contains("material.damping_ratio="),
                );
                see(
                    "compliant by restitution",
                    l.contains("contact=compliant") && l.contains("material.restitution="),
                );
            }
        }
    }
    println!(
        "{n} random candidates: max {max_steps:.0} steps, mean {:.0}",
        total_steps / n as f64
    );
    for (k, v) in &seen {
        println!("  {k:<28} {v}");
        assert!(*v > 0, "the table never draws {k}");
    }
    assert!(max_steps <= t.run.max_steps);
}

/// `check` compares every column: on robust instances (ensembles that agree), a backend whose
/// rows are the reference's with one column biased fails, column by column, and the column is
/// named in every mismatch; the unbiased rows pass.
#[test]
fn a_bias_in_any_column_fails_check() {
    use vibrosweep::metrics::{Cell, Direction, METRIC_COLUMNS};
    let mut cands = small_set();
    let plain: Vec<_> = cands.iter().map(|c| (c.instance, c.timing)).collect();
    let mut rows = cpu().run_batch(&plain).unwrap();
    // A stopped instance too, so that stop_time is compared.
    let mut stopped = cands[0].clone();
    stopped.label = "a stopped instance".into();
    cands.push(stopped);
    rows.push(Metrics::stopped_at(0.1, |m| m.gap_closed = true));
    let opts = CheckOptions {
        ensemble: 2,
        ..CheckOptions::default()
    };
    // Every member equal to the reference value: every instance is robust.
    let ens: Vec<Metrics> = rows.iter().flat_map(|r| [r.clone(), r.clone()]).collect();
    let clean = judge(&cands, &rows, &ens, &opts);
    assert!(clean.passed(), "{clean}");
    assert_eq!(clean.robust_count(), cands.len());
    for (k, &(name, _, _)) in METRIC_COLUMNS.iter().enumerate() {
        let biased: Vec<Metrics> = rows
            .iter()
            .map(|r| {
                let mut m = r.clone();
                let c = match r.cells()[k] {
                    Cell::Real(v) if v.is_nan() => Cell::Real(1.0),
                    Cell::Real(v) => Cell::Real(v + 0.5 * v.abs().max(1.0)),
                    Cell::Int(p) => Cell::Int(p + 1),
                    Cell::Flag(f) => Cell::Flag(!f),
                    Cell::Text(t) => Cell::Text(Some(match name {
                        "regime" => {
                            if t == Some("hop") {
                                "aperiodic"
                            } else {
                                "hop"
                            }
                        }
                        _ => {
                            if t == Some(Direction::Forward.as_str()) {
                                "reverse"
                            } else {
                                "forward"
                            }
                        }
                    })),
                };
                assert!(m.set_cell(k, c), "{name}: set_cell");
                m
            })
            .collect();
        let report = judge(&cands, &biased, &ens, &opts);
        assert!(!report.passed(), "{name} biased: check passed");
        let failed: Vec<_> = report.instances.iter().filter(|r| !r.passed).collect();
        assert!(!failed.is_empty(), "{name}");
        let shown = if matches!(
            name,
            "gap_closed" | "nonfinite" | "painleve" | "unresolved_contact"
        ) {
            "flags"
        } else {
            name
        };
        for r in failed {
            assert!(
                r.mismatches.iter().any(|m| m.metric == shown),
                "{name} biased, {}: {:?}",
                r.label,
                r.mismatches
            );
        }
    }
}

/// Every metric column has a comparison rule in `check`'s table.
#[test]
fn every_metric_column_has_a_check_rule() {
    for (name, _, _) in vibrosweep::metrics::METRIC_COLUMNS {
        assert!(vibrosweep::check::rule(name).is_some(), "{name}: no rule");
    }
}
