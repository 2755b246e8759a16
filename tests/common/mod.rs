//! Fixtures shared by the test binaries: the binary and its output, temporary sweep files,
//! sweeps from TOML text, batches on the reference, and whether a GPU adapter is required.
#![allow(dead_code)] // each test binary uses its own part

pub mod ramp;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use vibrosweep::backend::Backend;
use vibrosweep::metrics::Metrics;
use vibrosweep::model::Instance;
use vibrosweep::sweep::{Sweep, Timing};
use vibrosweep::CpuBackend;

/// The crate's root folder.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The `vibrosweep` binary.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_vibrosweep"))
}

/// Run the binary in `dir` and wait for it.
pub fn run_in(dir: &Path, args: &[&str]) -> Output {
    bin()
        .current_dir(dir)
        .args(args)
        .output()
        .expect("the binary runs")
}

/// A process's stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A temporary folder holding one file `name` with `text`.
pub fn temp_with(name: &str, text: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

/// A small kinematic sweep of six instances (a rigid lump, two axes).
pub const SMALL: &str = r#"
output = "out/small.csv"
[run]
settle_cycles = 5
measure_cycles = 5
steps_per_cycle = 100
[machine]
kind = "kinematic"
vibration_angle = 30.0
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.2
[material.friction]
static = 0.5
sliding = 0.4
[[axis]]
key = "machine.amplitude"
linspace = [0.1e-3, 2e-3, 3]
[[axis]]
key = "drive.frequency"
values = [25.0, 50.0]
"#;

/// A sweep from TOML text (panics with the error's message).
pub fn sweep(text: &str) -> Sweep {
    Sweep::from_toml(text, Path::new("test.toml")).unwrap_or_else(|e| panic!("{e}"))
}

/// A bundled sweep, `sweeps/<name>.toml`.
pub fn bundled(name: &str) -> Sweep {
    Sweep::load(&root().join(format!("sweeps/{name}.toml"))).unwrap_or_else(|e| panic!("{e}"))
}

/// Every instance of a sweep.
pub fn batch(s: &Sweep) -> Vec<(Instance, Timing)> {
    (0..s.instance_count())
        .map(|i| s.instance(i).unwrap_or_else(|e| panic!("{e}")))
        .collect()
}

/// A batch on the f64 reference.
pub fn cpu(b: &[(Instance, Timing)]) -> Vec<Metrics> {
    CpuBackend::new(None).unwrap().run_batch(b).unwrap()
}

/// An environment variable set to a true value: anything but empty, `0`, `false`, `no`, `off`.
pub fn truthy(key: &str) -> bool {
    std::env::var(key).is_ok_and(|v| {
        !matches!(
            v.trim().to_ascii_lowercase().as_str(),
            "" | "0" | "false" | "no" | "off"
        )
    })
}

/// GPU tests must run (and fail without an adapter) rather than show as ignored: under CI
/// (`CI` truthy) or with `VIBROSWEEP_REQUIRE_GPU` truthy.
pub fn require_gpu() -> bool {
    truthy("CI") || truthy("VIBROSWEEP_REQUIRE_GPU")
}

/// Whether wgpu finds any adapter.
pub fn adapter_present() -> bool {
    !vibrosweep::gpu::list_adapters().is_empty()
}

/// Whether GPU tests are to be ignored in this run: no adapter, and none required.
pub fn ignore_gpu_tests() -> bool {
    !require_gpu() && !adapter_present()
}

/// A line on the real stderr: the harness captures `println!`/`eprintln!` of passing tests,
/// not writes to the stream itself.
pub fn say(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{line}");
}

/// A whole-number environment variable, or `default` when unset.
pub fn env_usize(key: &str, default: usize) -> usize {
    match std::env::var(key) {
        Ok(v) => v
            .parse()
            .unwrap_or_else(|_| panic!("{key}={v}: not a whole number")),
        Err(_) => default,
    }
}

/// The fixed seed of the check samples.
pub const FIXED_SEED: u64 = 0x5EED_0003;

/// `check` one set of candidates against the reference, print its report, and return a
/// failure line naming the verdicts that failed.
pub fn check_set(
    name: &str,
    cands: &[vibrosweep::check::Candidate],
    backend: &mut dyn Backend,
    opts: &vibrosweep::check::CheckOptions,
) -> Option<String> {
    let report =
        vibrosweep::check::check(cands, backend, &mut CpuBackend::new(None).unwrap(), opts)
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

/// Run a test and say how long it took (the harness does not).
fn timed(name: &str, f: fn()) -> Result<(), libtest_mimic::Failed> {
    let t0 = std::time::Instant::now();
    f();
    say(&format!("{name}: {:.1} s", t0.elapsed().as_secs_f64()));
    Ok(())
}

/// A test binary's trials, run by libtest-mimic: `gpu` ones are ignored (shown as such in
/// the summary) where no adapter is found and none is required.
pub struct Trials {
    trials: Vec<libtest_mimic::Trial>,
    ignore_gpu: bool,
}

impl Trials {
    /// An empty list; probes for an adapter once.
    pub fn new() -> Trials {
        Trials {
            trials: Vec::new(),
            ignore_gpu: ignore_gpu_tests(),
        }
    }
    /// A test that needs no GPU.
    pub fn plain(&mut self, name: &'static str, f: fn()) {
        self.trials
            .push(libtest_mimic::Trial::test(name, move || timed(name, f)));
    }
    /// A test that needs a GPU adapter.
    pub fn gpu(&mut self, name: &'static str, f: fn()) {
        let ignore = self.ignore_gpu;
        self.trials.push(
            libtest_mimic::Trial::test(name, move || timed(name, f)).with_ignored_flag(ignore),
        );
    }
    /// Run them with the command line's arguments, and exit.
    pub fn run(self) -> ! {
        let args = libtest_mimic::Arguments::from_args();
        if self.ignore_gpu {
            say("no GPU adapter: the GPU tests are ignored (set CI or VIBROSWEEP_REQUIRE_GPU to fail instead)");
        }
        libtest_mimic::run(&args, self.trials).exit()
    }
}

/// A 1 kg lump on a kinematic tray inclined by 10 deg, without friction.
pub const FRICTIONLESS_INCLINE: &str = r#"
[run]
settle_time = 0.1
measure_time = 0.3
steps_per_cycle = 400
[machine]
kind = "kinematic"
vibration_angle = 30.0
amplitude = 0.5e-3
[drive]
frequency = 50.0
[tray]
inclination = 10.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.3
[material.friction]
static = 0.0
sliding = 0.0
"#;

/// A 0.25 kg lump resting on a 1 kg one_mass machine tuned to 50 Hz, near its loaded resonance.
pub const LOADED_RESONANCE: &str = r#"
[run]
settle_time = 2.0
measure_time = 0.5
steps_per_cycle = 200
[machine]
kind = "one_mass"
vibration_angle = 90.0
mass = 1.0
[machine.x]
natural_frequency = 50.0
damping_ratio = 0.02
[machine.y]
natural_frequency = 50.0
damping_ratio = 0.02
[drive]
kind = "force"
force = 0.1
[material]
mass = 0.25
contact = "rigid"
restitution = 0.0
[material.friction]
static = 0.5
[[axis]]
key = "drive.frequency"
linspace = [43.5, 46.0, 51]
"#;

/// Fig. 19: a 1 kg lump (restitution 0.9) on a horizontal kinematic tray at 50 Hz, 20 deg, on a
/// soft contact resonant near the drive (1e5 N/m: 50.3 Hz) and a stiff one (1e7 N/m), at
/// 0.1, 0.2, 0.3 and 0.65 mm (instances 0-3 soft, 4-7 stiff), with `ensemble` reruns.
pub fn soft_contact_reversal(ensemble: u32) -> String {
    format!(
        r#"
[run]
settle_cycles = 100
measure_cycles = 40
steps_per_cycle = 400
ensemble = {ensemble}
[machine]
kind = "kinematic"
vibration_angle = 20.0
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "compliant"
restitution = 0.9
[material.friction]
static = 0.4
sliding = 0.3
[[axis]]
key = "material.stiffness"
values = [1.0e5, 1.0e7]
[[axis]]
key = "machine.amplitude"
values = [0.1e-3, 0.2e-3, 0.3e-3, 0.65e-3]
"#
    )
}

/// A rigid lump dropped from `h` onto a still tray (vibration angle 90 deg, amplitude 0) with
/// restitution `e`, measured from `settle` for `measure` seconds at a step of 1e-5 s.
pub fn drop_on_still_tray(settle: f64, measure: f64, e: f64, h: f64) -> String {
    format!(
        r#"
[run]
settle_time = {settle}
measure_time = {measure}
dt = 1.0e-5
[machine]
kind = "kinematic"
vibration_angle = 90.0
amplitude = 0.0
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = {e}
[material.friction]
static = 0.5
[initial]
drop_height = {h}
"#
    )
}

/// A rigid lump (e = 0.5) dropped from 3 mm onto a kinematic tray at 50 Hz, 30 deg, amplitudes
/// 0.2 and 0.3 mm (throw numbers 1.0 and 1.5), settling `settle` s then 0.2 s measured: its
/// bouncing dies into a period-1 hop within about 0.3 s.
pub fn drop_on_hopping_tray(settle: f64) -> String {
    format!(
        r#"
[run]
settle_time = {settle}
measure_time = 0.2
steps_per_cycle = 400
[machine]
kind = "kinematic"
vibration_angle = 30.0
amplitude = 0.3e-3
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.5
[material.friction]
static = 0.5
sliding = 0.4
[initial]
drop_height = 3e-3
[[axis]]
key = "machine.amplitude"
values = [0.2e-3, 0.3e-3]
"#
    )
}

/// [`drop_on_hopping_tray`] settled 0.5 s with `ensemble = 6`, at 0.3 mm (a period-1 hop) and
/// 0.4 mm (chaotic hopping: its members' speeds spread over about 15 mm/s).
pub fn ensemble_on_hopping_tray() -> String {
    drop_on_hopping_tray(0.5)
        .replace("measure_time = 0.2", "measure_time = 0.2\nensemble = 6")
        .replace("values = [0.2e-3, 0.3e-3]", "values = [0.3e-3, 0.4e-3]")
}

/// A rigid lump (e = 0.5) bouncing on a vertical kinematic tray at 50 Hz, settled 200 cycles and
/// measured 64, keeping its last 8 Poincare points: a period-1 bounce at throw number 1.3 and a
/// period-2 one at 4.7.
pub const BOUNCING_POINCARE: &str = r#"
[run]
settle_cycles = 200
measure_cycles = 64
steps_per_cycle = 400
poincare = 8
[machine]
kind = "kinematic"
vibration_angle = 90.0
throw_number = 2.0
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.5
[material.friction]
static = 0.5
[[axis]]
key = "machine.throw_number"
values = [1.3, 4.7]
"#;

/// Assert that `m`'s Poincare samples (the last 8 of a 264-cycle run) repeat with period `p`
/// and with no shorter one, in the gap w_1 - y (to `tol` m); `side` names the backend.
pub fn assert_samples_have_period(
    m: &vibrosweep::metrics::Metrics,
    p: usize,
    tol: f64,
    side: &str,
) {
    let s = &m.poincare;
    assert_eq!(s.len(), 8, "{side}: {s:?}");
    for (j, q) in s.iter().enumerate() {
        assert_eq!(q.cycle, 257 + j as u64, "{side}: cycle indices {s:?}");
    }
    for j in 0..8 - p {
        assert!(
            (s[j].gap - s[j + p].gap).abs() <= tol,
            "{side}: not period {p}: {s:?}"
        );
    }
    for q in 1..p {
        assert!(
            (0..8 - q).any(|j| (s[j].gap - s[j + q].gap).abs() > 100.0 * tol),
            "{side}: period {q} < {p}: {s:?}"
        );
    }
}

/// Basins (MODEL.md section 8): a rigid lump with restitution 0.5 that sticks where it lands
/// (friction 1e6) on a kinematic tray at 30 degrees, 50 Hz, at the throw numbers of the axis,
/// with 32 random initial states per point. At throw number 1.25 a chatter-and-lock
/// attractor (the lump's own run: about 9 impacts per cycle, then it rides the tray) coexists
/// with the period-1 orbit of one flight per cycle (Holmes 1982; Luck and Mehta 1993), whose
/// speed is known in closed form ([`one_flight_per_cycle_speed`]); at 0.5 the lump never
/// leaves the tray and every state comes to rest on it.
pub fn bouncing_basins(throw_numbers: &str) -> String {
    format!(
        r#"
[run]
settle_cycles = 40
measure_cycles = 20
steps_per_cycle = 400
[machine]
kind = "kinematic"
vibration_angle = 30.0
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.5
[material.friction]
static = 1e6
sliding = 1e6
[basins]
states = 32
seed = 1
[[axis]]
key = "machine.throw_number"
values = {throw_numbers}
"#
    )
}

/// The transport speed of the period-1 orbit of one flight per cycle of a lump that sticks
/// where it lands: a flight of one period T = 1/f leaves with normal speed g T / 2 and lands
/// at the same phase, so the restitution law fixes the tray's normal velocity there,
/// V = g T (1 - e) / (2 (1 + e)); the lump leaves with the tray's along-tray velocity
/// V cot(beta) and keeps it all cycle.
pub fn one_flight_per_cycle_speed(e: f64, frequency: f64, beta_deg: f64) -> f64 {
    let t = 1.0 / frequency;
    vibrosweep::model::G * t * (1.0 - e) / (2.0 * (1.0 + e)) / beta_deg.to_radians().tan()
}

/// A linear one_mass machine without material (f0 = 50 Hz on both axes, zeta = 0.05) driven
/// at 50 Hz, with `run.lyapunov`: its exponent is -zeta omega_n = -15.708 1/s.
pub const LYAPUNOV_LINEAR: &str = r#"
[run]
settle_time = 0.2
measure_time = 1.0
steps_per_cycle = 200
lyapunov = true
[machine]
kind = "one_mass"
vibration_angle = 90.0
mass = 1.0
[machine.x]
natural_frequency = 50.0
damping_ratio = 0.05
[machine.y]
natural_frequency = 50.0
damping_ratio = 0.05
[drive]
kind = "force"
force = 10.0
frequency = 50.0
[[axis]]
key = "drive.frequency"
values = [30.0, 50.0]
"#;

/// A rigid lump on a vertical kinematic tray at 50 Hz with `run.lyapunov` (the bouncing ball
/// on a sinusoidally vibrating table: Holmes 1982, J. Sound Vib. 84, 173-189; Tufillaro et
/// al. 1986, J. Physique 47, 1477-1482), one instance per (throw number, restitution, drop
/// height) row, in order:
/// 0. Gamma 0.5, e 0.5: stuck to the tray (every cycle merges);
/// 1. Gamma 1.3, e 0.5: the period-1 chatter that ends in a plastic landing each cycle;
/// 2. Gamma 1.2, e 0.7 dropped from 0.7 mm: one impact a cycle, period 2 (a stable focus of
///    the impact map, whose Jacobian has determinant e^2 per impact: exponent f ln e);
/// 3. Gamma 2.5, e 0.8 and 4. Gamma 3.0, e 0.8: chaotic bouncing without sticking (period 0,
///    exponent > 0 on both backends; at e = 0.5 the chaotic motion sticks now and then, and
///    each cycle that merges counts ln(1e-9)).
pub const LYAPUNOV_BOUNCING: &str = r#"
[run]
settle_cycles = 300
measure_cycles = 200
steps_per_cycle = 200
lyapunov = true
[machine]
kind = "kinematic"
vibration_angle = 90.0
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.5
[material.friction]
static = 0.5
sliding = 0.4
[initial]
drop_height = 0.0
[[axis]]
zip = [
  { key = "machine.throw_number", values = [0.5, 1.3, 1.2, 2.5, 3.0] },
  { key = "material.restitution", values = [0.5, 0.5, 0.7, 0.8, 0.8] },
  { key = "initial.drop_height", values = [0.0, 0.0, 0.7e-3, 0.0, 0.0] },
]
"#;

/// sweeps/bifurcation.toml: a plastic lump hopping at 30 degrees doubles its period where the
/// completely inelastic bouncing ball does (Gilet, Vandewalle and Dorbolo, Phys. Rev. E 79,
/// 055201, 2009: Gamma = 3.72): one Poincare point per throw number below, two above.
pub fn assert_period_doubling(rows: &[vibrosweep::metrics::Metrics], gammas: &[f64], side: &str) {
    let distinct = |m: &vibrosweep::metrics::Metrics| {
        let mut v: Vec<f64> = m.poincare.iter().map(|p| p.slip).collect();
        v.sort_by(f64::total_cmp);
        1 + v.windows(2).filter(|w| w[1] - w[0] > 1e-6).count()
    };
    let first_doubled = gammas
        .iter()
        .zip(rows)
        .find(|(_, m)| m.period == 2)
        .map(|(g, _)| *g)
        .unwrap_or_else(|| panic!("{side}: no period 2"));
    assert!(
        (first_doubled - 3.7245).abs() < 0.05,
        "{side}: the period doubles at Gamma = {first_doubled}, not near 3.72"
    );
    for (g, m) in gammas.iter().zip(rows) {
        assert_eq!(m.poincare.len(), 32, "{side}: Gamma {g}");
        if *g <= 3.65 {
            assert_eq!((m.period, distinct(m)), (1, 1), "{side}: Gamma {g}: {m:?}");
        } else if (3.8..=4.4).contains(g) {
            assert_eq!((m.period, distinct(m)), (2, 2), "{side}: Gamma {g}: {m:?}");
        }
    }
}

/// The throw numbers of sweeps/bifurcation.toml, instance by instance.
pub fn bifurcation_gammas(s: &vibrosweep::sweep::Sweep) -> Vec<f64> {
    (0..s.instance_count())
        .map(|i| s.column_values(i as u64)[0])
        .collect()
}
