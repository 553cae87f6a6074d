//! The radio between robots: what becomes of one robot's message to another.
//!
//! A directed link j → i carries one message a tick (robot j's state). Its [`LinkParams`] say
//! how the medium treats it: a loss law ([`Loss`]: independent, or bursty Gilbert–Elliott), a
//! delay (fixed plus a [`Jitter`] law), an optional rate limit, and an optional range law
//! ([`Range`]: a disc of radius R, or a delivery ratio that falls logistically with distance).
//! A [`Channel`] is one link's state (the Gilbert–Elliott state, the rate limiter's credit) and
//! decides the [`Fate`] of each message in tick order.
//!
//! Determinism: every draw of the message of tick k on link j → i comes from a ChaCha8 block at
//! a fixed position of the stream (j, i) of the medium's seed, so a message's fate depends on
//! the seed, the link, its tick, the parameters and the distance only — not on which other
//! messages were judged, nor in which order they arrived.

mod channel;
mod params;
#[cfg(test)]
mod tests;

pub use channel::{Channel, DropCause, Fate};
pub use params::{GilbertElliott, Jitter, LinkParams, Loss, Range};
