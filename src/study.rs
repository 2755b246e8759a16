//! A study: what the command line's `run` does, as a library call: resolve the output path,
//! choose the backend (`--backend auto`), write the metadata, stream the sweep through the
//! backend into the CSV, and report what happened. The only module that knows both backends.

use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::backend::{Backend, SetupEvent};
use crate::cpu::CpuBackend;
use crate::error::{Error, Result};
use crate::gpu::GpuBackend;
use crate::output::{csv_sink, human, meta, CsvSink, Format, ParquetSink, RowSink, RunMeta};
use crate::runner::{run_plan, Event, Flow, Plan, RunReport};
use crate::shard::Shard;
use crate::sweep::{Summary, Sweep};

/// Which backend a run asks for (`--backend`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendChoice {
    /// A hardware GPU; else the software adapter where it beats the CPU reference; else the
    /// CPU reference ([`auto_choice`]).
    Auto,
    /// The wgpu f32 integrator.
    Gpu,
    /// The f64 CPU reference.
    Cpu,
}

/// Load a sweep and validate every instance.
pub fn load(path: &Path) -> Result<(Sweep, Summary)> {
    let sweep = Sweep::load(path)?;
    let summary = sweep.validate_all()?;
    Ok((sweep, summary))
}

/// Load a sweep and validate every instance, or, above `max` instances, an even sample of
/// 100,000 of them ([`Sweep::validate_sample`]: the summary's `checked` says which).
pub fn load_within(path: &Path, max: u64) -> Result<(Sweep, Summary)> {
    let sweep = Sweep::load(path)?;
    let summary = if sweep.instance_count() > max {
        sweep.validate_sample(100_000)?
    } else {
        sweep.validate_all()?
    };
    Ok((sweep, summary))
}

/// Where a run writes when no `--out` is given: the sweep's `output`, else
/// `results/<name or file stem>.csv`.
pub fn default_output(sweep: &Sweep) -> PathBuf {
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

/// [`default_output`] for a results file in `format`: its extension that format's
/// (`results/x.parquet`).
pub fn default_output_in(sweep: &Sweep, format: Format) -> PathBuf {
    let csv = default_output(sweep);
    match format {
        Format::Csv => csv,
        Format::Parquet => csv.with_extension(format.as_str()),
    }
}

/// The backend `choice` names (threads for the CPU, the adapter for the GPU); `note` hears
/// what the user should know (the choice of `auto` and why, a driver hint, a fallback).
pub fn make_backend(
    choice: BackendChoice,
    threads: Option<usize>,
    adapter: Option<&str>,
    summary: &Summary,
    note: &mut dyn FnMut(String),
) -> Result<Box<dyn Backend>> {
    let cpu = || -> Result<Box<dyn Backend>> { Ok(Box::new(CpuBackend::new(threads)?)) };
    let gpu = |name: Option<&str>, note: &mut dyn FnMut(String)| -> Result<Box<dyn Backend>> {
        let g = GpuBackend::new(name)?;
        if let Some(hint) = g.adapter().driver_hint() {
            note(format!("note: {hint}"));
        }
        Ok(Box::new(g))
    };
    match choice {
        BackendChoice::Cpu => cpu(),
        BackendChoice::Gpu => gpu(adapter, note),
        BackendChoice::Auto => {
            if let Some(name) = adapter {
                note(format!("--backend auto: the adapter asked for ({name})"));
                return gpu(Some(name), note);
            }
            let found = crate::gpu::list_adapters();
            match auto_choice(&found, summary) {
                AutoChoice::Gpu { adapter, why } => {
                    note(format!("--backend auto: gpu: {why}"));
                    match gpu(Some(&adapter), note) {
                        Ok(g) => Ok(g),
                        Err(e) => {
                            note(format!("--backend auto: {e}; using the CPU reference"));
                            cpu()
                        }
                    }
                }
                AutoChoice::Cpu { why } => {
                    note(format!("--backend auto: cpu: {why}"));
                    cpu()
                }
            }
        }
    }
}

/// The most instances one `run` computes unless `--max-instances` says more: about a week
/// of the CPU reference at bench.toml's 25,000 steps each, or 30 GB of CSV at 10^8.
pub const DEFAULT_MAX_INSTANCES: u64 = 100_000_000;

/// What `run` is asked to do.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The sweep file.
    pub sweep: PathBuf,
    /// The backend asked for.
    pub backend: BackendChoice,
    /// A GPU adapter by name.
    pub adapter: Option<String>,
    /// The output file (None: [`default_output_in`], for a shard [`Shard::output_for`] of it).
    pub out: Option<PathBuf>,
    /// The results file's format.
    pub format: Format,
    /// Parquet: rows per row group (None: [`crate::output::parquet_sink::ROW_GROUP_ROWS`]).
    pub row_group: Option<u64>,
    /// Worker threads of the CPU reference (None: one per core).
    pub threads: Option<usize>,
    /// Replace an existing output (written aside, renamed over it when the run succeeds).
    pub force: bool,
    /// Continue the run recorded beside the output (or start it when there is none).
    pub resume: bool,
    /// Run this part of the grid only.
    pub shard: Option<Shard>,
    /// Instances per committed batch (None: the backend's preferred batch).
    pub batch: Option<u64>,
    /// Refuse a run of more instances than this ([`DEFAULT_MAX_INSTANCES`]), refined
    /// instances counted.
    pub max_instances: u64,
    /// `--refine L` (and `--refine-tol`): refine the grid up to L levels.
    pub refine: Option<RefineOptions>,
    /// Set (by a signal handler) to stop after the batch in flight, recorded `interrupted`.
    pub stop: Option<Arc<AtomicBool>>,
    /// The command line, for the metadata.
    pub command_line: String,
}

