//! Where a run's wall time goes, stage by stage, when `VIBROSWEEP_PROFILE=1`: the grid's
//! decoding, the lanes' packing and ordering, the kernel's submissions, the readbacks, the
//! rows' metrics, their text and the commits. Short runs are bound by the host, and these
//! say by which part of it. Off, a stage costs one relaxed load.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;
use std::time::Instant;

/// A stage of a run's work.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Grid points decoded into instances.
    Decode,
    /// Parameters and initial states packed for the GPU's lanes and uploaded.
    Pack,
    /// Lanes ordered by their work.
    Order,
    /// The kernel's submissions and their waits (GPU), or the integration (reference).
    Kernel,
    /// Final states and rings read back from the adapter.
    Readback,
    /// Metrics from the final states.
    Finish,
    /// Rows laid out and written to the sink.
    Rows,
    /// Rows made durable and the run's record rewritten.
    Commit,
}

const STAGES: [(Stage, &str); 8] = [
    (Stage::Decode, "decode grid"),
    (Stage::Pack, "pack lanes"),
    (Stage::Order, "order lanes"),
    (Stage::Kernel, "kernel"),
    (Stage::Readback, "readback"),
    (Stage::Finish, "metrics"),
    (Stage::Rows, "rows"),
    (Stage::Commit, "commit"),
];

static NANOS: [AtomicU64; 8] = [const { AtomicU64::new(0) }; 8];

/// Whether `VIBROSWEEP_PROFILE` asks for the stages (any value but empty or `0`).
pub fn enabled() -> bool {
    static ON: OnceLock<bool> = OnceLock::new();
    *ON.get_or_init(|| std::env::var("VIBROSWEEP_PROFILE").is_ok_and(|v| !v.is_empty() && v != "0"))
}

/// Run `f`, adding its wall time to `stage` when profiling.
pub fn time<T>(stage: Stage, f: impl FnOnce() -> T) -> T {
    if !enabled() {
        return f();
    }
    let t0 = Instant::now();
    let out = f();
    NANOS[stage as usize].fetch_add(t0.elapsed().as_nanos() as u64, Ordering::Relaxed);
    out
}

/// The stages' wall times so far, in seconds, in run order.
pub fn totals() -> Vec<(&'static str, f64)> {
    STAGES
        .iter()
        .map(|(s, name)| {
            (
                *name,
                NANOS[*s as usize].load(Ordering::Relaxed) as f64 * 1e-9,
            )
        })
        .collect()
}

/// One line for the run's end: each stage's seconds and microseconds per instance.
pub fn summary(instances: u64) -> String {
    let per = |s: f64| s * 1e6 / instances.max(1) as f64;
    let parts: Vec<String> = totals()
        .into_iter()
        .filter(|(_, s)| *s > 0.0)
        .map(|(name, s)| format!("{name} {s:.2} s ({:.2} us)", per(s)))
        .collect();
    format!("profile (wall, us per instance): {}", parts.join(", "))
}
