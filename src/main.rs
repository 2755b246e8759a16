//! The `vibrosweep` command line: parse arguments, call the library, print. No physics here.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use vibrosweep::backend::{Backend, CpuBackend};
use vibrosweep::gpu::GpuBackend;
use vibrosweep::output::{csv_sink, CsvSink, RunMeta};
use vibrosweep::sweep::Sweep;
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
    /// A hardware GPU, else a software adapter, else the CPU reference.
    Auto,
    /// The wgpu f32 integrator (fails when no adapter is found).
    Gpu,
    /// The f64 CPU reference integrator.
    Cpu,
}

#[derive(Subcommand)]
enum Command {
    /// Run a sweep and write one CSV row per instance.
    Run {
        /// The sweep file (TOML).
        sweep: PathBuf,
        /// Which integrator runs the instances.
        #[arg(long, value_enum, default_value = "cpu")]
        backend: BackendChoice,
        /// GPU adapter: a case-insensitive part of its name (see `vibrosweep adapters`).
        #[arg(long)]
        adapter: Option<String>,
        /// Output CSV (default: the sweep's `output`, else results/<sweep name>.csv).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads for the CPU backend (default: one per core).
        #[arg(long)]
        threads: Option<usize>,
        /// Overwrite an existing output file.
        #[arg(long)]
        force: bool,
    },
    /// Check a sweep file and print its size, work and output estimates.
    Validate {
        /// The sweep file (TOML).
        sweep: PathBuf,
    },
    /// Write the time series of one instance as CSV (the paper's oscillograms).
    Trace {
        /// The sweep file (TOML).
        sweep: PathBuf,
        /// Instance index (from 0, as in the results CSV).
        #[arg(long)]
        instance: u64,
        /// Output CSV (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Keep every n-th step (contact changes are always kept).
        #[arg(long, default_value_t = 1)]
        every: u64,
        /// Overwrite an existing output file.
        #[arg(long)]
        force: bool,
    },
    /// Run a sample of a sweep on a backend and on the f64 reference (as an ensemble of
    /// perturbed runs per instance) and judge their agreement; exit code 1 when a verdict fails.
    Check {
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
    },
    /// List the metric columns with their units.
    Metrics,
    /// List the GPU adapters wgpu finds (name, backend, device type, the limits that matter).
    Adapters,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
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

fn load(path: &Path) -> Result<Sweep, Error> {
    let sweep = Sweep::load(path)?;
    sweep.validate_all()?;
    Ok(sweep)
}

fn default_output(sweep: &Sweep) -> PathBuf {
    sweep.output.clone().unwrap_or_else(|| {
        let stem = sweep.name.clone().unwrap_or_else(|| {
            sweep
                .path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "sweep".into())
        });
        PathBuf::from("results").join(format!("{stem}.csv"))
    })
}