impl RunOptions {
    /// Options for running `sweep` on `backend` with the defaults of the command line.
    pub fn new(sweep: PathBuf, backend: BackendChoice) -> RunOptions {
        RunOptions {
            sweep,
            backend,
            adapter: None,
            out: None,
            format: Format::Csv,
            row_group: None,
            threads: None,
            force: false,
            resume: false,
            shard: None,
            batch: None,
            max_instances: DEFAULT_MAX_INSTANCES,
            refine: None,
            stop: None,
            command_line: String::new(),
        }
    }
}

/// `run --refine L [--refine-tol V]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineOptions {
    /// Levels of halving, 1 to [`crate::refine::MAX_LEVELS`].
    pub levels: u32,
    /// The speed difference (m/s) that splits a cell; None: [`crate::refine::default_tolerance`].
    pub tol: Option<f64>,
}

/// Refuse what `--refine` does not take: the sweep (see [`crate::refine::refusal`]), a shard,
/// `--resume`, a tolerance that is not a number >= 0.
fn check_refine(opts: &RunOptions, sw: &Sweep) -> Result<()> {
    let Some(r) = opts.refine else {
        return Ok(());
    };
    let refuse = |why: &str| Err(Error::Usage(format!("{}: {why}", sw.path.display())));
    if let Some(why) = crate::refine::refusal(sw, r.levels) {
        return Err(Error::Usage(why));
    }
    if opts.shard.is_some() {
        return refuse("--refine with --shard: a refined run is one file (its cells cross shards)");
    }
    if opts.resume {
        return refuse(
            "--refine with --resume: a refined run is not resumed (run it again with --force)",
        );
    }
    match r.tol {
        Some(t) if !(t.is_finite() && t >= 0.0) => {
            refuse(&format!("--refine-tol {t}: must be a speed >= 0 (m/s)"))
        }
        _ => Ok(()),
    }
}

/// What a run tells its caller as it goes.
#[derive(Clone, Debug)]
pub enum StudyEvent {
    /// Something the user should know, in words.
    Note(String),
    /// The run starts: instances, on which backend and device, to which file.
    Started {
        /// Instances this run's file holds when done (the grid, or a shard of it).
        instances: u64,
        /// Of them, rows already committed by an earlier run (`--resume`).
        resumed: u64,
        /// Nominal steps of those instances, in all.
        steps: f64,
        /// The backend's name.
        backend: &'static str,
        /// The backend's device.
        device: String,
        /// The output CSV.
        out: PathBuf,
    },
    /// Rows written so far, of the total.
    Progress(u64, u64),
    /// One-off setup of the backend, started or done.
    Setup(SetupEvent),
}

/// A finished or interrupted run: what happened and where the rows are.
#[derive(Clone, Debug)]
pub struct RunOutcome {
    /// The runner's report of this process's part (counts, times, rate, regimes and flags;
    /// `interrupted` when a signal stopped it).
    pub report: RunReport,
    /// The output CSV.
    pub out: PathBuf,
    /// Rows in it (committed), of `of`.
    pub rows: u64,
    /// Rows it holds when complete.
    pub of: u64,
}

/// A run that failed; `written` says how many rows were kept and where, once the output existed.
#[derive(Debug)]
pub struct RunFailure {
    /// What went wrong.
    pub error: Error,
    /// Rows kept and the file they are in (None: it failed before the output was opened).
    pub written: Option<(u64, PathBuf)>,
}

impl From<Error> for RunFailure {
    fn from(error: Error) -> RunFailure {
        RunFailure {
            error,
            written: None,
        }
    }
}

/// Where a run that replaces an existing output (`--force`) writes until it succeeds.
pub fn aside_path(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".new");
    PathBuf::from(s)
}

/// The refusal of a run above `--max-instances`, with the work a sample of the grid predicts.
fn too_many(sw: &Sweep, instances: u64, max: u64) -> Error {
    let work = match sw.validate_sample(256) {
        Ok(s) => format!(
            ", about {} steps",
            human::count(s.total_steps * instances as f64 / s.instances.max(1) as f64)
        ),
        Err(e) => return e,
    };
    Error::Usage(format!(
        "{}: {} instances to run{work}, above the limit of {} (--max-instances): raise it with \
         --max-instances N, or split the grid with --shard K/N (`vibrosweep validate` estimates \
         the time and the output size)",
        sw.path.display(),
        human::count(instances as f64),
        human::grouped(max)
    ))
}

