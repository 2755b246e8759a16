//! Plots, oscillograms and unstable regions: the marching squares against analytic fields,
//! the `plot`, `trace --plot` and `regions` commands on runs and on results whose content is
//! known, bad input as one-line errors.

use std::collections::HashMap;
use std::path::Path;

use vibrosweep::plot::contour::contour;
use vibrosweep::plot::{plot, PlotKind, PlotRequest};
use vibrosweep::regions;
use vibrosweep::results::Table;

use crate::common::{run_in, stderr, temp_with, SMALL};

/// Width and height of a PNG file, after decoding every pixel.
pub fn png_size(path: &Path) -> (u32, u32) {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert!(
        buf.iter().any(|&b| b != 255),
        "{}: all white",
        path.display()
    );
    (info.width, info.height)
}

#[test]
fn contour_of_a_circle_lies_on_it_and_closes() {
    let (n, c, r) = (41usize, 20.0, 12.3);
    let f: Vec<f64> = (0..n * n)
        .map(|k| {
            let (i, j) = ((k % n) as f64, (k / n) as f64);
            (i - c).powi(2) + (j - c).powi(2) - r * r
        })
        .collect();
    let segs = contour(&f, n, n, 0.0);
    assert!(!segs.is_empty());
    let mut length = 0.0;
    let mut ends: HashMap<(i64, i64), usize> = HashMap::new();
    for s in &segs {
        for p in s {
            let d = ((p.0 - c).powi(2) + (p.1 - c).powi(2)).sqrt();
            // Linear interpolation of x^2 across a unit step misplaces the crossing by at
            // most 1/(8 r) of a step.
            assert!((d - r).abs() <= 1.0 / (8.0 * r) + 1e-12, "{p:?} at {d}");
            *ends
                .entry(((p.0 * 1e9).round() as i64, (p.1 * 1e9).round() as i64))
                .or_default() += 1;
        }
        length += ((s[0].0 - s[1].0).powi(2) + (s[0].1 - s[1].1).powi(2)).sqrt();
    }
    // A closed curve: every end is shared by exactly two segments.
    assert!(ends.values().all(|&k| k == 2), "open ends");
    let circumference = 2.0 * std::f64::consts::PI * r;
    assert!(
        (length / circumference - 1.0).abs() < 0.01,
        "{length} vs {circumference}"
    );
}

#[test]
fn contour_of_a_plane_is_its_line_and_skips_nan_cells() {
    let (nx, ny) = (8usize, 5usize);
    let mut f: Vec<f64> = (0..nx * ny).map(|k| (k % nx) as f64 - 3.25).collect();
    let segs = contour(&f, nx, ny, 0.0);
    assert_eq!(segs.len(), ny - 1);
    for s in &segs {
        assert_eq!((s[0].0, s[1].0), (3.25, 3.25));
        assert_eq!((s[0].1 - s[1].1).abs(), 1.0);
    }
    // A NaN corner drops the two cells that share it on the crossing.
    f[2 * nx + 3] = f64::NAN;
    assert_eq!(contour(&f, nx, ny, 0.0).len(), ny - 1 - 2);
    // The level is a parameter: x = 5.5 crosses between columns 5 and 6.
    let g: Vec<f64> = (0..nx * ny).map(|k| (k % nx) as f64).collect();
    assert!(contour(&g, nx, ny, 5.5)
        .iter()
        .all(|s| s[0].0 == 5.5 && s[1].0 == 5.5));
}

#[test]
fn contour_saddle_follows_the_centre() {
    // Corners (0,0) and (1,1) above, the centre's mean above: they join through the middle,
    // so the segments cut off the corners below, (1,0) and (0,1).
    let f = [1.0, -1.0, -1.0, 1.2]; // row j = 0: (0,0), (1,0); row 1: (0,1), (1,1)
    let segs = contour(&f, 2, 2, 0.0);
    assert_eq!(segs.len(), 2);
    for s in &segs {
        let mid = (0.5 * (s[0].0 + s[1].0), 0.5 * (s[0].1 + s[1].1));
        let near_10 = (mid.0 - 1.0).abs() + mid.1.abs() < 1.0;
        let near_01 = mid.0.abs() + (mid.1 - 1.0).abs() < 1.0;
        assert!(near_10 || near_01, "{s:?}");
    }
    // Centre below: the corners above, (0,0) and (1,1), are the ones cut off.
    let f = [1.0, -1.0, -1.0, 0.5];
    let segs = contour(&f, 2, 2, 0.0);
    assert_eq!(segs.len(), 2);
    for s in &segs {
        let mid = (0.5 * (s[0].0 + s[1].0), 0.5 * (s[0].1 + s[1].1));
        assert!(
            mid.0 + mid.1 < 1.0 - 0.2 || mid.0 + mid.1 > 1.0 + 0.2,
            "{s:?}"
        );
    }
}

