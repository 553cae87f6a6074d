//! Fuzz entry `tello_reply` (fuzz/fuzz_targets/tello_reply.rs runs it under libFuzzer,
//! tests/fuzz_regressions.rs over the corpus on stable): the input is one datagram from a
//! drone's command port, read by `Reply::parse` as the driver does.
//!
//! Beyond "never panics": a parsed reply prints as text that parses to the same reply (when
//! that text still fits a reply datagram).

use advswarm_tello::command::MAX_REPLY_LEN;
use advswarm_tello::{Answer, Reply};

/// The entry: never panics, whatever `data` is.
pub fn run(data: &[u8]) {
    let Ok(reply) = Reply::parse(data) else { return };
    for answer in [Answer::None, Answer::OkOrError, Answer::Value] {
        let _ = reply.fits(answer);
    }
    let text = reply.to_string();
    if text.len() <= MAX_REPLY_LEN {
        assert_eq!(Reply::parse(text.as_bytes()), Ok(reply), "printed as {text:?}");
    }
}