/// Which file a run writes and the record of the run it continues, if any.
fn choose_target(opts: &RunOptions, out: &Path) -> Result<(PathBuf, Option<RunMeta>)> {
    let aside = aside_path(out);
    if opts.resume {
        if let Some(m) = RunMeta::read(&aside)? {
            return Ok((aside, Some(m)));
        }
        if let Some(m) = RunMeta::read(out)? {
            return Ok((out.to_path_buf(), Some(m)));
        }
        if out.exists() {
            return Err(Error::Usage(format!(
                "{}: --resume: the file has no run record beside it ({}); cannot resume it",
                out.display(),
                RunMeta::path_for(out).display()
            )));
        }
        csv_sink::prepare_output(out, false)?;
        return Ok((out.to_path_buf(), None));
    }
    let exists = out.exists() || RunMeta::path_for(out).exists();
    if exists && opts.force {
        csv_sink::prepare_output(&aside, true)?;
        return Ok((aside, None));
    }
    csv_sink::prepare_output(out, false)?;
    if exists {
        return Err(Error::Usage(format!(
            "{}: a run record exists; pass --resume to continue it or --force to replace it",
            RunMeta::path_for(out).display()
        )));
    }
    Ok((out.to_path_buf(), None))
}

/// Rows per Parquet row group of a new run.
fn row_group_rows(opts: &RunOptions) -> u64 {
    opts.row_group
        .unwrap_or(crate::output::parquet_sink::ROW_GROUP_ROWS)
}

/// Refuse to continue a run recorded in another format or row-group size.
fn check_format(m: &RunMeta, opts: &RunOptions, target: &Path) -> Result<()> {
    let refuse = |what: String| {
        Err(Error::Usage(format!(
            "{}: --resume: {what}; start afresh with --force",
            RunMeta::path_for(target).display()
        )))
    };
    if m.format != opts.format.as_str() {
        return refuse(format!(
            "the run writes {}, not {} (give --format {})",
            m.format,
            opts.format.as_str(),
            m.format
        ));
    }
    match opts.row_group {
        Some(r) if opts.format == Format::Parquet && r != m.row_group_rows => refuse(format!(
            "the run writes row groups of {} rows, not {r} (leave --row-group out)",
            m.row_group_rows
        )),
        _ => Ok(()),
    }
}

/// Refuse to continue a run recorded by another sweep, version, backend or shard.
fn check_resumable(
    m: &RunMeta,
    sw: &Sweep,
    backend: &str,
    range: &std::ops::Range<u64>,
    target: &Path,
) -> Result<()> {
    let refuse = |what: String| {
        Error::Usage(format!(
            "{}: --resume: {what}; start afresh with --force",
            RunMeta::path_for(target).display()
        ))
    };
    if m.sweep_sha256 != sw.source_hash {
        return Err(refuse(format!(
            "the sweep file changed since the run began (SHA-256 {} then, {} now)",
            &m.sweep_sha256[..m.sweep_sha256.len().min(12)],
            &sw.source_hash[..12]
        )));
    }
    if m.refine.is_some() {
        return Err(refuse(
            "the run was refined (run --refine), which is not resumed".into(),
        ));
    }
    if m.tool != "vibrosweep" || m.version != env!("CARGO_PKG_VERSION") {
        return Err(refuse(format!(
            "written by {} {}, this is vibrosweep {}",
            m.tool,
            m.version,
            env!("CARGO_PKG_VERSION")
        )));
    }
    if m.backend != backend {
        return Err(refuse(format!(
            "run on backend {}, not {backend} (give --backend {})",
            m.backend, m.backend
        )));
    }
    if (m.first_instance, m.end_instance) != (range.start, range.end) {
        return Err(refuse(format!(
            "it holds instances {}..{} ({}), this run asks for {}..{}",
            m.first_instance,
            m.end_instance,
            m.shard.as_deref().unwrap_or("the whole grid"),
            range.start,
            range.end
        )));
    }
    if m.completed > range.end - range.start {
        return Err(refuse(format!(
            "it records {} rows, more than its instances",
            m.completed
        )));
    }
    Ok(())
}

