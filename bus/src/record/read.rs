//! Reading a recording back: its messages in file order, from a finished file or from one whose
//! recorder was killed (then up to the last complete chunk, and the reason it ends early).

use anyhow::Context;
use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

/// One recorded sample.
#[derive(Debug, Clone)]
pub struct Recorded {
    /// Its key (the channel's topic).
    pub key: String,
    /// The channel's message encoding (`cbor` for ours; Zenoh's for a foreign key's).
    #[cfg_attr(not(test), allow(dead_code, reason = "read by the recorder's tests only, so far"))]
    pub encoding: String,
    /// When the recorder received it, ns since the UNIX epoch.
    pub log_time: u64,
    /// The sender's `header.stamp_ns` (the receive time for a payload without our header).
    #[cfg_attr(not(test), allow(dead_code, reason = "read by the recorder's tests only, so far"))]
    pub publish_time: u64,
    /// The payload, as the bus carried it.
    pub data: Vec<u8>,
}

/// The messages of a recording in file order (streamed: memory follows the largest chunk, not
/// the file).
pub struct Reading {
    inner: mcap::io::MessageReader<BufReader<File>>,
    /// Set when the file ends before its footer (a recorder that was killed) or is damaged:
    /// the messages before it were read, none after.
    pub ended_early: Option<String>,
    /// Each channel's last sequence number. Ours count from 0 per channel, so a gap is a
    /// record the reader skipped: a damaged opcode reads as a record of an unknown kind, which
    /// MCAP readers pass over, chunk and all. (A skipped last chunk leaves no gap after it.)
    sequences: HashMap<u16, u32>,
}

impl Reading {
    /// Opens `path` for reading.
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let mut file = File::open(path)
            .with_context(|| format!("cannot open the recording {}", path.display()))?;
        // What is not MCAP at all is refused here, not read as a recording that ends at once.
        let mut magic = [0u8; 8];
        let is_mcap = file.read_exact(&mut magic).is_ok() && magic[..] == *mcap::MAGIC;
        anyhow::ensure!(
            is_mcap,
            "{} is not an MCAP file (no MCAP magic at its start)",
            path.display()
        );
        file.seek(SeekFrom::Start(0))
            .with_context(|| format!("cannot read the recording {}", path.display()))?;
        // A chunk's CRC is checked before any of its messages is given out: checked only at
        // the chunk's end (the crate's default), a damaged chunk's messages would come out
        // before the error (tests.rs flips bytes to see). It costs holding one decompressed
        // chunk, some 4 MiB.
        let options = mcap::sans_io::LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(1 << 31);
        Ok(Self {
            inner: mcap::io::MessageReader::new_with_options(
                BufReader::with_capacity(1 << 20, file),
                options,
            ),
            ended_early: None,
            sequences: HashMap::new(),
        })
    }
}

impl Iterator for Reading {
    type Item = Recorded;

    fn next(&mut self) -> Option<Recorded> {
        if self.ended_early.is_some() {
            return None;
        }
        match self.inner.next()? {
            Ok(m) => {
                let last = self.sequences.insert(m.channel.id, m.sequence);
                // Writers that number nothing write 0 throughout.
                let unnumbered = m.sequence == 0 && last == Some(0);
                if let Some(last) = last
                    && !unnumbered
                    && m.sequence != last.wrapping_add(1)
                {
                    self.ended_early = Some(format!(
                        "{}: message {} follows {last}, those between are missing (a damaged \
                         record)",
                        m.channel.topic, m.sequence
                    ));
                    return None;
                }
                Some(Recorded {
                    key: m.channel.topic.clone(),
                    encoding: m.channel.message_encoding.clone(),
                    log_time: m.log_time,
                    publish_time: m.publish_time,
                    data: m.data.into_owned(),
                })
            }
            Err(e) => {
                self.ended_early = Some(e.to_string());
                None
            }
        }
    }
}

/// The run nonce a recording's messages carry (the first header's).
pub fn run_of(file: &Path) -> anyhow::Result<u64> {
    let mut reading = Reading::open(file)?;
    reading
        .find_map(|m| advswarm_protocol::decode_header(&m.data).ok().map(|h| h.run))
        .with_context(|| format!("{}: no message of ours in it", file.display()))
}
