//! Error types of the crate: names, keys and decoding. All are plain values; nothing here panics.

use thiserror::Error;

/// Why a string is not a valid [`RobotId`](crate::RobotId) or [`SwarmName`](crate::SwarmName).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum NameError {
    /// The name is the empty string.
    #[error("name is empty")]
    Empty,
    /// The name is longer than [`MAX_NAME_LEN`](crate::MAX_NAME_LEN) bytes.
    #[error("name is {len} characters long, at most {max} allowed")]
    TooLong {
        /// Length of the offending name in bytes.
        len: usize,
        /// The maximum, [`MAX_NAME_LEN`](crate::MAX_NAME_LEN).
        max: usize,
    },
    /// The name contains a character outside `[A-Za-z0-9_-]`.
    #[error("character {ch:?} at byte {at} is not one of [A-Za-z0-9_-]")]
    BadChar {
        /// The offending character.
        ch: char,
        /// Its byte offset in the name.
        at: usize,
    },
    /// The name is one of the words reserved for the key space (see
    /// [`RESERVED_WORDS`](crate::RESERVED_WORDS)).
    #[error("{0:?} is a reserved word of the key space")]
    Reserved(String),
}

/// Why a string is not one of our key expressions (see [`Key::parse`](crate::Key::parse)).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum KeyError {
    /// The key does not start with `advswarm/`.
    #[error("key {0:?} does not start with \"advswarm/\"")]
    WrongPrefix(String),
    /// The key has an empty segment (`a//b`, a leading or trailing `/`).
    #[error("key {0:?} has an empty segment")]
    EmptySegment(String),
    /// The key has a number of segments or a layout that matches no topic.
    #[error("key {0:?} has no topic of ours at its place")]
    UnknownTopic(String),
    /// The swarm segment is not a valid swarm name.
    #[error("bad swarm name in key: {0}")]
    BadSwarm(#[source] NameError),
    /// The robot segment is not a valid robot id.
    #[error("bad robot id in key: {0}")]
    BadRobot(#[source] NameError),
    /// A per-robot topic was asked for without a robot, or a swarm-wide one with a robot.
    #[error("topic {topic} {}", if *.per_robot { "needs a robot" } else { "is swarm-wide and takes no robot" })]
    WrongScope {
        /// The topic asked for.
        topic: crate::Topic,
        /// Whether that topic is per robot.
        per_robot: bool,
    },
}

/// Why a payload did not decode. A decode error is always a value, never a panic.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum DecodeError {
    /// The payload ends before the message does.
    #[error("payload truncated")]
    Truncated,
    /// The bytes are not CBOR, or not CBOR of the shape of the message (a string where a map is
    /// expected, an unsupported simple value, nesting too deep, invalid UTF-8, ...).
    #[error("malformed CBOR: {0}")]
    Malformed(String),
    /// The message decoded but bytes follow it.
    #[error("{count} trailing bytes after the message")]
    TrailingBytes {
        /// Number of bytes after the end of the message.
        count: usize,
    },
    /// The header's schema version is not [`SCHEMA_VERSION`](crate::SCHEMA_VERSION).
    #[error("schema version {found}, expected {expected}")]
    SchemaMismatch {
        /// Schema version found in the header.
        found: u16,
        /// The version this build speaks.
        expected: u16,
    },
    /// Well-formed CBOR, but a field is missing or its value is not allowed: a bad robot id or
    /// swarm name, a covariance that is not 36 numbers, an adjacency that is not n², an array of
    /// the wrong length, an unknown enum variant, ...
    #[error("invalid field: {0}")]
    InvalidField(String),
}
