//! Streams a sweep through a backend into a sink: grid -> backend -> metrics -> CSV, in
//! instance order, batch by batch, so memory stays bounded whatever the sweep's size.

use std::time::{Duration, Instant};

use crate::backend::Backend;
use crate::error::Result;
use crate::output::CsvSink;
use crate::sweep::Sweep;

/// How a run went.
#[derive(Clone, Debug)]
pub struct RunReport {
    /// Instances written.
    pub instances: u64,
    /// Instances that stopped early (gap closed, non-finite, Painleve).
    pub stopped: u64,
    /// Wall time.
    pub wall: Duration,
    /// Nominal instance-steps (simulated time over the nominal step, summed).
    pub instance_steps: f64,
}

impl RunReport {
    /// Nominal instance-steps per second of wall time.
    pub fn rate(&self) -> f64 {
        self.instance_steps / self.wall.as_secs_f64().max(1e-9)
    }
}

/// Run every instance of `sweep` on `backend`, writing rows to `sink` in instance order.
/// `progress(done, total)` is called after each batch. The sweep must have passed
/// [`Sweep::validate_all`]; rows already written stay in the file if a batch fails.
pub fn run_sweep(
    sweep: &Sweep,
    backend: &mut dyn Backend,
    sink: &mut CsvSink,
    mut progress: impl FnMut(u64, u64),
) -> Result<RunReport> {
    let total = sweep.instance_count();
    let batch_len = backend.preferred_batch().max(1) as u64;
    let precision = backend.precision();
    let start = Instant::now();
    let mut report = RunReport {
        instances: 0,
        stopped: 0,
        wall: Duration::ZERO,
        instance_steps: 0.0,
    };
    let mut first = 0u64;
    let mut batch = Vec::with_capacity(batch_len as usize);
    while first < total {
        let last = (first + batch_len).min(total);
        batch.clear();
        for i in first..last {
            batch.push(sweep.instance(i)?);
        }
        let rows = backend.run_batch(&batch)?;
        for (k, m) in rows.iter().enumerate() {
            let i = first + k as u64;
            sink.write(i, &sweep.column_values(i), m, precision)?;
            report.stopped += m.stopped() as u64;
            let (_, timing) = &batch[k];
            report.instance_steps += timing.t_end / timing.dt;
        }
        sink.flush()?;
        report.instances = last;
        first = last;
        progress(first, total);
    }
    report.wall = start.elapsed();
    Ok(report)
}

/// What a short probe of a sweep measured, for `validate`'s estimates.
#[derive(Clone, Copy, Debug)]
pub struct Probe {
    /// Instances probed.
    pub instances: usize,
    /// Nominal steps per second of one thread on the CPU reference.
    pub steps_per_s: f64,
    /// Mean CSV row size in bytes.
    pub row_bytes: f64,
    /// Columns in a row.
    pub columns: usize,
}

/// Run up to 4 instances spread over the grid, each cut to at most 2,000 steps, on one thread.
pub fn probe(sweep: &Sweep) -> Result<Probe> {
    let n = sweep.instance_count();
    let k = n.min(4);
    let (mut steps, mut secs, mut bytes) = (0.0, 0.0, 0.0);
    let columns = 1 + sweep.columns().len() + crate::metrics::METRIC_COLUMNS.len();
    for j in 0..k {
        let i = if k > 1 { j * (n - 1) / (k - 1) } else { 0 };
        let (inst, mut timing) = sweep.instance(i)?;
        timing.t_end = timing.t_end.min(2000.0 * timing.dt);
        timing.t_settle = timing.t_settle.min(0.5 * timing.t_end);
        let t0 = Instant::now();
        let m = crate::cpu::simulate(&inst, &timing);
        secs += t0.elapsed().as_secs_f64();
        steps += timing.t_end / timing.dt;
        let row: usize = m
            .cells()
            .iter()
            .map(|c| crate::output::csv_sink::cell_text(c).len() + 1)
            .sum::<usize>()
            + sweep
                .column_values(i)
                .iter()
                .map(|v| crate::output::csv_sink::format_real(*v).len() + 1)
                .sum::<usize>()
            + i.to_string().len()
            + 1;
        bytes += row as f64;
    }
    Ok(Probe {
        instances: k as usize,
        steps_per_s: steps / secs.max(1e-9),
        row_bytes: bytes / k.max(1) as f64,
        columns,
    })
}
