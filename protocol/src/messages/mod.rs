//! The wire types, one module per key topic, and the [`Message`] trait tying each to its topic.
//!
//! Conventions: SI units; world frame W is FLU with z up, body frame B, camera frame C with z
//! forward; quaternions are `[w, x, y, z]`; 3-vectors are `[f64; 3]`. Every message is a CBOR map
//! keyed by field names, its first field the [`Header`].
//!
//! Forward compatibility: unknown fields are *ignored* on decode (no `deny_unknown_fields`), so a
//! newer writer may add fields without breaking older readers; `Option` fields may be absent.
//! Any change that removes, renames or re-types a field bumps
//! [`SCHEMA_VERSION`](crate::SCHEMA_VERSION), and [`decode`](crate::decode) refuses any version
//! other than its own.

mod alarm;
mod attack;
mod camera;
mod clock;
mod command;
mod detections;
mod preflight;
mod state;
mod telemetry;
mod topology;
mod truth;
mod vio;

pub use alarm::{Alarm, AlarmMonitor};
pub use attack::AttackLog;
pub use camera::{CameraFrame, Image, ImageEncoding};
pub use clock::{Clock, ClockMode};
pub use command::Command;
pub use detections::{Detection, Detections};
pub use preflight::{Preflight, PreflightCheck, Takeoff};
pub use state::{Covariance6, State};
pub use telemetry::{RejectCounts, Telemetry, Timings};
pub use topology::{Topology, TopologyError};
pub use truth::Truth;
pub use vio::Vio;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::{Header, Key, RobotId, Topic};

/// A 3-vector `[x, y, z]`.
pub type Vec3 = [f64; 3];

/// A unit quaternion `[w, x, y, z]`.
pub type Quaternion = [f64; 4];

/// A wire message: serde-(de)serializable, with a [`Header`], published on one [`Topic`].
pub trait Message: Serialize + DeserializeOwned {
    /// The topic (last key segment) this message is published on.
    const TOPIC: Topic;

    /// The common header.
    fn header(&self) -> &Header;

    /// The common header, mutably (e.g. to restamp a replayed message).
    fn header_mut(&mut self) -> &mut Header;

    /// The robot segment of this message's key, for per-robot topics: the sender by default,
    /// the target robot for [`AttackLog`]. Unused for swarm-wide topics.
    fn key_robot(&self) -> &RobotId {
        &self.header().robot
    }

    /// The concrete key this message is published on, built from its header.
    fn key(&self) -> Key {
        Key::for_message(self)
    }
}

/// Implements [`Message`] for a struct with a `header` field.
macro_rules! impl_message {
    ($ty:ty, $topic:expr) => {
        impl $crate::Message for $ty {
            const TOPIC: $crate::Topic = $topic;
            fn header(&self) -> &$crate::Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut $crate::Header {
                &mut self.header
            }
        }
    };
}
pub(crate) use impl_message;

/// serde helpers for byte strings: a shared `Bytes` as a CBOR byte string (major type 2), not an
/// array of integers. Decoding also accepts an array of integers 0..=255 from encoders that
/// write one.
///
/// Decoded inside [`with_owner`] (what [`crate::codec::decode_shared`] does), a byte string
/// that lies in the owner's buffer becomes a slice of it — a reference count, not a copy of a
/// frame's megabyte; anywhere else it is copied into a buffer of its own.
pub(crate) mod shared_bytes {
    use std::cell::RefCell;
    use std::fmt;

    use bytes::Bytes;

    thread_local! {
        /// The buffer being decoded by [`with_owner`] on this thread, if any.
        static OWNER: RefCell<Option<Bytes>> = const { RefCell::new(None) };
    }

    /// Runs `f` (a decode of `owner`'s bytes) with `owner` as the buffer that byte strings may
    /// share; the previous owner, if any, is restored after (also when `f` panics).
    pub(crate) fn with_owner<R>(owner: &Bytes, f: impl FnOnce() -> R) -> R {
        struct Restore(Option<Bytes>);
        impl Drop for Restore {
            fn drop(&mut self) {
                let previous = self.0.take();
                OWNER.with(|o| *o.borrow_mut() = previous);
            }
        }
        let _restore = Restore(OWNER.with(|o| o.replace(Some(owner.clone()))));
        f()
    }

    /// `v` as a slice of the owner's buffer when it lies inside it, else a copy.
    fn share(v: &[u8]) -> Bytes {
        OWNER.with(|o| match &*o.borrow() {
            Some(owner) if inside(owner, v) => owner.slice_ref(v),
            _ => Bytes::copy_from_slice(v),
        })
    }

    fn inside(owner: &[u8], v: &[u8]) -> bool {
        let (start, p) = (owner.as_ptr() as usize, v.as_ptr() as usize);
        p >= start && p + v.len() <= start + owner.len()
    }
    use serde::de::{Error, SeqAccess, Visitor};
    use serde::{Deserializer, Serializer};

    /// Serializes as a byte string.
    pub fn serialize<S: Serializer>(v: &Bytes, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }

    /// Deserializes a byte string (or an array of small integers): a slice of the buffer being
    /// decoded under [`with_owner`], otherwise one new buffer.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Bytes, D::Error> {
        struct BytesVisitor;
        impl<'de> Visitor<'de> for BytesVisitor {
            type Value = Bytes;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a byte string")
            }
            fn visit_bytes<E: Error>(self, v: &[u8]) -> Result<Bytes, E> {
                Ok(Bytes::copy_from_slice(v))
            }
            fn visit_borrowed_bytes<E: Error>(self, v: &'de [u8]) -> Result<Bytes, E> {
                Ok(share(v))
            }
            fn visit_byte_buf<E: Error>(self, v: Vec<u8>) -> Result<Bytes, E> {
                Ok(Bytes::from(v))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Bytes, A::Error> {
                let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 20));
                while let Some(b) = seq.next_element::<u8>()? {
                    out.push(b);
                }
                Ok(Bytes::from(out))
            }
        }
        d.deserialize_byte_buf(BytesVisitor)
    }
}
