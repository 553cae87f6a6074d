//! Flying through the Tello SDK: the virtual Tellos' UDP side (in the simulator and behind
//! `advswarm virtual-tello`), the agent's link to its drone (driver, state, VIO, watchdog) and
//! the pre-flight checks. `[tello]` is `advswarm_experiment::tello`. The SDK codec and driver are `advswarm_tello`; the virtual drone's
//! behaviour is `advswarm_tello::virtual_drone`.

pub mod cli;
pub mod fleet;
pub mod link;
pub mod preflight;
pub mod video_out;

pub use advswarm_experiment::tello::TelloSection;
