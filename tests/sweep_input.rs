//! Bad sweep input: every refusal is one line naming the file, the key and the value.

use std::path::Path;

use vibrosweep::sweep::Sweep;
use vibrosweep::Error;

/// A minimal valid kinematic sweep.
const BASE: &str = r#"
[run]
settle_cycles = 10
measure_cycles = 10
steps_per_cycle = 200
[machine]
kind = "kinematic"
vibration_angle = 30.0
amplitude = 1e-3
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.0
[material.friction]
static = 0.5
sliding = 0.4
"#;

const FILE: &str = "bad_sweep.toml";

/// BASE with `from` replaced by `to` (which must occur).
fn edit(from: &str, to: &str) -> String {
    assert!(BASE.contains(from), "BASE lacks {from:?}");
    BASE.replacen(from, to, 1)
}

/// Assert a message is one line and contains the file name and every needle.
fn check(msg: &str, needles: &[&str]) {
    assert!(!msg.contains('\n'), "more than one line: {msg}");
    assert!(msg.contains(FILE), "no file name: {msg}");
    for n in needles {
        assert!(msg.contains(n), "{n:?} missing from: {msg}");
    }
}

/// The file-level refusal of a sweep text.
fn refused(text: &str, needles: &[&str]) -> String {
    match Sweep::from_toml(text, Path::new(FILE)) {
        Ok(_) => panic!("accepted: {text}"),
        Err(e) => {
            assert!(matches!(e, Error::Sweep { .. }), "not a sweep error: {e}");
            assert!(e.is_bad_input());
            let msg = e.to_string();
            check(&msg, needles);
            msg
        }
    }
}

/// The instance-level refusal of a sweep text that loads (through `validate_all`).
fn refused_instance(text: &str, needles: &[&str]) -> String {
    let sweep =
        Sweep::from_toml(text, Path::new(FILE)).unwrap_or_else(|e| panic!("refused at load: {e}"));
    match sweep.validate_all() {
        Ok(_) => panic!("accepted: {text}"),
        Err(e) => {
            assert!(
                matches!(e, Error::Instance { .. }),
                "not an instance error: {e}"
            );
            assert!(e.is_bad_input());
            let msg = e.to_string();
            check(&msg, needles);
            msg
        }
    }
}

#[test]
fn base_sweep_is_valid() {
    let s = Sweep::from_toml(BASE, Path::new(FILE)).unwrap();
    assert_eq!(s.instance_count(), 1);
    let sum = s.validate_all().unwrap();
    assert_eq!(sum.instances, 1);
}

#[test]
fn load_reads_the_file_and_hashes_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(FILE);
    std::fs::write(&path, format!("name = \"t\"\noutput = \"out.csv\"\n{BASE}")).unwrap();
    let s = Sweep::load(&path).unwrap();
    assert_eq!(s.name.as_deref(), Some("t"));
    assert_eq!(s.output.as_deref(), Some(Path::new("out.csv")));
    assert_eq!(s.source_hash.len(), 64);
    assert!(s.source_hash.chars().all(|c| c.is_ascii_hexdigit()));
    let again = Sweep::from_toml(&std::fs::read_to_string(&path).unwrap(), &path).unwrap();
    assert_eq!(again.source_hash, s.source_hash);
}

#[test]
fn missing_file_is_bad_input_naming_the_file() {
    let e = Sweep::load(Path::new("no/such/bad_sweep.toml")).unwrap_err();
    assert!(matches!(e, Error::Sweep { .. }), "{e}");
    assert!(e.is_bad_input());
    assert!(
        e.to_string().contains(FILE) && e.to_string().contains("cannot read"),
        "{e}"
    );
}

#[test]
fn toml_syntax_error_names_the_line() {
    let text = edit("amplitude = 1e-3", "amplitude 1e-3");
    let msg = refused(&text, &["line 9", "amplitude 1e-3"]);
    assert!(msg.contains("expected"), "{msg}");
}

#[test]
fn unknown_top_level_key() {
    let msg = refused(
        &format!("nmae = \"x\"\n{BASE}"),
        &["nmae", "\"x\"", "unknown key"],
    );
    assert!(msg.contains("did you mean name"), "{msg}");
}

#[test]
fn unknown_key_in_a_section() {
    refused(
        &edit("mass = 1.0", "masss = 1.0"),
        &["material.masss", "1.0", "unknown key", "allowed: mass"],
    );
    refused(
        &edit("static = 0.5", "statc = 0.5"),
        &["material.friction.statc", "0.5", "unknown key", "static"],
    );
    refused(&edit("[drive]", "[driv]"), &["driv", "unknown key"]);
}

