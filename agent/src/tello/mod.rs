//! The Tello SDK 2.0 / 3.0 over UDP: the text codec shared by the driver and the virtual Tello,
//! and the driver itself (tokio). SDK facts: `shared/reference/tello-sdk.md`.
//!
//! Layers, one role each:
//! - [`command`]: the commands as typed values, their SDK text both ways, range checks, and the
//!   replies;
//! - [`state`]: the state string both ways, and its conversion to SI units and FLU frames;
//! - [`driver`]: one drone's command channel — one acknowledged command in flight, its reply
//!   matched to it, timeouts, retries, typed errors, a rate-limited `rc` that never blocks;
//! - [`listener`]: the state port, shared by several drones and told apart by source address;
//! - [`video`]: the H.264 stream, assembled from datagrams and decoded (openh264, built from
//!   source).
//!
//! Units (DESIGN.md): degrees, dm/s, cm and percent exist only here, at the boundary.

pub mod command;
#[cfg(feature = "driver")]
pub mod driver;
#[cfg(feature = "driver")]
pub mod listener;
#[cfg(feature = "driver")]
pub mod socket;
pub mod state;
#[cfg(feature = "video")]
pub mod video;

pub use command::{Answer, Command, CommandError, Fps, Query, Reply};
pub use state::{SiState, StateError, TelloState};
