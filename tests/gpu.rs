//! The GPU backend: shaders validated by naga and laid out like the Rust structs (no GPU
//! needed); GPU (f32) against the CPU reference (f64) on small sweeps of every option;
//! determinism; chunked == unchunked.
//!
//! Without an adapter a GPU test fails when `CI=true` or `VIBROSWEEP_REQUIRE_GPU=1` and
//! otherwise prints `skipped: no GPU adapter` and returns.

use std::path::Path;
use std::sync::Mutex;

use vibrosweep::backend::Backend;
use vibrosweep::gpu::layout::field_offsets;
use vibrosweep::gpu::shaders::{Variant, SHADERS, WORKGROUP_SIZE};
use vibrosweep::gpu::GpuBackend;
use vibrosweep::metrics::{Metrics, Regime};
use vibrosweep::model::Instance;
use vibrosweep::sweep::{Sweep, Timing};

// ---------------------------------------------------------------- naga, no GPU needed

fn parse(v: &Variant) -> (naga::Module, String) {
    let src = v.source();
    let file = format!("shaders/{}", SHADERS[0].file);
    let module = naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| {
        panic!(
            "{} ({}):\n{}",
            file,
            v.label(),
            e.emit_to_string_with_path(&src, &file)
        )
    });
    let mut val = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    );
    if let Err(e) = val.validate(&module) {
        panic!(
            "{} ({}):\n{}",
            file,
            v.label(),
            e.emit_to_string_with_path(&src, &file)
        );
    }
    (module, src)
}

#[test]
fn every_shader_variant_validates_with_the_right_entry_point() {
    assert_eq!(
        SHADERS.len(),
        1,
        "one integrator shader; add new ones to this test"
    );
    for v in Variant::coverage() {
        let (module, _) = parse(&v);
        let ep = module
            .entry_points
            .iter()
            .find(|e| e.name == SHADERS[0].entry)
            .unwrap_or_else(|| panic!("{}: no entry point {}", SHADERS[0].file, SHADERS[0].entry));
        assert_eq!(ep.stage, naga::ShaderStage::Compute);
        assert_eq!(ep.workgroup_size, [WORKGROUP_SIZE, 1, 1], "{}", v.label());
    }
}

#[test]
fn host_structs_match_the_wgsl_layout() {
    let v = Variant::coverage()[0];
    let (module, _) = parse(&v);
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).expect("layout");
    for (name, size, fields) in field_offsets() {
        let (h, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("WGSL struct {name} missing"));
        let naga::TypeInner::Struct { members, span } = &ty.inner else {
            panic!("{name} is not a struct")
        };
        assert_eq!(
            *span as usize, size,
            "{name}: WGSL size {span} vs Rust {size}"
        );
        assert_eq!(layouter[h].size as usize, size, "{name}: layouter size");
        assert_eq!(members.len(), fields.len(), "{name}: member count");
        for (m, (fname, off)) in members.iter().zip(&fields) {
            assert_eq!(m.name.as_deref(), Some(*fname), "{name}: member order");
            assert_eq!(
                m.offset as usize, *off,
                "{name}.{fname}: WGSL offset {} vs Rust {off}",
                m.offset
            );
        }
    }
}

// ---------------------------------------------------------------- helpers

/// One backend per test binary (lavapipe is slow to start; tests share it in turn).
static GPU: Mutex<Option<Option<GpuBackend>>> = Mutex::new(None);

fn require_gpu() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
        || std::env::var("VIBROSWEEP_REQUIRE_GPU").is_ok_and(|v| v == "1")
}

/// Run `f` with the shared backend, or skip (or fail under CI) without an adapter.
fn with_gpu(test: &str, f: impl FnOnce(&mut GpuBackend)) {
    let mut g = GPU.lock().unwrap_or_else(|e| e.into_inner());
    if g.is_none() {
        *g = Some(match GpuBackend::new(None) {
            Ok(b) => Some(b),
            Err(e) => {
                eprintln!("GPU backend unavailable: {e}");
                None
            }
        });
    }
    match g.as_mut().unwrap() {
        Some(b) => {
            b.set_max_chunk(usize::MAX);
            f(b)
        }
        None => {
            assert!(
                !require_gpu(),
                "{test}: no GPU adapter, and CI=true or VIBROSWEEP_REQUIRE_GPU=1"
            );
            println!("{test}: skipped: no GPU adapter");
        }
    }
}

fn sweep(text: &str) -> Sweep {
    Sweep::from_toml(text, Path::new("gpu-test.toml")).unwrap_or_else(|e| panic!("{e}"))
}

fn batch(s: &Sweep) -> Vec<(Instance, Timing)> {
    (0..s.instance_count())
        .map(|i| s.instance(i).unwrap_or_else(|e| panic!("{e}")))
        .collect()
}