#[test]
fn unknown_key_in_an_axis() {
    let text = format!("{BASE}[[axis]]\nkey = \"drive.frequency\"\nlineshape = [1.0, 2.0, 2]\n");
    refused(
        &text,
        &[
            "axis 1.lineshape",
            "[1.0, 2.0, 2]",
            "unknown key",
            "linspace",
        ],
    );
    let text = format!("{BASE}[[axis]]\nzip = [{{ key = \"drive.frequency\", valuse = [1.0] }}]\n");
    refused(
        &text,
        &["axis 1.zip 1.valuse", "[1.0]", "unknown key", "values"],
    );
}

#[test]
fn wrong_type() {
    refused(
        &edit("mass = 1.0", "mass = \"heavy\""),
        &["material.mass", "\"heavy\"", "invalid type", "f64"],
    );
    refused(
        &edit("kind = \"kinematic\"", "kind = \"kinetic\""),
        &[
            "machine.kind",
            "\"kinetic\"",
            "kinematic, one_mass, two_mass",
        ],
    );
    refused(
        &format!("{BASE}[[axis]]\nkey = 5\nvalues = [1.0]\n"),
        &["axis 1.key", "5", "invalid type"],
    );
    refused(
        &edit(
            "steps_per_cycle = 200",
            "steps_per_cycle = 200\nstep_check = \"maybe\"",
        ),
        &["run.step_check", "\"maybe\"", "refuse, refine, flag"],
    );
}

#[test]
fn negative_mass() {
    let msg = refused_instance(
        &edit("mass = 1.0", "mass = -1.0"),
        &["material.mass", "-1", ">= 0"],
    );
    assert!(msg.contains("instance 0 (single point)"), "{msg}");
}

#[test]
fn sliding_friction_above_static() {
    refused_instance(
        &edit("sliding = 0.4", "sliding = 0.6"),
        &[
            "material.friction.sliding",
            "0.6",
            "<= material.friction.static",
        ],
    );
}

#[test]
fn restitution_outside_its_range() {
    refused_instance(
        &edit("restitution = 0.0", "restitution = 1.5"),
        &["material.restitution", "1.5", "[0, 1]"],
    );
    let compliant = edit(
        "contact = \"rigid\"\nrestitution = 0.0",
        "contact = \"compliant\"\nrestitution = 0.0\nstiffness = 1e5",
    );
    refused_instance(&compliant, &["material.restitution", "= 0:", "(0, 1]"]);
    // Through an axis: the point names the swept value, the lowest failing index is reported.
    let text =
        format!("{BASE}[[axis]]\nkey = \"material.restitution\"\nvalues = [0.0, 0.5, 1.2, 1.5]\n");
    refused_instance(
        &text,
        &[
            "instance 2",
            "material.restitution=1.2",
            "material.restitution = 1.2",
        ],
    );
}

#[test]
fn zero_frequency() {
    refused_instance(
        &edit("frequency = 50.0", "frequency = 0.0"),
        &["drive.frequency", "= 0:", "> 0"],
    );
    let text = format!("{BASE}[[axis]]\nkey = \"drive.frequency\"\nvalues = [50.0, 0.0]\n");
    refused_instance(
        &text,
        &["instance 1", "drive.frequency=0", "drive.frequency = 0"],
    );
}

#[test]
fn empty_axis_values() {
    refused(
        &format!("{BASE}[[axis]]\nkey = \"drive.frequency\"\nvalues = []\n"),
        &["axis 1 (drive.frequency)", "values = []", "at least one"],
    );
}

#[test]
fn linspace_count_zero() {
    refused(
        &format!("{BASE}[[axis]]\nkey = \"drive.frequency\"\nlinspace = [10.0, 100.0, 0]\n"),
        &[
            "axis 1 (drive.frequency)",
            "linspace count = 0",
            "whole number >= 1",
        ],
    );
    refused(
        &format!("{BASE}[[axis]]\nkey = \"drive.frequency\"\nlinspace = [10.0, 100.0, 2.5]\n"),
        &["linspace count = 2.5"],
    );
    refused(
        &format!("{BASE}[[axis]]\nkey = \"drive.frequency\"\nlinspace = [10.0, 100.0]\n"),
        &["linspace = [10, 100]", "[start, end, count]"],
    );
}

#[test]
fn logspace_needs_positive_ends() {
    refused(
        &format!("{BASE}[[axis]]\nkey = \"material.drag\"\nlogspace = [0.0, 1.0, 3]\n"),
        &["axis 1 (material.drag)", "logspace = [0, 1, 3]", "> 0"],
    );
}

