//! The `vibrosweep` command line: parse arguments, call the library, print. No physics here.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use vibrosweep::backend::Backend;
use vibrosweep::output::csv_sink;
use vibrosweep::output::human;
use vibrosweep::output::Format;
use vibrosweep::study::{self, StudyEvent};
use vibrosweep::sweep::{Summary, Sweep};
use vibrosweep::CpuBackend;
use vibrosweep::Error;

/// Sweeps of vibratory conveyors and feeders: transport speed, resonance and stability maps.
#[derive(Parser)]
#[command(name = "vibrosweep", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum BackendChoice {
    /// A hardware GPU; else the software adapter where it beats the CPU reference (a
    /// kinematic tray with a lump); else the CPU reference. Says which it took and why.
    Auto,
    /// The wgpu f32 integrator (fails when no adapter is found).
    Gpu,
    /// The f64 CPU reference integrator.
    Cpu,
}

impl From<BackendChoice> for study::BackendChoice {
    fn from(c: BackendChoice) -> study::BackendChoice {
        match c {
            BackendChoice::Auto => study::BackendChoice::Auto,
            BackendChoice::Gpu => study::BackendChoice::Gpu,
            BackendChoice::Cpu => study::BackendChoice::Cpu,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run a sweep and write one row per instance (CSV, or Parquet with --format parquet).
    Run {
        /// The sweep file (TOML).
        sweep: PathBuf,
        /// Which integrator runs the instances.
        #[arg(long, value_enum, default_value = "cpu")]
        backend: BackendChoice,
        /// GPU adapter: a case-insensitive part of its name (see `vibrosweep adapters`).
        #[arg(long)]
        adapter: Option<String>,
        /// Output file (default: the sweep's `output`, else results/<sweep name>.csv; with
        /// --format parquet, its extension .parquet).
        #[arg(long)]
        out: Option<PathBuf>,
        /// The results file's format: csv, or parquet (typed columns in row groups; the side
        /// tables stay CSV).
        #[arg(long, value_name = "csv|parquet", default_value = "csv")]
        format: String,
        /// Parquet: rows per row group (default 65536).
        #[arg(long, value_name = "ROWS")]
        row_group: Option<u64>,
        /// Worker threads for the CPU backend (default: one per core).
        #[arg(long)]
        threads: Option<usize>,
        /// Replace an existing output: the run writes beside it (OUT.new) and renames over
        /// it only when it completes.
        #[arg(long, conflicts_with = "resume")]
        force: bool,
        /// Continue the run recorded in OUT.meta.toml (after Ctrl-C, kill or a crash) from
        /// its last committed batch; starts the run when there is none.
        #[arg(long)]
        resume: bool,
        /// Run part K of N of the grid (K from 0); `slurm`: K and N of the Slurm array job;
        /// `index/N`: K from JOB_COMPLETION_INDEX (a Kubernetes indexed job).
        #[arg(long, value_name = "K/N|slurm|index/N")]
        shard: Option<String>,
        /// Instances per committed batch (default: the backend's batch).
        #[arg(long, value_name = "N")]
        batch: Option<u64>,
        /// Refuse to run more instances than this (refined ones counted).
        #[arg(long, value_name = "N", default_value_t = study::DEFAULT_MAX_INSTANCES)]
        max_instances: u64,
        /// Refine the grid up to L levels (1-8): cells whose corners differ in regime or in
        /// transport speed by more than --refine-tol are halved on every axis; their new
        /// points are appended with a `level` column.
        #[arg(long, value_name = "L")]
        refine: Option<u32>,
        /// The speed difference (m/s) between a cell's corners that splits it (default: 5 %
        /// of the base grid's speed range).
        #[arg(long, value_name = "M_PER_S", requires = "refine")]
        refine_tol: Option<f64>,
    },
    /// Join the complete shards of one sweep (`run --shard`) into the file one whole run
    /// writes (CSV or Parquet, as the shards are).
    Merge {
        /// The merged file.
        out: PathBuf,
        /// The shards' files (each with its .meta.toml), in any order.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        /// Overwrite an existing output file.
        #[arg(long)]
        force: bool,
    },
    /// Check a sweep file and print its size, work and output estimates for a backend, with
    /// warnings where the window is too short for the period search or settling too short.
    Validate(ValidateArgs),
    /// Write the time series of one instance as CSV (the paper's oscillograms).
    #[command(after_help = vibrosweep::output::trace::columns_help())]
    Trace(TraceArgs),
    /// Run a sample of a sweep on a backend and on the f64 reference (as an ensemble of
    /// perturbed runs per instance) and judge their agreement; exit code 1 when a verdict fails.
    Check(CheckArgs),
    /// Draw a metric of a results CSV: a map over two swept axes (colour bar, the
    /// transport_speed = 0 contour; regime and direction as categories), small multiples over
    /// a third (--facet), or a line plot over one axis. PNG or SVG by --out's extension.
    Plot(PlotArgs),
    /// The unstable regions of a results CSV (MODEL.md section 8) as parameter boxes, printed
    /// and written as CSV; with --target-speed, the robust operating windows that reach it.
    Regions(RegionsArgs),
    /// A self-contained HTML page of a results CSV: the sweep file, the run's metadata, the
    /// maps, the unstable regions and the declared figures (images embedded; nothing fetched).
    Report {
        /// The results CSV of `vibrosweep run`.
        result: PathBuf,
        /// The page (default: beside the results, <stem>.report.html).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Overwrite an existing page.
        #[arg(long)]
        force: bool,
    },
    /// List the metric columns with their units.
    Metrics,
    /// List the GPU adapters wgpu finds (name, backend, device type, the limits that matter).
    Adapters,
}

#[derive(clap::Args)]
struct PlotArgs {
    /// The results CSV of `vibrosweep run`.
    result: PathBuf,
    /// The metric column drawn (see `vibrosweep metrics`; default transport_speed); for a
    /// bifurcation diagram a Poincare component (w1_minus_y, vu_minus_vx, machine,
    /// machine_velocity; default auto: the one that varies most).
    #[arg(long)]
    metric: Option<String>,
    /// heatmap (two axes), line (one axis), auto (a heatmap where two axes vary; a ramp plot
    /// of a `[ramp]` run), bifurcation (the Poincare samples of `[run] poincare` against one
    /// axis), ramp (a `[ramp]` run's up and down branches against the ramp key, jumps as
    /// arrows, hysteresis as bands), or basins (every attractor of `[basins]`, its speed and
    /// basin share, against one axis).
    #[arg(long, default_value = "auto")]
    kind: String,
    /// The horizontal axis (a swept key; default: the first that varies).
    #[arg(long)]
    x: Option<String>,
    /// The vertical axis of a heatmap (default: the next that varies).
    #[arg(long)]
    y: Option<String>,
    /// A third axis: one panel per value (heatmap) or one line per value (line, ramp).
    #[arg(long)]
    facet: Option<String>,
    /// Fix an axis at one of its values: KEY=VALUE (repeatable).
    #[arg(long = "where", value_name = "KEY=VALUE")]
    conditions: Vec<String>,
    /// The title (default: the file's name and the metric).
    #[arg(long)]
    title: Option<String>,
    /// The image, .png or .svg (default: beside the CSV, <stem>-<metric>.png).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Overwrite an existing image.
    #[arg(long)]
    force: bool,
}

#[derive(clap::Args)]
struct RegionsArgs {
    /// The results CSV of `vibrosweep run`.
    result: PathBuf,
    /// The criteria, comma-separated (default: all): period, aperiodic, unsettled,
    /// attractors, sensitive, lyapunov, jump, hysteresis, stopped, amp_spread. One whose
    /// column the file lacks is skipped with a note.
    #[arg(long)]
    criteria: Option<String>,
    /// The regions' CSV (default: beside the results, <stem>.regions.csv).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also list the robust operating windows reaching this transport speed (m/s; negative:
    /// reverse), ranked by their distance in grid steps to the nearest unstable region.
    #[arg(long, allow_hyphen_values = true)]
    target_speed: Option<f64>,
    /// Overwrite an existing regions CSV.
    #[arg(long)]
    force: bool,
}

#[derive(clap::Args)]
struct ValidateArgs {
    /// The sweep file (TOML).
    sweep: PathBuf,
    /// The backend to estimate for (gpu: a short probe on the adapter, its shader compile
    /// given apart).
    #[arg(long, value_enum, default_value = "cpu")]
    backend: BackendChoice,
    /// GPU adapter: a case-insensitive part of its name (see `vibrosweep adapters`).
    #[arg(long)]
    adapter: Option<String>,
    /// Worker threads for the CPU backend (default: one per core).
    #[arg(long)]
    threads: Option<usize>,
    /// Above this many instances, check an even sample of them (and warn that `run`
    /// refuses the sweep without --max-instances).
    #[arg(long, value_name = "N", default_value_t = study::DEFAULT_MAX_INSTANCES)]
    max_instances: u64,
}

#[derive(clap::Args)]
struct TraceArgs {
    /// The sweep file (TOML).
    sweep: PathBuf,
    /// Instance index (from 0, as in the results CSV).
    #[arg(long)]
    instance: u64,
    /// Output CSV (default: standard output).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Keep every n-th step (contact changes and events are always kept).
    #[arg(long, default_value_t = 1)]
    every: u64,
    /// Overwrite an existing output file.
    #[arg(long)]
    force: bool,
    /// Also draw chosen cycles as an oscillogram (PNG or SVG): tray x and y, material u
    /// and w, velocities, normal and friction force, stick/slide/flight shaded, the
    /// measured window marked. Without --out, no CSV is written.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// With --plot: how many whole cycles to draw.
    #[arg(long, default_value_t = 3)]
    cycles: u64,
    /// With --plot: the first cycle drawn (from 0 at t = 0; default: the run's last ones).
    #[arg(long)]
    from_cycle: Option<u64>,
    /// With --plot: phase portraits (tray y against y'; layer 1 relative to the tray)
    /// instead of the time series.
    #[arg(long)]
    portrait: bool,
}

#[derive(clap::Args)]
struct CheckArgs {
    /// The sweep file (TOML).
    sweep: PathBuf,
    /// Instances to sample (all when the sweep is smaller).
    #[arg(long, default_value_t = 200)]
    sample: usize,
    /// Seed of the sample and of the perturbations.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The backend checked against the reference (cpu checks the reference against itself).
    #[arg(long, value_enum, default_value = "gpu")]
    backend: BackendChoice,
    /// GPU adapter: a case-insensitive part of its name (see `vibrosweep adapters`).
    #[arg(long)]
    adapter: Option<String>,
    /// Worker threads of the reference ensembles (default: one per core).
    #[arg(long)]
    threads: Option<usize>,
    /// Check the reference itself, run on inputs perturbed at the f32 scale with seeds of
    /// its own, instead of --backend: the rates an ideal f32 backend would reach here.
    #[arg(long)]
    calibrate: bool,
    /// Relative size of the ensemble's perturbations (default 2^-24, the scale of one f32
    /// rounding); larger values show which robust instances are only weakly chaotic.
    #[arg(long, default_value_t = vibrosweep::check::F32_EPS)]
    perturbation: f64,
    /// With --calibrate: also multiply every state component by 1 + EPS r (r uniform in
    /// [-1, 1)) after every step, a stand-in for a backend that rounds its state at every
    /// step (an f32 integrator: about 6e-8); shows what agreement such rounding allows.
    #[arg(long, default_value_t = 0.0)]
    step_noise: f64,
    /// Relative state noise EPS given to the perturbed ensemble members after every step
    /// (default 6e-8, f32's unit roundoff: the members round all along as an f32 run does,
    /// so that chaotic instances whose runs part late are found sensitive; 0: members
    /// differ by their inputs only).
    #[arg(long, default_value_t = vibrosweep::check::CheckOptions::default().member_step_noise)]
    member_step_noise: f64,
    /// Reference runs per sampled instance: the unperturbed one and ENSEMBLE - 1 perturbed
    /// ones (at least 8). Larger ensembles estimate a sensitive instance's range better.
    #[arg(long, default_value_t = vibrosweep::check::CheckOptions::default().ensemble)]
    ensemble: usize,
}

/// `<dir>/<stem><suffix>` beside a results CSV.
fn beside(result: &Path, suffix: &str) -> PathBuf {
    let stem = result
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "results".into());
    result.with_file_name(format!("{stem}{suffix}"))
}

fn plot_command(a: PlotArgs) -> anyhow::Result<ExitCode> {
    let kind = vibrosweep::plot::PlotKind::parse(&a.kind).ok_or_else(|| {
        Error::Usage(format!(
            "plot: --kind {}: allowed: {}",
            a.kind,
            vibrosweep::plot::PlotKind::NAMES
        ))
    })?;
    use vibrosweep::plot::PlotKind;
    let metric = a.metric.clone().unwrap_or_else(|| match kind {
        PlotKind::Bifurcation => vibrosweep::plot::bifurcation::AUTO.into(),
        PlotKind::Basins => "basin_share".into(),
        _ => "transport_speed".into(),
    });
    let stem = match kind {
        PlotKind::Bifurcation => "bifurcation",
        PlotKind::Basins => "basins",
        _ => &metric,
    };
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| beside(&a.result, &format!("-{stem}.png")));
    let table = vibrosweep::results::Table::load(&a.result)?;
    let req = vibrosweep::plot::PlotRequest {
        metric,
        kind,
        x: a.x,
        y: a.y,
        facet: a.facet,
        conditions: a.conditions,
        title: a.title,
    };
    vibrosweep::plot::ImageFormatCheck::check(&out)?;
    csv_sink::prepare_output(&out, a.force)?;
    let done = vibrosweep::plot::plot(&table, &req, &out)?;
    eprintln!("vibrosweep: {}", done.describe());
    Ok(ExitCode::SUCCESS)
}

