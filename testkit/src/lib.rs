//! `advswarm-testkit`: what a multi-process test of advswarm runs needs besides the run itself
//! (which `advswarm_lab::runner` starts and reads back).
//!
//! - [`executable`]: the `advswarm` executable the run's processes are, built if need be;
//! - [`free_port`]: a TCP port on loopback nobody listens on;
//! - [`logs`]: waiting for a log to reach a number of rows, reading a CSV log;
//! - [`processes`]: a run's processes by name (`processes.json`), whether they live, waiting for
//!   them to die, and [`processes::Leftovers`], which kills what a failing test left behind;
//! - [`faults`]: a signal to one of a run's processes, busy CPUs, a full disk.
//!
//! Every wait is bounded by a timeout; nothing here panics on a file that is not there yet.

#![warn(missing_docs)]

pub mod faults;
pub mod logs;
pub mod processes;

mod executable;

pub use executable::executable;

/// A TCP port of 127.0.0.1 that was free a moment ago (the OS's choice of an ephemeral port).
///
/// # Errors
/// When the OS gives no port.
pub fn free_port() -> std::io::Result<u16> {
    std::net::TcpListener::bind("127.0.0.1:0")?.local_addr().map(|a| a.port())
}
