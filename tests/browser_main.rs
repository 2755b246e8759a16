//! The report in a headless browser: `vibrosweep report` of a bundled sweep's run renders in
//! Chromium, every image decodes (the page's own script says so in the DOM), text from the
//! sweep file stays text, and the regions table equals `regions`' CSV. libtest-mimic, so
//! that without `chromium` the test shows as ignored; under CI (`CI` truthy) it fails instead.

mod common;

use std::path::Path;
use std::process::Command;

use common::{run_in, stderr};

/// The Chromium command on this machine, if any.
fn chromium() -> Option<&'static str> {
    ["chromium", "chromium-browser"].into_iter().find(|name| {
        Command::new(name)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    })
}

/// Text of a DOM dump's cell back to the characters (the serialiser escapes &, <, >, nbsp).
fn unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&#39;", "'")
        .replace("&nbsp;", "\u{a0}")
        .replace("&amp;", "&")
}

/// The cells of each row of the table with this id in a serialised DOM.
fn table_rows(dom: &str, id: &str) -> Vec<Vec<String>> {
    let start = dom
        .find(&format!("<table id=\"{id}\">"))
        .unwrap_or_else(|| panic!("no table {id}"));
    let body = &dom[start..start + dom[start..].find("</table>").expect("the table ends")];
    body.split("<tr>")
        .skip(1)
        .map(|row| {
            row.split(['<'])
                .filter_map(|part| {
                    part.strip_prefix("td>")
                        .or_else(|| part.strip_prefix("th>"))
                })
                .map(unescape)
                .collect()
        })
        .collect()
}

fn report_in_chromium(browser: &str) {
    let dir = tempfile::tempdir().unwrap();
    let kinematic = std::fs::read_to_string(common::root().join("sweeps/kinematic.toml")).unwrap();
    let text = format!(
        "{kinematic}\n# A note with markup: <script>alert(1)</script> & \"quotes\"\n[[plot]]\nkind = \"line\"\nmetric = \"regime\"\naxes = [\"machine.throw_number\"]\nwhere = {{ \"drive.frequency\" = 50 }}\ntitle = \"regime at 50 Hz <i>&</i>\"\n"
    );
    let sweep = dir.path().join("study.toml");
    std::fs::write(&sweep, text).unwrap();
    for args in [
        vec!["run", "study.toml", "--out", "k.csv"],
        vec!["regions", "k.csv"],
        vec!["report", "k.csv"],
    ] {
        let o = run_in(dir.path(), &args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    }
    let page = dir.path().join("k.report.html");
    let dom = dump_dom(browser, &page);
    // 3 maps (speed, regime, direction) and the declared figure.
    assert!(
        dom.contains("id=\"images-status\">all 4 images loaded<"),
        "images: {}",
        status_of(&dom)
    );
    // The sweep file's markup is text: the only script is the page's own.
    assert_eq!(dom.matches("<script").count(), 1);
    assert!(dom.contains("&lt;script&gt;alert(1)&lt;/script&gt; &amp;"));
    // The regions table is the regions CSV, record by record.
    let mut rd = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_path(dir.path().join("k.regions.csv"))
        .unwrap();
    let records: Vec<Vec<String>> = rd
        .records()
        .map(|r| r.unwrap().iter().map(str::to_string).collect())
        .collect();
    assert!(records.len() > 1, "the bundled sweep has unstable regions");
    assert_eq!(table_rows(&dom, "regions"), records);
}

/// The `#images-status` text of a DOM dump, for a failure's message.
fn status_of(dom: &str) -> &str {
    dom.find("id=\"images-status\"")
        .map(|i| &dom[i..(i + 80).min(dom.len())])
        .unwrap_or("no #images-status")
}

/// The page's DOM after its scripts ran (headless, no sandbox: CI runs as root).
fn dump_dom(browser: &str, page: &Path) -> String {
    let url = format!("file://{}", page.canonicalize().unwrap().display());
    let o = Command::new("timeout")
        .args([
            "120",
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
        ])
        .args(["--virtual-time-budget=10000", "--dump-dom", &url])
        .output()
        .expect("chromium runs");
    assert!(
        o.status.success(),
        "chromium: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

fn main() {
    let args = libtest_mimic::Arguments::from_args();
    let browser = chromium();
    let ignore = browser.is_none() && !common::truthy("CI");
    if ignore {
        common::say("no chromium: the browser test is ignored (apt-get install chromium; with CI set it fails instead)");
    }
    let trial = libtest_mimic::Trial::test(
        "report_renders_in_chromium_with_every_image_and_the_regions_table",
        move || {
            let browser =
                browser.ok_or("chromium is not installed (Debian: apt-get install chromium)")?;
            let t0 = std::time::Instant::now();
            report_in_chromium(browser);
            common::say(&format!(
                "report in chromium: {:.1} s",
                t0.elapsed().as_secs_f64()
            ));
            Ok(())
        },
    )
    .with_ignored_flag(ignore);
    libtest_mimic::run(&args, vec![trial]).exit()
}
