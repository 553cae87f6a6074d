//! How a run ended, as a type: [`Outcome`] (`summary.json` → `run.outcome`) and the
//! [`Failure`]s behind a failed one (`run.failures`).
//!
//! `run.outcome` stays one line of text — "completed", "interrupted by SIGTERM", "failed:
//! agent-r2 died of SIGKILL at tick 252" — which is what a person (and every earlier summary)
//! reads; the text is the exact [`Display`](std::fmt::Display) of the value and parses back to
//! it, so a summary round-trips. `run.failures` holds the same facts as objects for programs.
//! A text no version of this module wrote (the free-form errors of earlier launchers) reads as
//! [`Outcome::Other`].

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// Every process did its part up to the stop tick.
    Completed,
    /// Every process did its part, but some robot missed more of the plan's ticks than
    /// `[experiment] max_missed_fraction` allows (the numbers after it are of fewer ticks).
    Degraded {
        /// Which robots missed how many ticks, against what limit.
        reason: String,
    },
    /// Some process did not; the first failure found (`RunStats::failures` lists them all).
    Failed(Failure),
    /// The launcher was stopped by a signal before the run's end.
    Interrupted {
        /// Its name, e.g. "SIGTERM".
        signal: String,
    },
    /// `advswarm report`: the processes were started by hand, nothing is known of how they
    /// ended, and their logs reached the last tick.
    ByHand,
    /// A text of an earlier version that is none of the above (kept as it was).
    Other(String),
}

impl Default for Outcome {
    /// Unknown: what a summary without the key says (an empty [`Outcome::Other`]).
    fn default() -> Self {
        Outcome::Other(String::new())
    }
}

impl Outcome {
    /// Whether the run did everything it was to do.
    pub fn is_completed(&self) -> bool {
        matches!(self, Outcome::Completed)
    }

    /// Whether the run completed with robots missing too many ticks.
    pub fn is_degraded(&self) -> bool {
        matches!(self, Outcome::Degraded { .. })
    }

    /// Whether the run is known to have gone wrong (failed, interrupted, or an earlier
    /// version's error text); `false` for a completed run and for processes started by hand.
    pub fn is_failure(&self) -> bool {
        !matches!(self, Outcome::Completed | Outcome::ByHand)
    }
}

const COMPLETED: &str = "completed";
const BY_HAND: &str = "processes started by hand (advswarm report)";
const INTERRUPTED_BY: &str = "interrupted by ";
const FAILED: &str = "failed: ";
const DEGRADED: &str = "degraded: ";

impl fmt::Display for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Outcome::Completed => f.write_str(COMPLETED),
            Outcome::Degraded { reason } => write!(f, "{DEGRADED}{reason}"),
            Outcome::Failed(failure) => write!(f, "{FAILED}{failure}"),
            Outcome::Interrupted { signal } => write!(f, "{INTERRUPTED_BY}{signal}"),
            Outcome::ByHand => f.write_str(BY_HAND),
            Outcome::Other(text) => f.write_str(text),
        }
    }
}

impl From<&str> for Outcome {
    /// The inverse of `Display`; any other text is [`Outcome::Other`].
    fn from(text: &str) -> Self {
        if text == COMPLETED {
            return Outcome::Completed;
        }
        if text == BY_HAND {
            return Outcome::ByHand;
        }
        if let Some(signal) = text.strip_prefix(INTERRUPTED_BY)
            && !signal.is_empty()
            && !signal.contains(char::is_whitespace)
        {
            return Outcome::Interrupted { signal: signal.to_owned() };
        }
        if let Some(reason) = text.strip_prefix(DEGRADED).filter(|r| !r.is_empty()) {
            return Outcome::Degraded { reason: reason.to_owned() };
        }
        if let Some(failure) = text.strip_prefix(FAILED).and_then(Failure::parse) {
            return Outcome::Failed(failure);
        }
        Outcome::Other(text.to_owned())
    }
}

impl Serialize for Outcome {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Outcome {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        Ok(Outcome::from(text.as_str()))
    }
}

