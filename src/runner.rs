//! Streams a sweep through a backend into a sink: grid -> backend -> metrics -> file, in
//! instance order, batch by batch, so memory stays bounded whatever the sweep's size.

use crate::profile::{self, Stage};
use std::time::{Duration, Instant};

use crate::backend::{Backend, Precision, SetupEvent};
use crate::error::Result;
use crate::metrics::{Cell, Metrics, METRIC_COLUMNS};
use crate::output::csv_sink::{cell_text_in, format_real};
use crate::output::RowSink;
use crate::sweep::Sweep;

/// How a run went.
#[derive(Clone, Debug, Default)]
pub struct RunReport {
    /// Instances written.
    pub instances: u64,
    /// Instances that stopped early (gap closed, non-finite, Painleve).
    pub stopped: u64,
    /// Wall time, setup included.
    pub wall: Duration,
    /// Of the wall time: one-off setup (shader compiles), which the rate excludes.
    pub setup: Duration,
    /// Nominal instance-steps (simulated time over the nominal step, summed).
    pub instance_steps: f64,
    /// Rows per value of the `regime` column (as written: `hop`, `NaN`, ...), in the order
    /// values first appear; any new regime shows up without code changes.
    pub regimes: Vec<(String, u64)>,
    /// Rows with each flag column set, in column order (every 0/1 column of the metrics).
    pub flags: Vec<(&'static str, u64)>,
    /// True when the run stopped before its end (SIGINT, SIGTERM) after a committed batch.
    pub interrupted: bool,
}

impl RunReport {
    /// Nominal instance-steps per second of wall time, setup excluded.
    pub fn rate(&self) -> f64 {
        self.instance_steps
            / (self.wall.saturating_sub(self.setup))
                .as_secs_f64()
                .max(1e-9)
    }

    /// [`Self::regimes`] sorted by name, `NaN` last (for the summary line).
    pub fn regimes_sorted(&self) -> Vec<(String, u64)> {
        let mut regimes = self.regimes.clone();
        regimes.sort_by(|a, b| (a.0 == "NaN").cmp(&(b.0 == "NaN")).then(a.0.cmp(&b.0)));
        regimes
    }

    /// Add the counts and times of a run that continued this one (`run --refine`'s levels).
    pub fn absorb(&mut self, more: RunReport) {
        self.instances += more.instances;
        self.stopped += more.stopped;
        self.wall += more.wall;
        self.setup += more.setup;
        self.instance_steps += more.instance_steps;
        for (r, n) in more.regimes {
            match self.regimes.iter_mut().find(|(q, _)| *q == r) {
                Some((_, m)) => *m += n,
                None => self.regimes.push((r, n)),
            }
        }
        for (f, n) in more.flags {
            match self.flags.iter_mut().find(|(g, _)| *g == f) {
                Some((_, m)) => *m += n,
                None => self.flags.push((f, n)),
            }
        }
        self.interrupted |= more.interrupted;
    }

    /// Count one row's regime and flags.
    pub(crate) fn tally(&mut self, m: &Metrics) {
        for ((name, _, _), cell) in METRIC_COLUMNS.iter().zip(m.cells()) {
            match cell {
                Cell::Text(t) if *name == "regime" => {
                    let t = t.unwrap_or("NaN");
                    match self.regimes.iter_mut().find(|(r, _)| r == t) {
                        Some((_, n)) => *n += 1,
                        None => self.regimes.push((t.to_string(), 1)),
                    }
                }
                Cell::Flag(on) => match self.flags.iter_mut().find(|(f, _)| f == name) {
                    Some((_, n)) => *n += u64::from(on),
                    None => self.flags.push((name, u64::from(on))),
                },
                _ => {}
            }
        }
    }
}

/// What [`run_sweep`] tells its caller as it goes.
#[derive(Clone, Debug)]
pub enum Event {
    /// Rows written so far, of the total.
    Progress(u64, u64),
    /// One-off setup of the backend (a shader variant's compile), started or done.
    Setup(SetupEvent),
    /// What the backend had to say about the batch just run (a chunk retried smaller, a
    /// fallback to the CPU reference), one line.
    Note(String),
}

/// What the hook after each batch wants next.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Run the next batch.
    Continue,
    /// Stop here (an interrupt): the batches so far are committed.
    Stop,
}

/// Which instances a run computes and how it commits them.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The instances, in order (a whole grid, a shard, what a resumed run has left).
    pub range: std::ops::Range<u64>,
    /// Instances per batch (each batch is one commit).
    pub batch: u64,
}

