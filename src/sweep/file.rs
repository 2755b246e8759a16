//! The raw sweep file as serde reads it, and the one-line rendering of TOML and serde errors.
//!
//! Nothing here checks ranges or combinations: [`super::Sweep::from_toml`] validates the raw
//! structs (ripgrep's low/high split). Every section refuses unknown keys.

use std::fmt;

use serde::de::value::{MapAccessDeserializer, SeqAccessDeserializer};
use serde::de::{MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer};

use crate::model::params::{
    DriveParams, ImpulseParams, InitialParams, MachineParams, MaterialParams, TrayParams,
};

use super::text::closest;

/// What to do when the step is coarser than a compliant contact needs (MODEL.md sections 3, 5).
#[derive(Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StepCheck {
    /// Refuse the instance (and so the sweep).
    #[default]
    Refuse,
    /// Use a finer step that resolves the contact.
    Refine,
    /// Keep the step and flag the instance `unresolved_contact`.
    Flag,
}

/// The whole sweep file.
#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct SweepFile {
    /// Optional name of the sweep.
    pub name: Option<String>,
    /// Optional CSV path, relative to the current directory.
    pub output: Option<String>,
    /// `[run]`: time spans and the step (required keys are checked later).
    #[serde(default)]
    pub run: RunFile,
    /// `[machine]`
    #[serde(default)]
    pub machine: MachineParams,
    /// `[drive]`
    #[serde(default)]
    pub drive: DriveParams,
    /// `[impulse]`
    #[serde(default)]
    pub impulse: ImpulseParams,
    /// `[tray]`
    #[serde(default)]
    pub tray: TrayParams,
    /// `[material]`
    #[serde(default)]
    pub material: MaterialParams,
    /// `[initial]` or `[[initial]]` (None = not given).
    pub initial: Option<Initials>,
    /// `[[axis]]` in file order.
    #[serde(default)]
    pub axis: Vec<AxisFile>,
    /// `[[plot]]`: the figures a run draws beside its CSV (checked in `super::plots`).
    #[serde(default)]
    pub plot: Vec<PlotFile>,
    /// `[ramp]`: quasi-static continuation (checked in `super::ramp`).
    pub ramp: Option<RampFile>,
    /// `[basins]`: random initial states per point (checked in `crate::analysis::basins`).
    pub basins: Option<BasinsFile>,
}

/// `[ramp]` as written (MODEL.md section 8, Ramp).
#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct RampFile {
    pub key: Option<String>,
    pub values: Option<Vec<f64>>,
    pub linspace: Option<Vec<f64>>,
    pub logspace: Option<Vec<f64>>,
    pub direction: Option<String>,
    pub settle_cycles: Option<f64>,
    pub measure_cycles: Option<f64>,
    pub first_settle_cycles: Option<f64>,
}

/// `[basins]` as written; numbers as f64 so that `32.5` gets a key-named message.
#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct BasinsFile {
    pub states: Option<f64>,
    pub seed: Option<f64>,
}

/// One `[[plot]]` as written.
#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct PlotFile {
    pub kind: Option<String>,
    pub metric: Option<String>,
    pub axes: Option<Vec<String>>,
    pub facet: Option<String>,
    pub file: Option<String>,
    pub title: Option<String>,
    #[serde(rename = "where")]
    pub conditions: Option<toml::Table>,
}

/// `[run]` as written; numbers are read as f64 so that `50.0` and `50.5` get key-named messages.
#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct RunFile {
    pub settle_cycles: Option<f64>,
    pub settle_time: Option<f64>,
    pub measure_cycles: Option<f64>,
    pub measure_time: Option<f64>,
    pub steps_per_cycle: Option<f64>,
    pub dt: Option<f64>,
    pub step_check: Option<StepCheck>,
    pub period_max: Option<f64>,
    pub ensemble: Option<f64>,
    pub poincare: Option<f64>,
    pub lyapunov: Option<bool>,
}

/// One `[[axis]]`: a key with one generator, or a `zip` of such entries.
#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct AxisFile {
    pub key: Option<String>,
    pub values: Option<Vec<f64>>,
    pub linspace: Option<Vec<f64>>,
    pub logspace: Option<Vec<f64>>,
    pub zip: Option<Vec<ZipEntry>>,
}

