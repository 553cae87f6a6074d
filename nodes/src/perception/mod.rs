//! Perception in the runtime: camera frames on the bus ([`frames`]) and the simulator's cameras
//! ([`camera_out`]). The agent's detector stage is `crate::agent::perception`; the
//! `[perception]` section is `advswarm_experiment::perception`.

pub mod camera_out;
pub mod frames;

pub use advswarm_experiment::perception::{FrameEncoding, PerceptionSection, PerceptionSource};

#[cfg(test)]
mod tests;
