//! Perception in the runtime: the `[perception]` section (rendered images + the ONNX detector,
//! or the oracle's boxes), camera frames on the bus ([`frames`]), the simulator's cameras
//! ([`camera_out`]) and the renderer's dataset command ([`dataset`]). The agent's detector stage
//! is `node::agent::perception`.

pub mod camera_out;
pub mod dataset;
pub mod evaluate;
pub mod frames;

pub use advswarm_experiment::perception::{FrameEncoding, PerceptionSection, PerceptionSource};

#[cfg(test)]
mod tests;
