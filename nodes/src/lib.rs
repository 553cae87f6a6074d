//! `advswarm-nodes`: the processes of a run besides the launcher — `advswarm sim` (the world and
//! its cameras, and the virtual Tellos), `advswarm agent` (one robot: perception, estimation,
//! control, monitors, and in flights its Tello link), `advswarm attacker` (the tamper node),
//! `advswarm coordinator` (a flight's clock and graph) and `advswarm play` (a recording put back
//! on the bus). Each talks to the others only over Zenoh, through `advswarm_bus`.
//!
//! Each node is a function from its [`launch::NodeArgs`] to the end of its run, so that a
//! program may host one in-process; `advswarm_lab` spawns them as child processes.

#![warn(missing_docs)]

pub mod agent;
pub mod attacker;
pub mod coordinator;
pub mod launch;
pub mod perception;
pub mod play;
pub mod sim;
pub mod tello;
pub mod window;