/// One entry of a zipped axis.
#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct ZipEntry {
    pub key: Option<String>,
    pub values: Option<Vec<f64>>,
    pub linspace: Option<Vec<f64>>,
    pub logspace: Option<Vec<f64>>,
}

/// The initial states: `[initial]` (one table) or `[[initial]]` (an array of tables).
#[derive(Debug, Default)]
pub(crate) struct Initials(pub Vec<InitialParams>);

impl<'de> Deserialize<'de> for Initials {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Initials;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a table [initial] or an array of tables [[initial]]")
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Initials, A::Error> {
                InitialParams::deserialize(MapAccessDeserializer::new(map))
                    .map(|p| Initials(vec![p]))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<Initials, A::Error> {
                Vec::<InitialParams>::deserialize(SeqAccessDeserializer::new(seq)).map(Initials)
            }
        }
        d.deserialize_any(V)
    }
}

/// Parse the text of a sweep file; the error is one line naming the line, or the key and value.
pub(crate) fn parse(text: &str) -> Result<SweepFile, String> {
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| syntax_error(text, &e))?;
    let value = toml::Value::Table(table);
    serde_path_to_error::deserialize(value.clone()).map_err(|e| {
        let (path, message) = (e.path().clone(), e.into_inner());
        schema_error(&value, &path, message.message())
    })
}

/// `line 3, column 7: expected '='` from a toml syntax error.
fn syntax_error(text: &str, e: &toml::de::Error) -> String {
    let message = one_line(e.message());
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            let text_line = text[span.start.min(text.len())..]
                .split('\n')
                .next()
                .unwrap_or("");
            let shown = before.rsplit('\n').next().unwrap_or("").to_string() + text_line;
            format!(
                "line {line}, column {column}: {message} (in `{}`)",
                clip(shown.trim())
            )
        }
        None => message,
    }
}

/// `material.mass = "heavy": invalid type: ...`, with serde's wording made TOML's.
fn schema_error(root: &toml::Value, path: &serde_path_to_error::Path, message: &str) -> String {
    use serde_path_to_error::Segment;
    let mut shown = String::new();
    let mut value = Some(root);
    for seg in path.iter() {
        match seg {
            Segment::Map { key } => {
                if !shown.is_empty() {
                    shown.push('.');
                }
                shown.push_str(key);
                value = value.and_then(|v| v.get(key.as_str()));
            }
            Segment::Seq { index } => {
                // Arrays of tables have no index in TOML: count the blocks from 1, as a reader does.
                shown.push_str(&format!(" {}", index + 1));
                value = value.and_then(|v| v.get(*index));
            }
            Segment::Enum { .. } | Segment::Unknown => value = None,
        }
    }
    let message = rewrite_serde_message(message);
    let shown_value = value.map(short_value);
    match (shown.is_empty(), shown_value) {
        (true, _) => message,
        (false, Some(v)) => format!("{shown} = {v}: {message}"),
        (false, None) => format!("{shown}: {message}"),
    }
}

/// Turn serde's `unknown field` / `unknown variant` messages into the sweep file's words.
fn rewrite_serde_message(message: &str) -> String {
    let message = one_line(message);
    for (prefix, what) in [("unknown field `", "key"), ("unknown variant `", "value")] {
        let Some(rest) = message.strip_prefix(prefix) else {
            continue;
        };
        let Some((given, tail)) = rest.split_once('`') else {
            continue;
        };
        let allowed: Vec<&str> = tail.split('`').skip(1).step_by(2).collect();
        if allowed.is_empty() {
            return format!("unknown {what}; this table takes no keys");
        }
        let mut out = format!("unknown {what}; allowed: {}", allowed.join(", "));
        let close = closest(given, allowed.iter().copied());
        if !close.is_empty() {
            out.push_str(&format!(" (did you mean {}?)", close.join(" or ")));
        }
        return out;
    }
    message
}

/// A value as TOML writes it, on one line and at most 60 characters.
fn short_value(v: &toml::Value) -> String {
    clip(&one_line(&v.to_string()))
}

/// At most 60 characters of `s`.
fn clip(s: &str) -> String {
    if s.chars().count() > 60 {
        format!("{}...", s.chars().take(57).collect::<String>())
    } else {
        s.to_string()
    }
}

/// Collapse a message onto one line.
pub(crate) fn one_line(s: &str) -> String {
    s.split('\n')
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}
