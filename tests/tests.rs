mod sweep_input;
mod physics;