/// Run every instance of `sweep` on `backend`, writing rows to `sink` in instance order.
/// `on_event` hears each batch's progress and each piece of setup (timed apart from the rate).
/// The sweep must have passed [`Sweep::validate_all`]; rows already written stay in the file
/// if a batch fails.
pub fn run_sweep(
    sweep: &Sweep,
    backend: &mut dyn Backend,
    sink: &mut dyn RowSink,
    on_event: impl FnMut(Event),
) -> Result<RunReport> {
    let plan = Plan {
        range: 0..sweep.instance_count(),
        batch: backend.preferred_batch().max(1) as u64,
    };
    run_plan(
        sweep,
        backend,
        sink,
        &plan,
        |s, _| s.commit().map(|_| Flow::Continue),
        on_event,
    )
}

/// Run the instances of `plan` on `backend` into `sink` in order, batch by batch; after each
/// batch's rows are written, `after_batch(sink, next)` commits them (`next`: the first
/// instance not yet written) and says whether to go on. The report's `interrupted` is set when
/// it said stop before the end. The instances must have been validated.
pub fn run_plan(
    sweep: &Sweep,
    backend: &mut dyn Backend,
    sink: &mut dyn RowSink,
    plan: &Plan,
    after_batch: impl FnMut(&mut dyn RowSink, u64) -> Result<Flow>,
    on_event: impl FnMut(Event),
) -> Result<RunReport> {
    let grid = |i: u64| Ok((sweep.instance(i)?, sweep.column_values(i)));
    run_points(sweep, backend, sink, plan, &grid, after_batch, on_event)
}

/// An instance of a plan, its timing and its swept columns' values.
pub type Point = ((crate::model::Instance, crate::sweep::Timing), Vec<f64>);

/// [`run_plan`] over any points: `point(i)` gives instance `i` of the plan's range and its
/// swept values (the grid's, or `run --refine`'s points between them).
pub fn run_points(
    sweep: &Sweep,
    backend: &mut dyn Backend,
    sink: &mut dyn RowSink,
    plan: &Plan,
    point: &(dyn Fn(u64) -> Result<Point> + Sync),
    mut after_batch: impl FnMut(&mut dyn RowSink, u64) -> Result<Flow>,
    mut on_event: impl FnMut(Event),
) -> Result<RunReport> {
    let total = plan.range.end;
    let batch_len = plan.batch.max(1);
    let start = Instant::now();
    let mut report = RunReport {
        instances: 0,
        stopped: 0,
        wall: Duration::ZERO,
        setup: Duration::ZERO,
        instance_steps: 0.0,
        regimes: Vec::new(),
        flags: Vec::new(),
        interrupted: false,
    };
    let mut first = plan.range.start;
    let mut batch = Vec::with_capacity(batch_len.min(1 << 20) as usize);
    let mut swept = Vec::with_capacity(batch.capacity());
    if sweep.run.poincare > 0 && sink.rows() > 0 {
        // Its rows are not part of the run's commit record.
        return Err(crate::error::Error::Usage(format!(
            "{}: [run] poincare = {}: a run with a Poincare side table cannot be resumed; \
             run it again with --force",
            sink.path().display(),
            sweep.run.poincare
        )));
    }
    if sweep.run.basins.states > 0 && sink.rows() > 0 {
        // Its rows are not part of the run's commit record either.
        return Err(crate::error::Error::Usage(format!(
            "{}: [basins] states = {}: a run with an attractor side table cannot be resumed; \
             run it again with --force",
            sink.path().display(),
            sweep.run.basins.states
        )));
    }
    let mut attractors = if sweep.run.basins.states > 0 {
        Some(crate::analysis::basins::AttractorSink::create(sink.path())?)
    } else {
        None
    };
    let mut poincare = if sweep.run.poincare > 0 {
        Some(crate::analysis::poincare::PoincareSink::create(
            sink.path(),
        )?)
    } else {
        None
    };
    while first < total {
        let last = first.saturating_add(batch_len).min(total);
        batch.clear();
        swept.clear();
        // On every core: a short run's grid points cost the host as much as their rows.
        let points = profile::time(Stage::Decode, || {
            use rayon::prelude::*;
            (first..last)
                .into_par_iter()
                .map(point)
                .collect::<Vec<Result<Point>>>()
        });
        // The first bad point's error, as a loop in order would give.
        for p in points {
            let (inst, values) = p?;
            batch.push(inst);
            swept.push(values);
        }
        let t_setup = Instant::now();
        backend.prepare(&batch, &mut |e| on_event(Event::Setup(e)))?;
        report.setup += t_setup.elapsed();
        let rows = crate::analysis::run_batch(backend, &batch, first, &sweep.run)?;
        // Asked per batch: a backend that fell back to the reference wrote these rows in f64.
        let precision = backend.precision();
        for note in backend.take_notes() {
            on_event(Event::Note(note));
        }
        profile::time(Stage::Rows, || {
            sink.write_rows(first, &rows, &swept, precision)
        })?;
        for (k, m) in rows.iter().enumerate() {
            let i = first + k as u64;
            if let Some(p) = poincare.as_mut() {
                p.write(i, m, precision)?;
            }
            if let Some(a) = attractors.as_mut() {
                a.write(i, m, precision)?;
            }
            report.stopped += m.stopped() as u64;
            report.tally(m);
            let (_, timing) = &batch[k];
            report.instance_steps +=
                timing.t_end / timing.dt * crate::analysis::runs_per_instance(&sweep.run) as f64;
        }
        if let Some(p) = poincare.as_mut() {
            p.flush()?;
        }
        if let Some(a) = attractors.as_mut() {
            a.flush()?;
        }
        let flow = profile::time(Stage::Commit, || after_batch(sink, last))?;
        report.instances += last - first;
        first = last;
        on_event(Event::Progress(first, total));
        if flow == Flow::Stop && first < total {
            report.interrupted = true;
            break;
        }
    }
    report.wall = start.elapsed();
    Ok(report)
}

