//! Reading TOML configuration files with errors that name the file and the field, and turning
//! their seconds and rates into `Duration`s without a panic.

use advswarm_agent::range::{MAX_DURATION_S, Range};
use anyhow::Context;
use serde::de::DeserializeOwned;
use std::path::Path;
use std::time::Duration;

/// Reads and parses a TOML file into `T` (whose serde derives reject unknown fields).
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read config {}", path.display()))?;
    parse_toml(&text).with_context(|| format!("invalid config {}", path.display()))
}

/// Parses TOML into `T`; a bad value's error starts with its dotted path (`network.mode: …`),
/// which TOML's own message (a line and column) leaves out.
pub fn parse_toml<T: DeserializeOwned>(text: &str) -> anyhow::Result<T> {
    let doc = toml::Deserializer::parse(text)?;
    serde_path_to_error::deserialize(doc).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        // A document-level error (a missing section) has no path worth naming.
        if path == "." { anyhow::anyhow!(inner) } else { anyhow::anyhow!("{path}: {inner}") }
    })
}

/// A config's seconds as a `Duration`, or an error naming `field` when the value is no duration
/// of a run (NaN, not above 0, beyond a day). `Experiment::load` refuses such values already;
/// this keeps a plan made another way from panicking in `Duration::from_secs_f64`.
///
/// # Errors
/// When `s` is outside (0, a day].
pub fn duration(field: &str, s: f64) -> anyhow::Result<Duration> {
    Range::duration().check(field, s)?;
    Duration::try_from_secs_f64(s).with_context(|| format!("{field}: {s:?} s is no duration"))
}

/// The period of a config's rate, with the guard of [`duration`]: an error naming `field` when
/// the rate is not in (0, 10 kHz] or its period is longer than a day.
///
/// # Errors
/// When `hz` or its period is out of range.
pub fn period(field: &str, hz: f64) -> anyhow::Result<Duration> {
    Range::rate().check(field, hz)?;
    duration(field, 1.0 / hz).with_context(|| format!("{field}: the period of {hz:?} Hz"))
}

/// Seconds as a `Duration` clamped into [0, a day] (NaN as 0), for a value that only says when
/// something happens (a message's delay, a router's outage): a bad one must not panic there.
pub fn clamped(s: f64) -> Duration {
    let s = if s.is_nan() { 0.0 } else { s.clamp(0.0, MAX_DURATION_S) };
    Duration::from_secs_f64(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_never_panic() {
        assert_eq!(duration("a", 0.5).unwrap(), Duration::from_millis(500));
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e300] {
            let e = format!("{:#}", duration("agent.x_s", bad).unwrap_err());
            assert!(e.contains("agent.x_s"), "{e}");
        }
        assert_eq!(period("r", 50.0).unwrap(), Duration::from_millis(20));
        for bad in [0.0, 1e-300, 1e6, f64::NAN] {
            assert!(period("r", bad).is_err(), "{bad}");
        }
        assert_eq!(clamped(f64::NAN), Duration::ZERO);
        assert_eq!(clamped(-3.0), Duration::ZERO);
        assert_eq!(clamped(1e300), Duration::from_secs(86_400));
    }
}