#[test]
fn unknown_axis_key() {
    let msg = refused(
        &format!("{BASE}[[axis]]\nkey = \"drive.frequncy\"\nvalues = [1.0]\n"),
        &["axis 1 (drive.frequncy)", "unknown key"],
    );
    assert!(msg.contains("did you mean drive.frequency"), "{msg}");
    refused(
        &format!("{BASE}[[axis]]\nkey = \"run.dt\"\nvalues = [1e-4]\n"),
        &["run.dt", "not sweepable"],
    );
}

#[test]
fn axis_shape_rules() {
    // Two generators, none, a key in two axes, unequal zip lengths, non-finite and non-whole values.
    refused(
        &format!(
            "{BASE}[[axis]]\nkey = \"drive.frequency\"\nvalues = [1.0]\nlinspace = [1.0, 2.0, 2]\n"
        ),
        &["axis 1 (drive.frequency)", "values and linspace"],
    );
    refused(
        &format!("{BASE}[[axis]]\nkey = \"drive.frequency\"\n"),
        &["axis 1 (drive.frequency)", "no values"],
    );
    refused(
        &format!("{BASE}[[axis]]\nkey = \"drive.frequency\"\nvalues = [1.0]\n[[axis]]\nkey = \"drive.frequency\"\nvalues = [2.0]\n"),
        &["axis 2 (drive.frequency)", "already swept by axis 1"],
    );
    refused(
        &format!("{BASE}[[axis]]\nzip = [{{ key = \"drive.frequency\", values = [25.0, 50.0] }}, {{ key = \"machine.amplitude\", values = [1e-3] }}]\n"),
        &["axis 1 (machine.amplitude)", "length 1, but drive.frequency has length 2", "equal lengths"],
    );
    refused(
        &format!("{BASE}[[axis]]\nzip = []\n"),
        &["axis 1", "zip = []"],
    );
    refused(
        &format!("{BASE}[[axis]]\nkey = \"drive.frequency\"\nvalues = [50.0, inf]\n"),
        &["axis 1 (drive.frequency)", "inf", "finite"],
    );
    refused(
        &format!("{BASE}[[axis]]\nkey = \"material.layers\"\nvalues = [1.0, 2.5]\n"),
        &["axis 1 (material.layers)", "2.5", "whole number"],
    );
}

#[test]
fn initial_axis_with_several_initial_states() {
    let text = format!(
        "{BASE}[[initial]]\nvelocity_u = 0.0\n[[initial]]\nvelocity_u = 0.1\n[[axis]]\nkey = \"initial.velocity_u\"\nvalues = [0.2]\n"
    );
    refused(&text, &["axis 1 (initial.velocity_u)", "2 states"]);
    refused(
        &format!("initial = []\n{BASE}"),
        &["initial = []", "at least one"],
    );
    refused(
        &format!("{BASE}[[initial]]\ndrop_hight = 0.1\n"),
        &["initial 1.drop_hight", "0.1", "unknown key", "drop_height"],
    );
}

#[test]
fn step_too_coarse_for_the_contact() {
    // 1e8 N/m on 1 kg: the contact needs <= 31.4 us; 200 steps per cycle at 50 Hz are 100 us.
    let text = edit(
        "contact = \"rigid\"\nrestitution = 0.0",
        "contact = \"compliant\"\nrestitution = 0.5\nstiffness = 1e8",
    );
    refused_instance(
        &text,
        &[
            "run.steps_per_cycle = 200",
            "coarser than the contact needs",
            "steps_per_cycle >= 637",
            "step_check",
        ],
    );
    let fixed = text.replace("steps_per_cycle = 200", "dt = 1e-4");
    refused_instance(&fixed, &["run.dt = 1e-4", "use dt <= 3.142e-5"]);
    // Refine and flag accept it.
    let refine = text.replace(
        "steps_per_cycle = 200",
        "steps_per_cycle = 200\nstep_check = \"refine\"",
    );
    let sum = Sweep::from_toml(&refine, Path::new(FILE))
        .unwrap()
        .validate_all()
        .unwrap();
    assert_eq!(sum.refined, 1);
    let flag = text.replace(
        "steps_per_cycle = 200",
        "steps_per_cycle = 200\nstep_check = \"flag\"",
    );
    let sum = Sweep::from_toml(&flag, Path::new(FILE))
        .unwrap()
        .validate_all()
        .unwrap();
    assert_eq!(sum.unresolved, 1);
}