fn make_backend(
    choice: BackendChoice,
    threads: Option<usize>,
    adapter: Option<&str>,
) -> anyhow::Result<Box<dyn Backend>> {
    let cpu = || -> anyhow::Result<Box<dyn Backend>> { Ok(Box::new(CpuBackend::new(threads)?)) };
    let gpu = |name: Option<&str>| -> vibrosweep::error::Result<Box<dyn Backend>> {
        let g = GpuBackend::new(name)?;
        if let Some(hint) = g.adapter().driver_hint() {
            eprintln!("vibrosweep: note: {hint}");
        }
        Ok(Box::new(g))
    };
    match choice {
        BackendChoice::Cpu => cpu(),
        BackendChoice::Gpu => Ok(gpu(adapter)?),
        BackendChoice::Auto => {
            // A hardware GPU, else a software adapter, else the CPU reference; say which and why.
            if let Some(name) = adapter {
                return Ok(gpu(Some(name))?);
            }
            let found = vibrosweep::gpu::list_adapters();
            let pick = found
                .iter()
                .find(|a| !a.is_software)
                .or_else(|| found.first());
            match pick {
                Some(a) => {
                    let why = if a.is_software {
                        "no hardware GPU; using the software adapter"
                    } else {
                        "hardware GPU"
                    };
                    eprintln!(
                        "vibrosweep: --backend auto: {why} {} ({}, {})",
                        a.name, a.device_type, a.backend
                    );
                    match gpu(Some(&a.name)) {
                        Ok(g) => Ok(g),
                        Err(e) => {
                            eprintln!("vibrosweep: --backend auto: {e}; using the CPU reference");
                            cpu()
                        }
                    }
                }
                None => {
                    eprintln!(
                        "vibrosweep: --backend auto: no GPU adapter found; using the CPU reference"
                    );
                    cpu()
                }
            }
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Run {
            sweep,
            backend,
            adapter,
            out,
            threads,
            force,
        } => {
            let sw = load(&sweep)?;
            let out = out.unwrap_or_else(|| default_output(&sw));
            csv_sink::prepare_output(&out, force)?;
            let mut be = make_backend(backend, threads, adapter.as_deref())?;
            let mut meta = RunMeta {
                tool: "vibrosweep".into(),
                version: env!("CARGO_PKG_VERSION").into(),
                sweep: sweep.display().to_string(),
                sweep_sha256: sw.source_hash.clone(),
                backend: be.name().into(),
                device: be.device(),
                command_line: std::env::args().collect::<Vec<_>>().join(" "),
                started_unix: std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map(|d| d.as_secs())
                    .unwrap_or(0),
                instances: sw.instance_count(),
                completed: 0,
                status: "running".into(),
                wall_s: 0.0,
                instance_steps_per_s: 0.0,
            };
            meta.write(&out)?;
            eprintln!(
                "vibrosweep: {} instances of {} on {} ({})",
                sw.instance_count(),
                sweep.display(),
                be.name(),
                be.device()
            );
            let mut sink = CsvSink::create(&out, &sw.columns())?;
            let bar = progress_bar(sw.instance_count());
            let started = Instant::now();
            let result = vibrosweep::runner::run_sweep(&sw, be.as_mut(), &mut sink, |done, _| {
                if started.elapsed() > Duration::from_secs(1)
                    && bar.is_hidden()
                    && std::io::stderr().is_terminal()
                {
                    bar.set_draw_target(ProgressDrawTarget::stderr());
                }
                bar.set_position(done);
            });
            bar.finish_and_clear();
            meta.completed = sink.rows();
            meta.wall_s = started.elapsed().as_secs_f64();
            match result {
                Ok(report) => {
                    meta.status = "complete".into();
                    meta.instance_steps_per_s = report.rate();
                    meta.write(&out)?;
                    let stopped = if report.stopped > 0 {
                        format!(" ({} stopped early: see the flag columns)", report.stopped)
                    } else {
                        String::new()
                    };
                    eprintln!(
                        "vibrosweep: {} instances in {:.2} s, {:.3e} instance-steps/s -> {}{}",
                        report.instances,
                        report.wall.as_secs_f64(),
                        report.rate(),
                        out.display(),
                        stopped
                    );
                    Ok(ExitCode::SUCCESS)
                }
                Err(e) => {
                    meta.status = format!("failed: {e}");
                    let _ = meta.write(&out);
                    Err(anyhow::Error::new(e).context(format!(
                        "after {} rows (kept in {})",
                        sink.rows(),
                        out.display()
                    )))
                }
            }
        }
        Command::Validate { sweep } => {
            let sw = Sweep::load(&sweep)?;
            let summary = sw.validate_all()?;
            let probe = vibrosweep::runner::probe(&sw)?;
            let n = summary.instances;
            println!("{}: valid", sweep.display());
            println!("  instances:      {n}");
            if !sw.columns().is_empty() {
                println!("  columns swept:  {}", sw.columns().join(", "));
            }
            println!(
                "  steps:          {:.4e} per instance (max), {:.4e} in all",
                summary.max_steps, summary.total_steps
            );
            if summary.refined > 0 {
                println!(
                    "  refined:        {} instances got a finer step for their contact",
                    summary.refined
                );
            }
            if summary.unresolved > 0 {
                println!("  unresolved:     {} instances run with a step too coarse for their contact (flagged)", summary.unresolved);
            }
            let threads = rayon::current_num_threads();
            println!(
                "  work:           about {:.0} s on the cpu backend here ({threads} threads, {:.2e} steps/s per thread measured on {} probe instances)",
                summary.total_steps / (probe.steps_per_s * threads as f64),
                probe.steps_per_s,
                probe.instances
            );
            println!(
                "  output:         about {} ({} columns, ~{} bytes per row)",
                human_bytes(probe.row_bytes * n as f64),
                probe.columns,
                probe.row_bytes.round()
            );
            println!("  to:             {}", default_output(&sw).display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Trace {
            sweep,
            instance,
            out,
            every,
            force,
        } => {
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
            let label = out
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| "stdout".into());
            let m = match &out {
                Some(path) => {
                    csv_sink::prepare_output(path, force)?;
                    let f = std::fs::File::create(path)
                        .with_context(|| format!("{}", path.display()))?;
                    vibrosweep::output::trace::write_trace(
                        &inst,
                        &timing,
                        std::io::BufWriter::new(f),
                        every,
                        &label,
                    )?
                }
                None => {
                    let stdout = std::io::stdout().lock();
                    vibrosweep::output::trace::write_trace(
                        &inst,
                        &timing,
                        std::io::BufWriter::new(stdout),
                        every,
                        &label,
                    )?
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
        Command::Check {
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
        } => {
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
            if !(8..=4096).contains(&ensemble) {
                return Err(Error::Usage(format!(
                    "check: --ensemble {ensemble}: must be in 8..=4096 (the unperturbed run and at least 7 perturbed ones)"
                ))
                .into());
            }
            let sw = load(&sweep)?;
            let mut checked: Box<dyn Backend> = if calibrate {
                Box::new(vibrosweep::check::Perturbed::new(
                    CpuBackend::new(threads)?.with_step_noise(step_noise),
                    seed,
                    perturbation,
                ))
            } else {
                make_backend(backend, threads, adapter.as_deref())?
            };
            let mut reference = CpuBackend::new(threads)?;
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
            let report =
                vibrosweep::check::check_sweep(&sw, checked.as_mut(), &mut reference, &opts)?;
            println!("{report}");
            Ok(if report.passed() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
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
            for (name, unit, doc) in vibrosweep::metrics::METRIC_COLUMNS {
                println!("{name:<20} {unit:<8} {doc}");
            }
            Ok(ExitCode::SUCCESS)
        }
    }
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

fn human_bytes(b: f64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = b;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    format!("{v:.1} {}", units[u])
}