fn regions_command(a: RegionsArgs) -> anyhow::Result<ExitCode> {
    let criteria = vibrosweep::regions::parse_criteria(a.criteria.as_deref())?;
    let table = vibrosweep::results::Table::load(&a.result)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| beside(&a.result, ".regions.csv"));
    csv_sink::prepare_output(&out, a.force)?;
    let found = vibrosweep::regions::find(&table, &criteria);
    let windows = match a.target_speed {
        Some(v) if !v.is_finite() => {
            return Err(Error::Usage(format!(
                "regions: --target-speed {v}: must be a finite speed in m/s"
            ))
            .into())
        }
        Some(v) => Some((v, vibrosweep::regions::windows(&table, &found, v)?)),
        None => None,
    };
    vibrosweep::regions::write_csv(&found, &out)?;
    let mut stdout = std::io::stdout().lock();
    vibrosweep::regions::print_summary(
        &mut stdout,
        &table,
        &found,
        windows.as_ref().map(|(v, w)| (*v, w.as_slice())),
    )?;
    eprintln!("vibrosweep: regions -> {}", out.display());
    Ok(ExitCode::SUCCESS)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // A file size limit (`ulimit -f`) makes write fail with EFBIG instead of killing the
    // process, so that the error is reported and the run record written.
    let _ = signal_hook::flag::register(
        signal_hook::consts::SIGXFSZ,
        std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false)),
    );
    match run(cli) {
        Ok(code) => code,
        Err(err) => {
            let bad_input = err
                .downcast_ref::<Error>()
                .is_some_and(|e| e.is_bad_input());
            eprintln!("vibrosweep: error: {err:#}");
            ExitCode::from(if bad_input { 2 } else { 1 })
        }
    }
}