/// A results CSV of `nf` x `na` grid points (frequency slowest) whose cells `row(i, j)` gives:
/// transport_speed, period, regime, direction, amp_spread, gap_closed; `extra` adds columns.
fn synthetic(
    dir: &Path,
    name: &str,
    nf: usize,
    na: usize,
    extra: &[&str],
    row: impl Fn(usize, usize) -> Vec<String>,
) -> std::path::PathBuf {
    let mut text = String::from(
        "instance,drive.frequency,machine.amplitude,transport_speed,period,regime,direction,amp_spread,gap_closed,painleve",
    );
    for e in extra {
        text.push(',');
        text.push_str(e);
    }
    text.push('\n');
    for i in 0..nf {
        for j in 0..na {
            let f = 10.0 + 10.0 * i as f64;
            let a = format!("{}e-4", j + 1);
            text.push_str(&format!("{},{f},{a},{}\n", i * na + j, row(i, j).join(",")));
        }
    }
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// A field with forward transport at low frequency and reverse at high: speed = (5 - i) mm/s
/// at frequency index i (in place at i = 5).
fn reversing(i: usize, j: usize) -> Vec<String> {
    let v = (5.0 - i as f64) * 1e-3 * (1.0 + 0.1 * j as f64);
    let dir = match i {
        0..=4 => "forward",
        5 => "in_place",
        _ => "reverse",
    };
    let regime = if j < 2 { "slide" } else { "hop" };
    vec![
        v.to_string(),
        "1".into(),
        regime.into(),
        dir.into(),
        "0".into(),
        "0".into(),
        "0".into(),
    ]
}

#[test]
fn a_map_has_the_data_range_on_its_colour_bar_and_the_zero_contour_between_senses() {
    let dir = tempfile::tempdir().unwrap();
    let csv = synthetic(dir.path(), "r.csv", 9, 4, &[], reversing);
    let table = Table::load(&csv).unwrap();
    let png = dir.path().join("speed.png");
    let done = plot(&table, &PlotRequest::new("transport_speed"), &png).unwrap();
    assert_eq!(done.kind, PlotKind::Heatmap);
    let s = done.scale.unwrap();
    let speeds = table.numbers(table.column("transport_speed").unwrap());
    let min = speeds.iter().cloned().fold(f64::INFINITY, f64::min);
    let max = speeds.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    assert_eq!((s.min, s.max), (min, max));
    assert!(s.diverging);
    // In place (i = 5) is left out of the contour: no cell joins a forward and a reverse
    // point, so nothing is drawn across the in-place column...
    assert_eq!(done.contour_segments, 0);
    assert_eq!(png_size(&png), done.size);
    // ... but with the in-place column gone, the contour runs between i = 4 and i = 6.
    let csv = synthetic(dir.path(), "r2.csv", 9, 4, &[], |i, j| {
        let mut r = reversing(i, j);
        if i == 5 {
            r[0] = "-0.0005".into();
            r[3] = "reverse".into();
        }
        r
    });
    let table = Table::load(&csv).unwrap();
    let done = plot(
        &table,
        &PlotRequest::new("transport_speed"),
        &dir.path().join("s2.svg"),
    )
    .unwrap();
    assert_eq!(done.contour_segments, 3, "one segment per row of cells");
    let svg = std::fs::read_to_string(dir.path().join("s2.svg")).unwrap();
    assert!(
        svg.contains("transport_speed = 0") && svg.contains("mm/s"),
        "legend and unit"
    );
    // Regime as categories with their counts.
    let done = plot(
        &table,
        &PlotRequest::new("regime"),
        &dir.path().join("g.png"),
    )
    .unwrap();
    assert_eq!(
        done.categories,
        vec![("slide".to_string(), 18), ("hop".to_string(), 18)]
    );
}

#[test]
fn plot_writes_png_and_svg_for_two_axes_and_a_line_for_one() {
    let (dir, sweep) = temp_with("small.toml", SMALL);
    let o = run_in(dir.path(), &["run", sweep.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = "out/small.csv";
    let o = run_in(dir.path(), &["plot", csv, "--out", "map.png"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (w, h) = png_size(&dir.path().join("map.png"));
    assert!(w >= 600 && h >= 400, "{w} x {h}");
    let o = run_in(
        dir.path(),
        &[
            "plot",
            csv,
            "--metric",
            "regime",
            "--out",
            "regime.svg",
            "--title",
            "<b>&\"x\"",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let svg = std::fs::read_to_string(dir.path().join("regime.svg")).unwrap();
    assert!(svg.starts_with("<svg"), "{}", &svg[..80]);
    assert!(
        svg.contains("&lt;b&gt;&amp;&quot;x&quot;") && !svg.contains("<b>"),
        "escaped title"
    );
    assert!(svg.contains("machine.amplitude (mm)") && svg.contains("drive.frequency (Hz)"));
    // One axis fixed: a line plot; the default file name beside the CSV.
    let o = run_in(
        dir.path(),
        &[
            "plot",
            csv,
            "--where",
            "drive.frequency=25",
            "--metric",
            "amp_x",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("line plot"), "{}", stderr(&o));
    png_size(&dir.path().join("out/small-amp_x.png"));
    // Existing image: refused without --force.
    let o = run_in(
        dir.path(),
        &[
            "plot",
            csv,
            "--where",
            "drive.frequency=25",
            "--metric",
            "amp_x",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn plot_refuses_bad_input_in_one_line() {
    let (dir, sweep) = temp_with("small.toml", SMALL);
    assert!(run_in(dir.path(), &["run", sweep.to_str().unwrap()])
        .status
        .success());
    let csv = "out/small.csv";
    for (args, needle) in [
        (
            vec!["--where", "drive.frequncy=25"],
            "\"drive.frequncy\" is not a swept axis",
        ),
        (
            vec!["--where", "drive.frequency=30"],
            "\"30\" is not a value of drive.frequency; it takes: 25, 50",
        ),
        (vec!["--where", "drive.frequency"], "must be KEY=VALUE"),
        (vec!["--metric", "speed"], "unknown metric \"speed\""),
        (vec!["--kind", "pie"], "allowed: auto, heatmap, line"),
        (
            vec!["--kind", "line"],
            "axis drive.frequency has 2 values: fix it with --where",
        ),
        (vec!["--out", "map.jpg"], "written as .png or .svg"),
        (
            vec!["--facet", "machine.amplitude", "--x", "machine.amplitude"],
            "already drawn",
        ),
    ] {
        let mut all = vec!["plot", csv];
        all.extend(args.iter().copied());
        let o = run_in(dir.path(), &all);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
        assert!(e.contains(needle), "{args:?}: {e}");
    }
}

#[test]
fn small_multiples_over_a_third_axis() {
    let (dir, sweep) = temp_with(
        "three.toml",
        &format!("{SMALL}[[axis]]\nkey = \"tray.inclination\"\nvalues = [0.0, 5.0, -5.0]\n"),
    );
    assert!(run_in(dir.path(), &["run", sweep.to_str().unwrap()])
        .status
        .success());
    let table = Table::load(&dir.path().join("out/small.csv")).unwrap();
    let mut req = PlotRequest::new("transport_speed");
    let err = plot(&table, &req, &dir.path().join("x.png"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("axis tray.inclination has 3 values"), "{err}");
    req.facet = Some("tray.inclination".into());
    let done = plot(&table, &req, &dir.path().join("facets.png")).unwrap();
    assert_eq!(done.panels, 3);
    assert_eq!(png_size(&dir.path().join("facets.png")), done.size);
}

#[test]
fn trace_plot_writes_an_oscillogram_and_a_portrait() {
    let (dir, sweep) = temp_with("small.toml", SMALL);
    let s = sweep.to_str().unwrap();
    let o = run_in(
        dir.path(),
        &[
            "trace",
            s,
            "--instance",
            "5",
            "--plot",
            "osc.png",
            "--cycles",
            "2",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let (w, h) = png_size(&dir.path().join("osc.png"));
    assert!(h > w, "{w} x {h}: panels one above the other");
    // With the settling part: the window's start inside the cycles drawn; and a CSV too.
    let o = run_in(
        dir.path(),
        &[
            "trace",
            s,
            "--instance",
            "5",
            "--plot",
            "p.svg",
            "--from-cycle",
            "3",
            "--cycles",
            "4",
            "--out",
            "t.csv",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let svg = std::fs::read_to_string(dir.path().join("p.svg")).unwrap();
    assert!(svg.contains("the measured window starts"), "window marked");
    assert!(svg.contains("normal force N1") && svg.contains("friction force F_t"));
    assert!(std::fs::read_to_string(dir.path().join("t.csv"))
        .unwrap()
        .starts_with("t,x,y"));
    let o = run_in(
        dir.path(),
        &[
            "trace",
            s,
            "--instance",
            "5",
            "--plot",
            "pp.png",
            "--portrait",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    png_size(&dir.path().join("pp.png"));
    let o = run_in(
        dir.path(),
        &[
            "trace",
            s,
            "--instance",
            "5",
            "--plot",
            "q.png",
            "--cycles",
            "11",
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--cycles 11: must be in 1..=10"),
        "{}",
        stderr(&o)
    );
}

/// A 7 x 6 grid with two unstable regions that touch only diagonally, and one stopped point:
///
/// ```text
///  j\i 0 1 2 3 4 5 6
///   5  . . . . . . .
///   4  . . . . . S .      S: stopped (gap_closed)
///   3  . . . . . . .
///   2  . . A P . . .      A: aperiodic (period 0), P: period 2
///   1  . . A . . . .
///   0  P P . . . . .      (touches A at (2,1) only diagonally)
/// ```
fn regions_row(i: usize, j: usize) -> Vec<String> {
    let (period, regime, gap) = match (i, j) {
        (2, 1) | (2, 2) => ("0", "aperiodic", "0"),
        (3, 2) | (0, 0) | (1, 0) => ("2", "hop", "0"),
        (5, 4) => ("0", "stopped", "1"),
        _ => ("1", "hop", "0"),
    };
    let speed = 0.01 * (i as f64 + 1.0);
    vec![
        speed.to_string(),
        period.into(),
        regime.into(),
        "forward".into(),
        "0".into(),
        gap.into(),
        "0".into(),
    ]
}

#[test]
fn regions_are_connected_sets_with_their_boxes_and_criteria() {
    let dir = tempfile::tempdir().unwrap();
    let csv = synthetic(dir.path(), "g.csv", 7, 6, &[], regions_row);
    let table = Table::load(&csv).unwrap();
    let all = regions::parse_criteria(None).unwrap();
    let r = regions::find(&table, &all);
    assert_eq!(r.grid_points, 42);
    assert_eq!(r.unstable_points, 6);
    assert!(r
        .skipped
        .iter()
        .any(|(c, col)| *c == "sensitive" && *col == "sensitive"));
    let sizes: Vec<usize> = r.regions.iter().map(|g| g.points).collect();
    assert_eq!(sizes, vec![3, 2, 1]);
    let first = &r.regions[0];
    assert_eq!(
        (first.lo.clone(), first.hi.clone()),
        (vec![30.0, 2e-4], vec![40.0, 3e-4])
    );
    assert_eq!(first.criteria, vec![("period", 3), ("aperiodic", 2)]);
    assert_eq!(r.regions[1].criteria, vec![("period", 2)]);
    assert_eq!(
        (r.regions[1].lo.clone(), r.regions[1].hi.clone()),
        (vec![10.0, 1e-4], vec![20.0, 1e-4])
    );
    assert_eq!(r.regions[2].criteria, vec![("period", 1), ("stopped", 1)]);
    // Only aperiodic: one region of two points.
    let only = regions::parse_criteria(Some("aperiodic")).unwrap();
    let r2 = regions::find(&table, &only);
    assert_eq!(
        r2.regions.iter().map(|g| g.points).collect::<Vec<_>>(),
        vec![2]
    );
    let Err(e) = regions::parse_criteria(Some("aperiodic,chaos")) else {
        panic!("chaos accepted")
    };
    assert!(e.to_string().contains("unknown criterion \"chaos\""), "{e}");

    // Robust windows at >= 0.055 m/s: i >= 5 (60, 70 Hz) minus the stopped point: one window
    // of 11 points whose best point is the corner (6, 0), 5 grid steps from the nearest
    // unstable points: |6-3| + |0-2| from P(3,2), |6-5| + |0-4| from S, |6-2| + |0-1| from A.
    let w = regions::windows(&table, &r, 0.055).unwrap();
    assert_eq!(w.len(), 1);
    assert_eq!(w[0].points, 11);
    assert_eq!(w[0].margin, Some(5));
    assert_eq!(w[0].best, vec![70.0, 1e-4]);
    // With a sensitive column: the criterion is used, and a sensitive point is no window.
    let csv = synthetic(dir.path(), "s.csv", 7, 6, &["sensitive"], |i, j| {
        let mut r = regions_row(i, j);
        r.push(if (i, j) == (5, 0) { "1" } else { "0" }.into());
        r
    });
    let table = Table::load(&csv).unwrap();
    let r = regions::find(&table, &all);
    assert!(r.used.contains(&"sensitive") && !r.skipped.iter().any(|(c, _)| *c == "sensitive"));
    assert_eq!(r.unstable_points, 7);
    let w = regions::windows(&table, &r, 0.055).unwrap();
    assert_eq!(w[0].points, 10);
}

#[test]
fn regions_command_on_a_bundled_sweep_covers_every_unstable_row() {
    let dir = tempfile::tempdir().unwrap();
    let root = crate::common::root();
    let sweep = root.join("sweeps/kinematic.toml");
    let o = run_in(
        dir.path(),
        &["run", sweep.to_str().unwrap(), "--out", "k.csv"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run_in(dir.path(), &["regions", "k.csv", "--target-speed", "0.05"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(text.contains("unstable points in"), "{text}");
    let table = Table::load(&dir.path().join("k.csv")).unwrap();
    let mut rd = csv::Reader::from_path(dir.path().join("k.regions.csv")).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(str::to_string).collect();
    let boxes: Vec<Vec<String>> = rd
        .records()
        .map(|r| r.unwrap().iter().map(str::to_string).collect())
        .collect();
    // Every row that meets a criterion lies inside some region's box.
    let (period, regime) = (
        table.column("period").unwrap(),
        table.column("regime").unwrap(),
    );
    let keys: Vec<(usize, usize)> = table
        .axes
        .iter()
        .map(|a| {
            let k = header
                .iter()
                .position(|h| *h == format!("{}_min", a.key))
                .unwrap();
            (table.column(&a.key).unwrap(), k)
        })
        .collect();
    let mut unstable = 0;
    for row in &table.rows {
        if row[period] == "1" && row[regime] != "aperiodic" {
            continue;
        }
        unstable += 1;
        let inside = boxes.iter().any(|b| {
            keys.iter().all(|&(c, k)| {
                let v: f64 = row[c].parse().unwrap();
                b[k].parse::<f64>().unwrap() <= v && v <= b[k + 1].parse::<f64>().unwrap()
            })
        });
        assert!(inside, "{row:?}");
    }
    assert!(unstable > 0, "the bundled sweep has unstable points");
}

#[test]
fn declared_figures_are_drawn_beside_the_csv() {
    let text = format!(
        "{SMALL}
[[plot]]
kind = \"heatmap\"
metric = \"transport_speed\"
axes = [\"drive.frequency\", \"machine.amplitude\"]
file = \"figs/speed.svg\"
title = \"<script>alert('x')</script> & co\"

[[plot]]
kind = \"line\"
metric = \"regime\"
axes = [\"machine.amplitude\"]
where = {{ \"drive.frequency\" = 50 }}

[[plot]]
metric = \"direction\"
file = \"direction.png\"
"
    );
    let (dir, sweep) = temp_with("figs.toml", &text);
    let o = run_in(dir.path(), &["run", sweep.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert_eq!(e.matches("figure: ").count(), 3, "{e}");
    let svg = std::fs::read_to_string(dir.path().join("out/figs/speed.svg")).unwrap();
    assert!(
        svg.contains("&lt;script&gt;alert(&apos;x&apos;)&lt;/script&gt; &amp; co"),
        "escaped"
    );
    assert!(!svg.contains("<script"));
    png_size(&dir.path().join("out/small-regime.png"));
    png_size(&dir.path().join("out/direction.png"));
}

#[test]
fn bad_plot_tables_are_refused_in_one_line() {
    for (table, needle) in [
        ("kind = \"pie\"\nmetric = \"regime\"", "plot 1.kind = \"pie\": allowed: auto, heatmap, line"),
        ("metric = \"speed\"", "plot 1.metric = \"speed\": not a metric column"),
        ("kind = \"line\"", "plot 1: give metric"),
        ("metric = \"regime\"\naxes = [\"drive.freq\"]", "plot 1.axes = \"drive.freq\": not a swept key of this sweep"),
        ("kind = \"line\"\nmetric = \"regime\"\naxes = [\"drive.frequency\", \"machine.amplitude\"]", "a line plot takes one axis"),
        ("metric = \"regime\"\nwhere = { \"drive.frequency\" = 30 }", "plot 1.where.drive.frequency = 30: not a value of the axis; it takes: 25, 50"),
        ("metric = \"regime\"\nfile = \"../up.png\"", "must be a relative path inside the CSV's folder"),
        ("metric = \"regime\"\nfile = \"x.jpg\"", "must end in .png or .svg"),
        ("metric = \"regime\"\ncolour = \"red\"", "plot 1.colour = \"red\": unknown key; allowed: kind, metric, axes, facet, file, title, where"),
        ("metric = \"regime\"\naxes = [\"drive.frequency\"]\nfacet = \"drive.frequency\"", "one axis is named twice"),
    ] {
        let (dir, sweep) = temp_with("bad.toml", &format!("{SMALL}\n[[plot]]\n{table}\n"));
        let o = run_in(dir.path(), &["validate", sweep.to_str().unwrap()]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{table}: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{table}: {e}");
        assert!(e.contains(needle), "{table}: {e}");
    }
}

#[test]
fn several_initial_states_are_an_axis_of_a_plot_and_one_point_of_a_region() {
    let text = format!("{SMALL}[[initial]]\nvelocity_u = 0.0\n[[initial]]\nvelocity_u = 0.05\n");
    let (dir, sweep) = temp_with("init.toml", &text);
    assert!(run_in(dir.path(), &["run", sweep.to_str().unwrap()])
        .status
        .success());
    let table = Table::load(&dir.path().join("out/small.csv")).unwrap();
    assert_eq!(
        table
            .axes
            .iter()
            .map(|a| a.key.as_str())
            .collect::<Vec<_>>(),
        ["machine.amplitude", "drive.frequency", "initial"]
    );
    assert!(!table.metric_columns().contains(&"initial"));
    let err = plot(
        &table,
        &PlotRequest::new("regime"),
        &dir.path().join("x.png"),
    )
    .unwrap_err();
    assert!(
        err.to_string().contains("axis initial has 2 values"),
        "{err}"
    );
    let mut req = PlotRequest::new("regime");
    req.conditions = vec!["initial=1".into()];
    plot(&table, &req, &dir.path().join("x.png")).unwrap();
    let r = regions::find(&table, &regions::parse_criteria(None).unwrap());
    assert_eq!(r.grid_points, 6);
    assert_eq!(r.axes.len(), 2);
}

#[test]
fn a_bifurcation_diagram_draws_every_poincare_sample_against_its_axis() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = crate::common::root().join("sweeps/bifurcation.toml");
    let o = run_in(
        dir.path(),
        &["run", sweep.to_str().unwrap(), "--out", "b.csv"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // The sweep declares the figure: run drew it beside the CSV.
    assert!(
        stderr(&o).contains("bifurcation diagram of 4512 Poincare samples"),
        "{}",
        stderr(&o)
    );
    assert_eq!(png_size(&dir.path().join("b-bifurcation.png")), (1000, 700));
    // Run again over it: the side table goes with the results it belongs to.
    let o = run_in(
        dir.path(),
        &["run", sweep.to_str().unwrap(), "--out", "b.csv", "--force"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!dir.path().join("b.csv.new.poincare.csv").exists());
    let table = Table::load(&dir.path().join("b.csv")).unwrap();
    let mut req = PlotRequest::new("auto");
    req.kind = PlotKind::Bifurcation;
    let svg = dir.path().join("b.svg");
    let done = plot(&table, &req, &svg).unwrap();
    // 141 throw numbers x 32 samples; auto takes the slip (a plastic lump rests at the
    // section: its gap is zero), whose samples span 0 to -0.156 m/s.
    assert_eq!((done.kind, done.points), (PlotKind::Bifurcation, 141 * 32));
    let s = done.scale.unwrap();
    assert!(s.max <= 1e-12 && (-0.16..-0.15).contains(&s.min), "{s:?}");
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        text.contains("vu_minus_vx") && text.contains("<circle"),
        "svg"
    );
    // Bad requests: one line each, exit 2.
    for (args, says) in [
        (vec!["--metric", "speed"], "a Poincare component"),
        (vec!["--y", "machine.throw_number"], "one axis"),
    ] {
        let mut a = vec!["plot", "b.csv", "--kind", "bifurcation", "--out", "x.png"];
        a.extend(args);
        let o = run_in(dir.path(), &a);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(
            stderr(&o).contains(says) && stderr(&o).trim().lines().count() == 1,
            "{}",
            stderr(&o)
        );
    }
    std::fs::remove_file(dir.path().join("b.csv.poincare.csv")).unwrap();
    let o = run_in(
        dir.path(),
        &["plot", "b.csv", "--kind", "bifurcation", "--out", "y.png"],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("[run] poincare = K"), "{}", stderr(&o));
    // A declared diagram needs the samples.
    let (_d, path) = temp_with(
        "p.toml",
        &format!("{SMALL}\n[[plot]]\nkind = \"bifurcation\"\n"),
    );
    let e = vibrosweep::sweep::Sweep::load(&path)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("plot 1.kind = \"bifurcation\"") && e.contains("poincare"),
        "{e}"
    );
}

/// Rows of `<csv>.jumps.csv` of each kind: (jumps, hysteresis intervals).
fn findings_of(csv: &Path) -> (usize, usize) {
    let text = std::fs::read_to_string(vibrosweep::analysis::ramp::jumps_path(csv)).unwrap();
    let count = |k: &str| {
        text.lines()
            .filter(|l| l.contains(&format!(",{k},")))
            .count()
    };
    (count("jump"), count("hysteresis"))
}

#[test]
fn a_ramp_plot_draws_both_branches_with_every_jump_and_hysteresis_interval() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = crate::common::root().join("sweeps/afr.toml");
    let o = run_in(
        dir.path(),
        &[
            "run",
            sweep.to_str().unwrap(),
            "--backend",
            "cpu",
            "--out",
            "a.csv",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = dir.path().join("a.csv");
    // The run's record, as an ordinary run's.
    let m = vibrosweep::output::RunMeta::read(&csv).unwrap().unwrap();
    assert_eq!(
        (m.status.as_str(), m.completed, m.instances),
        ("complete", 456, 456)
    );
    assert_eq!(m.committed_bytes, std::fs::metadata(&csv).unwrap().len());
    // Its report: the overview ramp plots (speed, amp_x, amp_y) and the declared figure.
    let report = run_in(dir.path(), &["report", "a.csv"]);
    assert!(
        stderr(&report).contains("report with 4 images"),
        "{}",
        stderr(&report)
    );
    let (jumps, bands) = findings_of(&csv);
    // The bundled walk finds both (the README's and docs/ramps.md's account of afr.toml).
    assert!(
        jumps >= 4 && bands >= 1,
        "jumps {jumps}, hysteresis {bands}"
    );
    // The sweep declares the figure: run drew it beside the CSV, every finding on it.
    let says = format!(
        "ramp plot of 456 rows in 4 line(s), range 1.085e-5 to 2.754e-4, {jumps} jumps, {bands} hysteresis intervals"
    );
    assert!(stderr(&o).contains(&says), "{}", stderr(&o));
    assert_eq!(png_size(&dir.path().join("a-amp_y.png")), (1000, 700));
    // The same from the library, as SVG: an arrow head (a polygon) per jump, a band per interval.
    let table = Table::load(&csv).unwrap();
    let mut req = PlotRequest::new("amp_y");
    req.kind = PlotKind::Ramp;
    let svg = dir.path().join("a.svg");
    let done = plot(&table, &req, &svg).unwrap();
    assert_eq!(
        (done.kind, done.panels, done.points, done.jumps, done.bands),
        (PlotKind::Ramp, 4, 456, jumps, bands)
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    assert_eq!(text.matches("<polygon").count(), jumps, "arrow heads");
    assert!(text.contains("drive.force = 4 N") && text.contains("drive.frequency (Hz)"));
    // Auto draws a ramp run as a ramp plot; one force alone is one line.
    req.kind = PlotKind::Auto;
    req.conditions = vec!["drive.force=1".into()];
    let one = plot(&table, &req, &dir.path().join("one.png")).unwrap();
    assert_eq!((one.kind, one.panels, one.points), (PlotKind::Ramp, 1, 114));
    // Bad requests: one line each, exit 2.
    for (args, needle) in [
        (
            vec!["--kind", "heatmap", "--metric", "amp_y"],
            "draw them with --kind ramp",
        ),
        (
            vec!["--metric", "regime"],
            "a ramp plot draws a numeric metric",
        ),
        (vec!["--y", "drive.force"], "a ramp plot has one axis"),
        (vec!["--where", "drive.force=3"], "drive.force"),
    ] {
        let mut a = vec!["plot", "a.csv", "--out", "x.png"];
        a.extend(args);
        let o = run_in(dir.path(), &a);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(
            stderr(&o).contains(needle) && stderr(&o).trim().lines().count() == 1,
            "{}",
            stderr(&o)
        );
    }
    // A grid run has no branches to draw.
    let grid = synthetic(dir.path(), "g.csv", 3, 3, &[], reversing);
    let mut req = PlotRequest::new("transport_speed");
    req.kind = PlotKind::Ramp;
    let e = plot(
        &Table::load(&grid).unwrap(),
        &req,
        &dir.path().join("g.png"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no `branch` column"), "{e}");
}

#[test]
fn ramp_plot_tables_are_checked_against_the_ramp() {
    let ramp = std::fs::read_to_string(crate::common::root().join("sweeps/afr.toml")).unwrap();
    let without = ramp.split("[[plot]]").next().unwrap().to_string();
    for (text, needle) in [
        (
            format!("{without}[[plot]]\nkind = \"heatmap\"\nmetric = \"amp_y\"\n"),
            "plot 1.kind = \"heatmap\": the rows of a sweep with [ramp] are walks",
        ),
        (
            format!("{without}[[plot]]\nkind = \"ramp\"\nmetric = \"amp_y\"\naxes = [\"drive.force\"]\n"),
            "plot 1.axes = [\"drive.force\"]: a ramp plot's x is the ramp key",
        ),
        (
            format!("{SMALL}\n[[plot]]\nkind = \"ramp\"\nmetric = \"amp_y\"\n"),
            "plot 1.kind = \"ramp\": it draws the branches of a [ramp]",
        ),
    ] {
        let (dir, sweep) = temp_with("r.toml", &text);
        let o = run_in(dir.path(), &["validate", sweep.to_str().unwrap()]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{e}");
        assert!(e.contains(needle), "{e}");
    }
}

#[test]
fn a_basin_diagram_draws_every_attractor_of_every_point() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = crate::common::root().join("sweeps/basins.toml");
    let o = run_in(
        dir.path(),
        &[
            "run",
            sweep.to_str().unwrap(),
            "--backend",
            "cpu",
            "--out",
            "b.csv",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("figure: basin diagram of"),
        "{}",
        stderr(&o)
    );
    assert_eq!(png_size(&dir.path().join("b-basins.png")), (1000, 860));
    // The kinds the side table holds, counted here from its columns.
    let side = std::fs::read_to_string(dir.path().join("b.csv.attractors.csv")).unwrap();
    let mut kinds: HashMap<String, usize> = HashMap::new();
    let mut share: HashMap<String, f64> = HashMap::new();
    for line in side.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        // instance, attractor, states, share, transport_speed, period, regime, ...
        let kind = match f[6] {
            "aperiodic" | "unsettled" | "stopped" => f[6].to_string(),
            r => format!("{r} p{}", f[5]),
        };
        *kinds.entry(kind).or_default() += 1;
        *share.entry(f[0].to_string()).or_default() += f[3].parse::<f64>().unwrap();
    }
    // 13 throw numbers; the shares of each point sum to 1; chatter beside the one-flight orbit.
    assert_eq!(share.len(), 13);
    assert!(share.values().all(|s| (s - 1.0).abs() < 1e-12), "{share:?}");
    assert!(kinds["hop p1"] > 13, "{kinds:?}");
    let table = Table::load(&dir.path().join("b.csv")).unwrap();
    let mut req = PlotRequest::new("basin_share");
    req.kind = PlotKind::Basins;
    let svg = dir.path().join("b.svg");
    let done = plot(&table, &req, &svg).unwrap();
    assert_eq!(done.points, side.lines().count() - 1);
    let drawn: HashMap<String, usize> = done.categories.iter().cloned().collect();
    assert_eq!(drawn, kinds);
    // Periodic kinds lead the legend, by period.
    assert_eq!(done.categories[0].0, "hop p1");
    // The speed axis spans the attractors' speeds (the one-flight orbit: 0.0566 m/s).
    let s = done.scale.unwrap();
    assert!(s.min.abs() < 1e-3 && s.max > 0.0566, "{s:?}");
    // One axis only; without the side table, a one-line hint.
    for (args, needle) in [
        (
            vec!["--facet", "machine.throw_number"],
            "a basin diagram has one axis",
        ),
        (
            vec!["--where", "machine.throw_number=1.3"],
            "no axis left that varies",
        ),
    ] {
        let mut a = vec!["plot", "b.csv", "--kind", "basins", "--out", "x.png"];
        a.extend(args);
        let o = run_in(dir.path(), &a);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(
            stderr(&o).contains(needle) && stderr(&o).trim().lines().count() == 1,
            "{}",
            stderr(&o)
        );
    }
    std::fs::remove_file(dir.path().join("b.csv.attractors.csv")).unwrap();
    let o = run_in(
        dir.path(),
        &["plot", "b.csv", "--kind", "basins", "--out", "y.png"],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("[basins] states = N"), "{}", stderr(&o));
    // A declared diagram needs the basins, and draws no other metric.
    for (table, needle) in [
        (
            "kind = \"basins\"",
            "plot 1.kind = \"basins\": it draws the attractors",
        ),
        (
            "kind = \"basins\"\nmetric = \"transport_speed\"",
            "plot 1.metric = \"transport_speed\": a basin diagram draws the attractors",
        ),
    ] {
        let (_d, path) = temp_with("p.toml", &format!("{SMALL}\n[[plot]]\n{table}\n"));
        let e = vibrosweep::sweep::Sweep::load(&path)
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "{e}");
    }
}

#[test]
fn parquet_results_draw_the_figures_and_regions_of_the_csv() {
    let text = format!("{SMALL}\n[[plot]]\nmetric = \"transport_speed\"\nfile = \"speed.png\"\n");
    let (dir, sweep) = temp_with("pq.toml", &text);
    let s = sweep.to_str().unwrap();
    let mut figures = Vec::new();
    for (out, format) in [("r.csv", "csv"), ("r.parquet", "parquet")] {
        let o = run_in(dir.path(), &["run", s, "--out", out, "--format", format]);
        assert!(o.status.success(), "{format}: {}", stderr(&o));
        figures.push(std::fs::read(dir.path().join("speed.png")).unwrap());
        let o = run_in(
            dir.path(),
            &["regions", out, "--out", &format!("{format}.regions.csv")],
        );
        assert!(o.status.success(), "{format}: {}", stderr(&o));
    }
    // The same rows read back from either file: the same picture and the same regions.
    assert!(figures[0] == figures[1], "the declared figure differs");
    let regions = |f: &str| std::fs::read_to_string(dir.path().join(f)).unwrap();
    assert_eq!(regions("csv.regions.csv"), regions("parquet.regions.csv"));
    let csv = Table::load(&dir.path().join("r.csv")).unwrap();
    let pq = Table::load(&dir.path().join("r.parquet")).unwrap();
    assert_eq!((csv.columns, csv.axes), (pq.columns, pq.axes));
}

#[test]
fn plot_and_regions_read_a_refined_run_on_its_finest_grid() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sweep = crate::common::root().join("sweeps/kinematic.toml");
    let o = run_in(
        d,
        &[
            "run",
            sweep.to_str().unwrap(),
            "--out",
            "k.csv",
            "--refine",
            "2",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run_in(d, &["run", sweep.to_str().unwrap(), "--out", "base.csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (fine, base) = (
        Table::load(&d.join("k.csv")).unwrap(),
        Table::load(&d.join("base.csv")).unwrap(),
    );
    // Every node of the grid 4 times finer, each once.
    let nodes: usize = base.axes.iter().map(|a| (a.len() - 1) * 4 + 1).product();
    assert_eq!(fine.rows.len(), nodes);
    for (f, b) in fine.axes.iter().zip(&base.axes) {
        assert_eq!(f.len(), (b.len() - 1) * 4 + 1, "{}", f.key);
    }
    let o = run_in(
        d,
        &["plot", "k.csv", "--metric", "regime", "--out", "k.png"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let (w, h) = png_size(&d.join("k.png"));
    assert!(w > 100 && h > 100, "{w} x {h}");
    let o = run_in(d, &["regions", "k.csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The regions' boxes end between the base grid's values: sharper than its own.
    let all = regions::parse_criteria(None).unwrap();
    let r = regions::find(&fine, &all);
    assert!(!r.regions.is_empty());
    let off_base = |k: usize, v: f64| base.axes[k].position(v).is_none();
    let between = r
        .regions
        .iter()
        .flat_map(|g| g.lo.iter().zip(&g.hi).enumerate())
        .filter(|&(k, (&lo, &hi))| off_base(k, lo) || off_base(k, hi))
        .count();
    assert!(between > 0, "every box edge is on the base grid");
}
