//! A study: what the command line's `run` does, as a library call: resolve the output path,
//! choose the backend (`--backend auto`), write the metadata, stream the sweep through the
//! backend into the CSV, and report what happened. The only module that knows both backends.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::backend::{Backend, SetupEvent};
use crate::cpu::CpuBackend;
use crate::error::{Error, Result};
use crate::gpu::GpuBackend;
use crate::output::{csv_sink, CsvSink, RunMeta};
use crate::runner::{Event, RunReport};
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

/// What `run` is asked to do.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The sweep file.
    pub sweep: PathBuf,
    /// The backend asked for.
    pub backend: BackendChoice,
    /// A GPU adapter by name.
    pub adapter: Option<String>,
    /// The output CSV (None: [`default_output`]).
    pub out: Option<PathBuf>,
    /// Worker threads of the CPU reference (None: one per core).
    pub threads: Option<usize>,
    /// Overwrite an existing output.
    pub force: bool,
    /// The command line, for the metadata.
    pub command_line: String,
}

/// What a run tells its caller as it goes.
#[derive(Clone, Debug)]
pub enum StudyEvent {
    /// Something the user should know, in words.
    Note(String),
    /// The run starts: instances, on which backend and device, to which file.
    Started {
        /// Instances in the sweep.
        instances: u64,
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

/// A finished run: what happened and where the rows are.
#[derive(Clone, Debug)]
pub struct RunOutcome {
    /// The runner's report (counts, times, rate, regimes and flags).
    pub report: RunReport,
    /// The output CSV.
    pub out: PathBuf,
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

/// `vibrosweep run`: load and validate the sweep, resolve the output, choose the backend,
/// write the metadata (`running`, then `complete` or `failed: ...`), stream every instance
/// into the CSV.
pub fn run(
    opts: &RunOptions,
    mut on_event: impl FnMut(StudyEvent),
) -> std::result::Result<RunOutcome, RunFailure> {
    let (sw, summary) = load(&opts.sweep)?;
    let out = opts.out.clone().unwrap_or_else(|| default_output(&sw));
    csv_sink::prepare_output(&out, opts.force)?;
    let mut be = make_backend(
        opts.backend,
        opts.threads,
        opts.adapter.as_deref(),
        &summary,
        &mut |line| on_event(StudyEvent::Note(line)),
    )?;
    let mut meta = RunMeta {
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
        instances: sw.instance_count(),
        completed: 0,
        status: "running".into(),
        wall_s: 0.0,
        instance_steps_per_s: 0.0,
        setup_s: 0.0,
    };
    meta.write(&out)?;
    on_event(StudyEvent::Started {
        instances: sw.instance_count(),
        backend: be.name(),
        device: be.device(),
        out: out.clone(),
    });
    let mut sink = CsvSink::create(&out, &sw.columns())?;
    let started = Instant::now();
    let result = crate::runner::run_sweep(&sw, be.as_mut(), &mut sink, |event| match event {
        Event::Progress(done, total) => on_event(StudyEvent::Progress(done, total)),
        Event::Setup(e) => on_event(StudyEvent::Setup(e)),
    });
    meta.completed = sink.rows();
    meta.wall_s = started.elapsed().as_secs_f64();
    match result {
        Ok(report) => {
            meta.status = "complete".into();
            meta.instance_steps_per_s = report.rate();
            meta.setup_s = report.setup.as_secs_f64();
            meta.write(&out)?;
            // The figures the sweep file declares ([[plot]]), beside the CSV.
            match crate::plot::draw_declared(&sw.plots, &out) {
                Ok(done) => done
                    .iter()
                    .for_each(|d| on_event(StudyEvent::Note(format!("figure: {}", d.describe())))),
                Err(error) => {
                    return Err(RunFailure {
                        error,
                        written: Some((sink.rows(), out)),
                    })
                }
            }
            Ok(RunOutcome { report, out })
        }
        Err(error) => {
            meta.status = format!("failed: {error}");
            let _ = meta.write(&out);
            Err(RunFailure {
                error,
                written: Some((sink.rows(), out)),
            })
        }
    }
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
