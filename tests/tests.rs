mod sweep_input;
mod physics;
mod gpu;