/// `--threads N` (None: one per core); 0 is refused, naming the flag, the value and what is
/// allowed.
fn check_threads(cmd: &str, threads: Option<usize>) -> Result<(), Error> {
    if threads == Some(0) {
        return Err(Error::Usage(format!(
            "{cmd}: --threads 0: must be a whole number >= 1 (worker threads; leave it out for one per core)"
        )));
    }
    Ok(())
}

/// A setup event as the user sees it: "compiling ..." before a first build, "compiled ... in
/// N s" after one that was first or took over a second; nothing for a quick cached one.
fn setup_line(e: &vibrosweep::backend::SetupEvent) -> Option<String> {
    match e.seconds {
        None if e.first => Some(format!(
            "vibrosweep: compiling {}: new on this adapter (10-40 s on lavapipe, unless the \
             driver has it cached; later runs take it from the driver's cache)",
            e.what
        )),
        None => None,
        Some(t) if e.first || t > 1.0 => Some(format!(
            "vibrosweep: compiled {} in {}",
            e.what,
            human::duration(t)
        )),
        Some(_) => None,
    }
}

/// The two summary lines of a finished run.
fn print_run_summary(report: &vibrosweep::runner::RunReport, out: &Path) {
    let stopped = if report.stopped > 0 {
        format!(" ({} stopped early: see the flag columns)", report.stopped)
    } else {
        String::new()
    };
    let setup = report.setup.as_secs_f64();
    let setup = if setup >= 0.05 {
        format!(
            " (of which setup {}: not in the rate)",
            human::duration(setup)
        )
    } else {
        String::new()
    };
    eprintln!(
        "vibrosweep: {} instances in {}{setup}, {:.3e} instance-steps/s -> {}{}",
        report.instances,
        human::duration(report.wall.as_secs_f64()),
        report.rate(),
        out.display(),
        stopped
    );
    let regimes = report.regimes_sorted();
    eprintln!(
        "vibrosweep: rows per regime: {}; rows per flag: {}",
        if regimes.is_empty() {
            "none".to_string()
        } else {
            tally_text(&regimes)
        },
        tally_text(&report.flags)
    );
}