/// `vibrosweep run`: load the sweep, refuse it above the instance limit, validate the
/// instances it runs, choose the file (aside with `--force`, the recorded one with
/// `--resume`) and the backend, stream every instance into the CSV, committing each batch
/// (rows synced, then the record rewritten), and record `complete`, `interrupted` (a stop
/// request) or `failed` and why.
pub fn run(
    opts: &RunOptions,
    mut on_event: impl FnMut(StudyEvent),
) -> std::result::Result<RunOutcome, RunFailure> {
    let sw = Sweep::load(&opts.sweep)?;
    check_refine(opts, &sw)?;
    if sw.ramp.is_some() {
        return run_ramp(opts, &sw, &mut on_event).map_err(RunFailure::from);
    }
    let n = sw.instance_count();
    let range = opts.shard.map(|s| s.range(n)).unwrap_or(0..n);
    let len = range.end - range.start;
    if len > opts.max_instances {
        return Err(too_many(&sw, len, opts.max_instances).into());
    }
    let summary = sw.validate_range(range.clone())?;
    let out = match &opts.out {
        Some(p) => p.clone(),
        None => {
            let whole = default_output_in(&sw, opts.format);
            opts.shard.map(|s| s.output_for(&whole)).unwrap_or(whole)
        }
    };
    let (target, previous) = choose_target(opts, &out)?;
    let mut be = make_backend(
        opts.backend,
        opts.threads,
        opts.adapter.as_deref(),
        &summary,
        &mut |line| on_event(StudyEvent::Note(line)),
    )?;
    if be.name() == "gpu" {
        // Past a GPU fault: the adapter once more, then the CPU reference (src/fallback.rs).
        let adapter = opts.adapter.clone();
        let reopen: crate::fallback::Reopen =
            Box::new(
                move || Ok(Box::new(GpuBackend::new(adapter.as_deref())?) as Box<dyn Backend>),
            );
        be = Box::new(crate::fallback::Fallback::new(be, reopen, opts.threads));
    }
    if let Some(m) = &previous {
        check_resumable(m, &sw, be.name(), &range, &target)?;
        check_format(m, opts, &target)?;
    }
    let mut meta = match previous.clone() {
        Some(m) => RunMeta {
            device: be.device(),
            status: meta::RUNNING.into(),
            error: None,
            ..m
        },
        None => new_record(opts, &sw, be.as_ref(), n, &range),
    };
    let resumed = meta.completed;
    if previous
        .as_ref()
        .is_some_and(|m| m.status == meta::COMPLETE)
        && resumed == len
    {
        on_event(StudyEvent::Note(format!(
            "{}: already complete ({resumed} rows): nothing to run",
            target.display()
        )));
        finish_aside(&target, &out)?;
        return Ok(RunOutcome {
            report: RunReport::default(),
            out,
            rows: resumed,
            of: len,
        });
    }
    meta.write(&target)?;
    let mut sink: Box<dyn RowSink> = match (opts.format, resumed > 0) {
        (Format::Csv, true) => Box::new(CsvSink::reopen(&target, meta.committed_bytes, resumed)?),
        (Format::Csv, false) => Box::new(CsvSink::create_with(
            &target,
            &sw.columns(),
            opts.refine.is_some(),
        )?),
        (Format::Parquet, true) => Box::new(ParquetSink::reopen(
            &target,
            &sw.columns(),
            meta.row_group_rows,
            meta.committed_bytes,
            resumed,
        )?),
        (Format::Parquet, false) => Box::new(ParquetSink::create_with(
            &target,
            &sw.columns(),
            meta.row_group_rows,
            opts.refine.is_some(),
        )?),
    };
    on_event(StudyEvent::Started {
        instances: len,
        resumed,
        steps: summary.total_steps,
        backend: be.name(),
        device: be.device(),
        out: out.clone(),
    });
    let plan = Plan {
        range: range.start + resumed..range.end,
        // A backend's batch is of runs: an instance with analyses is several.
        batch: opts
            .batch
            .unwrap_or(be.preferred_batch() as u64 / crate::analysis::runs_per_instance(&sw.run))
            .max(1),
    };
    let result = stream(
        &sw,
        be.as_mut(),
        sink.as_mut(),
        &plan,
        &mut meta,
        opts,
        &target,
        &out,
        on_event,
    );
    if result.is_err() {
        record_failure(sink, &meta, &target);
    }
    result
}

/// Longest time between two commits of a run without `--batch`.
const COMMIT_INTERVAL: Duration = Duration::from_secs(1);

