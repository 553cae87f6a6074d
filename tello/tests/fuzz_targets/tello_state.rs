//! Fuzz entry `tello_state` (fuzz/fuzz_targets/tello_state.rs runs it under libFuzzer,
//! tests/fuzz_regressions.rs over the corpus on stable): the input is one datagram to the state
//! port (8890), read by `TelloState::parse` as the state listener does.
//!
//! Beyond "never panics": a parsed state converts to SI units with finite numbers only (they
//! become the agent's odometry), and the SDK text it prints, when no longer than a datagram may
//! be, parses again.

use advswarm_tello::TelloState;
use advswarm_tello::state::MAX_STATE_LEN;

/// The entry: never panics, whatever `data` is.
pub fn run(data: &[u8]) {
    let Ok((state, _unknown)) = TelloState::parse(data) else { return };
    for start_yaw in [0.0, 2.5] {
        let si = state.to_si(start_yaw);
        let scalars = [si.height_m, si.battery_pct, si.baro_m, si.motor_time_s, si.height()];
        let numbers = si
            .attitude
            .coords
            .iter()
            .chain(si.velocity.iter())
            .chain(si.specific_force.iter())
            .chain(si.temperature_c.iter())
            .chain(si.tof_m.iter())
            .chain(scalars.iter());
        for v in numbers {
            assert!(v.is_finite(), "a parsed state gives a non-finite SI value: {si:?}");
        }
    }
    let text = state.to_string();
    if text.len() <= MAX_STATE_LEN
        && let Err(e) = TelloState::parse(text.as_bytes())
    {
        panic!("the printed state {text:?} does not parse: {e}");
    }
}
