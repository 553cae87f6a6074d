//! The Tello EDU at its boundary: SDK 2.0 / 3.0 over UDP, spoken by the agent's driver and
//! answered by the virtual drone alike, so that the driver is the same code against a real
//! Tello and a simulated one. SDK facts: `shared/reference/tello-sdk.md`.
//!
//! Layers, one role each:
//! - [`command`]: the commands as typed values, their SDK text both ways, range checks, and the
//!   replies;
//! - [`state`]: the state string both ways, and its conversion to SI units and FLU frames;
//! - [`virtual_drone`]: a virtual Tello EDU, the SDK's command handling and flight phases as a
//!   state machine over a world it is given, with no I/O;
//! - [`watchdog`]: what ends a flight besides the run (battery, temperature, a lost estimate,
//!   a silent drone), a pure state machine fed once per tick;
//! - [`driver`] (feature `driver`): one drone's command channel — one acknowledged command in
//!   flight, its reply matched to it, timeouts, retries, typed errors, a rate-limited `rc` that
//!   never blocks; [`listener`]: the state port, shared by several drones and told apart by
//!   source address; [`socket`]: UDP sockets bound to one interface;
//! - [`video`] (feature `video`): the H.264 stream, assembled from datagrams and decoded
//!   (openh264, built from source).
//!
//! Units (DESIGN.md): degrees, dm/s, cm and percent exist only here, at the boundary.

#![warn(missing_docs)]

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
pub mod virtual_drone;
pub mod watchdog;

/// The longest interface name Linux takes (IFNAMSIZ less its terminating zero): a direct-mode
/// drone's Wi-Fi adapter, which `[[robots]] interface` names.
pub const MAX_INTERFACE_LEN: usize = 15;

pub use command::{Answer, Command, CommandError, Fps, Query, Reply};
pub use state::{SiState, StateError, TelloState};
