//! The one integration-test binary: physics against analytic values, sweep-file input, the
//! command line, and the GPU/CPU check machinery.

mod check;
mod cli;
mod physics;
mod sweep_input;