/// One process that did not do its part.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Failure {
    /// Its name: `sim`, `attacker`, `agent-<robot>`, `router-<name>`, `proxy-<name>`, or
    /// `launcher` for the launcher's own error.
    pub process: String,
    /// The last tick it reached: the last row of its CSV log (`truth.csv` for the simulator,
    /// its `attack-*.csv` for the attacker), else the last clock tick the launcher heard;
    /// `null` before any.
    pub tick: Option<u64>,
    /// What went wrong.
    pub cause: Cause,
}

/// What went wrong with a process.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Cause {
    /// Killed by a signal.
    Signal {
        /// Its name, e.g. "SIGKILL" (or "signal N" for one without a name).
        signal: String,
    },
    /// Exited with a non-zero status.
    Exit {
        /// The status.
        code: i32,
    },
    /// Ended (or stopped logging) before the experiment's last tick.
    StoppedEarly {
        /// The experiment's ticks.
        expected_ticks: u64,
    },
    /// The simulator ended without publishing the stop tick.
    NoStopTick,
    /// Still running this long after the simulator had finished.
    DidNotStop {
        /// The grace it was given, s.
        grace_s: u64,
    },
    /// An agent of `[[robots]] agent = "external"` whose liveliness token did not appear in
    /// time (`[agent] external_wait_s`).
    NeverJoined {
        /// The token waited for, `advswarm/<swarm>/<robot>/alive/<run>`.
        key: String,
        /// How long, ms.
        waited_ms: u64,
    },
    /// An agent that no process of the launcher runs (`agent = "external"`) whose liveliness
    /// token went away before the stop tick: it died or closed its session.
    Left,
    /// The launcher could not go on (spawning, the lab, the bus).
    Error {
        /// The error and its chain, on one line.
        message: String,
    },
}

const AT_TICK: &str = " at tick ";
const NO_TICK: &str = " before its first tick";

impl fmt::Display for Cause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Cause::Signal { signal } => write!(f, "died of {signal}"),
            Cause::Exit { code } => write!(f, "exited with status {code}"),
            Cause::StoppedEarly { expected_ticks } => {
                write!(f, "stopped before the stop tick (of {expected_ticks} ticks)")
            }
            Cause::NoStopTick => f.write_str("never published the stop tick"),
            Cause::DidNotStop { grace_s } => {
                write!(f, "did not stop within {grace_s} s of the simulator's end")
            }
            Cause::NeverJoined { key, waited_ms } => write!(
                f,
                "never joined: no liveliness token on {key} within {}.{:03} s",
                waited_ms / 1000,
                waited_ms % 1000
            ),
            Cause::Left => f.write_str("left the run: its liveliness token went away"),
            // One line: the outcome is a line of text, and parses back only as one.
            Cause::Error { message } => write!(f, "error ({})", message.replace(['\r', '\n'], " ")),
        }
    }
}

impl Cause {
    /// The inverse of `Display`.
    fn parse(text: &str) -> Option<Self> {
        if let Some(signal) = text.strip_prefix("died of ") {
            return Some(Cause::Signal { signal: signal.to_owned() });
        }
        if let Some(code) = text.strip_prefix("exited with status ") {
            return code.parse().ok().map(|code| Cause::Exit { code });
        }
        if let Some(rest) = text.strip_prefix("stopped before the stop tick (of ") {
            let n = rest.strip_suffix(" ticks)")?;
            return n.parse().ok().map(|expected_ticks| Cause::StoppedEarly { expected_ticks });
        }
        if text == "never published the stop tick" {
            return Some(Cause::NoStopTick);
        }
        if let Some(rest) = text.strip_prefix("did not stop within ") {
            let n = rest.strip_suffix(" s of the simulator's end")?;
            return n.parse().ok().map(|grace_s| Cause::DidNotStop { grace_s });
        }
        if let Some(rest) = text.strip_prefix("never joined: no liveliness token on ") {
            let (key, waited) = rest.rsplit_once(" within ")?;
            let seconds: f64 = waited.strip_suffix(" s")?.parse().ok()?;
            let waited_ms = (seconds * 1000.0).round() as u64;
            return Some(Cause::NeverJoined { key: key.to_owned(), waited_ms });
        }
        if text == "left the run: its liveliness token went away" {
            return Some(Cause::Left);
        }
        let message = text.strip_prefix("error (")?.strip_suffix(')')?;
        Some(Cause::Error { message: message.to_owned() })
    }
}

