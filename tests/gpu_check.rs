//! The acceptance run of the GPU integrator against the f64 reference: `check` on a sample of
//! every bundled sweep, and on random instances of every machine kind over the committed table
//! `tests/data/parameter_ranges.toml`, with a fixed seed (the required rates) and with a seed
//! that changes every run and is printed (the rates less the 3-sigma binomial margin).
//!
//! Its own command (`cargo test --test gpu_check`, 20-30 minutes on
//! 2 cores, nearly all of it the reference's ensembles); `cargo test` runs a smaller `check`
//! (tests/gpu.rs). Without an adapter these tests show as ignored; under CI (`CI` truthy) or
//! with `VIBROSWEEP_REQUIRE_GPU` truthy they fail instead. Sizes (environment variables,
//! defaults): `VIBROSWEEP_CHECK_RANDOM_N` instances per machine kind (2000),
//! `VIBROSWEEP_CHECK_SWEEP_N` instances per bundled sweep (256); `VIBROSWEEP_CHECK_SEED`
//! replays a changing-seed run; `VIBROSWEEP_CHECK_ENSEMBLE` sets the ensemble (default
//! `CheckOptions`'s, 24). Cost: the reference runs 24 members per instance (about 2.5e4 steps
//! each over the table), so 2000 per kind is 1.2e9 reference steps per kind and seed.

mod common;

use std::path::PathBuf;

use common::{check_set, env_usize, root, say, FIXED_SEED};
use vibrosweep::check::{random_candidates, sample_sweep, CheckOptions, RangeTable};
use vibrosweep::gpu::GpuBackend;
use vibrosweep::model::MachineKind;
use vibrosweep::sweep::Sweep;

/// The GPU backend (the harness ignores these tests where none is found and none required).
fn gpu(test: &str) -> GpuBackend {
    GpuBackend::new(None).unwrap_or_else(|e| {
        panic!(
            "{test}: no GPU adapter ({e}): install a Vulkan driver (lavapipe: mesa-vulkan-drivers)"
        )
    })
}

/// Reference runs per instance (`VIBROSWEEP_CHECK_ENSEMBLE`, default `CheckOptions`'s).
fn ensemble() -> usize {
    env_usize(
        "VIBROSWEEP_CHECK_ENSEMBLE",
        CheckOptions::default().ensemble,
    )
}

fn random_sets(seed: u64, margin_sigmas: f64, test: &str) {
    let mut g = gpu(test);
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
        failures.extend(check_set(&name, &cands, &mut g, &opts));
    }
    assert!(
        failures.is_empty(),
        "{test} (seed {seed}; replay with VIBROSWEEP_CHECK_SEED={seed}):\n  {}",
        failures.join("\n  ")
    );
}

fn gpu_matches_the_reference_on_every_bundled_sweep() {
    let mut g = gpu("gpu_matches_the_reference_on_every_bundled_sweep");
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
        failures.extend(check_set(&name, &cands, &mut g, &opts));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n  "));
}

fn gpu_matches_the_reference_on_random_instances_fixed_seed() {
    random_sets(
        FIXED_SEED,
        0.0,
        "gpu_matches_the_reference_on_random_instances_fixed_seed",
    );
}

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

fn main() {
    let mut t = common::Trials::new();
    t.gpu(
        "gpu_matches_the_reference_on_every_bundled_sweep",
        gpu_matches_the_reference_on_every_bundled_sweep,
    );
    t.gpu(
        "gpu_matches_the_reference_on_random_instances_fixed_seed",
        gpu_matches_the_reference_on_random_instances_fixed_seed,
    );
    t.gpu(
        "gpu_matches_the_reference_on_random_instances_changing_seed",
        gpu_matches_the_reference_on_random_instances_changing_seed,
    );
    t.run()
}