/// Run `plan` into `sink`, committing its batches to `meta`, and record the end.
#[allow(clippy::too_many_arguments)]
fn stream(
    sw: &Sweep,
    be: &mut dyn Backend,
    sink: &mut dyn RowSink,
    plan: &Plan,
    meta: &mut RunMeta,
    opts: &RunOptions,
    target: &Path,
    out: &Path,
    mut on_event: impl FnMut(StudyEvent),
) -> std::result::Result<RunOutcome, RunFailure> {
    let started = Instant::now();
    let (wall_before, setup_before) = (meta.wall_s, meta.setup_s);
    let first = meta.first_instance;
    let len = meta.end_instance - meta.first_instance;
    let size_note: Cell<Option<String>> = Cell::new(None);
    // The backend's warnings (a fallback), recorded with the commit they precede.
    let warnings = std::cell::RefCell::new(Vec::new());
    let header_bytes = sink.committed();
    // `run --refine`: the per-level counts so far, copied into the record at each commit.
    let refined: std::cell::RefCell<Option<meta::RefineRecord>> = Default::default();
    // A commit syncs the rows and the record to the disk: after every batch where --batch
    // asks for it, else at most once per COMMIT_INTERVAL (a short run's batches take
    // milliseconds, and a commit per batch took a tenth of its time). The grid's last batch,
    // each refined level's and an interrupted one always commit.
    let paced = opts.batch.is_none();
    let mut last_commit = Instant::now();
    let mut first_commit = true;
    let mut after = |sink: &mut dyn RowSink, next: u64| {
        let stop = opts.stop.as_ref().is_some_and(|s| s.load(Ordering::SeqCst));
        if paced && !stop && next < plan.range.end && last_commit.elapsed() < COMMIT_INTERVAL {
            return Ok(Flow::Continue);
        }
        last_commit = Instant::now();
        let bytes = sink.commit()?;
        meta.warnings.append(&mut warnings.borrow_mut());
        meta.completed = next - first;
        meta.committed_bytes = bytes;
        meta.wall_s = wall_before + started.elapsed().as_secs_f64();
        meta.refine = refined.borrow().clone();
        meta.write(target)?;
        // The size on the disk as the first commit measures it (a CSV's: Parquet's rows
        // are in their final form only when a row group is full).
        if std::mem::take(&mut first_commit)
            && next < meta.end_instance
            && meta.format == Format::Csv.as_str()
        {
            let done = next - plan.range.start;
            let per_row = (bytes - header_bytes) as f64 / done.max(1) as f64;
            size_note.set(Some(format!(
                "output: about {} at {} bytes per row (as measured on the first rows)",
                human::bytes(bytes as f64 + per_row * (meta.end_instance - next) as f64),
                per_row.round()
            )));
        }
        Ok(if stop { Flow::Stop } else { Flow::Continue })
    };
    let note = |line: String, on_event: &mut dyn FnMut(StudyEvent)| {
        warnings.borrow_mut().push(line.clone());
        on_event(StudyEvent::Note(line))
    };
    let mut recorder = crate::refine::Recorder::new(sink, opts.refine.is_some());
    let result = run_plan(
        sw,
        be,
        &mut recorder,
        plan,
        &mut after,
        |event| match event {
            Event::Progress(done, _) => {
                if let Some(line) = size_note.take() {
                    on_event(StudyEvent::Note(line));
                }
                on_event(StudyEvent::Progress(done - first, len))
            }
            Event::Setup(e) => on_event(StudyEvent::Setup(e)),
            Event::Note(line) => note(line, &mut on_event),
        },
    );
    let result = match (result, opts.refine) {
        (Ok(report), Some(r)) if !report.interrupted => {
            let levels = LevelRun {
                sw,
                opts,
                refine: r,
                first_instance: first + len,
                batch: plan.batch,
                refined: &refined,
            };
            let on_event = std::cell::RefCell::new(&mut on_event);
            levels.run(
                be,
                &mut recorder,
                report,
                &mut after,
                &mut |event| match event {
                    Event::Setup(e) => (on_event.borrow_mut())(StudyEvent::Setup(e)),
                    Event::Note(line) => note(line, &mut *on_event.borrow_mut()),
                    Event::Progress(..) => {}
                },
                &mut |line| (on_event.borrow_mut())(StudyEvent::Note(line)),
            )
        }
        (result, _) => result,
    };
    let sink = recorder.into_inner();
    if opts.refine.is_some() {
        meta.refine = refined.borrow().clone();
    }
    // The finished file (Parquet: its row groups joined) before the record says complete;
    // where that fails, the run failed and its committed rows stay for --resume.
    let result = result.and_then(|report| {
        if !report.interrupted {
            meta.committed_bytes = sink.finish()?;
        }
        Ok(report)
    });
    meta.wall_s = wall_before + started.elapsed().as_secs_f64();
    match result {
        Ok(report) => {
            meta.setup_s = setup_before + report.setup.as_secs_f64();
            meta.instance_steps_per_s = report.rate();
            meta.status = if report.interrupted {
                meta::INTERRUPTED
            } else {
                meta::COMPLETE
            }
            .into();
            meta.write(target)?;
            if !report.interrupted {
                sink.clean_up()?;
                finish_aside(target, out)?;
                // The figures the sweep file declares ([[plot]]), beside the CSV.
                for d in crate::plot::draw_declared(&sw.plots, out)? {
                    on_event(StudyEvent::Note(format!("figure: {}", d.describe())));
                }
            }
            Ok(RunOutcome {
                report,
                out: if meta.status == meta::COMPLETE {
                    out.to_path_buf()
                } else {
                    target.to_path_buf()
                },
                rows: meta.completed,
                of: len.max(meta.completed),
            })
        }
        Err(error) => {
            meta.status = meta::FAILED.into();
            meta.error = Some(error.to_string());
            // Notes since the last commit (commits are paced) belong to the failed record too.
            meta.warnings.append(&mut warnings.borrow_mut());
            Err(RunFailure {
                error,
                // A Parquet run's committed rows are in its parts until it completes.
                written: Some((
                    meta.completed,
                    if meta.format == Format::Parquet.as_str() {
                        crate::output::parquet_sink::parts_dir(target)
                    } else {
                        target.to_path_buf()
                    },
                )),
            })
        }
    }
}

/// `run --refine`'s levels after the base grid's rows: each level's new points computed as
/// batches through the same backend and sink, numbered on from `first_instance`.
struct LevelRun<'a> {
    sw: &'a Sweep,
    opts: &'a RunOptions,
    refine: RefineOptions,
    first_instance: u64,
    batch: u64,
    /// The record's `[refine]` table, updated before each level's first commit.
    refined: &'a std::cell::RefCell<Option<meta::RefineRecord>>,
}

