//! The GPU integrator against the f64 reference (issue 3, item 6): `check` on a sample of every
//! bundled sweep, and on random instances of every machine kind over the committed table
//! `tests/data/parameter_ranges.toml`, with a fixed seed (the thresholds of item 5) and with a
//! seed that changes every run and is printed (the thresholds less the 3-sigma binomial margin).
//!
//! Without a GPU adapter these tests fail when `CI=true` or `VIBROSWEEP_REQUIRE_GPU=1`, and
//! otherwise print a visible skip line. Sizes (environment variables, defaults as the issue asks):
//! `VIBROSWEEP_CHECK_RANDOM_N` instances per machine kind (2000), `VIBROSWEEP_CHECK_SWEEP_N`
//! instances per bundled sweep (256); `VIBROSWEEP_CHECK_SEED` replays a changing-seed run.
//! `VIBROSWEEP_CHECK_ENSEMBLE` sets the ensemble (default `CheckOptions`'s, 24).
//! Cost: the reference runs 24 members per instance (about 2.5e4 steps each over the table), so
//! 2000 per kind is 1.2e9 reference steps per kind and seed: the whole file takes 20 to 50
//! minutes on 2 cores (lavapipe, by the VM), most of it in the reference.

use std::io::Write;
use std::path::PathBuf;

use vibrosweep::backend::CpuBackend;
use vibrosweep::check::{
    check, random_candidates, sample_sweep, Candidate, CheckOptions, CheckReport, RangeTable,
};
use vibrosweep::gpu::GpuBackend;
use vibrosweep::model::MachineKind;
use vibrosweep::sweep::Sweep;

/// The fixed seed of the random sample.
const FIXED_SEED: u64 = 0x5EED_0003;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A line on the real stderr: the test harness captures `println!`/`eprintln!` of passing
/// tests, not writes to the stream itself.
fn say(line: &str) {
    let _ = writeln!(std::io::stderr(), "{line}");
}

fn env_usize(key: &str, default: usize) -> usize {
    match std::env::var(key) {
        Ok(v) => v
            .parse()
            .unwrap_or_else(|_| panic!("{key}={v}: not a whole number")),
        Err(_) => default,
    }
}

/// The GPU backend, or None after a visible skip line; a failure where a GPU is required.
fn gpu(test: &str) -> Option<GpuBackend> {
    match GpuBackend::new(None) {
        Ok(g) => Some(g),
        Err(e) => {
            let ci = std::env::var("CI").is_ok_and(|v| v == "true");
            let required = std::env::var("VIBROSWEEP_REQUIRE_GPU").is_ok_and(|v| v == "1");
            if ci || required {
                panic!(
                    "{test}: no GPU adapter ({e}), and {} requires one: install a Vulkan driver \
                     (lavapipe: mesa-vulkan-drivers)",
                    if ci {
                        "CI=true"
                    } else {
                        "VIBROSWEEP_REQUIRE_GPU=1"
                    }
                );
            }
            say(&format!(
                "SKIPPED {test}: no GPU adapter ({e}); set VIBROSWEEP_REQUIRE_GPU=1 to fail instead"
            ));
            None
        }
    }
}

/// Reference runs per instance (`VIBROSWEEP_CHECK_ENSEMBLE`, default `CheckOptions`'s).
fn ensemble() -> usize {
    env_usize(
        "VIBROSWEEP_CHECK_ENSEMBLE",
        CheckOptions::default().ensemble,
    )
}

fn reference() -> CpuBackend {
    CpuBackend::new(None).unwrap()
}

/// Check one set ("a sweep" for the thresholds), print its report, and return a failure line.
fn run_set(
    name: &str,
    cands: &[Candidate],
    g: &mut GpuBackend,
    opts: &CheckOptions,
) -> Option<String> {
    let report: CheckReport = check(cands, g, &mut reference(), opts)
        .unwrap_or_else(|e| panic!("{name}: check could not run: {e}"));
    say(&format!("===== {name}\n{report}"));
    if report.passed() {
        None
    } else {
        let failed: Vec<String> = report
            .failed_verdicts()
            .iter()
            .map(|v| v.to_string())
            .collect();
        Some(format!("{name}:\n    {}", failed.join("\n    ")))
    }
}

fn random_sets(seed: u64, margin_sigmas: f64, test: &str) {
    let Some(mut g) = gpu(test) else { return };
    let table = RangeTable::load(&root().join("tests/data/parameter_ranges.toml"))
        .unwrap_or_else(|e| panic!("{e}"));
    let n = env_usize("VIBROSWEEP_CHECK_RANDOM_N", 2000);
    let opts = CheckOptions {
        sample: n,
        seed,
        margin_sigmas,
        ensemble: ensemble(),
        ..CheckOptions::default()
    };
    let mut failures = Vec::new();
    for kind in [
        MachineKind::Kinematic,
        MachineKind::OneMass,
        MachineKind::TwoMass,
    ] {
        let cands = random_candidates(&table, kind, n, seed).unwrap_or_else(|e| panic!("{e}"));
        let name = format!("random {kind:?}, {n} instances, seed {seed}");
        failures.extend(run_set(&name, &cands, &mut g, &opts));
    }
    assert!(
        failures.is_empty(),
        "{test} (seed {seed}; replay with VIBROSWEEP_CHECK_SEED={seed}):\n  {}",
        failures.join("\n  ")
    );
}

#[test]
fn gpu_matches_the_reference_on_every_bundled_sweep() {
    let Some(mut g) = gpu("gpu_matches_the_reference_on_every_bundled_sweep") else {
        return;
    };
    let n = env_usize("VIBROSWEEP_CHECK_SWEEP_N", 256);
    let mut paths: Vec<PathBuf> = std::fs::read_dir(root().join("sweeps"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    paths.sort();
    assert!(!paths.is_empty());
    let mut failures = Vec::new();
    for path in paths {
        let sweep = Sweep::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let opts = CheckOptions {
            sample: n,
            seed: FIXED_SEED,
            ensemble: ensemble(),
            ..CheckOptions::default()
        };
        let cands = sample_sweep(&sweep, n, FIXED_SEED).unwrap_or_else(|e| panic!("{e}"));
        let name = format!(
            "{} ({} of {})",
            path.display(),
            cands.len(),
            sweep.instance_count()
        );
        failures.extend(run_set(&name, &cands, &mut g, &opts));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n  "));
}

#[test]
fn gpu_matches_the_reference_on_random_instances_fixed_seed() {
    random_sets(
        FIXED_SEED,
        0.0,
        "gpu_matches_the_reference_on_random_instances_fixed_seed",
    );
}

#[test]
fn gpu_matches_the_reference_on_random_instances_changing_seed() {
    let seed = match std::env::var("VIBROSWEEP_CHECK_SEED") {
        Ok(v) => v
            .parse()
            .unwrap_or_else(|_| panic!("VIBROSWEEP_CHECK_SEED={v}: not a u64")),
        Err(_) => std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(1),
    };
    say(&format!(
        "gpu_matches_the_reference_on_random_instances_changing_seed: seed {seed} \
         (replay with VIBROSWEEP_CHECK_SEED={seed})"
    ));
    random_sets(
        seed,
        3.0,
        "gpu_matches_the_reference_on_random_instances_changing_seed",
    );
}
