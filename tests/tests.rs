//! The test binary that needs no GPU: physics against analytic values, sweep-file input, the
//! command line, and the check machinery (the GPU's tests: tests/gpu_main.rs).

mod analysis;
mod basins;
mod check;
mod cli;
mod common;
mod faults;
mod fuzz_sweep;
mod lyapunov;
mod maps;
mod paper;
mod physics;
mod ramp;
mod studies;
mod sweep_input;
