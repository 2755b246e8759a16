//! The GPU backend: shaders validated by naga and laid out like the Rust structs (no GPU
//! needed); GPU (f32) against the CPU reference (f64) on small sweeps of every option;
//! determinism; chunked == unchunked; `check` on a sample of every bundled sweep and machine
//! kind; `--backend gpu` through the binary.
//!
//! Without an adapter the GPU tests show as ignored (tests/gpu_main.rs); under CI (`CI`
//! truthy) or with `VIBROSWEEP_REQUIRE_GPU` truthy they run and fail instead.

use std::path::Path;

use crate::common::{batch, cpu, require_gpu, sweep};

use vibrosweep::backend::Backend;
use vibrosweep::gpu::layout::{field_offsets, SKIP_FLIGHT, SKIP_PRESSED, SKIP_STAGES};
use vibrosweep::gpu::shaders::{Variant, SHADERS, WORKGROUP_SIZE};
use vibrosweep::gpu::GpuBackend;
use vibrosweep::metrics::{Direction, Metrics, Regime};
use vibrosweep::model::Instance;
use vibrosweep::sweep::{Sweep, Timing};

/// The backend's default: every kind of skipping on.
const ALL_SKIPS: u32 = SKIP_FLIGHT | SKIP_PRESSED | SKIP_STAGES;

// ---------------------------------------------------------------- naga, no GPU needed

fn parse(v: &Variant) -> (naga::Module, String) {
    // The header and the files joined as the backend joins them; an error names file:line.
    let joined = v.joined();
    let module = joined
        .module(&format!("{} ({})", SHADERS[0].name, v.label()))
        .unwrap_or_else(|e| panic!("{e}"));
    (module, joined.text)
}

pub fn every_shader_variant_validates_with_the_right_entry_point() {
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
            .unwrap_or_else(|| panic!("{}: no entry point {}", SHADERS[0].name, SHADERS[0].entry));
        assert_eq!(ep.stage, naga::ShaderStage::Compute);
        assert_eq!(ep.workgroup_size, [WORKGROUP_SIZE, 1, 1], "{}", v.label());
    }
}

pub fn host_structs_match_the_wgsl_layout() {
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

/// The yardstick kernel of benches/naive_kernel.rs validates, and its structs have the sizes
/// that bench's host side writes and reads (Run: 4 u32 + 4 f32; Lump: 8 f32).
pub fn the_naive_benchmark_kernel_validates() {
    let file = "benches/naive_rk4.wgsl";
    let src =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(file)).expect(file);
    let module = naga::front::wgsl::parse_str(&src)
        .unwrap_or_else(|e| panic!("{file}:\n{}", e.emit_to_string_with_path(&src, file)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{file}:\n{}", e.emit_to_string_with_path(&src, file)));
    assert!(module.entry_points.iter().any(|e| e.name == "integrate"));
    for (name, size) in [("Run", 32), ("Lump", 32)] {
        let (_, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("{file}: struct {name} missing"));
        let naga::TypeInner::Struct { span, .. } = ty.inner else {
            panic!("{name} is not a struct")
        };
        assert_eq!(span, size, "{file}: {name}");
    }
}

// ---------------------------------------------------------------- helpers

thread_local! {
    /// One backend per test thread (lavapipe is slow to start): the harness runs two tests at
    /// once on 2 cores, so two shader variants compile at a time.
    static GPU: std::cell::RefCell<Option<Option<GpuBackend>>> = const { std::cell::RefCell::new(None) };
}

/// Run `f` with this thread's backend (a failure without an adapter: the harness ignores GPU
/// tests where none is found and none is required).
pub(crate) fn with_gpu(test: &str, f: impl FnOnce(&mut GpuBackend)) {
    GPU.with_borrow_mut(|g| with_backend(test, g, f))
}

fn with_backend(test: &str, g: &mut Option<Option<GpuBackend>>, f: impl FnOnce(&mut GpuBackend)) {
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
            b.set_skip(ALL_SKIPS);
            b.set_step_budget(None);
            b.set_work_limit(None);
            b.set_cut_after(None);
            f(b)
        }
        None => panic!(
            "{test}: no GPU adapter{}: install a Vulkan driver (lavapipe: mesa-vulkan-drivers)",
            if require_gpu() {
                ", and CI or VIBROSWEEP_REQUIRE_GPU requires one"
            } else {
                ""
            }
        ),
    }
}

