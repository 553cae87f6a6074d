//! Range checks for configuration values, shared by every config of this crate and by the
//! crates above it (the simulator's world, the root's sections), so that a bad value is refused
//! at load with one kind of message: `<field> must be in <range>, got <value>`.
//!
//! The conventions every config follows:
//! - a duration is finite, > 0 where zero means nothing, and at most [`MAX_DURATION_S`] (a day),
//!   so that turning it into a `std::time::Duration` or adding it to an `Instant` cannot panic;
//! - a rate is > 0 and at most [`MAX_RATE_HZ`];
//! - a probability is in [0, 1]; an angle in its physical range;
//! - NaN is outside every range (every comparison with it is false).

use std::fmt;

/// The longest duration any config may give, s: a day.
pub const MAX_DURATION_S: f64 = 86_400.0;

/// The highest rate any config may give, Hz.
pub const MAX_RATE_HZ: f64 = 10_000.0;

/// A configuration value outside its range. `field` is the value's TOML path below the section
/// that the caller adds (`filter.q_pos`, `saturation.max_abs_rad`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} must be {range}, got {value}")]
pub struct RangeError {
    /// Dotted path of the field.
    pub field: String,
    /// The range it must lie in, as written in the docs (`in (0, 86400] s`).
    pub range: String,
    /// The value it had.
    pub value: String,
}

/// An interval of the real line, open or closed at either end, with an optional unit for its
/// message. Either bound may be infinite; the value itself must always be finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    lo: f64,
    hi: f64,
    lo_open: bool,
    hi_open: bool,
    unit: &'static str,
}

impl Range {
    /// [lo, hi].
    pub const fn closed(lo: f64, hi: f64) -> Self {
        Self { lo, hi, lo_open: false, hi_open: false, unit: "" }
    }

    /// (lo, hi].
    pub const fn left_open(lo: f64, hi: f64) -> Self {
        Self { lo, hi, lo_open: true, hi_open: false, unit: "" }
    }

    /// (lo, hi).
    pub const fn open(lo: f64, hi: f64) -> Self {
        Self { lo, hi, lo_open: true, hi_open: true, unit: "" }
    }

    /// Any finite number.
    pub const fn finite() -> Self {
        Self::open(f64::NEG_INFINITY, f64::INFINITY)
    }

    /// The same interval, its message in `unit` (`"s"`, `"Hz"`).
    pub const fn unit(mut self, unit: &'static str) -> Self {
        self.unit = unit;
        self
    }

    /// A duration that may not be zero: (0, a day] s.
    pub const fn duration() -> Self {
        Self::left_open(0.0, MAX_DURATION_S).unit("s")
    }

    /// A duration that may be zero (a delay, an optional filter): [0, a day] s.
    pub const fn duration_or_zero() -> Self {
        Self::closed(0.0, MAX_DURATION_S).unit("s")
    }

    /// A rate: (0, 10 kHz].
    pub const fn rate() -> Self {
        Self::left_open(0.0, MAX_RATE_HZ).unit("Hz")
    }

    /// A probability or a fraction: [0, 1].
    pub const fn probability() -> Self {
        Self::closed(0.0, 1.0)
    }

    /// Whether `v` lies in the interval (never for NaN or an infinity).
    pub fn contains(&self, v: f64) -> bool {
        let above = if self.lo_open { v > self.lo } else { v >= self.lo };
        let below = if self.hi_open { v < self.hi } else { v <= self.hi };
        v.is_finite() && above && below
    }

    /// `v` when it lies in the interval, else an error naming `field`.
    ///
    /// # Errors
    /// [`RangeError`] naming the field, the range and the value.
    pub fn check(&self, field: impl Into<String>, v: f64) -> Result<f64, RangeError> {
        if self.contains(v) {
            Ok(v)
        } else {
            // `{:?}` writes 1e300 as such where `{}` writes all 301 digits.
            Err(RangeError {
                field: field.into(),
                range: self.to_string(),
                value: format!("{v:?}"),
            })
        }
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (lo_inf, hi_inf) = (self.lo == f64::NEG_INFINITY, self.hi == f64::INFINITY);
        match (lo_inf, hi_inf) {
            (true, true) => f.write_str("finite")?,
            (false, true) => {
                write!(f, "finite and {} {}", if self.lo_open { ">" } else { ">=" }, self.lo)?
            }
            (true, false) => {
                write!(f, "finite and {} {}", if self.hi_open { "<" } else { "<=" }, self.hi)?
            }
            (false, false) => write!(
                f,
                "in {}{}, {}{}",
                if self.lo_open { '(' } else { '[' },
                self.lo,
                self.hi,
                if self.hi_open { ')' } else { ']' }
            )?,
        }
        if !self.unit.is_empty() {
            write!(f, " {}", self.unit)?;
        }
        Ok(())
    }
}

/// An integer count in [lo, hi].
///
/// # Errors
/// [`RangeError`] naming the field, the range and the value.
pub fn count<T>(field: impl Into<String>, v: T, lo: T, hi: T) -> Result<T, RangeError>
where
    T: PartialOrd + fmt::Display + Copy,
{
    if v >= lo && v <= hi {
        Ok(v)
    } else {
        Err(RangeError {
            field: field.into(),
            range: format!("in [{lo}, {hi}]"),
            value: v.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_field_range_and_value() {
        let e = Range::duration().check("agent.neighbour_timeout_s", 1e300).unwrap_err();
        assert_eq!(e.to_string(), "agent.neighbour_timeout_s must be in (0, 86400] s, got 1e300");
        let e = Range::finite().check("x0", f64::NAN).unwrap_err();
        assert_eq!(e.to_string(), "x0 must be finite, got NaN");
        let e = Range::closed(0.0, f64::INFINITY).check("q", -1.0).unwrap_err();
        assert_eq!(e.to_string(), "q must be finite and >= 0, got -1.0");
        let e = count("n", 0u64, 1, 10).unwrap_err();
        assert_eq!(e.to_string(), "n must be in [1, 10], got 0");
    }

    #[test]
    fn bounds_open_and_closed() {
        assert!(Range::duration().contains(MAX_DURATION_S));
        assert!(!Range::duration().contains(0.0));
        assert!(Range::duration_or_zero().contains(0.0));
        assert!(!Range::open(0.0, 90.0).contains(90.0));
        assert!(!Range::finite().contains(f64::INFINITY));
        assert!(!Range::probability().contains(f64::NAN));
        assert!(Range::probability().contains(1.0));
    }
}
