//! vibrosweep: parameter sweeps of vibratory conveyors and feeders.
//!
//! Data flows one way: sweep file -> grid -> backend -> metrics -> sink -> plots.

pub mod error;
pub mod model;
pub mod sweep;

pub use error::{Error, Result};
pub mod cpu;
pub mod metrics;
pub mod backend;
pub mod gpu;