impl LevelRun<'_> {
    /// Split, compute and record level after level, from the base rows' corners that `rec`
    /// kept; `say` hears a line per level.
    fn run(
        &self,
        be: &mut dyn Backend,
        rec: &mut crate::refine::Recorder,
        mut report: RunReport,
        after: &mut dyn FnMut(&mut dyn RowSink, u64) -> Result<Flow>,
        events: &mut dyn FnMut(Event),
        say: &mut dyn FnMut(String),
    ) -> Result<RunReport> {
        use crate::refine::{default_tolerance, FineGrid, Refinement};
        let sw = self.sw;
        let levels = self.refine.levels;
        let grid = FineGrid::new(sw, levels)?;
        let uniform = grid.point_count();
        let base = rec.take();
        let tol = self.refine.tol.unwrap_or_else(|| default_tolerance(&base));
        let mut per_level = vec![base.len() as u64];
        let publish = |per_level: &[u64]| {
            *self.refined.borrow_mut() = Some(meta::RefineRecord {
                levels,
                tolerance: tol,
                instances_per_level: per_level.to_vec(),
                uniform_instances: uniform,
            });
        };
        publish(&per_level);
        let mut refinement = Refinement::new(grid, base, tol);
        let mut next = self.first_instance;
        loop {
            // A stop in the grid's last batch or a level's last one ends the refinement too
            // (the batch it came in committed).
            if self
                .opts
                .stop
                .as_ref()
                .is_some_and(|s| s.load(Ordering::SeqCst))
            {
                report.interrupted = true;
                break;
            }
            let points = refinement.next_level();
            if points.is_empty() {
                break;
            }
            let level = refinement.level();
            let len = points.len() as u64;
            if next + len > self.opts.max_instances {
                return Err(Error::Usage(format!(
                    "{}: --refine: level {level} brings the run to {} instances, above the \
                     limit of {} (--max-instances): raise it, or give fewer levels or a larger \
                     --refine-tol",
                    sw.path.display(),
                    human::grouped(next + len),
                    human::grouped(self.opts.max_instances)
                )));
            }
            per_level.push(len);
            publish(&per_level);
            rec.set_level(level);
            let plan = Plan {
                range: next..next + len,
                batch: self.batch,
            };
            let grid = &refinement.grid;
            let point = |i: u64| {
                let values = grid.values(sw, &grid.coords(points[(i - next) as usize]));
                Ok((sw.instance_at(&values, i)?, values))
            };
            let done =
                crate::runner::run_points(sw, be, rec, &plan, &point, &mut *after, &mut *events)?;
            refinement.record(&points, &rec.take());
            let stopped = done.interrupted;
            report.absorb(done);
            say(format!(
                "refine: level {level}: {} points (tolerance {} m/s)",
                human::grouped(len),
                crate::results::short_number(tol)
            ));
            next += len;
            if stopped {
                break;
            }
        }
        say(format!(
            "refine: {} instances in all, where the uniform grid {} times finer has {}",
            human::grouped(per_level.iter().sum()),
            1u64 << levels,
            human::grouped(uniform)
        ));
        Ok(report)
    }
}

/// A failed run's file cut back to its last commit (nothing half-written stays; the sink is
/// dropped first, so that nothing it still buffers lands after the cut), and its record.
fn record_failure(sink: Box<dyn RowSink>, meta: &RunMeta, target: &Path) {
    drop(sink);
    // A Parquet run's row log is cut on `--resume` (its file is made only at the end).
    if meta.format == Format::Csv.as_str() {
        if let Ok(f) = std::fs::OpenOptions::new().write(true).open(target) {
            let _ = f.set_len(meta.committed_bytes).and_then(|_| f.sync_data());
        }
    }
    let _ = meta.write(target);
}

/// A run written aside (`--force`) that is complete replaces the old output: the CSV, then
/// its record, renamed into place.
fn finish_aside(target: &Path, out: &Path) -> Result<()> {
    if target == out {
        return Ok(());
    }
    let rename = |from: PathBuf, to: PathBuf| {
        std::fs::rename(&from, &to).map_err(|cause| Error::Output { path: to, cause })
    };
    rename(target.to_path_buf(), out.to_path_buf())?;
    // Its side tables with it; a side table the old results had and these lack goes.
    for side in [
        crate::analysis::poincare::side_path,
        crate::analysis::basins::side_path,
    ] {
        if side(target).exists() {
            rename(side(target), side(out))?;
        } else if side(out).exists() {
            let _ = std::fs::remove_file(side(out));
        }
    }
    rename(RunMeta::path_for(target), RunMeta::path_for(out))?;
    meta::sync_parent(out);
    Ok(())
}

/// Integrate one instance (the f64 reference) and write its trace as CSV to `out`.
/// `every`: keep every n-th step (contact changes and events are always kept). `label` names
/// `out` in errors.
pub fn write_trace<W: std::io::Write>(
    inst: &crate::model::Instance,
    timing: &crate::sweep::Timing,
    out: W,
    every: u64,
    label: &str,
) -> crate::Result<crate::metrics::Metrics> {
    let mut sink = crate::output::trace::TraceCsv::new(out, label);
    let m = crate::trace(inst, timing, every, &mut sink);
    sink.finish()?;
    Ok(m)
}

