//! CBOR encoding and decoding of [`Message`]s through cbor4ii + serde.
//!
//! # Wire format
//! Every message is a CBOR map keyed by field names (struct-as-map), so that any language can
//! read it; `Option::None` is `null`; enums with no data are their snake_case name as a text
//! string; byte payloads are byte strings; fixed arrays and `Vec`s are arrays. Our encoder
//! writes every float as a CBOR double (`0xfb`, 8 bytes), so NaN payloads, infinities and
//! negative zero survive bit for bit.
//!
//! # Float-width rule
//! Decoding accepts, for every float field, a CBOR half (`0xf9`), single (`0xfa`) or double
//! (`0xfb`), or an integer (major type 0 or 1); each is converted to `f64` (halves and singles
//! exactly, integers with `as`, i.e. rounding to nearest beyond 2⁵³).
//!
//! cbor4ii 1.2 itself is strict: its `deserialize_f64` takes only `0xfb`, `deserialize_f32` only
//! `0xfa`, and anything else is a `Mismatch`; only its `deserialize_any` dispatches on the
//! marker (halves need its `half-f16` feature, which this crate enables). So decoding first runs
//! cbor4ii's strict deserializer, which is all our own encoder's output ever needs (the fast
//! path, no overhead); only if that fails does it decode once more through an adapter that
//! routes float fields through `deserialize_any` (see `lenient.rs`). Foreign encoders that
//! shrink floats (ciborium always; Python cbor2 with `canonical=True`) take that slower path.
//!
//! # Errors
//! [`decode`] never panics. Its [`DecodeError`] says why: [`Truncated`](DecodeError::Truncated),
//! [`Malformed`](DecodeError::Malformed), [`TrailingBytes`](DecodeError::TrailingBytes),
//! [`SchemaMismatch`](DecodeError::SchemaMismatch) (checked also when the rest of a
//! foreign-version message does not decode), or [`InvalidField`](DecodeError::InvalidField).

mod lenient;

use std::convert::Infallible;

use cbor4ii::core::dec::Read;
use cbor4ii::core::error::DecodeError as CoreError;
use cbor4ii::core::utils::SliceReader;
use cbor4ii::serde::{DecodeError as SerdeError, Deserializer};
use serde::Deserialize;
use serde::de::DeserializeOwned;

use crate::{DecodeError, Header, Message, SCHEMA_VERSION};
use lenient::Lenient;

/// Encodes a message into a fresh buffer.
///
/// # Panics
/// Only if memory cannot be allocated (our types never fail to serialize).
pub fn encode<M: Message>(msg: &M) -> Vec<u8> {
    let mut buf = Vec::new();
    encode_into(msg, &mut buf);
    buf
}

/// Encodes a message into `buf`, which is cleared first; its capacity is reused.
///
/// # Panics
/// Only if memory cannot be allocated (our types never fail to serialize).
pub fn encode_into<M: Message>(msg: &M, buf: &mut Vec<u8>) {
    let mut owned = std::mem::take(buf);
    owned.clear();
    match cbor4ii::serde::to_vec(owned, msg) {
        Ok(out) => *buf = out,
        Err(e) => panic!("advswarm-protocol: encoding failed (out of memory?): {e}"),
    }
}

/// Decodes a message: exactly one CBOR item, nothing after it, schema version
/// [`SCHEMA_VERSION`], every field valid. See the module docs for the float-width rule.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, DecodeError> {
    match decode_value::<M>(bytes) {
        Ok(msg) => {
            check_schema(msg.header())?;
            Ok(msg)
        }
        Err(e) => Err(schema_or(bytes, e)),
    }
}

/// [`decode`] of a shared buffer: the message's byte strings (a camera frame's pixels) come
/// out as slices of `bytes` — reference counts, not copies.
pub fn decode_shared<M: Message>(bytes: &bytes::Bytes) -> Result<M, DecodeError> {
    crate::messages::shared_bytes::with_owner(bytes, || decode(bytes))
}

/// Decodes only the header of any message (other fields are skipped, not checked), e.g. to
/// drop a payload from an unknown sender before decoding it whole. Checks the schema version.
pub fn decode_header(bytes: &[u8]) -> Result<Header, DecodeError> {
    /// Any message, seen through its header.
    #[derive(Deserialize)]
    struct HeaderOnly {
        header: Header,
    }
    match decode_value::<HeaderOnly>(bytes) {
        Ok(h) => {
            check_schema(&h.header)?;
            Ok(h.header)
        }
        Err(e) => Err(schema_or(bytes, e)),
    }
}

/// `SchemaMismatch` unless `header.schema` is ours.
fn check_schema(header: &Header) -> Result<(), DecodeError> {
    if header.schema == SCHEMA_VERSION {
        Ok(())
    } else {
        Err(DecodeError::SchemaMismatch { found: header.schema, expected: SCHEMA_VERSION })
    }
}

/// After a failed decode: if the payload at least has a header with another schema version,
/// that is the error to report (a message of another version need not decode as ours).
#[cold]
fn schema_or(bytes: &[u8], err: DecodeError) -> DecodeError {
    /// Only `header.schema`; everything else is skipped.
    #[derive(Deserialize)]
    struct Probe {
        header: ProbeHeader,
    }
    /// Only `schema`.
    #[derive(Deserialize)]
    struct ProbeHeader {
        schema: u16,
    }
    let mut de = Deserializer::new(SliceReader::new(bytes));
    match Probe::deserialize(Lenient(&mut de)) {
        Ok(p) if p.header.schema != SCHEMA_VERSION => {
            DecodeError::SchemaMismatch { found: p.header.schema, expected: SCHEMA_VERSION }
        }
        _ => err,
    }
}

/// Strict decode (fast path), then the lenient one if that fails.
fn decode_value<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, DecodeError> {
    let mut de = Deserializer::new(SliceReader::new(bytes));
    match T::deserialize(&mut de) {
        Ok(v) => finish(de, v),
        Err(_) => decode_lenient(bytes),
    }
}

/// Decode with every float field accepting any CBOR number.
#[cold]
fn decode_lenient<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, DecodeError> {
    let mut de = Deserializer::new(SliceReader::new(bytes));
    let v = T::deserialize(Lenient(&mut de)).map_err(convert)?;
    finish(de, v)
}

/// Refuses trailing bytes.
fn finish<T>(de: Deserializer<SliceReader<'_>>, v: T) -> Result<T, DecodeError> {
    let mut reader = de.into_inner();
    let count = match reader.fill(usize::MAX) {
        Ok(rest) => rest.as_ref().len(),
        Err(never) => match never {},
    };
    if count == 0 { Ok(v) } else { Err(DecodeError::TrailingBytes { count }) }
}

/// Maps cbor4ii's errors onto ours.
#[cold]
fn convert(e: SerdeError<Infallible>) -> DecodeError {
    match e {
        SerdeError::Custom(msg) => DecodeError::InvalidField(msg.into()),
        SerdeError::Core(core) => match core {
            CoreError::Eof { .. } => DecodeError::Truncated,
            CoreError::RequireLength { name, found } => {
                DecodeError::InvalidField(format!("wrong length for {name}: {found:?}"))
            }
            CoreError::Mismatch { name, found } => {
                DecodeError::Malformed(format!("expected {name}, found initial byte 0x{found:02x}"))
            }
            CoreError::Unsupported { name, found } => {
                DecodeError::Malformed(format!("unsupported initial byte 0x{found:02x} for {name}"))
            }
            other => DecodeError::Malformed(format!("{other:?}")),
        },
    }
}
