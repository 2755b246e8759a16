//! The printed `check` report: robust fraction, per-metric differences, verdicts, and every
//! instance out of tolerance with its parameters.

use std::fmt;

use super::{CheckReport, Verdict};

fn pct(x: f64) -> String {
    format!("{:.2} %", 100.0 * x)
}

fn num(x: f64) -> String {
    if x.is_nan() {
        "-".to_string()
    } else {
        format!("{x:.3e}")
    }
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let tag = if self.passed() { "PASS" } else { "FAIL" };
        match self {
            Verdict::Rate {
                name,
                passes,
                n,
                required,
                min_passes,
            } => {
                if *n == 0 {
                    return write!(f, "{tag} {name}: no such instances");
                }
                let rate = *passes as f64 / *n as f64;
                write!(
                    f,
                    "{tag} {name}: {passes}/{n} = {} (required {}: {min_passes} of {n}",
                    pct(rate),
                    pct(*required)
                )?;
                let plain = ((required * *n as f64) - 1e-9).ceil() as usize;
                if *min_passes != plain.min(*n) {
                    write!(f, ", after the binomial margin of this size")?;
                }
                write!(f, ")")
            }
            Verdict::Mean {
                name,
                n,
                gpu,
                reference,
                tolerance,
                std_error,
                noise_sigmas,
                paired_error,
                paired_sigmas,
            } => {
                let d = (gpu - reference).abs();
                write!(
                    f,
                    "{tag} {name} (n = {n}): gpu {gpu:.6e} m/s, ensemble {reference:.6e} m/s, \
                     |difference| {d:.3e} m/s, allowed {tolerance:.3e} + max({noise_sigmas} x \
                     {std_error:.3e} (ensemble scatter)"
                )?;
                if paired_error.is_finite() {
                    write!(
                        f,
                        ", {paired_sigmas:.2} x {paired_error:.3e} (scatter of the differences)"
                    )?;
                }
                write!(f, ") m/s")?;
                if d > *tolerance && self.passed() {
                    write!(f, " [beyond max(2 %, 0.5 mm/s) alone]")?;
                }
                Ok(())
            }
        }
    }
}

impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let o = &self.options;
        let n = self.instances.len();
        writeln!(
            f,
            "check: {n} instances (seed {}), reference ensembles of {} (the unperturbed run and {} \
             perturbed by {:.3e} relative{})",
            o.seed,
            o.ensemble,
            o.ensemble - 1,
            o.perturbation,
            if o.member_step_noise > 0.0 {
                format!(", with step noise {:.1e}", o.member_step_noise)
            } else {
                String::new()
            }
        )?;
        writeln!(
            f,
            "  checked:   {} ({:.1} s)",
            self.gpu_device, self.gpu_seconds
        )?;
        writeln!(
            f,
            "  reference: {} ({:.1} s)",
            self.reference_device, self.reference_seconds
        )?;
        let robust = self.robust_count();
        writeln!(
            f,
            "robust: {robust} of {n} ({}); sensitive: {}",
            pct(robust as f64 / n.max(1) as f64),
            n - robust
        )?;
        writeln!(
            f,
            "per metric |gpu - reference| (reference = unperturbed run; counts of unequal values \
             for discrete metrics):"
        )?;
        writeln!(
            f,
            "  {:<20} {:<8} {:>6} {:>10} {:>10} {:>11} {:>11} {:>8}",
            "metric", "unit", "n", "max", "median", "robust max", "robust med", "NaN/one"
        )?;
        for d in &self.diffs {
            if d.real {
                writeln!(
                    f,
                    "  {:<20} {:<8} {:>6} {:>10} {:>10} {:>11} {:>11} {:>8}",
                    d.name,
                    d.unit,
                    d.n,
                    num(d.max),
                    num(d.median),
                    num(d.robust_max),
                    num(d.robust_median),
                    d.nan_mismatch
                )?;
            } else {
                writeln!(
                    f,
                    "  {:<20} {:<8} {:>6} {:>10} {:>10} {:>11} {:>11} {:>8}",
                    d.name, d.unit, d.n, d.max, "", d.robust_max, "", ""
                )?;
            }
        }
        for (robust, title) in [
            (true, "robust instances out of tolerance"),
            (false, "sensitive instances outside the ensemble range"),
        ] {
            let bad: Vec<_> = self
                .instances
                .iter()
                .filter(|r| r.robust == robust && !r.passed)
                .collect();
            writeln!(f, "{title}: {}", bad.len())?;
            for r in bad {
                writeln!(f, "  {}", r.label)?;
                for m in &r.mismatches {
                    writeln!(
                        f,
                        "    {}: gpu {}, reference {}, allowed {}",
                        m.metric, m.gpu, m.reference, m.allowed
                    )?;
                }
            }
        }
        writeln!(f, "verdicts:")?;
        for v in &self.verdicts {
            writeln!(f, "  {v}")?;
        }
        write!(
            f,
            "check {}",
            if self.passed() { "PASSED" } else { "FAILED" }
        )
    }
}
