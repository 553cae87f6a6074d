//! Range checks shared by the configuration sections. Each names the field (its dotted TOML path)
//! in the error, so a bad experiment file points at the line to fix.

use crate::WorldError;
use advswarm_agent::range::{Range, RangeError};

/// `v` must be a finite number.
pub(crate) fn finite(field: &str, v: f64) -> Result<f64, WorldError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(WorldError::config(field, format!("must be finite, got {v}")))
    }
}

/// `v` must be finite and ≥ 0 (standard deviations, drag, margins).
pub(crate) fn non_negative(field: &str, v: f64) -> Result<f64, WorldError> {
    finite(field, v)?;
    if v >= 0.0 { Ok(v) } else { Err(WorldError::config(field, format!("must be >= 0, got {v}"))) }
}

/// `v` must lie in the closed interval [0, 1] (probabilities, confidences, area fractions).
pub(crate) fn unit_interval(field: &str, v: f64) -> Result<f64, WorldError> {
    finite(field, v)?;
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(WorldError::config(field, format!("must be in [0, 1], got {v}")))
    }
}

/// `v` must lie in `range` (the agent crate's [`Range`], so that every config of a run words its
/// ranges alike: `must be in (0, 86400] s, got 1e300`).
pub(crate) fn within(field: &str, v: f64, range: Range) -> Result<f64, WorldError> {
    range.check(field, v).map_err(|e| from_range(String::new(), e))
}

/// A [`RangeError`] of the agent crate as a world error, its field under `prefix`.
pub(crate) fn from_range(prefix: String, e: RangeError) -> WorldError {
    WorldError::config(prefix + &e.field, format!("must be {}, got {}", e.range, e.value))
}

/// Every component must be finite.
pub(crate) fn finite3(field: &str, v: [f64; 3]) -> Result<[f64; 3], WorldError> {
    if v.iter().all(|c| c.is_finite()) {
        Ok(v)
    } else {
        Err(WorldError::config(field, format!("all components must be finite, got {v:?}")))
    }
}