/// Integrate one instance (the f64 reference) and hand its trace to a recorder of the cycles
/// in `span` (s), drawn to `image` (an oscillogram, or phase portraits with `portrait`), and
/// to a CSV at `csv` when given.
#[allow(clippy::too_many_arguments)]
pub fn plot_trace(
    inst: &crate::model::Instance,
    timing: &crate::sweep::Timing,
    every: u64,
    span: (f64, f64),
    csv: Option<&Path>,
    image: &Path,
    title: &str,
    portrait: bool,
) -> crate::Result<crate::metrics::Metrics> {
    use crate::plot::oscillogram::{draw_trace, Tee, TraceRecorder};
    let mut rec = TraceRecorder::new(span);
    let m = match csv {
        Some(path) => {
            let f = std::fs::File::create(path).map_err(|cause| Error::Io {
                path: path.to_path_buf(),
                cause,
            })?;
            let label = path.display().to_string();
            let mut sink = crate::output::trace::TraceCsv::new(std::io::BufWriter::new(f), &label);
            let m = crate::trace(inst, timing, every, &mut Tee(&mut sink, &mut rec));
            sink.finish()?;
            m
        }
        None => crate::trace(inst, timing, every, &mut rec),
    };
    draw_trace(&rec, title, portrait, image)?;
    Ok(m)
}

/// What `--backend auto` takes for a sweep, and why (one line for the user).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum AutoChoice {
    /// The GPU backend on the adapter of this name.
    Gpu {
        /// Adapter name.
        adapter: String,
        /// Why, in words.
        why: String,
    },
    /// The CPU reference.
    Cpu {
        /// Why, in words.
        why: String,
    },
}

/// `--backend auto`: a hardware GPU always; a software adapter (lavapipe, device type Cpu)
/// only where it is expected to beat the f64 reference on this sweep, which on 2-core
/// lavapipe (measured) is a kinematic tray with a lump (about 6x the reference) and not one_mass
/// (about 1x), two_mass (about 0.3x) or bulk (about 1x): so only when every instance is a
/// kinematic tray with a lump. `adapters` best first, as [`crate::gpu::list_adapters`] gives them.
pub fn auto_choice(
    adapters: &[crate::gpu::AdapterSummary],
    sweep: &crate::sweep::Summary,
) -> AutoChoice {
    if let Some(a) = adapters.iter().find(|a| !a.is_software) {
        return AutoChoice::Gpu {
            adapter: a.name.clone(),
            why: format!("hardware GPU {} ({}, {})", a.name, a.device_type, a.backend),
        };
    }
    let Some(a) = adapters.first() else {
        return AutoChoice::Cpu {
            why: "no GPU adapter found; the CPU reference".into(),
        };
    };
    let others = sweep.instances - sweep.kinematic_lump;
    if others == 0 && sweep.instances > 0 {
        AutoChoice::Gpu {
            adapter: a.name.clone(),
            why: format!(
                "no hardware GPU; the software adapter {} ({}), since every instance is a \
                 kinematic tray with a lump, where it runs about 6x the CPU reference (measured \
                 on 2 cores)",
                a.name, a.device_type
            ),
        }
    } else {
        AutoChoice::Cpu {
            why: format!(
                "no hardware GPU, and the software adapter {} ({}) is not faster than the CPU \
                 reference here: {others} of {} instances are not a kinematic tray with a lump \
                 (measured on 2 cores: one_mass about 1x, two_mass 0.3x, bulk 1x); the CPU \
                 reference",
                a.name, a.device_type, sweep.instances
            ),
        }
    }
}

/// The run record of a new run of `range` (of `n` instances) on `be`.
fn new_record(
    opts: &RunOptions,
    sw: &Sweep,
    be: &dyn Backend,
    n: u64,
    range: &std::ops::Range<u64>,
) -> RunMeta {
    RunMeta {
        tool: "vibrosweep".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        sweep: opts.sweep.display().to_string(),
        sweep_sha256: sw.source_hash.clone(),
        backend: be.name().into(),
        device: be.device(),
        command_line: opts.command_line.clone(),
        started_unix: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0),
        instances: n,
        first_instance: range.start,
        end_instance: range.end,
        shard: opts.shard.map(|s| s.to_string()),
        format: opts.format.as_str().into(),
        row_group_rows: match opts.format {
            Format::Csv => 0,
            Format::Parquet => row_group_rows(opts),
        },
        completed: 0,
        committed_bytes: 0,
        status: meta::RUNNING.into(),
        error: None,
        wall_s: 0.0,
        instance_steps_per_s: 0.0,
        setup_s: 0.0,
        warnings: Vec::new(),
        refine: None,
    }
}

