//! advswarm wire protocol: the messages of every Zenoh key, their common [`Header`], the CBOR
//! codec ([`encode`], [`decode`]) and the key expressions ([`Key`], [`Selector`]).
//!
//! Messages only, no logic. See [`messages`] for units, frames and the forward-compatibility
//! rule, [`codec`] for the wire format and the float-width rule, [`keys`] for the key space.
//!
//! ```
//! use advswarm_protocol::*;
//!
//! let swarm = SwarmName::new("lab").unwrap();
//! let robot = RobotId::new("tello1").unwrap();
//! let msg = Detections {
//!     header: Header::new(swarm, robot, 7, 140_000_000),
//!     image_width: 640,
//!     image_height: 480,
//!     boxes: vec![Detection { class: 81, conf: 0.9, xywh: [320.0, 240.0, 50.0, 30.0] }],
//! };
//! let bytes = encode(&msg);
//! assert_eq!(decode::<Detections>(&bytes).unwrap(), msg);
//! assert_eq!(msg.key().to_string(), "advswarm/lab/tello1/detections");
//! ```

#![warn(missing_docs)]

pub mod codec;
pub mod error;
pub mod header;
pub mod keys;
pub mod messages;
pub mod robot;

pub use codec::{decode, decode_header, decode_shared, encode, encode_into};
pub use error::{DecodeError, KeyError, NameError};
pub use header::Header;
pub use keys::{Key, PREFIX, Selector, Topic};
pub use messages::{
    Alarm, AlarmMonitor, AttackLog, CameraFrame, Clock, ClockMode, Command, Covariance6, Detection,
    Detections, Image, ImageEncoding, Message, Preflight, PreflightCheck, Quaternion, RejectCounts,
    State, Takeoff, Telemetry, Timings, Topology, TopologyError, Truth, Vec3, Vio,
};
pub use robot::{MAX_NAME_LEN, RESERVED_WORDS, RobotId, SwarmName};

/// Version of the wire schema; every [`Header`] carries it and [`decode`] refuses any other.
/// Bump it on any change that removes, renames or re-types a field; adding an optional field
/// does not need a bump (unknown fields are ignored).
pub const SCHEMA_VERSION: u16 = 1;