/// `name count, ...` of a tally.
fn tally_text<S: AsRef<str>>(items: &[(S, u64)]) -> String {
    items
        .iter()
        .map(|(k, n)| format!("{} {}", k.as_ref(), human::grouped(*n)))
        .collect::<Vec<_>>()
        .join(", ")
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Run {
            sweep,
            backend,
            adapter,
            out,
            format,
            row_group,
            threads,
            force,
            resume,
            shard,
            batch,
            max_instances,
            refine,
            refine_tol,
        } => {
            check_threads("run", threads)?;
            let format = Format::parse(&format).ok_or_else(|| {
                Error::Usage(format!(
                    "run: --format {format}: must be one of {}",
                    Format::ALL.map(Format::as_str).join(", ")
                ))
            })?;
            match row_group {
                Some(0) => {
                    return Err(Error::Usage(
                        "run: --row-group 0: must be a whole number >= 1 (rows per row group)"
                            .into(),
                    )
                    .into())
                }
                Some(r) if format != Format::Parquet => {
                    return Err(Error::Usage(format!(
                        "run: --row-group {r}: only for --format parquet"
                    ))
                    .into())
                }
                _ => {}
            }
            if batch == Some(0) {
                return Err(Error::Usage(
                    "run: --batch 0: must be a whole number >= 1 (instances per committed batch)"
                        .into(),
                )
                .into());
            }
            let shard = shard
                .map(|s| vibrosweep::shard::Shard::parse(&s, &|k| std::env::var(k).ok()))
                .transpose()?;
            let opts = study::RunOptions {
                adapter,
                out,
                format,
                row_group,
                threads,
                force,
                resume,
                shard,
                batch,
                max_instances,
                refine: refine.map(|levels| study::RefineOptions {
                    levels,
                    tol: refine_tol,
                }),
                stop: Some(stop_on_signals()?),
                command_line: std::env::args().collect::<Vec<_>>().join(" "),
                ..study::RunOptions::new(sweep.clone(), backend.into())
            };
            run_study(&opts, &sweep)
        }
        Command::Merge { out, shards, force } => {
            let m = vibrosweep::shard::merge(&out, &shards, force)?;
            eprintln!(
                "vibrosweep: merged {} shards, {} rows -> {}",
                m.shards,
                human::grouped(m.rows),
                out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Validate(a) => validate_command(a),
        Command::Plot(a) => plot_command(a),
        Command::Regions(a) => regions_command(a),
        Command::Report { result, out, force } => {
            let out = out.unwrap_or_else(|| beside(&result, ".report.html"));
            csv_sink::prepare_output(&out, force)?;
            let done = vibrosweep::report::write(&result, &out)?;
            for n in &done.notes {
                eprintln!("vibrosweep: note: {n}");
            }
            eprintln!(
                "vibrosweep: report with {} images and {} unstable regions -> {}",
                done.images,
                done.regions,
                done.file.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Trace(a) => trace_command(a),
        Command::Check(a) => check_command(a),
        Command::Adapters => {
            let found = vibrosweep::gpu::list_adapters();
            if found.is_empty() {
                println!("no GPU adapter found (on Linux without a GPU: apt-get install mesa-vulkan-drivers for lavapipe)");
            }
            for a in found {
                let kind = if a.is_software {
                    "software"
                } else {
                    "hardware"
                };
                println!(
                    "{} | {} | {} ({kind}) | {} | {}",
                    a.name, a.backend, a.device_type, a.driver, a.limits
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Metrics => {
            println!("{:<20} {:<8} meaning", "column", "unit");
            let level = vibrosweep::metrics::LEVEL_COLUMN;
            for (name, unit, doc) in vibrosweep::metrics::METRIC_COLUMNS.iter().chain([&level]) {
                println!("{name:<20} {unit:<8} {doc}");
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Stop requests: the first SIGINT or SIGTERM sets the flag (the run stops after the batch
/// in flight, recorded `interrupted`); a second one ends the process at once (exit 130; the
/// committed batches stay, `--resume` continues).
fn stop_on_signals() -> anyhow::Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(sig, 130, stop.clone())
            .context("installing a signal handler")?;
        signal_hook::flag::register(sig, stop.clone()).context("installing a signal handler")?;
    }
    Ok(stop)
}

/// `run`: the study with a progress bar, its summary, exit 130 when interrupted.
fn run_study(opts: &study::RunOptions, sweep: &Path) -> anyhow::Result<ExitCode> {
    let mut bar: Option<ProgressBar> = None;
    let started = Instant::now();
    let result = study::run(opts, |event| match event {
        StudyEvent::Note(line) => match &bar {
            Some(bar) => bar.suspend(|| eprintln!("vibrosweep: {line}")),
            None => eprintln!("vibrosweep: {line}"),
        },
        StudyEvent::Started {
            instances,
            resumed,
            steps,
            backend,
            device,
            ..
        } => {
            let part = match opts.shard {
                Some(s) => format!(" (shard {s})"),
                None => String::new(),
            };
            let resuming = if resumed > 0 {
                format!(
                    ", resuming after {} committed rows",
                    human::grouped(resumed)
                )
            } else {
                String::new()
            };
            eprintln!(
                "vibrosweep: {} instances{part} of {}, {} steps, on {backend} ({device}){resuming}",
                human::grouped(instances),
                sweep.display(),
                human::count(steps)
            );
            let b = progress_bar(instances);
            b.set_position(resumed);
            bar = Some(b);
        }
        StudyEvent::Progress(done, _) => {
            if let Some(bar) = &bar {
                if started.elapsed() > Duration::from_secs(1)
                    && bar.is_hidden()
                    && std::io::stderr().is_terminal()
                {
                    bar.set_draw_target(ProgressDrawTarget::stderr());
                }
                bar.set_position(done);
            }
        }
        StudyEvent::Setup(e) => {
            if let Some(line) = setup_line(&e) {
                match &bar {
                    Some(bar) => bar.suspend(|| eprintln!("{line}")),
                    None => eprintln!("{line}"),
                }
            }
        }
    });
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    match result {
        Ok(done) if done.report.interrupted => {
            let next = if opts.refine.is_some() {
                "a refined run is not resumed: run it again with --force"
            } else {
                "the same command with --resume continues"
            };
            eprintln!(
                "vibrosweep: interrupted: {} of {} rows committed in {}; {next}",
                human::grouped(done.rows),
                human::grouped(done.of),
                done.out.display()
            );
            Ok(ExitCode::from(130))
        }
        Ok(done) => {
            if done.report.instances > 0 {
                print_run_summary(&done.report, &done.out);
                if vibrosweep::profile::enabled() {
                    eprintln!(
                        "vibrosweep: {}",
                        vibrosweep::profile::summary(done.report.instances)
                    );
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(study::RunFailure {
            error,
            written: None,
        }) => Err(error.into()),
        Err(study::RunFailure {
            error,
            written: Some((rows, out)),
        }) => Err(anyhow::Error::new(error)
            .context(format!("after {rows} rows (kept in {})", out.display()))),
    }
}

/// What `validate` warns about (never a refusal): a window too short for the period search,
/// settling short against the slowest decay the model can estimate.
fn validate_warnings(sw: &Sweep, s: &Summary) -> anyhow::Result<Vec<String>> {
    let mut out = Vec::new();
    let pmax = sw.run.period_max as u64;
    let (measure_key, settle_key) = (
        match sw.run.measure {
            vibrosweep::sweep::Span::Cycles(_) => "run.measure_cycles",
            vibrosweep::sweep::Span::Seconds(_) => "run.measure_time",
        },
        match sw.run.settle {
            vibrosweep::sweep::Span::Cycles(_) => "run.settle_cycles",
            vibrosweep::sweep::Span::Seconds(_) => "run.settle_time",
        },
    );
    if let Some((i, cycles)) = s.fewest_cycles {
        let found = vibrosweep::sweep::largest_findable_period(cycles);
        if found < pmax {
            let can = if found == 0 {
                "no period can be found (period reads 0 everywhere)".to_string()
            } else {
                format!("the largest period it can find is {found}")
            };
            out.push(format!(
                "{measure_key}: the measurement window holds {cycles} whole cycles (instance {i}: {}), \
                 and a period p needs 2p + 1: {can}, not run.period_max = {pmax} (that needs {} cycles)",
                sw.point(i),
                2 * pmax + 1
            ));
        }
    }
    if let Some((i, t_settle, tau)) = s.shortest_settle {
        // The rule: the start-up transient decays as exp(-t / tau); the period test compares
        // Poincare points to 1e-4 of their scale, so settling needs ln(1e4) = 9.2 tau.
        let need = 1e4f64.ln() * tau;
        if t_settle < need {
            let (inst, _) = sw.instance(i)?;
            let advice = if tau.is_finite() {
                format!(
                    "give {settle_key} >= {} ({} cycles)",
                    sig3(need * 1.0005),
                    (need * inst.frequency).ceil()
                )
            } else {
                "the machine is undamped: its start-up never dies out".to_string()
            };
            out.push(format!(
                "{settle_key}: settling is short against the slowest decay (instance {i}: {}): \
                 it settles {} s, its slowest free mode has time constant 1/(zeta omega_n) = {} s \
                 with the material on the tray, and the start-up falls below the period test's \
                 1e-4 only after ln(1e4) = 9.2 time constants; {advice}",
                sw.point(i),
                sig3(t_settle),
                sig3(tau)
            ));
        }
    }
    Ok(out)
}

/// Three significant digits, shortest text: `1.23`, `0.0456`, `1.2e-5`.
fn sig3(x: f64) -> String {
    let rounded: f64 = format!("{x:.2e}").parse().unwrap_or(x);
    csv_sink::format_real(rounded)
}

fn progress_bar(total: u64) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden());
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:40} {pos}/{len} instances  {elapsed_precise} elapsed, ETA {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

fn validate_command(a: ValidateArgs) -> anyhow::Result<ExitCode> {
    let ValidateArgs {
        sweep,
        backend,
        adapter,
        threads,
        max_instances,
    } = a;
    check_threads("validate", threads)?;
    let (sw, summary) = study::load_within(&sweep, max_instances)?;
    let n = summary.instances;
    if summary.checked < n {
        println!(
            "{}: valid as far as a sample of {} instances shows ({} of them: above \
                 --max-instances {}, `run` refuses it unless given a larger one; the counts \
                 below are estimates)",
            sweep.display(),
            human::grouped(summary.checked),
            human::count(n as f64),
            human::grouped(max_instances)
        );
    } else {
        println!("{}: valid", sweep.display());
    }
    let shape = if summary.kinematic_lump == n {
        " (every one a kinematic tray with a lump)".to_string()
    } else if summary.kinematic_lump > 0 {
        format!(
            " ({} a kinematic tray with a lump)",
            human::grouped(summary.kinematic_lump)
        )
    } else {
        String::new()
    };
    println!("  instances:      {}{shape}", human::grouped(n));
    if !sw.columns().is_empty() {
        println!("  columns swept:  {}", sw.columns().join(", "));
    }
    println!(
        "  steps:          {} per instance (max), {} in all",
        human::count(summary.max_steps),
        human::count(summary.total_steps)
    );
    if summary.refined > 0 {
        println!(
            "  refined:        {} instances got a finer step for their contact",
            summary.refined
        );
    }
    if summary.unresolved > 0 {
        println!(
            "  unresolved:     {} instances run with a step too coarse for their contact (flagged)",
            summary.unresolved
        );
    }
    let mut be = study::make_backend(
        backend.into(),
        threads,
        adapter.as_deref(),
        &summary,
        &mut |l| eprintln!("vibrosweep: {l}"),
    )?;
    // A GPU needs its lanes full to show its pace: a whole batch, and longer runs.
    let (lanes, probe_steps) = match be.name() {
        "gpu" => (be.preferred_batch() as u64, 6000.0),
        _ => (8 * rayon::current_num_threads().max(1) as u64, 2000.0),
    };
    let probe = vibrosweep::runner::probe(&sw, be.as_mut(), lanes, probe_steps)?;
    for e in &probe.setup {
        let t = e.seconds.unwrap_or(0.0);
        println!(
            "  setup:          {} took {}{}",
            e.what,
            human::duration(t),
            if t <= 1.0 {
                " (the driver had it cached)"
            } else if e.first {
                " (its first build on this adapter: a run pays it once, later ones take it from the driver's cache)"
            } else {
                " (built here before, but no longer in the driver's cache)"
            }
        );
    }
    // Each instance is this many runs (ensemble members, basin states).
    let runs = vibrosweep::analysis::runs_per_instance(&sw.run);
    if runs > 1 {
        println!("  runs:           {runs} per instance ([run] ensemble, [basins] states)");
    }
    println!(
            "  work:           about {} on {} ({}), setup apart: {:.2e} instance-steps/s measured on {} probe instances of up to {} steps",
            human::duration(summary.total_steps * runs as f64 / probe.steps_per_s),
            be.name(),
            be.device(),
            probe.steps_per_s,
            probe.instances,
            probe_steps
        );
    println!(
        "  output:         about {}: {} columns, ~{} bytes per row",
        human::bytes(probe.row_bytes * n as f64),
        probe.columns,
        probe.row_bytes.round()
    );
    println!("  to:             {}", study::default_output(&sw).display());
    for w in validate_warnings(&sw, &summary)? {
        println!("  warning:        {w}");
    }
    Ok(ExitCode::SUCCESS)
}

fn trace_command(a: TraceArgs) -> anyhow::Result<ExitCode> {
    let TraceArgs {
        sweep,
        instance,
        out,
        every,
        force,
        plot,
        cycles,
        from_cycle,
        portrait,
    } = a;
    if every == 0 {
        return Err(Error::Usage(
            "trace: --every 0: must be a whole number >= 1 (keep every n-th step; 1 keeps all)"
                .to_string(),
        )
        .into());
    }
    let sw = Sweep::load(&sweep)?;
    let n = sw.instance_count();
    if instance >= n {
        return Err(Error::Usage(format!(
            "--instance {instance}: the sweep has {n} instances (0..={})",
            n.saturating_sub(1)
        ))
        .into());
    }
    let (inst, timing) = sw.instance(instance)?;
    if let Some(image) = plot {
        let span = vibrosweep::plot::oscillogram::cycle_span(
            inst.frequency,
            timing.t_end,
            from_cycle,
            cycles,
        )?;
        vibrosweep::plot::ImageFormatCheck::check(&image)?;
        csv_sink::prepare_output(&image, force)?;
        if let Some(path) = &out {
            csv_sink::prepare_output(path, force)?;
        }
        let title = format!(
            "{} instance {instance}: {}",
            sweep.display(),
            sw.point(instance)
        );
        let m = vibrosweep::study::plot_trace(
            &inst,
            &timing,
            every,
            span,
            out.as_deref(),
            &image,
            &title,
            portrait,
        )?;
        eprintln!(
                "vibrosweep: trace of instance {instance} ({}) -> {}{}: transport_speed {} m/s, regime {}",
                sw.point(instance),
                image.display(),
                out.as_ref().map(|p| format!(" and {}", p.display())).unwrap_or_default(),
                csv_sink::format_real(m.transport_speed),
                m.regime.map(|r| r.as_str()).unwrap_or("NaN")
            );
        return Ok(ExitCode::SUCCESS);
    }
    let label = out
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_else(|| "stdout".into());
    let m = match &out {
        Some(path) => {
            csv_sink::prepare_output(path, force)?;
            let f = std::fs::File::create(path).with_context(|| format!("{}", path.display()))?;
            vibrosweep::study::write_trace(
                &inst,
                &timing,
                std::io::BufWriter::new(f),
                every,
                &label,
            )?
        }
        None => {
            let stdout = std::io::stdout().lock();
            match vibrosweep::study::write_trace(
                &inst,
                &timing,
                std::io::BufWriter::new(stdout),
                every,
                &label,
            ) {
                // The reader closed the pipe (`| head`): the trace ends there, quietly.
                Err(e) if vibrosweep::output::trace::is_broken_pipe(&e) => {
                    return Ok(ExitCode::SUCCESS)
                }
                other => other?,
            }
        }
    };
    eprintln!(
            "vibrosweep: trace of instance {instance} ({}) -> {label}: transport_speed {} m/s, regime {}",
            sw.point(instance),
            csv_sink::format_real(m.transport_speed),
            m.regime.map(|r| r.as_str()).unwrap_or("NaN")
        );
    Ok(ExitCode::SUCCESS)
}

fn check_command(a: CheckArgs) -> anyhow::Result<ExitCode> {
    let CheckArgs {
        sweep,
        sample,
        seed,
        backend,
        adapter,
        threads,
        calibrate,
        perturbation,
        step_noise,
        member_step_noise,
        ensemble,
    } = a;
    if !(perturbation > 0.0 && perturbation < 1e-2) {
        return Err(Error::Usage(format!(
            "check: --perturbation {perturbation}: must be in (0, 0.01) (relative size)"
        ))
        .into());
    }
    for (flag, eps) in [
        ("--step-noise", step_noise),
        ("--member-step-noise", member_step_noise),
    ] {
        if !(0.0..1e-2).contains(&eps) {
            return Err(Error::Usage(format!(
                "check: {flag} {eps:e}: must be in [0, 0.01) (relative size)"
            ))
            .into());
        }
    }
    if step_noise > 0.0 && !calibrate {
        return Err(Error::Usage(format!(
                "check: --step-noise {step_noise:e} needs --calibrate (it perturbs the calibrating reference, not --backend)"
            ))
            .into());
    }
    if sample == 0 {
        return Err(Error::Usage(
            "check: --sample 0 checks nothing and would pass; give --sample N with N >= 1".into(),
        )
        .into());
    }
    if !(8..=4096).contains(&ensemble) {
        return Err(Error::Usage(format!(
                "check: --ensemble {ensemble}: must be in 8..=4096 (the unperturbed run and at least 7 perturbed ones)"
            ))
            .into());
    }
    check_threads("check", threads)?;
    // check runs a sample: a grid above the run limit is validated on a sample too.
    let (sw, summary) = study::load_within(&sweep, study::DEFAULT_MAX_INSTANCES)?;
    let mut checked: Box<dyn Backend> = if calibrate {
        Box::new(vibrosweep::check::Perturbed::new(
            CpuBackend::new(threads)?.with_step_noise(step_noise),
            seed,
            perturbation,
        ))
    } else {
        study::make_backend(
            backend.into(),
            threads,
            adapter.as_deref(),
            &summary,
            &mut |l| eprintln!("vibrosweep: {l}"),
        )?
    };
    let mut reference = CpuBackend::new(threads)?;
    if sw.ramp.is_some() {
        // A ramp's rows are compared walk by walk (src/check/ramp.rs).
        let tol = vibrosweep::check::Tolerances::default();
        let report = vibrosweep::check::ramp::check_ramp(
            &sw,
            checked.as_mut(),
            &mut reference,
            sample,
            &tol,
        )?;
        println!("{report}");
        return Ok(if report.passed() {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        });
    }
    let opts = vibrosweep::check::CheckOptions {
        sample,
        seed,
        perturbation,
        member_step_noise,
        ensemble,
        ..Default::default()
    };
    eprintln!(
        "vibrosweep: checking {} of {} instances of {} on {} against {} (ensembles of {})",
        sample.min(sw.instance_count() as usize),
        sw.instance_count(),
        sweep.display(),
        checked.device(),
        reference.device(),
        opts.ensemble
    );
    let report = vibrosweep::check::check_sweep(&sw, checked.as_mut(), &mut reference, &opts)?;
    println!("{report}");
    Ok(if report.passed() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
