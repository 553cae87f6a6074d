//! `<robot>/preflight` and `takeoff`: the checks before a flight, and the one word that starts it.
//!
//! Every agent of a flight checks its drone on the ground (SDK, battery, state, video, the
//! landmark in view) and says the result on `<robot>/preflight` until the coordinator answers on
//! `takeoff`: `go` once every drone passed, so the team leaves the ground together, or no-go
//! (someone failed, or the flight was a preflight only), and nobody takes off.

use serde::{Deserialize, Serialize};

use super::impl_message;
use crate::{Header, Topic};

/// One check of a drone's preflight.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PreflightCheck {
    /// What was checked: `link`, `sdk`, `battery`, `state`, `video` or `landmark`.
    pub name: String,
    /// Whether the drone passed it.
    pub passed: bool,
    /// What was found, e.g. `"87 % (takeoff needs > 30 %)"`.
    pub detail: String,
    /// What to do when it failed (empty when it passed).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub remedy: String,
}

/// A drone's preflight (key `advswarm/<swarm>/<robot>/preflight`), said by its agent until the
/// coordinator's [`Takeoff`] comes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Preflight {
    /// Common header; `robot` is the drone's robot.
    pub header: Header,
    /// The drone's address, as the agent reaches it (`192.168.10.1:8889`).
    pub drone: String,
    /// The checks, in the order they ran; a check that could not run (the drone does not
    /// answer) is a failed one.
    pub checks: Vec<PreflightCheck>,
}

impl Preflight {
    /// Whether every check passed.
    pub fn passed(&self) -> bool {
        !self.checks.is_empty() && self.checks.iter().all(|c| c.passed)
    }
}

impl_message!(Preflight, Topic::Preflight);

/// The coordinator's word on the preflights (key `advswarm/<swarm>/takeoff`): take off now,
/// every drone at once, or not at all.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Takeoff {
    /// Common header; `robot` is the publishing process (`coordinator`).
    pub header: Header,
    /// Take off (true), or stay on the ground and end (false).
    pub go: bool,
    /// Why not, when `go` is false: the drones that failed, or "preflight only".
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
}

impl_message!(Takeoff, Topic::Takeoff);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Message, RobotId, SwarmName, decode, encode};

    fn header(robot: &str) -> Header {
        Header::new(SwarmName::new("tello").unwrap(), RobotId::new(robot).unwrap(), 0, 7)
    }

    #[test]
    fn a_preflight_and_the_word_round_trip_on_their_keys() {
        let check = |name: &str, passed| PreflightCheck {
            name: name.into(),
            passed,
            detail: "d".into(),
            remedy: if passed { String::new() } else { "charge it".into() },
        };
        let p = Preflight {
            header: header("r2"),
            drone: "192.168.10.1:8889".into(),
            checks: vec![check("sdk", true), check("battery", false)],
        };
        assert!(!p.passed(), "one check failed");
        assert_eq!(decode::<Preflight>(&encode(&p)).unwrap(), p);
        assert_eq!(p.key().to_string(), "advswarm/tello/r2/preflight");
        let go = Takeoff { header: header("coordinator"), go: true, reason: String::new() };
        assert_eq!(decode::<Takeoff>(&encode(&go)).unwrap(), go);
        assert_eq!(go.key().to_string(), "advswarm/tello/takeoff");
        // No checks is no preflight: it never passes.
        assert!(!Preflight { checks: Vec::new(), ..p }.passed());
    }
}
