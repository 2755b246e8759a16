//! Hostile input: proptest over the sweep parser and the grid's expansion. Each case takes a
//! valid sweep (a bundled one or a fixture), edits it (values replaced by hostile numbers,
//! strings, arrays; lines dropped; keys inserted into any section; axes over any key with
//! any count, zips, several initial states; bytes garbled) and loads it. A load may refuse,
//! but in one line; a loaded sweep must derive its instances (first, last, middle, a few
//! more, or all of a small grid) without a panic, each refusal one line, and never hang.
//!
//! Cases: VIBROSWEEP_FUZZ_CASES (default 10,000, about 2 s, fixed seed); `.ci/run` runs
//! 50,000 more with a changing seed (printed; replay with VIBROSWEEP_FUZZ_SEED).

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

use vibrosweep::model::SCALAR_KEYS;
use vibrosweep::sweep::Sweep;

use crate::common::{env_usize, root, FIXED_SEED, FRICTIONLESS_INCLINE, LOADED_RESONANCE, SMALL};

/// The valid sweeps the edits start from.
fn bases() -> Vec<String> {
    let mut v: Vec<String> = ["default", "kinematic", "one_mass", "two_mass", "bench"]
        .iter()
        .map(|n| std::fs::read_to_string(root().join(format!("sweeps/{n}.toml"))).unwrap())
        .collect();
    v.extend([SMALL, FRICTIONLESS_INCLINE, LOADED_RESONANCE].map(String::from));
    v
}

/// Values of every kind TOML has, hostile numbers first.
fn value() -> impl Strategy<Value = String> {
    let special = prop::sample::select(vec![
        "0",
        "1",
        "-1",
        "0.0",
        "-0.0",
        "1e308",
        "-1e308",
        "1e-320",
        "5e-324",
        "nan",
        "-nan",
        "inf",
        "-inf",
        "2.5",
        "1e3",
        "1e9",
        "1e19",
        "9223372036854775807",
        "-9223372036854775808",
        "16777217",
        "0.5",
        "360.0",
        "90.0",
        "-90.0",
        "1e-30",
        "true",
        "\"\"",
        "\"kinematic\"",
        "\"one_mass\"",
        "\"two_mass\"",
        "\"rigid\"",
        "\"compliant\"",
        "\"refine\"",
        "\"flag\"",
        "\"half_wave\"",
        "\"electromagnet\"",
        "[]",
        "[1]",
        "[0, 0, 0]",
        "{}",
        "\"a\\nb\"",
        "\"\\u0000\"",
        "1979-05-27",
    ])
    .prop_map(String::from);
    prop_oneof![
        4 => special,
        2 => (-1e4f64..1e4).prop_map(|v| format!("{v:?}")),
        1 => any::<f64>().prop_map(|v| format!("{v:?}")),
        1 => any::<i64>().prop_map(|v| v.to_string()),
        1 => "[a-z_]{0,10}".prop_map(|s| format!("\"{s}\"")),
        1 => prop::collection::vec(-1e3f64..1e3, 0..5)
            .prop_map(|v| format!("[{}]", v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(", "))),
    ]
}

/// A key: any sweepable one (its section's last part), a section-level word, or nonsense.
fn key() -> impl Strategy<Value = String> {
    let scalar: Vec<String> = SCALAR_KEYS.iter().map(|k| k.key.to_string()).collect();
    let words = prop::sample::select(vec![
        "kind",
        "contact",
        "supply",
        "step_check",
        "period_max",
        "settle_cycles",
        "measure_cycles",
        "settle_time",
        "measure_time",
        "steps_per_cycle",
        "dt",
        "name",
        "output",
        "key",
        "values",
        "linspace",
        "logspace",
        "zip",
        "layers",
        "static",
        "frequency",
        "bogus",
        "",
    ])
    .prop_map(String::from);
    prop_oneof![
        3 => prop::sample::select(scalar),
        2 => words,
        1 => "[a-z.]{1,12}",
    ]
}

