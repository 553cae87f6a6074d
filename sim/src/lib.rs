//! The simulated world of advswarm, as a library with no I/O: N quadrotors with the paper's
//! reduced-order dynamics (eq. ol_sys__) flown by Tello `rc` commands, one landmark (the
//! jackal-UGV) at the origin of W, an oracle camera that projects the known objects to noisy
//! boxes (a stand-in for the detector), VIO, a height sensor and ground truth.
//!
//! The runtime owns one [`World`]: each tick it calls [`World::sense`] for every drone,
//! publishes the results, collects the drones' commands and calls [`World::step`].
//!
//! Modules, one concept each:
//! - [`config`]: the `[world]` section ([`WorldConfig`] and its parts), validated field by field;
//! - [`rc`]: Tello rc percent → SI set-points, the inverse of the agent's mapping;
//! - [`dynamics`]: the model of eq. ol_sys__ with attitude and vertical-speed lags;
//! - [`oracle`]: projected landmark and drone boxes (eq. camera_model_pinhole_2), noise,
//!   field of view, misses and occlusion;
//! - `vio`: velocity, attitude and height readings; `noise`: the seeded random streams;
//! - [`medium`]: the radio between robots: loss, delay, rate limit and range of each
//!   directed link, seeded per link and tick;
//! - [`render`]: RGB camera frames (landmark, drones, room, lighting, blur, noise) with
//!   their nominal boxes as labels;
//! - `world`: [`World`] itself; `error`: [`WorldError`].
//!
//! Frames and units (DESIGN.md "Conventions"): W is FLU with z up and the landmark at the
//! origin; a drone's position is robot minus landmark in W; SI inside, degrees and percent only
//! in the configuration (`_deg`, `_px` fields) and at the rc boundary.
//!
//! Determinism: all randomness comes from `ChaCha8Rng` streams of the seed, two per drone (see
//! [`World::new`]); no hash maps, clocks or threads.

#![warn(missing_docs)]

mod check;
pub mod config;
pub mod dynamics;
mod error;
pub mod medium;
mod noise;
pub mod oracle;
pub mod rc;
pub mod render;
mod vio;
mod world;

pub use config::{DynamicsConfig, VioConfig, WindConfig, WorldConfig};
pub use dynamics::DroneState;
pub use error::WorldError;
pub use oracle::{ConfidenceModel, OracleConfig};
pub use rc::FlightCommand;
pub use world::{DroneSpec, MAX_SUBSTEPS, Sensed, TruthSample, World};