#[test]
fn more_instances_than_the_index_can_address() {
    let mut text = BASE.to_string();
    for key in [
        "drive.frequency",
        "machine.amplitude",
        "tray.inclination",
        "material.drag",
    ] {
        text.push_str(&format!(
            "[[axis]]\nkey = \"{key}\"\nlinspace = [1.0, 2.0, 1e6]\n"
        ));
    }
    refused(
        &text,
        &[
            "axis 4 (material.drag)",
            "1000000 values",
            "more instances than the index can address",
        ],
    );
}

#[test]
fn run_section_rules() {
    refused(
        &edit(
            "settle_cycles = 10",
            "settle_cycles = 10\nsettle_time = 0.1",
        ),
        &[
            "run.settle_cycles = 10",
            "run.settle_time = 0.1",
            "exactly one",
        ],
    );
    refused(
        &edit("settle_cycles = 10", "settle_cycles = 2.5"),
        &["run.settle_cycles = 2.5", "whole number"],
    );
    refused(
        &edit("measure_cycles = 10", "measure_cycles = 0"),
        &["run.measure_cycles = 0", ">= 1"],
    );
    refused(
        &edit("measure_cycles = 10", "measure_time = 0.0"),
        &["run.measure_time = 0", "> 0"],
    );
    refused(
        &edit("measure_cycles = 10\n", ""),
        &["run.measure_cycles", "missing"],
    );
    refused(
        &edit("steps_per_cycle = 200", "steps_per_cycle = 3"),
        &["run.steps_per_cycle = 3", ">= 4"],
    );
    refused(
        &edit("steps_per_cycle = 200", "dt = -1e-5"),
        &["run.dt = -0.00001", "> 0"],
    );
    refused(
        &edit(
            "steps_per_cycle = 200",
            "steps_per_cycle = 200\nperiod_max = 65",
        ),
        &["run.period_max = 65", "1..=64"],
    );
    refused(
        &edit(
            "steps_per_cycle = 200",
            "steps_per_cycle = 200\nensemble = 2.5",
        ),
        &["run.ensemble = 2.5", "0..=256"],
    );
    refused(
        &edit(
            "steps_per_cycle = 200",
            "steps_per_cycle = 200\npoincare = -1",
        ),
        &["run.poincare = -1", "0..=4096"],
    );
    refused(
        &edit(
            "steps_per_cycle = 200",
            "steps_per_cycle = 200\nfrequency = 50.0",
        ),
        &["run.frequency", "unknown key"],
    );
}

/// linspace axes of decimals give the decimals: default.toml's 46 frequencies and 60
/// amplitudes are each the f64 that its shortest text parses to (62, not 61.99999999999999).
#[test]
fn default_sweep_axes_are_exact_decimals() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/default.toml");
    let sw = Sweep::load(&path).unwrap();
    assert_eq!(sw.columns(), ["drive.frequency", "machine.amplitude"]);
    let n = sw.instance_count();
    assert_eq!(n, 46 * 60);
    for i in 0..n {
        let v = sw.column_values(i);
        let (fi, ai) = (i / 60, i % 60);
        assert_eq!(
            v[0],
            (10 + 2 * fi) as f64,
            "instance {i}: frequency {}",
            v[0]
        );
        let want: f64 = format!("{}e-5", 5 * (ai + 1)).parse().unwrap();
        assert_eq!(v[1], want, "instance {i}: amplitude {:e}", v[1]);
        // Its CSV text is that decimal's shortest text.
        let text = vibrosweep::output::csv_sink::format_real(v[1]);
        assert!(text.len() <= 7, "{text}");
    }
}

/// material.mass = 0 is an empty tray whatever other material keys say; absent mass with
/// material keys set is refused (most likely a forgotten mass), naming the key.
#[test]
fn zero_mass_is_an_empty_tray_and_absent_mass_is_refused() {
    let zero = edit("mass = 1.0\ncontact", "mass = 0.0\ncontact");
    let sw = Sweep::from_toml(&zero, Path::new(FILE)).unwrap();
    sw.validate_all().unwrap();
    assert!(sw.instance(0).unwrap().0.material.is_none());
    let axis = format!("{BASE}[[axis]]\nkey = \"material.mass\"\nlinspace = [0.0, 2.0, 3]\n");
    let sw = Sweep::from_toml(&axis, Path::new(FILE)).unwrap();
    sw.validate_all().unwrap();
    assert!(sw.instance(0).unwrap().0.material.is_none());
    assert!(sw.instance(1).unwrap().0.material.is_some());
    let absent = edit("mass = 1.0\ncontact", "contact");
    let sw = Sweep::from_toml(&absent, Path::new(FILE)).unwrap();
    let e = sw.validate_all().unwrap_err().to_string();
    check(&e, &["material.", "material.mass is absent"]);
}