/// Compare GPU and CPU rows: speed within max(2 %, 0.5 mm/s), amplitudes within 1 %,
/// regime, period and flags equal; rows the reference finds aperiodic (chaotic) are skipped.
fn compare(s: &Sweep, gpu: &[Metrics], cpu: &[Metrics], check_period: bool) {
    let mut bad = Vec::new();
    let mut robust = 0;
    for (i, (g, c)) in gpu.iter().zip(cpu).enumerate() {
        if matches!(c.regime, Some(Regime::Aperiodic | Regime::Unsettled)) {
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

pub fn kinematic_compliant_lump_matches_the_reference() {
    with_gpu("kinematic_compliant_lump_matches_the_reference", |gpu| {
        let s = sweep(KIN_LUMP);
        let b = batch(&s);
        let g = gpu.run_batch(&b).unwrap();
        let c = cpu(&b);
        show(&s, &g, &c);
        compare(&s, &g, &c, true);
    });
}

/// Run a sweep on both backends, print and compare.
fn cross_check(name: &str, text: &str, check_period: bool) {
    with_gpu(name, |gpu| {
        let s = sweep(text);
        let b = batch(&s);
        let g = gpu.run_batch(&b).unwrap();
        let c = cpu(&b);
        println!("{name}:");
        show(&s, &g, &c);
        compare(&s, &g, &c, check_period);
    });
}

// ---------------------------------------------------------------- machines without material

const ONE_MASS_FORCE: &str = r#"
[run]
settle_time = 0.6
measure_time = 0.3
steps_per_cycle = 200
[machine]
kind = "one_mass"
vibration_angle = 30.0
mass = 1.0
[machine.x]
natural_frequency = 45.0
damping_ratio = 0.05
[machine.y]
natural_frequency = 50.0
damping_ratio = 0.05
[drive]
kind = "force"
force = 10.0
[[axis]]
key = "drive.frequency"
values = [20.0, 48.0, 80.0]
"#;

pub fn one_mass_force_drive_matches_the_reference() {
    cross_check(
        "one_mass_force_drive_matches_the_reference",
        ONE_MASS_FORCE,
        true,
    );
}

pub fn one_mass_bilinear_suspension_matches_the_reference() {
    let text = ONE_MASS_FORCE
        .replace(
            "[machine.y]\nnatural_frequency = 50.0",
            "[machine.y]\nnatural_frequency_pos = 50.0\nnatural_frequency_neg = 25.0",
        )
        .replace("values = [20.0, 48.0, 80.0]", "values = [16.6, 34.0, 60.0]");
    cross_check(
        "one_mass_bilinear_suspension_matches_the_reference",
        &text,
        true,
    );
}

const TWO_MASS: &str = r#"
[run]
settle_time = 0.6
measure_time = 0.3
steps_per_cycle = 400
[machine]
kind = "two_mass"
vibration_angle = 30.0
active_mass = 2.0
reactive_mass = 6.0
[machine.spring]
natural_frequency = 55.0
damping_ratio = 0.05
[machine.active_suspension]
stiffness = 1000.0
damping = 2.0
[machine.reactive_suspension]
stiffness = 1000.0
damping = 2.0
[drive]
kind = "force"
force = 50.0
[[axis]]
key = "drive.frequency"
values = [30.0, 50.0]
"#;

pub fn two_mass_matches_the_reference() {
    cross_check("two_mass_matches_the_reference", TWO_MASS, true);
}

const ELECTROMAGNET: &str = r#"
[run]
settle_time = 0.6
measure_time = 0.3
steps_per_cycle = 400
[machine]
kind = "one_mass"
vibration_angle = 90.0
mass = 1.0
[machine.x]
natural_frequency = 110.0
damping_ratio = 0.05
[machine.y]
natural_frequency = 110.0
damping_ratio = 0.05
[drive]
kind = "electromagnetic"
supply = "ac"
frequency = 100.0
voltage = 20.0
turns = 200.0
resistance = 2.0
pole_area = 1.0e-3
gap = 2.0e-3
[[axis]]
key = "drive.voltage"
values = [10.0, 20.0]
"#;

pub fn electromagnet_ac_and_half_wave_match_the_reference() {
    cross_check("electromagnet_ac", ELECTROMAGNET, true);
    let hw = ELECTROMAGNET.replace(
        "supply = \"ac\"\nfrequency = 100.0",
        "supply = \"half_wave\"\nfrequency = 50.0",
    );
    cross_check("electromagnet_half_wave", &hw, true);
    with_gpu("electromagnet_power", |gpu| {
        let s = sweep(ELECTROMAGNET);
        let b = batch(&s);
        let (g, c) = (gpu.run_batch(&b).unwrap(), cpu(&b));
        for (i, (g, c)) in g.iter().zip(&c).enumerate() {
            for (n, a, r) in [
                ("electrical_power", g.electrical_power, c.electrical_power),
                ("copper_loss", g.copper_loss, c.copper_loss),
                ("drive_power", g.drive_power, c.drive_power),
            ] {
                assert!(
                    (a - r).abs() <= 0.02 * r.abs(),
                    "instance {i}: {n} gpu {a} cpu {r}"
                );
            }
        }
    });
}

pub fn armature_strike_stops_the_instance_and_flags_it() {
    // A 0.3 mm gap at resonance: the armature hits the core.
    let text = ELECTROMAGNET
        .replace("gap = 2.0e-3", "gap = 0.3e-3")
        .replace("values = [10.0, 20.0]", "values = [40.0]");
    let b = batch(&sweep(&text));
    let c = cpu(&b);
    assert!(c[0].gap_closed, "the reference must close the gap here");
    cross_check("armature_strike", &text, true);
    // Both say `stopped`, and when, within a few steps (the GPU's clock stays at the start of
    // the step that found the gap closed).
    with_gpu("armature_strike_stops_the_instance_and_flags_it", |gpu| {
        let g = gpu.run_batch(&b).unwrap();
        for m in [&g[0], &c[0]] {
            assert_eq!(m.regime, Some(Regime::Stopped));
        }
        let dt = b[0].1.dt;
        assert!(
            (g[0].stop_time - c[0].stop_time).abs() <= 3.0 * dt,
            "stop_time {} (GPU) against {} (reference), step {dt}",
            g[0].stop_time,
            c[0].stop_time
        );
    });
}

// ---------------------------------------------------------------- rigid and compliant lumps

fn vertical(contact: &str, throws: &str) -> String {
    format!(
        r#"
[run]
settle_cycles = 20
measure_cycles = 20
steps_per_cycle = 400
[machine]
kind = "kinematic"
vibration_angle = 90.0
[drive]
frequency = 50.0
[material]
mass = 1.0
{contact}
[material.friction]
static = 0.5
sliding = 0.4
[[axis]]
key = "machine.throw_number"
values = {throws}
"#
    )
}

pub fn lift_off_onset_matches_the_reference() {
    for contact in [
        "contact = \"rigid\"\nrestitution = 0.0",
        "contact = \"compliant\"\nstiffness = 1.0e7\ndamping_ratio = 0.5",
    ] {
        let text = vertical(contact, "[0.98, 1.02, 1.5]");
        cross_check("lift_off_onset", &text, true);
        with_gpu("lift_off_onset", |gpu| {
            let g = gpu.run_batch(&batch(&sweep(&text))).unwrap();
            assert_eq!(
                g[0].flight, 0.0,
                "{contact}: flight below throw 1: {:?}",
                g[0]
            );
            assert!(
                g[1].flight > 0.01,
                "{contact}: no flight above throw 1: {:?}",
                g[1]
            );
        });
    }
}

const RIGID_INCLINED: &str = r#"
[run]
settle_cycles = 20
measure_cycles = 20
steps_per_cycle = 400
[machine]
kind = "kinematic"
vibration_angle = 20.0
[drive]
frequency = 50.0
[tray]
inclination = 3.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.0
[material.friction]
static = 0.5
sliding = 0.4
[[axis]]
key = "machine.amplitude"
values = [0.05e-3, 0.2e-3, 0.4e-3, 1.0e-3]
"#;

pub fn rigid_lump_stick_slide_hop_matches_the_reference() {
    cross_check("rigid_lump_stick_slide_hop", RIGID_INCLINED, true);
}

pub fn rigid_lump_with_restitution_matches_the_reference() {
    // 0.4 mm included: a bouncing lump whose rebounds land within a step (transport
    // 0.0128456 m/s on both backends).
    let text = RIGID_INCLINED.replace("restitution = 0.0", "restitution = 0.5");
    cross_check("rigid_lump_with_restitution", &text, false);
}

pub fn dropped_lump_chatter_settles() {
    // A lump dropped from 3 mm with e = 0.5 on a still tray: fall time sqrt(2h/g), then a
    // chatter of total duration 2 e v / ((1 - e) g) with v = sqrt(2 g h), then rest; both
    // backends against that.
    let text = &crate::common::drop_on_still_tray(0.0, 0.3, 0.5, 0.003);
    with_gpu("dropped_lump_chatter_settles", |gpu| {
        let s = sweep(text);
        let b = batch(&s);
        let (h, e, gr) = (0.003f64, 0.5f64, 9.81f64);
        let v = (2.0 * gr * h).sqrt();
        let expect = ((2.0 * h / gr).sqrt() + 2.0 * e * v / ((1.0 - e) * gr)) / 0.3;
        for (side, g) in [
            ("gpu", &gpu.run_batch(&b).unwrap()[0]),
            ("cpu", &cpu(&b)[0]),
        ] {
            assert!(
                (g.flight - expect).abs() < 0.01,
                "{side}: flight {} vs analytic {expect}",
                g.flight
            );
            assert!(
                (g.max_flight_height - h).abs() < 1e-7,
                "{side}: height {}",
                g.max_flight_height
            );
            assert!(g.stick > 0.7, "{side}: the lump must come to rest: {g:?}");
        }
    });
}

pub fn one_mass_with_rigid_lump_and_impulse_matches_the_reference() {
    let text = r#"
[run]
settle_time = 0.5
measure_time = 0.3
steps_per_cycle = 400
[machine]
kind = "one_mass"
vibration_angle = 30.0
mass = 1.0
[machine.x]
natural_frequency = 55.0
damping_ratio = 0.05
[machine.y]
natural_frequency = 55.0
damping_ratio = 0.05
[drive]
kind = "force"
frequency = 50.0
force = 5.0
[impulse]
impulse = 0.01
cycle = 5
phase = 90.0
[material]
mass = 0.25
contact = "rigid"
restitution = 0.0
[material.friction]
static = 0.5
sliding = 0.4
[[axis]]
key = "drive.force"
values = [1.0, 5.0]
"#;
    cross_check("one_mass_rigid_impulse", text, true);
}

pub fn two_mass_with_compliant_lump_matches_the_reference() {
    let text = TWO_MASS.replace(
        "[drive]",
        "[material]\nmass = 0.5\ncontact = \"compliant\"\nstiffness = 1.0e7\ndamping_ratio = 0.3\n[material.friction]\nstatic = 0.5\nsliding = 0.4\n[drive]",
    ).replace("values = [30.0, 50.0]", "values = [30.0, 45.0]").replace("steps_per_cycle = 400", "steps_per_cycle = 800");
    cross_check("two_mass_compliant_lump", &text, true);
}

pub fn bulk_layers_with_drag_match_the_reference() {
    let text = r#"
[run]
settle_cycles = 20
measure_cycles = 20
steps_per_cycle = 400
[machine]
kind = "kinematic"
vibration_angle = 30.0
[drive]
frequency = 50.0
[material]
mass = 1.0
layers = 4
contact = "compliant"
stiffness = 4.0e6
damping_ratio = 0.5
drag = 0.05
[material.friction]
static = 0.5
sliding = 0.4
[[axis]]
key = "machine.amplitude"
values = [0.05e-3, 0.3e-3]
"#;
    cross_check("bulk_layers_with_drag", text, true);
}

pub fn bulk_of_many_layers_keeps_its_layers_apart() {
    // Five to eight layers thrown off a vertical tray: layer contacts close within the same
    // steps as other events. One missed that way let a layer fall through the one below it
    // (seen as an energy residual of -1); the balance must hold as it does on the reference.
    // (The hopping stack is chaotic: its flight fractions are `check`'s business, not this.)
    let text = r#"
[run]
settle_time = 0.5
measure_time = 0.3
steps_per_cycle = 400
step_check = "refine"
[machine]
kind = "kinematic"
vibration_angle = 90.0
amplitude = 1.5e-4
[drive]
frequency = 49.5
[material]
mass = 0.25
layers = 8
contact = "compliant"
stiffness = 2.0e6
restitution = 0.5
[material.friction]
static = 0.5
sliding = 0.4
[[axis]]
key = "material.layers"
values = [4, 5, 6, 7, 8]
"#;
    with_gpu("bulk_of_many_layers_keeps_its_layers_apart", |gpu| {
        let s = sweep(text);
        let b = batch(&s);
        let g = gpu.run_batch(&b).unwrap();
        let c = cpu(&b);
        show(&s, &g, &c);
        for (i, (g, c)) in g.iter().zip(&c).enumerate() {
            assert!(!g.nonfinite, "instance {i}: flagged nonfinite");
            assert!(
                g.energy_residual.abs() < 1e-3,
                "instance {i}: energy residual {} (reference {})",
                g.energy_residual,
                c.energy_residual
            );
        }
    });
}

pub fn bulk_on_a_vertical_machine_never_slides() {
    // A vertical one_mass machine under bulk (the paper's Figs 14-15): nothing pushes the
    // material along the tray (F_t* = 0), so it never slides and the tray never moves in x.
    // A bottom layer closing its contact at N_1 = 0, rounded slightly below zero in f32, once
    // broke away (|F_t*| <= f_k N_1 failed), slid for a few steps and shook the tray at 1e-4 of A.
    let text = r#"
[run]
settle_time = 1.0
measure_time = 0.5
steps_per_cycle = 400
step_check = "refine"
[machine]
kind = "one_mass"
vibration_angle = 90.0
mass = 1.0
[machine.x]
natural_frequency = 50.0
damping_ratio = 0.03
[machine.y]
natural_frequency = 50.0
damping_ratio = 0.03
[drive]
kind = "force"
frequency = 41.0
force = 4.0
[material]
mass = 0.25
layers = 8
contact = "compliant"
stiffness = 2.0e6
restitution = 0.5
[material.friction]
static = 0.5
sliding = 0.5
[[axis]]
key = "material.layers"
values = [2, 8]
[[axis]]
key = "drive.frequency"
values = [40.25, 41.0, 41.25]
"#;
    with_gpu("bulk_on_a_vertical_machine_never_slides", |gpu| {
        let s = sweep(text);
        let b = batch(&s);
        let g = gpu.run_batch(&b).unwrap();
        let c = cpu(&b);
        show(&s, &g, &c);
        for (i, (g, c)) in g.iter().zip(&c).enumerate() {
            assert!(g.stick > 0.0, "instance {i}: never stuck: {}", g.stick);
            for (side, m) in [("gpu", g), ("reference", c)] {
                assert_eq!(m.slide, 0.0, "instance {i}, {side}: slides");
                assert_eq!(m.amp_x, 0.0, "instance {i}, {side}: the tray moves in x");
                assert_eq!(m.transport_speed, 0.0, "instance {i}, {side}: transport");
            }
        }
    });
}

pub fn lift_off_and_stick_slip_on_their_boundaries_finish() {
    // Two instances of bench.toml that once came back flagged nonfinite: a lump thrown so hard
    // that its contact function sat within rounding of zero at lift-off (the contact phases
    // fired each other without end), and a stick/slip pair on its boundary doing the same.
    let bench =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/sweeps/bench.toml")).unwrap();
    let head = &bench[..bench.find("[[axis]]").unwrap()];
    let text = format!(
        r#"{head}
[[axis]]
zip = [
  {{ key = "material.friction.sliding", values = [0.2, 0.6] }},
  {{ key = "material.friction.static", values = [0.24, 0.72] }},
  {{ key = "drive.frequency", values = [28.0, 28.0] }},
  {{ key = "machine.amplitude", values = [0.002806666666666667, 0.0010666666666666667] }},
  {{ key = "machine.vibration_angle", values = [52.857142857142854, 24.285714285714285] }},
]
"#
    );
    with_gpu(
        "lift_off_and_stick_slip_on_their_boundaries_finish",
        |gpu| {
            let s = sweep(&text);
            let b = batch(&s);
            let g = gpu.run_batch(&b).unwrap();
            let c = cpu(&b);
            show(&s, &g, &c);
            for (i, (g, c)) in g.iter().zip(&c).enumerate() {
                assert!(
                    !g.nonfinite && !c.nonfinite,
                    "instance {i}: flagged nonfinite"
                );
                assert!(
                    (g.transport_speed - c.transport_speed).abs() <= 0.02 * c.transport_speed.abs(),
                    "instance {i}: speed {} vs {}",
                    g.transport_speed,
                    c.transport_speed
                );
            }
        },
    );
}

pub fn grazing_rigid_touchdown_rests_or_flies_on() {
    // Instances of scripts/ten_million.sh (rigid lump, e = 0.3, 50 steps per cycle) that once
    // never finished: a rebound too small to leave its step landed again at once with no
    // approach speed, over and over, without the clock moving on.
    let text = r#"
[run]
settle_cycles = 2
measure_cycles = 2
steps_per_cycle = 50
[machine]
kind = "kinematic"
vibration_angle = 30.0
amplitude = 1.0e-3
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.3
[material.friction]
static = 0.5
sliding = 0.4
[[axis]]
zip = [
  { key = "drive.frequency", values = [30.90909090909091, 30.90909090909091, 30.90909090909091] },
  { key = "machine.amplitude", values = [0.0024434343434343434, 0.0024434343434343434, 0.0024434343434343434] },
  { key = "machine.vibration_angle", values = [58.33333333333333, 58.33333333333333, 58.33333333333333] },
  { key = "material.friction.sliding", values = [0.25, 0.3500000000000001, 0.4] },
  { key = "material.friction.static", values = [0.3, 0.42000000000000004, 0.48] }
]
"#;
    with_gpu("grazing_rigid_touchdown_rests_or_flies_on", |gpu| {
        let s = sweep(text);
        let b = batch(&s);
        let g = gpu.run_batch(&b).unwrap();
        let c = cpu(&b);
        show(&s, &g, &c);
        for (i, (g, c)) in g.iter().zip(&c).enumerate() {
            assert!(!g.nonfinite, "instance {i}: did not finish");
            assert!(
                (g.transport_speed - c.transport_speed).abs() <= 0.02 * c.transport_speed.abs(),
                "instance {i}: speed {} vs {}",
                g.transport_speed,
                c.transport_speed
            );
        }
    });
}

pub fn runs_are_deterministic_and_chunking_does_not_change_rows() {
    with_gpu(
        "runs_are_deterministic_and_chunking_does_not_change_rows",
        |gpu| {
            let s = sweep(&RIGID_INCLINED.replace("restitution = 0.0", "restitution = 0.3"));
            let b = batch(&s);
            // Every cell exactly: reals by their bits, categories by their text.
            let bits = |rows: &[Metrics]| -> Vec<Vec<String>> {
                rows.iter()
                    .map(|m| {
                        m.cells()
                            .iter()
                            .map(|c| match c {
                                vibrosweep::metrics::Cell::Real(v) => {
                                    format!("{:016x}", v.to_bits())
                                }
                                other => format!("{other:?}"),
                            })
                            .collect()
                    })
                    .collect()
            };
            let a = bits(&gpu.run_batch(&b).unwrap());
            let again = bits(&gpu.run_batch(&b).unwrap());
            assert_eq!(a, again, "two runs on the same adapter differ");
            gpu.set_max_chunk(3);
            let chunked = bits(&gpu.run_batch(&b).unwrap());
            assert_eq!(
                a, chunked,
                "chunked (3 per dispatch) and unchunked rows differ"
            );
            // Many more submissions, each ending wherever its lanes are ready to plan.
            gpu.set_work_limit(Some(3_000));
            let short = bits(&gpu.run_batch(&b).unwrap());
            assert_eq!(a, short, "rows differ with shorter submissions");
            // A limit above the one Mesa 22.3's llvmpipe enforces (65,535 loop iterations),
            // on a run of 100,000 grid steps, every one stepped: that limiter cuts the
            // submission, and the chunk is rerun from its start at lower limits. Drivers
            // without a limiter (Mesa 25's llvmpipe, hardware) run it whole.
            let long = batch(&sweep(
                &RIGID_INCLINED.replace("measure_cycles = 20", "measure_cycles = 230"),
            ));
            gpu.set_skip(0);
            gpu.set_work_limit(None);
            let whole = bits(&gpu.run_batch(&long).unwrap());
            gpu.set_work_limit(Some(1_000_000));
            let cut = bits(&gpu.run_batch(&long).unwrap());
            assert_eq!(
                whole, cut,
                "rows differ with a work limit above the loop limiter's"
            );
            // The same cut on every driver: each invocation abandons its loops where it is
            // after 65,535 units of work, as that limiter does.
            gpu.set_work_limit(Some(1_000_000));
            gpu.set_cut_after(Some(65_535));
            let emulated = bits(&gpu.run_batch(&long).unwrap());
            gpu.set_cut_after(None);
            let lowered = gpu.work_limit();
            assert!(
                lowered.is_some_and(|l| l < 65_535),
                "the work limit was not lowered after a cut: {lowered:?}"
            );
            assert_eq!(
                whole, emulated,
                "rows differ after submissions cut as by a loop limiter"
            );
            gpu.set_skip(ALL_SKIPS);
            gpu.set_work_limit(None);
            // Submissions of a few hundred grid steps, on sweeps whose pieces skip grid points
            // (flights and pressed lumps, rigid and compliant): a piece never depends on
            // where a submission ends.
            for text in [RIGID_INCLINED, LONG_FLIGHTS] {
                let b = batch(&sweep(text));
                gpu.set_step_budget(None);
                let whole = bits(&gpu.run_batch(&b).unwrap());
                gpu.set_step_budget(Some(337));
                let split = bits(&gpu.run_batch(&b).unwrap());
                assert_eq!(whole, split, "rows differ with submissions of 337 steps");
            }
        },
    );
}

/// Rows and raw states of a batch run skipping the grid points `bits` allow, and skipping
/// only those `stepping` allows (0: stepping every one): (skipping rows, skipping states,
/// stepping rows, stepping states).
fn skip_and_step(
    gpu: &mut GpuBackend,
    b: &[(Instance, Timing)],
    bits: u32,
    stepping: u32,
) -> (
    Vec<Metrics>,
    Vec<vibrosweep::gpu::layout::GpuState>,
    Vec<Metrics>,
    Vec<vibrosweep::gpu::layout::GpuState>,
) {
    // Both with the unused stages skipped, as runs are (that has a test of its own).
    gpu.set_skip(bits | SKIP_STAGES);
    let skip = gpu.run_batch(b).unwrap();
    let skip_raw = gpu.run_raw(b).unwrap();
    gpu.set_skip(stepping | SKIP_STAGES);
    let every = gpu.run_batch(b).unwrap();
    let every_raw = gpu.run_raw(b).unwrap();
    gpu.set_skip(ALL_SKIPS);
    (skip, skip_raw, every, every_raw)
}

/// Assert |x - y| <= rel max(|x|, |y|) + abs for metric `what` of instance k.
fn assert_near(k: usize, what: &str, x: f64, y: f64, rel: f64, abs: f64) {
    assert!(
        (x - y).abs() <= rel * x.abs().max(y.abs()) + abs,
        "instance {k}: {what} {x:e} skipping, {y:e} stepping"
    );
}

/// Long flights over a kinematic tray (straight and elliptic vibration, inclined), of a
/// compliant and of a rigid lump with rebounds.
const LONG_FLIGHTS: &str = r#"
[run]
settle_cycles = 10
measure_cycles = 12
steps_per_cycle = 500
[machine]
kind = "kinematic"
vibration_angle = 30.0
phase_lead = 0.0
[drive]
frequency = 40.0
[tray]
inclination = 4.0
[material]
mass = 1.0
contact = "compliant"
stiffness = 4.0e6
damping_ratio = 0.2
[material.friction]
static = 0.5
sliding = 0.4
[[axis]]
key = "machine.throw_number"
values = [0.8, 1.5, 3.3, 6.0, 12.0]
[[axis]]
key = "machine.phase_lead"
values = [0.0, 35.0]
"#;

pub fn flights_skip_grid_points_without_changing_rows() {
    with_gpu("flights_skip_grid_points_without_changing_rows", |gpu| {
        let rigid = LONG_FLIGHTS
            .replace(
                "contact = \"compliant\"",
                "contact = \"rigid\"\nrestitution = 0.4",
            )
            .replace("stiffness = 4.0e6\ndamping_ratio = 0.2\n", "");
        for text in [LONG_FLIGHTS.to_string(), rigid] {
            let s = sweep(&text);
            let b = batch(&s);
            // Flights alone (a pressed lump's skipping has a test of its own).
            let (skip, skip_raw, every, every_raw) = skip_and_step(gpu, &b, SKIP_FLIGHT, 0);
            // Skipping happened where the lump flies, and only there.
            for (k, (a, e)) in skip_raw.iter().zip(&every_raw).enumerate() {
                let (fl, steps) = (every[k].flight, 22.0 * 500.0);
                assert!(
                    e.pieces as f64 >= steps,
                    "instance {k}: {} pieces stepping every grid point of {steps}",
                    e.pieces
                );
                if fl > 0.5 {
                    assert!(
                        (a.pieces as f64) < 0.5 * e.pieces as f64,
                        "instance {k} flies {fl:.2} of the time but took {} pieces of {}",
                        a.pieces,
                        e.pieces
                    );
                } else if fl == 0.0 {
                    assert_eq!(a.pieces, e.pieces, "instance {k} never flies");
                }
            }
            // The flight is in closed form from its lift-off state either way: the same rows,
            // but for sums of durations in another order and the samples between grid points.
            for (k, (a, e)) in skip.iter().zip(&every).enumerate() {
                let near = |x: f64, y: f64, rel: f64, abs: f64, what: &str| {
                    assert_near(k, what, x, y, rel, abs)
                };
                near(
                    a.transport_speed,
                    e.transport_speed,
                    1e-6,
                    1e-9,
                    "transport_speed",
                );
                near(a.flight, e.flight, 1e-5, 0.0, "flight");
                near(a.stick, e.stick, 1e-5, 1e-9, "stick");
                near(a.amp_x, e.amp_x, 1e-4, 0.0, "amp_x");
                near(a.amp_y, e.amp_y, 1e-4, 0.0, "amp_y");
                near(a.accel_number, e.accel_number, 1e-4, 0.0, "accel_number");
                near(
                    a.max_flight_height,
                    e.max_flight_height,
                    1e-4,
                    1e-9,
                    "max_flight_height",
                );
                near(a.drive_power, e.drive_power, 1e-5, 1e-9, "drive_power");
                assert_eq!(a.regime, e.regime, "instance {k}: regime");
                assert_eq!(a.period, e.period, "instance {k}: period");
                assert_eq!(
                    a.impacts_per_cycle, e.impacts_per_cycle,
                    "instance {k}: impacts"
                );
            }
        }
    });
}

/// A compliant lump that lifts off and lands every cycle (throw numbers just above 1, where
/// contact phases are long): the bench's contact, step and friction.
const LANDINGS: &str = r#"
[run]
settle_time = 0.25
measure_time = 0.25
dt = 2.0e-5
[machine]
kind = "kinematic"
vibration_angle = 20.0
[drive]
frequency = 60.0
[tray]
inclination = 0.0
[material]
mass = 1.0
contact = "compliant"
stiffness = 39478417.60435743
damping_ratio = 0.2155
[material.friction]
static = 0.72
sliding = 0.6
[[axis]]
key = "machine.throw_number"
values = [1.05, 1.2, 1.4]
[[axis]]
key = "machine.vibration_angle"
values = [15.0, 25.0]
"#;

pub fn landing_transients_skip_in_closed_form_without_changing_rows() {
    with_gpu(
        "landing_transients_skip_in_closed_form_without_changing_rows",
        |gpu| {
            let s = sweep(LANDINGS);
            let b = batch(&s);
            // Flights skip either way: only the pressed lump's skipping differs.
            let (skip, skip_raw, every, every_raw) =
                skip_and_step(gpu, &b, SKIP_FLIGHT | SKIP_PRESSED, SKIP_FLIGHT);
            for (k, (a, e)) in skip_raw.iter().zip(&every_raw).enumerate() {
                assert!(
                    every[k].flight > 0.05 && every[k].flight < 0.7,
                    "instance {k} lifts off"
                );
                // Skipping starts while the landing's transient still rings.
                assert!(
                    (a.pieces as f64) < 0.6 * e.pieces as f64,
                    "instance {k}: {} pieces skipping, {} stepping",
                    a.pieces,
                    e.pieces
                );
            }
            for (k, (a, e)) in skip.iter().zip(&every).enumerate() {
                let near = |x: f64, y: f64, rel: f64, abs: f64, what: &str| {
                    assert_near(k, what, x, y, rel, abs)
                };
                near(
                    a.transport_speed,
                    e.transport_speed,
                    1e-4,
                    1e-7,
                    "transport_speed",
                );
                near(a.flight, e.flight, 1e-4, 0.0, "flight");
                near(a.slide, e.slide, 1e-4, 1e-6, "slide");
                near(a.stick, e.stick, 1e-4, 1e-6, "stick");
                near(
                    a.peak_load_ratio,
                    e.peak_load_ratio,
                    1e-4,
                    0.0,
                    "peak_load_ratio",
                );
                near(
                    a.max_flight_height,
                    e.max_flight_height,
                    1e-4,
                    1e-12,
                    "max_flight_height",
                );
                let scale = 9.81 * e.transport_speed.abs().max(0.01);
                near(
                    a.drive_power,
                    e.drive_power,
                    1e-4,
                    1e-5 * scale,
                    "drive_power",
                );
                near(
                    a.friction_loss,
                    e.friction_loss,
                    1e-4,
                    1e-5 * scale,
                    "friction_loss",
                );
                near(
                    a.contact_loss,
                    e.contact_loss,
                    1e-4,
                    1e-5 * scale,
                    "contact_loss",
                );
                assert_eq!(a.regime, e.regime, "instance {k}: regime");
                assert_eq!(a.period, e.period, "instance {k}: period");
                assert_eq!(
                    a.impacts_per_cycle, e.impacts_per_cycle,
                    "instance {k}: impacts"
                );
            }
        },
    );
}

/// A compliant lump pressed on a kinematic tray (throw number < 1): sticking throughout, or
/// sticking and slipping, on a horizontal and an inclined tray, straight and elliptic (the test
/// runs a rigid lump too).
const PRESSED: &str = r#"
[run]
settle_cycles = 10
measure_cycles = 12
steps_per_cycle = 500
[machine]
kind = "kinematic"
vibration_angle = 20.0
phase_lead = 0.0
[drive]
frequency = 40.0
[tray]
inclination = 0.0
[material]
mass = 1.0
contact = "compliant"
stiffness = 4.0e6
damping_ratio = 0.2
[material.friction]
static = 0.5
sliding = 0.4
[[axis]]
key = "machine.throw_number"
values = [0.05, 0.15, 0.3]
[[axis]]
key = "machine.phase_lead"
values = [0.0, 35.0]
[[axis]]
key = "tray.inclination"
values = [0.0, 6.0]
"#;

pub fn a_pressed_lump_skips_grid_points_without_changing_rows() {
    with_gpu(
        "a_pressed_lump_skips_grid_points_without_changing_rows",
        |gpu| {
            let rigid = PRESSED.replace(
                "contact = \"compliant\"\nstiffness = 4.0e6\ndamping_ratio = 0.2",
                "contact = \"rigid\"\nrestitution = 0.0",
            );
            assert_ne!(rigid, PRESSED);
            for text in [PRESSED.to_string(), rigid] {
                let s = sweep(&text);
                let b = batch(&s);
                let (skip, skip_raw, every, every_raw) = skip_and_step(gpu, &b, SKIP_PRESSED, 0);
                let steps = 22.0 * 500.0;
                let mut sticking = 0;
                for (k, (a, e)) in skip_raw.iter().zip(&every_raw).enumerate() {
                    assert!(
                        e.pieces as f64 >= steps,
                        "instance {k}: {} pieces",
                        e.pieces
                    );
                    if every[k].stick > 0.999 {
                        sticking += 1;
                    }
                    if every[k].stick > 0.999 || every[k].slide > 0.9 {
                        // Stuck or sliding throughout: after the initial transient, a few pieces
                        // per cycle.
                        assert!(
                            (a.pieces as f64) < 0.1 * steps,
                            "instance {k} sticks or slides throughout but took {} pieces",
                            a.pieces
                        );
                    }
                }
                assert!(sticking >= 4, "only {sticking} instances stick throughout");
                assert!(
                    every.iter().filter(|m| m.slide > 0.9).count() >= 4,
                    "too few instances slide"
                );
                // The periodic response it is put on differs from the stepped state by less than
                // 1e-6 of its size: the rows agree to about that.
                for (k, (a, e)) in skip.iter().zip(&every).enumerate() {
                    let near = |x: f64, y: f64, rel: f64, abs: f64, what: &str| {
                        assert_near(k, what, x, y, rel, abs)
                    };
                    near(
                        a.transport_speed,
                        e.transport_speed,
                        1e-4,
                        1e-7,
                        "transport_speed",
                    );
                    near(a.stick, e.stick, 1e-4, 1e-6, "stick");
                    near(a.slide, e.slide, 1e-4, 1e-6, "slide");
                    near(a.amp_x, e.amp_x, 1e-4, 0.0, "amp_x");
                    near(a.amp_y, e.amp_y, 1e-4, 0.0, "amp_y");
                    near(
                        a.peak_load_ratio,
                        e.peak_load_ratio,
                        1e-4,
                        0.0,
                        "peak_load_ratio",
                    );
                    near(
                        a.max_flight_height,
                        e.max_flight_height,
                        1e-4,
                        1e-12,
                        "max_flight_height",
                    );
                    // The mean powers of a stuck lump are small remainders of instantaneous
                    // powers of the order m_t g v_tray, summed in f32 either way: compared on that
                    // scale.
                    let v_tray = 2.0 * std::f64::consts::PI * 40.0 * (e.amp_x + e.amp_y);
                    let scale = 1.0 * 9.81 * v_tray;
                    near(
                        a.contact_loss,
                        e.contact_loss,
                        1e-4,
                        1e-7 * scale,
                        "contact_loss",
                    );
                    near(
                        a.drive_power,
                        e.drive_power,
                        1e-4,
                        1e-7 * scale,
                        "drive_power",
                    );
                    near(
                        a.friction_loss,
                        e.friction_loss,
                        1e-4,
                        1e-7 * scale,
                        "friction_loss",
                    );
                    assert_eq!(a.regime, e.regime, "instance {k}: regime");
                    assert_eq!(a.period, e.period, "instance {k}: period");
                }
            }
        },
    );
}

/// A trial leaves out the RK4 stages it would discard (an evaluation at s0; over a kinematic
/// tray a flight or a pressed lump in closed form): rows and final states are bit for bit those
/// of running them, on flights of compliant and rigid lumps, pressed and sliding lumps, a
/// sample of the benchmark sweep (whose lanes fly, bounce, slide and stick), and machines with
/// dynamics (lump and bulk on one_mass, a two-mass electromagnet).
pub fn closed_form_trials_skip_their_stages_without_changing_rows() {
    with_gpu(
        "closed_form_trials_skip_their_stages_without_changing_rows",
        |gpu| {
            let rigid = LONG_FLIGHTS
                .replace(
                    "contact = \"compliant\"",
                    "contact = \"rigid\"\nrestitution = 0.4",
                )
                .replace("stiffness = 4.0e6\ndamping_ratio = 0.2\n", "");
            let bundled = |name: &str| {
                Sweep::load(
                    &Path::new(env!("CARGO_MANIFEST_DIR"))
                        .join("sweeps")
                        .join(name),
                )
                .unwrap_or_else(|e| panic!("{e}"))
            };
            let sets = [
                ("long flights, compliant", batch(&sweep(LONG_FLIGHTS))),
                ("long flights, rigid", batch(&sweep(&rigid))),
                ("rigid, inclined", batch(&sweep(RIGID_INCLINED))),
                (
                    "bench.toml, every 64th",
                    batch(&bundled("bench.toml"))
                        .into_iter()
                        .step_by(64)
                        .collect(),
                ),
                (
                    "one_mass.toml, every 8th",
                    batch(&bundled("one_mass.toml"))
                        .into_iter()
                        .step_by(8)
                        .collect(),
                ),
                (
                    "two_mass.toml, every 4th",
                    batch(&bundled("two_mass.toml"))
                        .into_iter()
                        .step_by(4)
                        .collect(),
                ),
            ];
            for (name, b) in &sets {
                gpu.set_skip(SKIP_FLIGHT | SKIP_PRESSED);
                let staged = gpu.run_batch(b).unwrap();
                let staged_raw = gpu.run_raw(b).unwrap();
                gpu.set_skip(ALL_SKIPS);
                let lean = gpu.run_batch(b).unwrap();
                let lean_raw = gpu.run_raw(b).unwrap();
                assert_eq!(staged.len(), lean.len());
                for (k, (a, e)) in lean.iter().zip(&staged).enumerate() {
                    assert_eq!(
                        format!("{:?}", a.cells()),
                        format!("{:?}", e.cells()),
                        "{name}, instance {k}: rows differ with the stages skipped"
                    );
                }
                for (k, (a, e)) in lean_raw.iter().zip(&staged_raw).enumerate() {
                    assert!(
                        bytemuck::bytes_of(a) == bytemuck::bytes_of(e),
                        "{name}, instance {k}: final states differ with the stages skipped"
                    );
                }
            }
        },
    );
}

// ---------------------------------------------------------------- the binary and `check`

/// `--backend gpu` and `adapters` through the binary.
pub fn gpu_backend_runs_from_the_command_line() {
    use crate::common::{bin, run_in, stderr, temp_with, SMALL};
    let o = bin().arg("adapters").output().unwrap();
    assert!(o.status.success() && !o.stdout.is_empty());
    let (dir, _) = temp_with("small.toml", SMALL);
    let o = run_in(
        dir.path(),
        &["run", "small.toml", "--backend", "gpu", "--out", "g.csv"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let meta = std::fs::read_to_string(dir.path().join("g.csv.meta.toml")).unwrap();
    assert!(meta.contains("backend = \"gpu\""), "{meta}");
    let rows = std::fs::read_to_string(dir.path().join("g.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(rows, 7);
    let bad = run_in(
        dir.path(),
        &[
            "run",
            "small.toml",
            "--backend",
            "gpu",
            "--adapter",
            "no-such-gpu",
            "--out",
            "h.csv",
        ],
    );
    assert_eq!(bad.status.code(), Some(1), "{}", stderr(&bad));
    assert!(stderr(&bad).contains("no-such-gpu"), "{}", stderr(&bad));
}

/// Instances per bundled sweep of the quick `check` (the acceptance run, tests/gpu_check.rs,
/// takes 256, and 2,000 random instances per machine kind over every option, which compile a
/// shader variant each: minutes on lavapipe; the cross-checks above run every option here).
const QUICK_SWEEP_N: usize = 16;
/// The quick check holds its small samples to the rates less the 3-sigma binomial margin (as
/// the acceptance run does a changing seed): an ideal backend lands outside the range of 24
/// members with probability 2/25, so 6 sensitive instances of 6 would fail one time in three.
const QUICK_MARGIN: f64 = 3.0;

/// `check` (the default ensemble, fixed seed) on a sample of every bundled sweep, so that
/// every option path of both backends runs in `cargo test`.
pub fn check_passes_on_a_sample_of_every_bundled_sweep() {
    use crate::common::{check_set, root, FIXED_SEED};
    use vibrosweep::check::{sample_sweep, CheckOptions};
    let mut paths: Vec<_> = std::fs::read_dir(root().join("sweeps"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    paths.sort();
    assert!(paths.len() >= 5, "bundled sweeps: {paths:?}");
    let opts = CheckOptions {
        sample: QUICK_SWEEP_N,
        seed: FIXED_SEED,
        margin_sigmas: QUICK_MARGIN,
        ..CheckOptions::default()
    };
    let mut failures = Vec::new();
    with_gpu("check_passes_on_a_sample_of_every_bundled_sweep", |g| {
        for path in &paths {
            let s = Sweep::load(path).unwrap_or_else(|e| panic!("{e}"));
            let cands = sample_sweep(&s, QUICK_SWEEP_N, FIXED_SEED).unwrap();
            let name = format!(
                "{} ({} of {})",
                path.display(),
                cands.len(),
                s.instance_count()
            );
            failures.extend(check_set(&name, &cands, g, &opts));
        }
    });
    assert!(failures.is_empty(), "{}", failures.join("\n  "));
}

// ---------------------------------------------------------------- rows you can trust

/// The GPU's energy-residual floor (f32): every resolved row of the bundled sweeps is below it
/// (measured: 1.3e-4 at most, on bench.toml's windows spent whole in flight).
pub const GPU_RESIDUAL_FLOOR: f64 = 1e-3;

/// Instances of a bundled sweep for the row tests: all of a small one, a fixed sample else.
fn rows_sample(name: &str, n: usize) -> Vec<(Instance, Timing)> {
    let s = crate::common::bundled(name);
    vibrosweep::check::sample_sweep(&s, n, 17)
        .unwrap()
        .into_iter()
        .map(|c| (c.instance, c.timing))
        .collect()
}

/// A period-p row's impacts_per_cycle times p is a whole number on both backends, on every
/// bundled sweep; and the two backends count the same on the period-1 rows where they agree
/// on the regime (MODEL.md section 4's rule does not depend on the step or the backend).
pub fn impacts_per_period_are_whole_on_both_backends() {
    with_gpu("impacts_per_period_are_whole_on_both_backends", |gpu| {
        for (name, n) in [
            ("kinematic", 92),
            ("default", 300),
            ("bench", 300),
            ("one_mass", 48),
            ("two_mass", 24),
        ] {
            let b = rows_sample(name, n);
            let g = gpu.run_batch(&b).unwrap();
            let c = cpu(&b);
            let mut periodic = 0;
            for (k, (g, c)) in g.iter().zip(&c).enumerate() {
                for (side, m) in [("gpu", g), ("cpu", c)] {
                    if m.period > 0 && m.impacts_per_cycle.is_finite() {
                        periodic += 1;
                        let per_period = m.impacts_per_cycle * m.period as f64;
                        assert!(
                            (per_period - per_period.round()).abs() < 1e-9,
                            "{name} sample {k} ({side}): period {} and {} impacts per cycle",
                            m.period,
                            m.impacts_per_cycle
                        );
                    }
                }
                if g.period == 1 && c.period == 1 && g.regime == c.regime {
                    assert_eq!(
                        g.impacts_per_cycle, c.impacts_per_cycle,
                        "{name} sample {k}: impacts per cycle on a period-1 orbit"
                    );
                }
            }
            if name != "two_mass" {
                assert!(periodic > 0, "{name}: no periodic row sampled");
            }
        }
    });
}

/// A rigid lump with restitution 0.5 on a kinematic tray that chatters every cycle (beta 30
/// deg, throw number 1.3, friction that never lets it slip, from rest): the backends cut the
/// chatter off at different speeds (the reference at 1e-6 cycles of chatter left, the GPU at
/// one step), and count the same impacts within one per cycle.
pub fn a_chattering_lump_counts_its_impacts_alike_on_both_backends() {
    let text = r#"
[run]
settle_cycles = 20
measure_cycles = 20
steps_per_cycle = 400
[machine]
kind = "kinematic"
vibration_angle = 30.0
throw_number = 1.3
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.5
[material.friction]
static = 1e6
sliding = 1e6
"#;
    with_gpu(
        "a_chattering_lump_counts_its_impacts_alike_on_both_backends",
        |gpu| {
            let b = batch(&sweep(text));
            let g = gpu.run_batch(&b).unwrap();
            let c = cpu(&b);
            eprintln!(
                "chatter: impacts per cycle {} (reference), {} (GPU); period {} / {}",
                c[0].impacts_per_cycle, g[0].impacts_per_cycle, c[0].period, g[0].period
            );
            assert!(c[0].impacts_per_cycle > 3.0, "no chatter: {:?}", c[0]);
            assert!(
                (g[0].impacts_per_cycle - c[0].impacts_per_cycle).abs() <= 1.0,
                "impacts per cycle: GPU {} against the reference's {}",
                g[0].impacts_per_cycle,
                c[0].impacts_per_cycle
            );
        },
    );
}

/// The GPU's energy residual stays below its floor on every resolved row of the bundled
/// sweeps (it carries the gross drive power that scales the residual, as the reference does).
pub fn gpu_energy_residual_is_below_its_floor_on_every_bundled_sweep() {
    with_gpu(
        "gpu_energy_residual_is_below_its_floor_on_every_bundled_sweep",
        |gpu| {
            for (name, n) in [
                ("kinematic", 92),
                ("default", 600),
                ("bench", 1200),
                ("one_mass", 48),
                ("two_mass", 24),
            ] {
                let b = rows_sample(name, n);
                let g = gpu.run_batch(&b).unwrap();
                let worst = g
                    .iter()
                    .filter(|m| !m.stopped() && !m.unresolved_contact)
                    .map(|m| m.energy_residual.abs())
                    .fold(0.0, f64::max);
                eprintln!("{name}: GPU energy residual at most {worst:.2e}");
                assert!(
                    worst < GPU_RESIDUAL_FLOOR,
                    "{name}: GPU energy residual {worst:e}"
                );
            }
        },
    );
}

// ---------------------------------------------------------------- the GPU against analytic values

/// A lump dropped from 3 mm with restitution 0.9 onto a still tray rebounds to e^2 h: the
/// window spans its first rebound (landing at sqrt(2h/g), next landing 2 e v / g later), so
/// max_flight_height is that apex (paper Fig. 9).
pub fn gpu_rebounds_to_e_squared_the_drop_height() {
    let (h, e, g) = (0.003f64, 0.9f64, 9.81f64);
    let v = (2.0 * g * h).sqrt();
    let t1 = (2.0 * h / g).sqrt();
    let text = crate::common::drop_on_still_tray(t1 + 0.002, 2.0 * e * v / g - 0.004, e, h);
    with_gpu("gpu_rebounds_to_e_squared_the_drop_height", |gpu| {
        let m = &gpu.run_batch(&batch(&sweep(&text))).unwrap()[0];
        let expect = e * e * h;
        assert!(
            (m.max_flight_height / expect - 1.0).abs() < 1e-4,
            "apex {} vs e^2 h = {expect}",
            m.max_flight_height
        );
        assert!(
            (m.flight - 1.0).abs() < 1e-6,
            "the window lies inside the rebound: {m:?}"
        );
    });
}

/// A 0.25 kg lump resting on a 1 kg machine tuned to 50 Hz: the resonance falls to
/// 50/sqrt(1.25) = 44.72 Hz (paper Figs 14-15), on the GPU as on the reference.
pub fn gpu_loaded_resonance_is_50_over_sqrt_1_25() {
    let text = crate::common::LOADED_RESONANCE;
    with_gpu("gpu_loaded_resonance_is_50_over_sqrt_1_25", |gpu| {
        let s = sweep(text);
        let rows = gpu.run_batch(&batch(&s)).unwrap();
        let amps: Vec<(f64, f64)> = rows
            .iter()
            .enumerate()
            .map(|(i, m)| {
                assert!(m.flight == 0.0, "the lump must stay in contact: {m:?}");
                (s.column_values(i as u64)[0], m.amp_y)
            })
            .collect();
        let k = (1..amps.len() - 1)
            .max_by(|&a, &b| amps[a].1.total_cmp(&amps[b].1))
            .unwrap();
        let ((f0, a0), (f1, a1), (_, a2)) = (amps[k - 1], amps[k], amps[k + 1]);
        let peak = f1 + 0.5 * (f1 - f0) * (a0 - a2) / (a0 - 2.0 * a1 + a2);
        let expect = 50.0 / 1.25f64.sqrt();
        assert!(
            (peak - expect).abs() < 0.3,
            "resonance at {peak} Hz, expected {expect}"
        );
    });
}

/// Fig. 19 (tests/paper.rs on the reference): a lump on a soft contact resonant near the drive
/// moves backwards at 0.1-0.3 mm where the same lump on a stiff contact moves forwards, on the
/// GPU as on the reference (rows compared where they are not chaotic).
pub fn gpu_soft_contact_reverses_the_transport_like_the_reference() {
    let name = "gpu_soft_contact_reverses_the_transport_like_the_reference";
    with_gpu(name, |gpu| {
        let s = sweep(&crate::common::soft_contact_reversal(0));
        let b = batch(&s);
        let (g, c) = (gpu.run_batch(&b).unwrap(), cpu(&b));
        show(&s, &g, &c);
        compare(&s, &g, &c, true);
        for i in 0..3 {
            assert_eq!(
                g[i].direction,
                Some(Direction::Reverse),
                "soft #{i}: {:?}",
                g[i]
            );
            let stiff = &g[4 + i];
            assert_eq!(
                stiff.direction,
                Some(Direction::Forward),
                "stiff: {stiff:?}"
            );
        }
    });
}

/// Without friction a lump on a tray inclined by 10 deg accelerates at -g sin(theta) along it
/// whatever the tray does: from u'(0) = x'(0) = A cos(beta) omega, the window's mean speed is
/// u'(0) - g sin(theta) (t_settle + t_end) / 2.
pub fn gpu_frictionless_incline_accelerates_at_g_sin_theta() {
    let text = crate::common::FRICTIONLESS_INCLINE;
    with_gpu(
        "gpu_frictionless_incline_accelerates_at_g_sin_theta",
        |gpu| {
            let m = &gpu.run_batch(&batch(&sweep(text))).unwrap()[0];
            let omega = 2.0 * std::f64::consts::PI * 50.0;
            let v0 = 0.5e-3 * 30f64.to_radians().cos() * omega;
            let expect = v0 - 9.81 * 10f64.to_radians().sin() * 0.5 * (0.1 + 0.4);
            assert!(
                (m.transport_speed / expect - 1.0).abs() < 1e-3,
                "transport {} vs {expect}",
                m.transport_speed
            );
        },
    );
}

pub fn gpu_landing_transient_is_unsettled_until_it_dies() {
    // tests/analysis.rs on the GPU: unsettled measured from 0.04 s, a period-1 hop from 0.5 s,
    // and the regime and period of every row as the reference's.
    with_gpu("gpu_landing_transient_is_unsettled_until_it_dies", |gpu| {
        for (settle, regime) in [(0.04, Regime::Unsettled), (0.5, Regime::Hop)] {
            let b = batch(&sweep(&crate::common::drop_on_hopping_tray(settle)));
            let (g, c) = (gpu.run_batch(&b).unwrap(), cpu(&b));
            for (i, (g, c)) in g.iter().zip(&c).enumerate() {
                assert_eq!(g.regime, Some(regime), "settle {settle} row {i}: {g:?}");
                assert_eq!(
                    (g.regime, g.period),
                    (c.regime, c.period),
                    "settle {settle} row {i}"
                );
            }
        }
    });
}

pub fn gpu_ensemble_flags_chaotic_hopping_and_not_a_period_1_hop() {
    // tests/analysis.rs on the GPU, whose members are perturbed by 2^-23 (one f32 ulp).
    with_gpu(
        "gpu_ensemble_flags_chaotic_hopping_and_not_a_period_1_hop",
        |gpu| {
            let s = sweep(&crate::common::ensemble_on_hopping_tray());
            let b = batch(&s);
            let rows = vibrosweep::analysis::run_batch(gpu, &b, 0, &s.run).unwrap();
            let (hop, chaos) = (&rows[0], &rows[1]);
            assert_eq!(
                (hop.regime, hop.period, hop.sensitive),
                (Some(Regime::Hop), 1, 0.0)
            );
            let spread = hop.transport_speed_max - hop.transport_speed_min;
            assert!(
                spread >= 0.0 && spread < 1e-5 * hop.transport_speed,
                "{hop:?}"
            );
            assert_eq!(chaos.sensitive, 1.0, "{chaos:?}");
            assert!(
                chaos.transport_speed_max - chaos.transport_speed_min > 5e-3,
                "{chaos:?}"
            );
            let again = vibrosweep::analysis::run_batch(gpu, &b, 0, &s.run).unwrap();
            assert_eq!(format!("{again:?}"), format!("{rows:?}"));
        },
    );
}

pub fn gpu_poincare_samples_show_period_1_then_period_2() {
    // tests/analysis.rs on the GPU, and each sample within f32 rounding of the reference's.
    with_gpu("gpu_poincare_samples_show_period_1_then_period_2", |gpu| {
        let b = batch(&sweep(crate::common::BOUNCING_POINCARE));
        let (g, c) = (gpu.run_batch(&b).unwrap(), cpu(&b));
        for (k, p) in [(0, 1), (1, 2)] {
            assert_eq!(g[k].period, p as u32);
            // f32 of a gap of a few mm: 1e-7 m.
            crate::common::assert_samples_have_period(&g[k], p, 1e-7, "gpu");
            for (x, y) in g[k].poincare.iter().zip(&c[k].poincare) {
                assert_eq!(x.cycle, y.cycle);
                assert!(
                    (x.gap - y.gap).abs() < 1e-6 + 1e-3 * y.gap.abs(),
                    "{x:?} vs {y:?}"
                );
                assert!(
                    (x.machine_velocity - y.machine_velocity).abs() < 1e-5,
                    "{x:?} vs {y:?}"
                );
            }
        }
    });
}

// ---------------------------------------------------------------- ramps (MODEL.md section 8)

pub fn gpu_linear_ramp_follows_the_forced_response_both_ways() {
    with_gpu(
        "gpu_linear_ramp_follows_the_forced_response_both_ways",
        |gpu| {
            crate::common::ramp::linear_up_and_down(gpu);
            crate::common::ramp::no_kick_at_a_step(gpu);
        },
    );
}

pub fn gpu_ramp_of_the_loaded_machine_matches_the_reference() {
    use vibrosweep::analysis::ramp;
    with_gpu(
        "gpu_ramp_of_the_loaded_machine_matches_the_reference",
        |gpu| {
            let s = crate::common::ramp::loaded_ramp();
            let g = ramp::run_range(&s, gpu, 0..2).unwrap();
            let c =
                ramp::run_range(&s, &mut vibrosweep::CpuBackend::new(None).unwrap(), 0..2).unwrap();
            crate::common::ramp::assert_loaded(&g);
            crate::common::ramp::assert_same_rows(&g, &c);
        },
    );
}

pub fn gpu_ramps_carry_the_ac_phase_and_a_kinematic_lump_like_the_reference() {
    use vibrosweep::analysis::ramp;
    with_gpu(
        "gpu_ramps_carry_the_ac_phase_and_a_kinematic_lump_like_the_reference",
        |gpu| {
            crate::common::ramp::ac_supply_keeps_its_phase(gpu);
            let mut cpu = vibrosweep::CpuBackend::new(None).unwrap();
            for text in [
                crate::common::ramp::AC_RAMP,
                crate::common::ramp::KINEMATIC_RAMP,
            ] {
                let s = sweep(text);
                let g = ramp::run_range(&s, gpu, 0..1).unwrap();
                let c = ramp::run_range(&s, &mut cpu, 0..1).unwrap();
                crate::common::ramp::assert_same_rows(&g, &c);
                if text == crate::common::ramp::KINEMATIC_RAMP {
                    crate::common::ramp::assert_kinematic_hysteresis(&g[0]);
                }
            }
        },
    );
}

pub fn gpu_check_of_a_ramp_sweep_passes() {
    with_gpu("gpu_check_of_a_ramp_sweep_passes", |gpu| {
        let s = crate::common::ramp::loaded_ramp();
        let mut reference = vibrosweep::CpuBackend::new(None).unwrap();
        let tol = vibrosweep::check::Tolerances::default();
        let r = vibrosweep::check::ramp::check_ramp(&s, gpu, &mut reference, 8, &tol).unwrap();
        assert_eq!((r.walks, r.rows), (2, 2 * 2 * 21), "{r}");
        assert!(r.compared > 0 && r.jump_walks.0 == 2, "{r}");
        assert!(r.passed(), "{r}");
    });
}

/// tests/lyapunov.rs on the GPU: -zeta omega_n within 2 %, merged (stuck, chatter) cycles as on
/// the reference, f ln e on the one-impact period-2 bounce within 5 % (f32 impact phases and
/// the twin at 1e-4), chaotic bouncing > 0; the rows' other columns as without the twin.
pub fn gpu_lyapunov_matches_the_linear_rate_and_the_signs_of_the_reference() {
    with_gpu(
        "gpu_lyapunov_matches_the_linear_rate_and_the_signs_of_the_reference",
        |gpu| {
            let linear = -0.05 * 2.0 * std::f64::consts::PI * 50.0;
            let b = batch(&sweep(crate::common::LYAPUNOV_LINEAR));
            for (i, m) in gpu.run_batch(&b).unwrap().iter().enumerate() {
                let rel = (m.lyapunov / linear - 1.0).abs();
                assert!(rel < 0.02, "row {i}: {} vs {linear} 1/s", m.lyapunov);
            }
            let text = crate::common::LYAPUNOV_BOUNCING;
            let b = batch(&sweep(text));
            let g = gpu.run_batch(&b).unwrap();
            let merged = 50.0 * (1e-16f64 / 1e-7).ln();
            for m in &g[..2] {
                assert!((m.lyapunov / merged - 1.0).abs() < 1e-6, "{m:?}");
            }
            let expect = 50.0 * 0.7f64.ln();
            assert_eq!(
                (g[2].period, g[2].impacts_per_cycle),
                (2, 1.0),
                "{:?}",
                g[2]
            );
            assert!(
                (g[2].lyapunov / expect - 1.0).abs() < 0.05,
                "{} vs {expect}",
                g[2].lyapunov
            );
            for m in &g[3..] {
                assert_eq!(m.period, 0, "{m:?}");
                assert!(m.lyapunov > 5.0, "chaotic bouncing: {m:?}");
            }
            // The instance's lanes do not see their twins: every other column as without.
            let off = batch(&sweep(&text.replace("lyapunov = true", "")));
            for (i, (a, o)) in g.iter().zip(gpu.run_batch(&off).unwrap()).enumerate() {
                assert!(o.lyapunov.is_nan());
                let mut a = a.clone();
                a.lyapunov = f64::NAN;
                assert_eq!(format!("{a:?}"), format!("{o:?}"), "row {i}");
            }
        },
    );
}

/// sweeps/bifurcation.toml on the GPU: the period doubles near Gamma = 3.72 as on the
/// reference (tests/analysis.rs), one Poincare point per throw number below, two above.
pub fn gpu_bifurcation_sweep_doubles_its_period_at_gamma_3_72() {
    with_gpu(
        "gpu_bifurcation_sweep_doubles_its_period_at_gamma_3_72",
        |gpu| {
            let s = crate::common::bundled("bifurcation");
            let rows = gpu.run_batch(&batch(&s)).unwrap();
            crate::common::assert_period_doubling(
                &rows,
                &crate::common::bifurcation_gammas(&s),
                "gpu",
            );
        },
    );
}
