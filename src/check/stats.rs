//! The statistics of `check`: the binomial margin of a pass rate, the Student-t quantile of a
//! small sample, the median, and the arithmetic of the per-regime mean verdict. Pure functions
//! of numbers; `check/mod.rs` orchestrates, `check/compare.rs` holds the per-column rules.

/// The required rate for `n` trials in the normal approximation: `p0` less `sigmas` binomial
/// standard deviations `sqrt(p0 (1 - p0) / n)` (`p0` itself for n = 0). For information; the
/// verdicts use the exact [`required_passes`].
pub fn rate_threshold(p0: f64, n: usize, sigmas: f64) -> f64 {
    if n == 0 {
        return p0;
    }
    p0 - sigmas * (p0 * (1.0 - p0) / n as f64).sqrt()
}

/// The one-sided standard normal tail `Phi(-sigmas)`.
fn normal_tail(sigmas: f64) -> f64 {
    0.5 * statrs::function::erf::erfc(sigmas / std::f64::consts::SQRT_2)
}

/// Passes required of `n` trials for a required rate `p0` less a margin of `sigmas`: with
/// `sigmas = 0`, `ceil(p0 n)`; otherwise the largest `k` with `P(X < k) <= Phi(-sigmas)` for
/// `X ~ Binomial(n, p0)`: the exact form of the `sigmas`-sigma binomial margin, so that a true
/// rate `p0` fails with probability at most `Phi(-3) = 0.135 %` at any size (the normal
/// approximation [`rate_threshold`] gives up to 0.46 % at n = 300, p0 = 0.97).
pub fn required_passes(p0: f64, n: usize, sigmas: f64) -> usize {
    if n == 0 {
        return 0;
    }
    let plain = ((p0 * n as f64) - 1e-9).ceil().max(0.0) as usize;
    if sigmas <= 0.0 || p0 <= 0.0 {
        return plain.min(n);
    }
    if p0 >= 1.0 {
        return n;
    }
    let alpha = normal_tail(sigmas);
    let mut lg = vec![0.0f64; n + 1];
    for i in 1..=n {
        lg[i] = lg[i - 1] + (i as f64).ln();
    }
    let pmf = |i: usize| {
        (lg[n] - lg[i] - lg[n - i] + i as f64 * p0.ln() + (n - i) as f64 * (1.0 - p0).ln()).exp()
    };
    // P(X < k) grows with k: walk up while it stays within alpha.
    let mut below = 0.0;
    let mut k = 0;
    while k < n && below + pmf(k) <= alpha {
        below += pmf(k);
        k += 1;
    }
    k.min(plain)
}

/// The Student-t quantile with `dof` degrees of freedom at the one-sided tail of `sigmas`
/// standard normal deviations (`Phi(-sigmas)`), so that a small sample's own scatter estimate
/// is held to the same false-alarm rate as the normal 3 sigma; NaN for `dof < 1`.
pub fn student_t_sigmas(sigmas: f64, dof: usize) -> f64 {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    if dof < 1 {
        return f64::NAN;
    }
    let tail = normal_tail(sigmas);
    match StudentsT::new(0.0, 1.0, dof as f64) {
        Ok(t) => t.inverse_cdf(1.0 - tail),
        Err(_) => f64::NAN,
    }
}

/// The median (NaN for none); sorts `v`.
pub(crate) fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The sample variance of `v` about the mean `mu` (0 below 2 values).
pub(crate) fn sample_variance(v: &[f64], mu: f64) -> f64 {
    if v.len() > 1 {
        v.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (v.len() - 1) as f64
    } else {
        0.0
    }
}

/// One instance of a mean verdict: its GPU value, its ensemble's mean and the scatter of one
/// ensemble member around it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Paired {
    pub gpu: f64,
    pub ensemble_mean: f64,
    pub member_variance: f64,
}

/// The means of a mean verdict and the standard errors of their difference.
#[derive(Clone, Copy, Debug)]
pub(crate) struct MeanDifference {
    pub n: usize,
    /// Mean of the GPU values.
    pub gpu: f64,
    /// Mean of the ensemble means.
    pub reference: f64,
    /// Standard error of `gpu - reference` from the ensembles' scatter alone.
    pub std_error: f64,
    /// Standard error of the mean of the paired differences (NaN below 2 instances).
    pub paired_error: f64,
}

impl MeanDifference {
    /// Over `pairs` with ensembles of `e` members; None for no pairs.
    pub fn of(pairs: &[Paired], e: usize) -> Option<MeanDifference> {
        let n = pairs.len();
        if n == 0 {
            return None;
        }
        let (mut sg, mut sr, mut var) = (0.0, 0.0, 0.0);
        for p in pairs {
            sg += p.gpu;
            sr += p.ensemble_mean;
            var += p.member_variance;
        }
        let (gm, rm) = (sg / n as f64, sr / n as f64);
        // The paired differences' own scatter: the sample variance of gpu - ensemble mean.
        let paired_error = if n > 1 {
            let md = gm - rm;
            let v = pairs
                .iter()
                .map(|p| (p.gpu - p.ensemble_mean - md).powi(2))
                .sum::<f64>()
                / (n - 1) as f64;
            (v / n as f64).sqrt()
        } else {
            f64::NAN
        };
        Some(MeanDifference {
            n,
            gpu: gm,
            reference: rm,
            // A GPU run scatters like one member, and the ensemble mean carries var / e:
            // SE of the difference of the means = sqrt(sum var (1 + 1/e)) / n.
            std_error: (var * (1.0 + 1.0 / e as f64)).sqrt() / n as f64,
            paired_error,
        })
    }
}

/// A mean verdict's allowed |difference|: the tolerance plus the larger of the two noise
/// terms, `noise_sigmas x std_error` and `paired_sigmas x paired_error` (the latter ignored
/// where it is not finite).
pub(crate) fn mean_allowance(
    tolerance: f64,
    std_error: f64,
    noise_sigmas: f64,
    paired_error: f64,
    paired_sigmas: f64,
) -> f64 {
    let paired = paired_sigmas * paired_error;
    let paired = if paired.is_finite() { paired } else { 0.0 };
    tolerance + (noise_sigmas * std_error).max(paired)
}