impl fmt::Display for Failure {
    /// "agent-r2 died of SIGKILL at tick 252".
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.process, self.cause)?;
        match self.tick {
            Some(k) => write!(f, "{AT_TICK}{k}"),
            None => f.write_str(NO_TICK),
        }
    }
}

impl Failure {
    /// A failure of `process` at `tick`.
    pub fn new(process: impl Into<String>, tick: Option<u64>, cause: Cause) -> Self {
        Self { process: process.into(), tick, cause }
    }

    /// The inverse of `Display`: process names hold no space, the tick is the text's end.
    fn parse(text: &str) -> Option<Self> {
        let (process, rest) = text.split_once(' ')?;
        let (cause, tick) = match rest.strip_suffix(NO_TICK) {
            Some(cause) => (cause, None),
            None => {
                let (cause, k) = rest.rsplit_once(AT_TICK)?;
                (cause, Some(k.parse().ok()?))
            }
        };
        Some(Self::new(process, tick, Cause::parse(cause)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(o: &Outcome) -> Outcome {
        let text = serde_json::to_string(o).unwrap();
        serde_json::from_str(&text).unwrap()
    }

    #[test]
    fn every_outcome_reads_back_from_its_text() {
        let causes = [
            Cause::Signal { signal: "SIGKILL".into() },
            Cause::Exit { code: 101 },
            Cause::StoppedEarly { expected_ticks: 300 },
            Cause::NoStopTick,
            Cause::DidNotStop { grace_s: 10 },
            Cause::NeverJoined { key: "advswarm/lab/r2/alive/77".into(), waited_ms: 2500 },
            Cause::Left,
            Cause::Error { message: "setting link a–b: at tick 3 (no such device)".into() },
        ];
        for cause in causes {
            for tick in [None, Some(0), Some(252)] {
                let o = Outcome::Failed(Failure::new("agent-r2", tick, cause.clone()));
                assert_eq!(round_trip(&o), o, "{o}");
            }
        }
        for o in [
            Outcome::Completed,
            Outcome::ByHand,
            Outcome::Interrupted { signal: "SIGINT".into() },
            Outcome::Degraded { reason: "r2 missed 400 of 1097 ticks (36.5 %)".into() },
            Outcome::Other("agent-r2 died (signal: 9 (SIGKILL)); last lines: …".into()),
        ] {
            assert_eq!(round_trip(&o), o, "{o}");
        }
    }

    #[test]
    fn the_text_names_the_process_the_cause_and_the_tick() {
        let o = Outcome::Failed(Failure::new(
            "agent-r2",
            Some(252),
            Cause::Signal { signal: "SIGKILL".into() },
        ));
        assert_eq!(
            serde_json::to_value(&o).unwrap(),
            "failed: agent-r2 died of SIGKILL at tick 252"
        );
        let f = Failure::new("sim", None, Cause::NoStopTick);
        assert_eq!(f.to_string(), "sim never published the stop tick before its first tick");
        let v = serde_json::to_value(&f).unwrap();
        assert_eq!(v["cause"]["kind"], "no_stop_tick");
        assert!(v["tick"].is_null());
        // A line break in an error would split the outcome line: it becomes a space.
        let e = Failure::new("launcher", Some(3), Cause::Error { message: "a\nb".into() });
        assert_eq!(e.to_string(), "launcher error (a b) at tick 3");
    }

    #[test]
    fn texts_of_earlier_launchers_still_read() {
        assert_eq!(Outcome::from("completed"), Outcome::Completed);
        assert_eq!(Outcome::from("processes started by hand (advswarm report)"), Outcome::ByHand);
        // The old launcher's interrupt and its free-form errors are kept as they were.
        for old in ["interrupted", "1 agents did not stop after the simulator finished"] {
            assert_eq!(Outcome::from(old), Outcome::Other(old.into()));
            assert!(Outcome::from(old).is_failure());
        }
        assert!(!Outcome::ByHand.is_failure() && !Outcome::Completed.is_failure());
    }
}
