//! A study's report: one self-contained HTML page (images as `data:` URIs, no script or
//! style fetched) with the sweep file, the run's metadata, the maps (transport speed, regime,
//! direction), the unstable regions' table (the same records as `regions` writes) and the
//! figures the sweep file declares. Every text from the sweep file, the metadata or the CSV
//! is escaped. An inline script writes `all N images loaded` into `#images-status` once
//! every image has decoded, for a browser test to read.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use sha2::{Digest, Sha256};

use crate::error::{Error, Result};
use crate::output::RunMeta;
use crate::plot::{self, PlotRequest};
use crate::regions;
use crate::results::Table;

/// HTML-escape text (element content and attribute values).
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// What the report holds (for the caller's message).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ReportOutcome {
    /// The page written.
    pub file: PathBuf,
    /// Images embedded.
    pub images: usize,
    /// Unstable regions listed.
    pub regions: usize,
    /// What could not be shown, in words (a missing sweep file, a map that cannot be drawn).
    pub notes: Vec<String>,
}

/// One embedded figure: caption and data URI.
struct Figure {
    caption: String,
    uri: String,
}

/// Draw a request to a temporary image beside `out` and return it as a data URI.
fn embed(table: &Table, req: &PlotRequest, out: &Path, k: usize, svg: bool) -> Result<String> {
    let ext = if svg { "svg" } else { "png" };
    let tmp = out.with_file_name(format!(
        ".{}.{}.{k}.{ext}",
        out.file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default(),
        std::process::id()
    ));
    let drawn = plot::plot(table, req, &tmp);
    let bytes = std::fs::read(&tmp);
    let _ = std::fs::remove_file(&tmp);
    drawn?;
    let bytes = bytes.map_err(|cause| Error::Io { path: tmp, cause })?;
    let mime = if svg { "image/svg+xml" } else { "image/png" };
    Ok(format!(
        "data:{mime};base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    ))
}

/// The sweep file a run names in its metadata: as written (relative to where it ran), else
/// beside the CSV by its file name.
fn find_sweep(meta_sweep: &str, csv: &Path) -> Option<PathBuf> {
    let p = PathBuf::from(meta_sweep);
    if p.is_file() {
        return Some(p);
    }
    let beside = csv.parent()?.join(p.file_name()?);
    beside.is_file().then_some(beside)
}

/// Write the report of a results CSV to `out`.
pub fn write(csv: &Path, out: &Path) -> Result<ReportOutcome> {
    let table = Table::load(csv)?;
    let mut notes = Vec::new();
    let meta_path = RunMeta::path_for(csv);
    let meta: Option<toml::Table> = std::fs::read_to_string(&meta_path)
        .ok()
        .and_then(|t| t.parse().ok());
    if meta.is_none() {
        notes.push(format!("no readable metadata file {}", meta_path.display()));
    }
    let meta_str = |k: &str| {
        meta.as_ref()
            .and_then(|m| m.get(k))
            .and_then(|v| v.as_str())
            .map(str::to_string)
    };
    // The sweep file: its text (checked against the recorded hash) and its declared figures.
    let mut sweep_text = None;
    let mut declared = Vec::new();
    match meta_str("sweep").and_then(|s| find_sweep(&s, csv)) {
        Some(path) => {
            let text = std::fs::read_to_string(&path).map_err(|cause| Error::Io {
                path: path.clone(),
                cause,
            })?;
            let hash: String = Sha256::digest(text.as_bytes())
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect();
            if meta_str("sweep_sha256").is_some_and(|h| h != hash) {
                notes.push(format!(
                    "{} changed since the run (its SHA-256 differs from the metadata's)",
                    path.display()
                ));
            }
            match crate::sweep::Sweep::from_toml(&text, &path) {
                Ok(sw) => declared = sw.plots.clone(),
                Err(e) => notes.push(format!("declared figures not drawn: {e}")),
            }
            sweep_text = Some((path, text));
        }
        None => notes.push("the sweep file named in the metadata was not found".into()),
    }
    let mut maps = Vec::new();
    let mut k = 0;
    // A ramp run's rows are walks: their overview is the ramp plot of its numeric metrics.
    let overview: &[&str] = if table.column("branch").is_some() {
        &["transport_speed", "amp_x", "amp_y"]
    } else {
        &["transport_speed", "regime", "direction"]
    };
    for &metric in overview {
        if table.column(metric).is_none() {
            continue;
        }
        k += 1;
        match embed(
            &table,
            &plot::overview_request(&table, metric),
            out,
            k,
            false,
        ) {
            Ok(uri) => maps.push(Figure {
                caption: metric.into(),
                uri,
            }),
            Err(e) => notes.push(format!("map of {metric} not drawn: {e}")),
        }
    }
    let mut figures = Vec::new();
    for d in &declared {
        k += 1;
        let svg = d
            .file
            .as_ref()
            .and_then(|f| f.extension())
            .is_some_and(|e| e.eq_ignore_ascii_case("svg"));
        let caption = d
            .title
            .clone()
            .unwrap_or_else(|| format!("{} ({})", d.metric, d.kind));
        match embed(&table, &plot::request_of(d), out, k, svg) {
            Ok(uri) => figures.push(Figure { caption, uri }),
            Err(e) => notes.push(format!("declared figure {caption} not drawn: {e}")),
        }
    }
    let found = regions::find(&table, &regions::parse_criteria(None)?);
    let page = page(
        &table,
        meta.as_ref(),
        sweep_text.as_ref(),
        &maps,
        &found,
        &figures,
        &notes,
    );
    std::fs::write(out, page).map_err(|cause| Error::Io {
        path: out.to_path_buf(),
        cause,
    })?;
    Ok(ReportOutcome {
        file: out.to_path_buf(),
        images: maps.len() + figures.len(),
        regions: found.regions.len(),
        notes,
    })
}

const STYLE: &str = "body{font-family:'DejaVu Sans',sans-serif;margin:2em;color:#222;max-width:1300px}\
table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #bbb;padding:2px 8px;text-align:left;font-size:90%}\
pre{background:#f4f4f4;padding:1em;overflow:auto;font-size:85%}figure{display:inline-block;margin:0.5em}\
img{max-width:100%;border:1px solid #ddd}.note{color:#a40}";

const SCRIPT: &str = "(function(){function check(){var imgs=document.images,ok=0;\
for(var i=0;i<imgs.length;i++){if(imgs[i].complete&&imgs[i].naturalWidth>0){ok++;}}\
document.getElementById('images-status').textContent=(ok===imgs.length?'all '+ok+' images loaded':ok+' of '+imgs.length+' images loaded');}\
if(document.readyState==='complete'){check();}else{window.addEventListener('load',check);}})();";

/// The page's HTML.
fn page(
    table: &Table,
    meta: Option<&toml::Table>,
    sweep: Option<&(PathBuf, String)>,
    maps: &[Figure],
    found: &regions::Regions,
    figures: &[Figure],
    notes: &[String],
) -> String {
    let name = table
        .path
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>vibrosweep report: {}</title><style>{STYLE}</style></head><body>\n<h1>vibrosweep report: {}</h1>\n<p>{} rows; axes: {}</p>\n",
        escape(&name),
        escape(&name),
        table.rows.len(),
        escape(&table.axis_names())
    );
    for n in notes {
        let _ = writeln!(h, "<p class=\"note\">note: {}</p>", escape(n));
    }
    h.push_str("<h2>Run</h2>\n<table id=\"meta\">\n");
    for (k, v) in meta.into_iter().flatten() {
        let v = v
            .as_str()
            .map(str::to_string)
            .unwrap_or_else(|| v.to_string());
        let _ = writeln!(h, "<tr><th>{}</th><td>{}</td></tr>", escape(k), escape(&v));
    }
    h.push_str("</table>\n<h2>Sweep file</h2>\n");
    match sweep {
        Some((path, text)) => {
            let _ = writeln!(
                h,
                "<p>{}</p>\n<pre id=\"sweep\">{}</pre>",
                escape(&path.display().to_string()),
                escape(text)
            );
        }
        None => h.push_str("<p>not found</p>\n"),
    }
    h.push_str("<h2>Maps</h2>\n");
    figures_html(&mut h, maps);
    h.push_str("<h2>Unstable regions</h2>\n");
    let _ = writeln!(
        h,
        "<p>{} of {} grid points unstable, in {} regions; criteria: {}{}</p>",
        found.unstable_points,
        found.grid_points,
        found.regions.len(),
        escape(&found.used.join(", ")),
        if found.skipped.is_empty() {
            String::new()
        } else {
            format!(
                "; skipped (no column): {}",
                escape(
                    &found
                        .skipped
                        .iter()
                        .map(|(c, _)| *c)
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            )
        }
    );
    h.push_str("<table id=\"regions\">\n");
    for (i, rec) in regions::csv_records(found).iter().enumerate() {
        let tag = if i == 0 { "th" } else { "td" };
        h.push_str("<tr>");
        for c in rec {
            let _ = write!(h, "<{tag}>{}</{tag}>", escape(c));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n<h2>Declared figures</h2>\n");
    if figures.is_empty() {
        h.push_str("<p>none ([[plot]] tables in the sweep file declare them)</p>\n");
    }
    figures_html(&mut h, figures);
    let _ = write!(
        h,
        "<p id=\"images-status\">images loading</p>\n<script>{SCRIPT}</script>\n</body></html>\n"
    );
    h
}

fn figures_html(h: &mut String, figs: &[Figure]) {
    for f in figs {
        let _ = writeln!(
            h,
            "<figure><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>",
            f.uri,
            escape(&f.caption),
            escape(&f.caption)
        );
    }
}