/// `run` of a sweep with `[ramp]` (MODEL.md section 8): every grid point walks the ramp's
/// values with its state carried; rows and findings go to the CSV and its `.jumps.csv`, and
/// each finding is a note at the end. Neither sharded nor resumable: a walk is one sequence.
fn run_ramp(
    opts: &RunOptions,
    sw: &Sweep,
    on_event: &mut dyn FnMut(StudyEvent),
) -> Result<RunOutcome> {
    use crate::analysis::ramp;
    if opts.format != Format::Csv {
        return Err(Error::Usage(format!(
            "{}: a sweep with [ramp] writes CSV (its rows and .jumps.csv): --format {} is not \
             supported for it",
            sw.path.display(),
            opts.format.as_str()
        )));
    }
    if opts.shard.is_some() || opts.resume {
        return Err(Error::Usage(format!(
            "{}: a sweep with [ramp] runs whole (each grid point's walk carries its state from \
             value to value): it takes neither --shard nor --resume",
            sw.path.display()
        )));
    }
    let spec = sw.ramp.as_ref().expect("a sweep with [ramp]");
    let n = sw.instance_count();
    let rows = n.saturating_mul(spec.steps().len() as u64);
    if rows > opts.max_instances {
        return Err(Error::Usage(format!(
            "{}: {rows} ramp rows to run, above the limit of {} (--max-instances)",
            sw.path.display(),
            opts.max_instances
        )));
    }
    // Every walk is derived before anything runs: a bad value is refused up front.
    let summary = sw.validate_all()?;
    let out = opts.out.clone().unwrap_or_else(|| default_output(sw));
    crate::output::csv_sink::prepare_output(&out, opts.force)?;
    let mut be = make_backend(
        opts.backend,
        opts.threads,
        opts.adapter.as_deref(),
        &summary,
        &mut |line| on_event(StudyEvent::Note(line)),
    )?;
    on_event(StudyEvent::Started {
        instances: rows,
        resumed: 0,
        steps: summary.total_steps,
        backend: be.name(),
        device: be.device(),
        out: out.clone(),
    });
    let batch = opts.batch.unwrap_or(be.preferred_batch() as u64).max(1);
    // The run record: rows are the (walk, value, branch) triples; written whole at the end
    // (a walk is one sequence: a ramp run is not resumed).
    let mut record = new_record(opts, sw, be.as_ref(), rows, &(0..rows));
    record.write(&out)?;
    let started = std::time::Instant::now();
    // The one-off setup (a shader variant's compile) timed apart, on each walk's first value.
    let firsts: Vec<(crate::model::Instance, crate::sweep::Timing)> = (0..n.min(batch))
        .map(|i| sw.ramp_walk(i).map(|w| (w[0].1, w[0].2)))
        .collect::<Result<_>>()?;
    let done = be
        .prepare(&firsts, &mut |e| on_event(StudyEvent::Setup(e)))
        .and_then(|_| ramp::run_all(sw, be.as_mut(), &out, batch));
    record.wall_s = started.elapsed().as_secs_f64();
    let done = match done {
        Ok(d) => d,
        Err(e) => {
            record.status = meta::FAILED.into();
            record.error = Some(e.to_string());
            let _ = record.write(&out);
            return Err(e);
        }
    };
    record.completed = done.rows;
    record.committed_bytes = std::fs::metadata(&out).map_or(0, |m| m.len());
    record.setup_s = (done.tally.setup).as_secs_f64();
    record.instance_steps_per_s = done.steps as f64 / done.wall_s.max(1e-9);
    record.status = meta::COMPLETE.into();
    record.write(&out)?;
    on_event(StudyEvent::Progress(done.rows, rows));
    on_event(StudyEvent::Note(format!(
        "ramp: {} walks, {} rows in {:.2} s; {} jumps and hysteresis intervals (in {})",
        done.walks,
        done.rows,
        done.wall_s,
        done.findings.len(),
        ramp::jumps_path(&out).display()
    )));
    for line in &done.findings {
        on_event(StudyEvent::Note(line.clone()));
    }
    for d in crate::plot::draw_declared(&sw.plots, &out)? {
        on_event(StudyEvent::Note(format!("figure: {}", d.describe())));
    }
    Ok(RunOutcome {
        report: RunReport {
            instances: done.rows,
            stopped: done.stopped,
            wall: std::time::Duration::from_secs_f64(done.wall_s),
            instance_steps: done.steps,
            ..done.tally
        },
        out,
        rows: done.rows,
        of: rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::AdapterSummary;
    use crate::sweep::Summary;

    fn adapter(name: &str, software: bool) -> AdapterSummary {
        AdapterSummary {
            name: name.into(),
            backend: "Vulkan".into(),
            device_type: if software { "Cpu" } else { "DiscreteGpu" }.into(),
            driver: String::new(),
            is_software: software,
            limits: String::new(),
        }
    }

    #[test]
    fn auto_takes_software_only_for_kinematic_lumps() {
        let lumps = Summary {
            instances: 10,
            kinematic_lump: 10,
            ..Default::default()
        };
        let mixed = Summary {
            instances: 10,
            kinematic_lump: 9,
            ..Default::default()
        };
        let soft = [adapter("llvmpipe", true)];
        let both = [adapter("RTX", false), adapter("llvmpipe", true)];
        let gpu = |c: AutoChoice| match c {
            AutoChoice::Gpu { adapter, .. } => Some(adapter),
            AutoChoice::Cpu { .. } => None,
        };
        assert_eq!(gpu(auto_choice(&soft, &lumps)).as_deref(), Some("llvmpipe"));
        assert_eq!(gpu(auto_choice(&soft, &mixed)), None);
        assert_eq!(gpu(auto_choice(&both, &mixed)).as_deref(), Some("RTX"));
        assert_eq!(gpu(auto_choice(&[], &lumps)), None);
        match auto_choice(&soft, &mixed) {
            AutoChoice::Cpu { why } => assert!(why.contains("1 of 10"), "{why}"),
            other => panic!("{other:?}"),
        }
    }
}