/// An axis table: `values`, `linspace`, `logspace` or a `zip` of two, over any key, with
/// counts from none to far too many.
fn axis() -> impl Strategy<Value = String> {
    let scalar: Vec<String> = SCALAR_KEYS.iter().map(|k| k.key.to_string()).collect();
    let count = prop::sample::select(vec![
        "0", "1", "2", "3", "5", "17", "-1", "2.5", "16777217", "1e12", "nan", "1e400",
    ]);
    let k = prop_oneof![4 => prop::sample::select(scalar), 1 => key()];
    let span = (value(), value(), count).prop_map(|(a, b, n)| format!("[{a}, {b}, {n}]"));
    let entry = (k, 0..4usize, span, value())
        .prop_map(|(k, how, span, v)| match how {
            0 => format!("key = \"{k}\", linspace = {span}"),
            1 => format!("key = \"{k}\", logspace = {span}"),
            2 => format!("key = \"{k}\", values = [{v}, {v}]"),
            _ => format!("key = \"{k}\", values = {v}"),
        })
        .boxed();
    (entry.clone(), entry, any::<bool>()).prop_map(|(a, b, zip)| {
        if zip {
            format!("\n[[axis]]\nzip = [{{ {a} }}, {{ {b} }}]\n")
        } else {
            format!("\n[[axis]]\n{}\n", a.replace(", ", "\n"))
        }
    })
}

/// Factors that move a valid number to the edges of what is allowed, and beyond.
fn factor() -> impl Strategy<Value = f64> {
    prop_oneof![
        2 => prop::sample::select(vec![
            0.0, -1.0, 1e-300, 1e-9, 1e-3, 0.5, 0.999999, 1.000001, 2.0, 10.0, 1e3, 1e9, 1e300,
            f64::MIN_POSITIVE, -1e-9,
        ]),
        1 => -10.0f64..10.0,
    ]
}

/// One edit of a sweep's text.
#[derive(Clone, Debug)]
enum Edit {
    /// Replace the value of the n-th `key = value` line.
    Value(usize, String),
    /// Drop the n-th line.
    Drop(usize),
    /// Insert `key = value` after the n-th line (so into whatever section is open there).
    Insert(usize, String, String),
    /// Append an axis.
    Axis(String),
    /// Append several initial states.
    Initials(Vec<String>),
    /// Multiply the number of the n-th `key = number` line by a factor.
    Scale(usize, f64),
    /// Replace the byte at a position (modulo the length) with another.
    Byte(usize, u8),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        5 => (any::<usize>(), value()).prop_map(|(n, v)| Edit::Value(n, v)),
        8 => (any::<usize>(), factor()).prop_map(|(n, f)| Edit::Scale(n, f)),
        1 => any::<usize>().prop_map(Edit::Drop),
        3 => (any::<usize>(), key(), value()).prop_map(|(n, k, v)| Edit::Insert(n, k, v)),
        2 => axis().prop_map(Edit::Axis),
        1 => prop::collection::vec(value(), 0..4).prop_map(Edit::Initials),
        1 => (any::<usize>(), any::<u8>()).prop_map(|(n, b)| Edit::Byte(n, b)),
    ]
}

fn apply(base: &str, edits: &[Edit]) -> String {
    let mut lines: Vec<String> = base.lines().map(String::from).collect();
    let mut tail = String::new();
    let mut garble = Vec::new();
    for e in edits {
        match e {
            Edit::Value(n, v) => {
                let kv: Vec<usize> = (0..lines.len())
                    .filter(|&i| lines[i].contains(" = "))
                    .collect();
                if !kv.is_empty() {
                    let i = kv[n % kv.len()];
                    let k = lines[i].split(" = ").next().unwrap().to_string();
                    lines[i] = format!("{k} = {v}");
                }
            }
            Edit::Scale(n, f) => {
                let num: Vec<(usize, String, f64)> = lines
                    .iter()
                    .enumerate()
                    .filter_map(|(i, l)| {
                        let (k, v) = l.split_once(" = ")?;
                        let v = v.split('#').next()?.trim().parse::<f64>().ok()?;
                        Some((i, k.to_string(), v))
                    })
                    .collect();
                if !num.is_empty() {
                    let (i, k, v) = &num[n % num.len()];
                    lines[*i] = format!("{k} = {:?}", v * f);
                }
            }
            Edit::Drop(n) if !lines.is_empty() => {
                let i = n % lines.len();
                lines.remove(i);
            }
            Edit::Drop(_) => {}
            Edit::Insert(n, k, v) => {
                let i = n % (lines.len() + 1);
                lines.insert(i, format!("{k} = {v}"));
            }
            Edit::Axis(a) => tail.push_str(a),
            Edit::Initials(vs) => {
                for v in vs {
                    tail.push_str(&format!("\n[[initial]]\ndrop_height = {v}\n"));
                }
            }
            Edit::Byte(n, b) => garble.push((*n, *b)),
        }
    }
    let mut text = lines.join("\n") + &tail;
    if !garble.is_empty() {
        let mut bytes = text.into_bytes();
        for (n, b) in garble {
            if !bytes.is_empty() {
                let i = n % bytes.len();
                bytes[i] = b;
            }
        }
        text = String::from_utf8_lossy(&bytes).into_owned();
    }
    text
}

