//! vibrosweep: parameter sweeps of vibratory conveyors and feeders.
//!
//! Data flows one way: sweep file -> grid -> backend -> metrics -> sink -> plots.

pub mod backend;
pub mod check;
pub mod cpu;
pub mod error;
pub mod gpu;
pub mod metrics;
pub mod model;
pub mod output;
pub mod runner;
pub mod study;
pub mod sweep;

pub use cpu::CpuBackend;
pub use error::{Error, Result};
