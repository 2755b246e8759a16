//! The one integration-test binary: physics against analytic values, sweep-file input, the
//! command line, the GPU integrator against the reference, and the check machinery.

mod check;
mod cli;
mod gpu;
mod physics;
mod sweep_input;