fn cpu(b: &[(Instance, Timing)]) -> Vec<Metrics> {
    vibrosweep::backend::CpuBackend::new(None)
        .unwrap()
        .run_batch(b)
        .unwrap()
}

/// Compare GPU and CPU rows: speed within max(2 %, 0.5 mm/s), amplitudes within 1 %,
/// regime, period and flags equal; rows the reference finds aperiodic (chaotic) are skipped.
fn compare(s: &Sweep, gpu: &[Metrics], cpu: &[Metrics], check_period: bool) {
    let mut bad = Vec::new();
    let mut robust = 0;
    for (i, (g, c)) in gpu.iter().zip(cpu).enumerate() {
        if c.regime == Some(Regime::Aperiodic) {
            // Chaotic hopping: f32 and f64 trajectories part ways; that is the statistical
            // `check`'s business, not a point-by-point one.
            continue;
        }
        robust += 1;
        let at = format!("instance {i} ({})", s.point(i as u64));
        let mut why = Vec::new();
        let close = |a: f64, b: f64, rel: f64, abs: f64| {
            (a.is_nan() && b.is_nan()) || (a - b).abs() <= abs.max(rel * b.abs())
        };
        if !close(g.transport_speed, c.transport_speed, 0.02, 5e-4) {
            why.push(format!(
                "transport_speed gpu {:.6e} cpu {:.6e}",
                g.transport_speed, c.transport_speed
            ));
        }
        for (n, a, b) in [
            ("amp_x", g.amp_x, c.amp_x),
            ("amp_y", g.amp_y, c.amp_y),
            ("amp_s", g.amp_s, c.amp_s),
        ] {
            if !close(a, b, 0.01, 1e-12) {
                why.push(format!("{n} gpu {a:.6e} cpu {b:.6e}"));
            }
        }
        if g.regime != c.regime {
            why.push(format!("regime gpu {:?} cpu {:?}", g.regime, c.regime));
        }
        if check_period && g.period != c.period {
            why.push(format!("period gpu {} cpu {}", g.period, c.period));
        }
        if (g.gap_closed, g.nonfinite, g.painleve, g.unresolved_contact)
            != (c.gap_closed, c.nonfinite, c.painleve, c.unresolved_contact)
        {
            why.push(format!(
                "flags gpu {:?} cpu {:?}",
                (g.gap_closed, g.nonfinite, g.painleve),
                (c.gap_closed, c.nonfinite, c.painleve)
            ));
        }
        if !why.is_empty() {
            bad.push(format!("{at}: {}", why.join("; ")));
        }
    }
    assert!(robust > 0, "no robust (non-chaotic) row to compare");
    assert!(
        bad.is_empty(),
        "{} of {robust} robust rows disagree:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

/// Print a side-by-side of the main metrics (visible with --nocapture).
fn show(s: &Sweep, gpu: &[Metrics], cpu: &[Metrics]) {
    for (i, (g, c)) in gpu.iter().zip(cpu).enumerate() {
        println!(
            "{i:3} {:50} v {:+.5e} {:+.5e} ax {:.5e} {:.5e} ay {:.5e} {:.5e} fl {:.4} {:.4} sl {:.4} {:.4} p {} {} imp {:.3} {:.3} res {:.1e} {:.1e}",
            s.point(i as u64),
            g.transport_speed, c.transport_speed, g.amp_x, c.amp_x, g.amp_y, c.amp_y,
            g.flight, c.flight, g.slide, c.slide, g.period, c.period,
            g.impacts_per_cycle, c.impacts_per_cycle, g.energy_residual, c.energy_residual
        );
    }
}

// ---------------------------------------------------------------- kinematic tray

const KIN_LUMP: &str = r#"
[run]
settle_time = 0.25
measure_time = 0.25
dt = 2.0e-5
[machine]
kind = "kinematic"
vibration_angle = 30.0
[drive]
frequency = 50.0
[material]
mass = 1.0
layers = 1
contact = "compliant"
stiffness = 39478417.60435743
damping_ratio = 0.2155
[material.friction]
static = 0.6
sliding = 0.5
[[axis]]
key = "drive.frequency"
values = [10.0, 25.0, 50.0, 100.0]
[[axis]]
key = "machine.amplitude"
values = [0.1e-3, 0.5e-3, 1.5e-3]
"#;

#[test]
fn kinematic_compliant_lump_matches_the_reference() {
    with_gpu("kinematic_compliant_lump_matches_the_reference", |gpu| {
        let s = sweep(KIN_LUMP);
        let b = batch(&s);
        let g = gpu.run_batch(&b).unwrap();
        let c = cpu(&b);
        show(&s, &g, &c);
        compare(&s, &g, &c, true);
    });
}