/// What a short probe of a sweep on a backend measured, for `validate`'s estimates.
#[derive(Clone, Debug)]
pub struct Probe {
    /// Instances probed.
    pub instances: usize,
    /// Nominal instance-steps the probe ran.
    pub steps: f64,
    /// Nominal instance-steps per second of the backend, setup excluded.
    pub steps_per_s: f64,
    /// One-off setup the probe needed (shader compiles), s; a run of the same variants on
    /// this machine pays it once, and not at all if the driver has them cached.
    pub setup_s: f64,
    /// What that setup was (one entry each, with whether it was a first build here).
    pub setup: Vec<SetupEvent>,
    /// Mean CSV row size in bytes, at the backend's precision.
    pub row_bytes: f64,
    /// Columns in a row.
    pub columns: usize,
}

/// Run `instances` instances spread evenly over the grid on `backend`, each cut to at most
/// `max_steps` steps (settling cut to half of that), timing setup apart from the run.
pub fn probe(
    sweep: &Sweep,
    backend: &mut dyn Backend,
    instances: u64,
    max_steps: f64,
) -> Result<Probe> {
    let n = sweep.instance_count();
    let k = n.min(instances.max(1));
    let columns = 1 + sweep.columns().len() + METRIC_COLUMNS.len();
    let mut batch = Vec::with_capacity(k as usize);
    let mut index = Vec::with_capacity(k as usize);
    let mut steps = 0.0;
    for j in 0..k {
        let i = if k > 1 { j * (n - 1) / (k - 1) } else { 0 };
        let (inst, mut timing) = sweep.instance(i)?;
        timing.t_end = timing.t_end.min(max_steps * timing.dt);
        timing.t_settle = timing.t_settle.min(0.5 * timing.t_end);
        steps += timing.t_end / timing.dt;
        batch.push((inst, timing));
        index.push(i);
    }
    let mut setup = Vec::new();
    let t0 = Instant::now();
    backend.prepare(&batch, &mut |e| {
        if e.seconds.is_some() {
            setup.push(e)
        }
    })?;
    let setup_s = t0.elapsed().as_secs_f64();
    // A first pass warms the backend up (buffers, thread pool, the GPU's submission pacing),
    // as the first batches of a run do; the second is timed.
    backend.run_batch(&batch)?;
    let t1 = Instant::now();
    let rows = backend.run_batch(&batch)?;
    let secs = t1.elapsed().as_secs_f64();
    let precision: Precision = backend.precision();
    let mut bytes = 0usize;
    for (m, &i) in rows.iter().zip(&index) {
        bytes += m
            .cells()
            .iter()
            .map(|c| cell_text_in(c, precision).len() + 1)
            .sum::<usize>()
            + sweep
                .column_values(i)
                .iter()
                .map(|v| format_real(*v).len() + 1)
                .sum::<usize>()
            + i.to_string().len()
            + 1;
    }
    Ok(Probe {
        instances: k as usize,
        steps,
        steps_per_s: steps / secs.max(1e-9),
        setup_s,
        setup,
        row_bytes: bytes as f64 / k.max(1) as f64,
        columns,
    })
}
