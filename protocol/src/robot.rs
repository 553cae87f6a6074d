//! Validated names: [`RobotId`] (a robot or a process) and [`SwarmName`].
//!
//! Both are 1..=[`MAX_NAME_LEN`] characters of `[A-Za-z0-9_-]`, so that they are always a single,
//! wildcard-free segment of a Zenoh key expression. A robot id may moreover not be one of the
//! [`RESERVED_WORDS`], so that `advswarm/<swarm>/<robot>/...` can never be confused with
//! `advswarm/<swarm>/clock`, `.../topology` or `.../attack/...`. Both validate on deserialization
//! too: an invalid name on the wire is a decode error.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::NameError;

/// Longest allowed robot id or swarm name, in bytes (= characters, since only ASCII is allowed).
pub const MAX_NAME_LEN: usize = 32;

/// Words that may not be robot ids: the swarm-wide key segments and every topic segment.
pub const RESERVED_WORDS: &[&str] = &[
    "advswarm",
    "clock",
    "topology",
    "takeoff",
    "attack",
    "alive",
    "log",
    "camera",
    "detections",
    "vio",
    "state",
    "cmd",
    "truth",
    "telemetry",
    "detections_attacked",
    "camera_attacked",
    "preflight",
    "alarm",
];

/// Checks the character rule shared by robot ids and swarm names.
fn check_chars(s: &str) -> Result<(), NameError> {
    if s.is_empty() {
        return Err(NameError::Empty);
    }
    if s.len() > MAX_NAME_LEN {
        return Err(NameError::TooLong { len: s.len(), max: MAX_NAME_LEN });
    }
    if let Some((at, ch)) =
        s.char_indices().find(|&(_, c)| !(c.is_ascii_alphanumeric() || c == '_' || c == '-'))
    {
        return Err(NameError::BadChar { ch, at });
    }
    Ok(())
}

/// Defines a validated string newtype with Display, FromStr, AsRef, serde (validating) impls.
macro_rules! name_type {
    ($(#[$doc:meta])* $name:ident, $check:path) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub struct $name(String);

        impl $name {
            /// Validates `s` and wraps it.
            pub fn new(s: impl Into<String>) -> Result<Self, NameError> {
                let s = s.into();
                $check(&s)?;
                Ok(Self(s))
            }

            /// The name as a string slice.
            pub fn as_str(&self) -> &str {
                &self.0
            }

            /// The name as an owned string.
            pub fn into_string(self) -> String {
                self.0
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }

        impl FromStr for $name {
            type Err = NameError;
            fn from_str(s: &str) -> Result<Self, NameError> {
                Self::new(s)
            }
        }

        impl TryFrom<String> for $name {
            type Error = NameError;
            fn try_from(s: String) -> Result<Self, NameError> {
                Self::new(s)
            }
        }

        impl TryFrom<&str> for $name {
            type Error = NameError;
            fn try_from(s: &str) -> Result<Self, NameError> {
                Self::new(s)
            }
        }

        impl AsRef<str> for $name {
            fn as_ref(&self) -> &str {
                &self.0
            }
        }

        impl PartialEq<str> for $name {
            fn eq(&self, other: &str) -> bool {
                self.0 == other
            }
        }

        impl PartialEq<&str> for $name {
            fn eq(&self, other: &&str) -> bool {
                self.0 == *other
            }
        }

        impl Serialize for $name {
            fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                serializer.serialize_str(&self.0)
            }
        }

        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                let s = String::deserialize(deserializer)?;
                Self::new(s).map_err(|e| {
                    serde::de::Error::custom(format_args!(concat!("bad ", stringify!($name), ": {}"), e))
                })
            }
        }
    };
}

/// Checks a robot id: the character rule, and not a reserved word.
fn check_robot(s: &str) -> Result<(), NameError> {
    check_chars(s)?;
    if RESERVED_WORDS.contains(&s) {
        return Err(NameError::Reserved(s.to_owned()));
    }
    Ok(())
}

name_type!(
    /// The id of a robot, or of a process for swarm-wide messages (`sim`, `attacker`, ...):
    /// 1..=32 characters of `[A-Za-z0-9_-]`, not one of [`RESERVED_WORDS`].
    RobotId,
    check_robot
);

name_type!(
    /// The name of a swarm, the second segment of every key: 1..=32 characters of
    /// `[A-Za-z0-9_-]` (reserved words are allowed, they cannot collide at that position).
    SwarmName,
    check_chars
);