/// A refusal is one line, and not empty.
fn one_line(e: &vibrosweep::Error, text: &str) -> Result<(), TestCaseError> {
    let m = e.to_string();
    prop_assert!(
        !m.trim().is_empty() && !m.contains('\n'),
        "refusal not one line: {m:?}\n{text}"
    );
    Ok(())
}

/// Files refused at load, files loaded, instances derived, instances refused.
static TALLY: [AtomicU64; 4] = [const { AtomicU64::new(0) }; 4];

fn count(k: usize) {
    TALLY[k].fetch_add(1, Ordering::Relaxed);
}

/// Load a text and derive instances of the grid it expands to.
fn exercise(text: &str) -> Result<(), TestCaseError> {
    let sweep = match Sweep::from_toml(text, Path::new("fuzz.toml")) {
        Ok(s) => s,
        Err(e) => {
            count(0);
            return one_line(&e, text);
        }
    };
    count(1);
    let n = sweep.instance_count();
    let columns = sweep.columns();
    let probe: Vec<u64> = if n <= 32 {
        (0..n).collect()
    } else {
        vec![0, 1, n / 3, n / 2, n - 2, n - 1]
    };
    for i in probe {
        prop_assert_eq!(sweep.column_values(i).len(), columns.len());
        let _ = sweep.point(i);
        match sweep.instance(i) {
            Ok(_) => count(2),
            Err(e) => {
                count(3);
                one_line(&e, text)?
            }
        }
    }
    let summary = if n <= 32 {
        sweep.validate_all()
    } else {
        sweep.validate_sample(8)
    };
    match summary {
        Ok(s) => prop_assert_eq!(s.instances, n),
        Err(e) => one_line(&e, text)?,
    }
    Ok(())
}

#[test]
fn edited_sweep_files_load_or_refuse_in_one_line_and_their_grids_expand() {
    let cases = env_usize("VIBROSWEEP_FUZZ_CASES", 10_000) as u32;
    let seed = std::env::var("VIBROSWEEP_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .unwrap_or(FIXED_SEED);
    eprintln!("fuzz: {cases} cases, seed {seed} (replay: VIBROSWEEP_FUZZ_SEED={seed})");
    let mut seed_bytes = [0u8; 32];
    seed_bytes[..8].copy_from_slice(&seed.to_le_bytes());
    let bases = bases();
    let config = Config {
        cases,
        failure_persistence: None,
        max_shrink_iters: 2000,
        max_shrink_time: 30_000,
        ..Config::default()
    };
    let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &seed_bytes);
    let mut runner = TestRunner::new_with_rng(config, rng);
    let strategy = (0..bases.len(), prop::collection::vec(edit(), 0..5));
    let t0 = std::time::Instant::now();
    let result = runner.run(&strategy, |(b, edits)| {
        let text = apply(&bases[b], &edits);
        if let Ok(p) = std::env::var("VIBROSWEEP_FUZZ_TRACE") {
            let _ = std::fs::write(p, format!("{text}\n#### {edits:?}"));
        }
        let t = std::time::Instant::now();
        let r = exercise(&text);
        if t.elapsed() > std::time::Duration::from_millis(200) {
            eprintln!(
                "fuzz: slow case, {:.1} s:\n{text}\n{edits:?}",
                t.elapsed().as_secs_f64()
            );
        }
        r
    });
    if let Err(e) = result {
        panic!("{e}");
    }
    let [refused, loaded, derived, bad] = TALLY.each_ref().map(|t| t.load(Ordering::Relaxed));
    eprintln!(
        "fuzz: {cases} sweep files in {:.1} s: {refused} refused at load, {loaded} loaded; \
         {derived} instances derived, {bad} refused",
        t0.elapsed().as_secs_f64()
    );
    // The edits must reach the grid's expansion, not only the parser's refusals.
    assert!(loaded * 5 > u64::from(cases) && derived > 0 && bad > 0);
}
