//! The recorder's file side: samples in, one MCAP file out, on a thread of its own.
//!
//! One channel per key (the topic is the whole key, `advswarm/<swarm>/<robot>/state`), the CBOR
//! payload verbatim (message encoding `cbor`), one schema per message type
//! ([`super::schema`]). A message's `log_time` is when the recorder received it (ns since the
//! UNIX epoch), its `publish_time` the sender's `header.stamp_ns` (ns since the run's epoch: the
//! clock of the run, not of the host). Chunks are zstd-compressed and closed at
//! [`RecorderOptions::chunk_bytes`] or after [`RecorderOptions::flush_every`], whichever comes
//! first, and each closed chunk is written through to the file: a recorder killed outright
//! leaves a file readable up to its last complete chunk ([`super::read`]), so at most about a
//! second of a run is lost.

use super::schema::{self, MESSAGE_ENCODING, SCHEMA_ENCODING};
use advswarm_protocol::{Key, decode_header};
use anyhow::Context;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{
    Receiver, RecvTimeoutError, SyncSender, TryRecvError, TrySendError, sync_channel,
};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Samples the recorder may hold before the bus waits for it, and the payload bytes: bounds on
/// its memory (256 MiB is some 280 camera frames), and backpressure instead of loss when it
/// falls behind.
const QUEUE: usize = 8192;
const QUEUE_BYTES: u64 = 256 << 20;

/// After the writer has emptied its queue it naps this long before it waits on the queue again:
/// a sender wakes a waiting thread with a system call and a context switch, several microseconds
/// of the bus's time a message, where a napping writer is woken by nobody and takes what came
/// meanwhile in one go (oracle Exp. 1 publishes some 30 messages a millisecond). A recording
/// lags the bus by at most this much.
const NAP: Duration = Duration::from_millis(5);

/// How the file is written.
#[derive(Debug, Clone)]
pub struct RecorderOptions {
    /// Uncompressed size at which a chunk is closed and written.
    pub chunk_bytes: u64,
    /// A chunk is also closed this long after it was opened, so that a crash loses at most
    /// this much of a quiet stream.
    pub flush_every: Duration,
    /// zstd level (1 fastest; 0 = zstd's default, 3).
    pub zstd_level: u32,
    /// Written first as the `advswarm` metadata record (the run's nonce, seed, config...).
    pub metadata: BTreeMap<String, String>,
    /// Write only on otherwise idle cores (Linux `SCHED_IDLE`): for a recorder beside the
    /// run's processes on one host (`run --record`).
    pub when_idle: bool,
    /// Beside the verbatim channels, Foxglove's ([`super::foxglove`]), with one camera frame in
    /// this many as an image (0: no images); `None`: no Foxglove channels.
    pub foxglove_image_every: Option<u64>,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            chunk_bytes: 4 << 20,
            flush_every: Duration::from_secs(1),
            zstd_level: 1,
            metadata: BTreeMap::new(),
            when_idle: false,
            foxglove_image_every: Some(DEFAULT_IMAGE_EVERY),
        }
    }
}

/// One camera frame in this many goes into a recording's Foxglove image channels by default: a
/// few frames a second to scrub through, for a tenth of the frames' bytes again.
pub const DEFAULT_IMAGE_EVERY: u64 = 10;

/// The MCAP metadata record every recording starts with.
pub const METADATA_NAME: &str = "advswarm";

/// One received sample, as the bus gave it.
struct Item {
    key: zenoh::key_expr::KeyExpr<'static>,
    /// Zenoh's encoding of the sample, for keys that are not ours.
    encoding: zenoh::bytes::Encoding,
    payload: zenoh::bytes::ZBytes,
    recv_ns: u64,
}

/// Where subscriptions put their samples; cheap to clone, one per subscription callback.
#[derive(Clone)]
pub struct Sink {
    tx: SyncSender<Item>,
    /// Wall time of the last sample, ns since the UNIX epoch (0 = none yet).
    last_ns: Arc<AtomicU64>,
    /// Samples that found the queue full (the bus waited for the writer).
    waits: Arc<AtomicU64>,
    /// Payload bytes queued and not yet written.
    queued: Arc<AtomicU64>,
    /// Cleared when the writer thread has ended (its queue takes nothing more).
    writing: Arc<AtomicBool>,
}

impl Sink {
    /// Hands a sample to the writer; waits while its queue is full (the bus then slows down
    /// rather than losing it). After [`Recorder::finish`] samples are dropped.
    pub fn put(&self, sample: &zenoh::sample::Sample) {
        // Clones of reference-counted parts: this runs on the bus's receiving thread.
        self.put_raw(
            sample.key_expr().clone().into_owned(),
            sample.encoding().clone(),
            sample.payload().clone(),
            crate::process::unix_ns(),
        );
    }

    /// [`Self::put`] of a sample's parts: its key, Zenoh encoding, payload and receive time
    /// (ns since the UNIX epoch).
    pub fn put_raw(
        &self,
        key: zenoh::key_expr::KeyExpr<'static>,
        encoding: zenoh::bytes::Encoding,
        payload: zenoh::bytes::ZBytes,
        recv_ns: u64,
    ) {
        self.last_ns.store(recv_ns, Ordering::Relaxed);
        let len = payload.len() as u64;
        let item = Item { key, encoding, payload, recv_ns };
        if self.queued.load(Ordering::Relaxed) > QUEUE_BYTES {
            self.waits.fetch_add(1, Ordering::Relaxed);
            // Bounded by the writer: it takes a frame in a few milliseconds, or has ended.
            while self.queued.load(Ordering::Relaxed) > QUEUE_BYTES
                && self.writing.load(Ordering::Relaxed)
            {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        self.queued.fetch_add(len, Ordering::Relaxed);
        match self.tx.try_send(item) {
            Ok(()) => {}
            Err(TrySendError::Full(item)) => {
                self.waits.fetch_add(1, Ordering::Relaxed);
                if self.tx.send(item).is_err() {
                    self.queued.fetch_sub(len, Ordering::Relaxed);
                }
            }
            Err(TrySendError::Disconnected(_)) => {
                self.queued.fetch_sub(len, Ordering::Relaxed);
            }
        }
    }

    /// How long ago the last sample came (since the start when none came).
    pub fn quiet_for(&self, since_start: Instant) -> Duration {
        match self.last_ns.load(Ordering::Relaxed) {
            0 => since_start.elapsed(),
            last => Duration::from_nanos(crate::process::unix_ns().saturating_sub(last)),
        }
    }
}

/// What a recording holds, written beside it as `<file>.stats.json` by the CLI and in a run's
/// `recorder.stats.json`.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct RecordStats {
    /// The file.
    pub file: PathBuf,
    /// Messages written.
    pub messages: u64,
    /// Their payload bytes.
    pub payload_bytes: u64,
    /// The file's size at the end.
    pub file_bytes: u64,
    /// Messages per key.
    pub channels: BTreeMap<String, u64>,
    /// Samples whose payload was not a message of ours on a key of ours (written all the same,
    /// without a schema).
    pub undecodable: u64,
    /// Wall time the writer thread spent on samples (encoding, compressing, file I/O), s: on a
    /// busy machine this includes the times it was preempted (`cpu_s` does not).
    pub busy_s: f64,
    /// CPU time of the writer thread, s (its throughput is messages and bytes over this).
    #[serde(default)]
    pub cpu_s: f64,
    /// From the first sample to the last, s.
    pub span_s: f64,
    /// Samples that found the writer's queue full: the bus waited for the disk that often.
    pub queue_full: u64,
    /// Messages written on the Foxglove channels.
    pub foxglove_messages: u64,
}

/// A recording in progress: a writer thread fed by [`Sink`]s.
pub struct Recorder {
    sink: Sink,
    thread: Option<JoinHandle<anyhow::Result<RecordStats>>>,
    started: Instant,
}

impl Recorder {
    /// Creates (or replaces) `path` and starts the writer thread.
    pub fn create(path: &Path, options: RecorderOptions) -> anyhow::Result<Self> {
        let file = File::create(path)
            .with_context(|| format!("cannot create the recording {}", path.display()))?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(options.zstd_level)
            // One thread: the run's processes need the cores more than the file does.
            .compression_threads(0)
            .chunk_size(Some(options.chunk_bytes))
            .library(concat!("advswarm ", env!("CARGO_PKG_VERSION")))
            .profile("")
            .create(BufWriter::with_capacity(1 << 20, file))
            .with_context(|| format!("cannot start the recording {}", path.display()))?;
        writer
            .write_metadata(&mcap::records::Metadata {
                name: METADATA_NAME.into(),
                metadata: options.metadata.clone(),
            })
            .with_context(|| format!("{}: cannot write its metadata", path.display()))?;
        let (tx, rx) = sync_channel(QUEUE);
        let file = path.to_path_buf();
        let queued = Arc::new(AtomicU64::new(0));
        let writing = Arc::new(AtomicBool::new(true));
        let (q, w) = (queued.clone(), writing.clone());
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                let result = write_all(writer, rx, &q, file, options);
                w.store(false, Ordering::Relaxed);
                result
            })
            .context("cannot start the recorder thread")?;
        Ok(Self {
            sink: Sink {
                tx,
                last_ns: Arc::new(AtomicU64::new(0)),
                waits: Arc::new(AtomicU64::new(0)),
                queued,
                writing,
            },
            thread: Some(thread),
            started: Instant::now(),
        })
    }

    /// A handle for subscription callbacks.
    pub fn sink(&self) -> Sink {
        self.sink.clone()
    }

    /// Waits until no sample has come for `quiet` (at most `max`): what is still in flight
    /// on the bus when its publishers have gone gets written too.
    pub async fn settle(&self, quiet: Duration, max: Duration) {
        let started = Instant::now();
        while self.sink.quiet_for(self.started) < quiet && started.elapsed() < max {
            tokio::time::sleep(quiet / 4).await;
        }
    }

    /// Writes every sample received so far, the summary and the footer, and closes the file.
    /// Subscriptions should be undeclared first; samples they still deliver are dropped.
    pub fn finish(mut self) -> anyhow::Result<RecordStats> {
        let thread = self.thread.take().context("the recorder was finished twice")?;
        // The writer ends when every sender is gone: ours here, the subscriptions' with them.
        let Self { sink, .. } = self;
        let waits = sink.waits.load(Ordering::Relaxed);
        drop(sink);
        let mut stats =
            thread.join().map_err(|_| anyhow::anyhow!("the recorder thread panicked"))??;
        stats.queue_full = waits;
        Ok(stats)
    }
}

/// One message on a known channel, given as (id, next sequence number), whose sequence it
/// advances.
fn write_on(
    writer: &mut mcap::Writer<BufWriter<File>>,
    channel: &mut (u16, u32),
    log_time: u64,
    publish_time: u64,
    data: &[u8],
) -> mcap::McapResult<()> {
    let header = mcap::records::MessageHeader {
        channel_id: channel.0,
        sequence: channel.1,
        log_time,
        publish_time,
    };
    writer.write_to_known_channel(&header, data)?;
    channel.1 = channel.1.wrapping_add(1);
    Ok(())
}

/// CPU time the calling thread has used, s (0 if the clock is unavailable).
fn thread_cpu_s() -> f64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: plain syscall writing into a valid timespec of ours.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    if rc != 0 {
        return 0.0;
    }
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// Puts the calling thread in Linux's `SCHED_IDLE` class: it runs only on a core nothing else
/// wants. A lockstep run leaves cores idle while it waits on its slowest process; compressing
/// there costs the run little, where competing for the cores would stretch every tick.
fn run_when_idle() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: plain syscall on the calling thread (pid 0) with a valid parameter.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) };
    if rc != 0 {
        tracing::debug!("recorder: SCHED_IDLE refused ({})", std::io::Error::last_os_error());
    }
}

/// The writer thread: until every sink is dropped, each sample into its channel.
fn write_all(
    writer: mcap::Writer<BufWriter<File>>,
    rx: Receiver<Item>,
    queued: &AtomicU64,
    file: PathBuf,
    options: RecorderOptions,
) -> anyhow::Result<RecordStats> {
    if options.when_idle {
        run_when_idle();
    }
    let mut out = McapFile {
        writer,
        stats: RecordStats { file: file.clone(), ..RecordStats::default() },
        schemas: HashMap::new(),
        channels: HashMap::new(),
        chunk_opened: None,
        translator: options.foxglove_image_every.map(super::foxglove::Translator::new),
        foxglove_schemas: HashMap::new(),
        first_ns: 0,
        last_ns: 0,
        napped: false,
        flush_every: options.flush_every,
        file,
    };
    while let Some(item) = out.receive(&rx)? {
        queued.fetch_sub(item.payload.len() as u64, Ordering::Relaxed);
        out.write(&item)?;
    }
    out.finish()
}

/// The error context of everything the writer thread does to `file`.
fn context(file: &Path) -> String {
    format!("recording {}", file.display())
}

/// The writer thread's file: the MCAP writer, the schemas and channels declared in it, the
/// chunk being filled, and what it counts for [`RecordStats`].
struct McapFile {
    writer: mcap::Writer<BufWriter<File>>,
    file: PathBuf,
    stats: RecordStats,
    /// Our message types' schema ids, by type name.
    schemas: HashMap<&'static str, u16>,
    /// Every channel's (id, next sequence number), by topic: the verbatim keys and Foxglove's.
    channels: HashMap<String, (u16, u32)>,
    /// When the chunk being filled took its first message (None: it is empty).
    chunk_opened: Option<Instant>,
    translator: Option<super::foxglove::Translator>,
    /// Foxglove's schema ids, by schema name.
    foxglove_schemas: HashMap<String, u16>,
    /// Receive times of the first and the last sample, ns since the UNIX epoch (0: none yet).
    first_ns: u64,
    last_ns: u64,
    /// Whether the queue was emptied with no nap since: the next empty queue is waited on.
    napped: bool,
    flush_every: Duration,
}

impl McapFile {
    /// The next sample, napping once on an empty queue and then waiting on it, and writing
    /// the open chunk through when none comes for `flush_every`; None when every sink is gone.
    fn receive(&mut self, rx: &Receiver<Item>) -> anyhow::Result<Option<Item>> {
        loop {
            let item = match rx.try_recv() {
                Ok(item) => item,
                Err(TryRecvError::Disconnected) => return Ok(None),
                Err(TryRecvError::Empty) if !self.napped => {
                    self.napped = true;
                    std::thread::sleep(NAP);
                    continue;
                }
                Err(TryRecvError::Empty) => match rx.recv_timeout(self.flush_every) {
                    Ok(item) => item,
                    Err(RecvTimeoutError::Timeout) => {
                        if self.chunk_opened.take().is_some() {
                            self.writer.flush().with_context(|| context(&self.file))?;
                        }
                        continue;
                    }
                    Err(RecvTimeoutError::Disconnected) => return Ok(None),
                },
            };
            self.napped = false;
            return Ok(Some(item));
        }
    }

    /// Writes one sample on its key's channel (declared on its first message), and its
    /// Foxglove translations; counts it and closes the chunk when it is due.
    fn write(&mut self, item: &Item) -> anyhow::Result<()> {
        let busy = Instant::now();
        let bytes = item.payload.to_bytes();
        let header = decode_header(&bytes).ok();
        let key = item.key.as_str();
        let topic = Key::parse(key).ok().map(|k| k.topic());
        let ours = topic.and_then(schema::message_type);
        if ours.is_none() || header.is_none() {
            self.stats.undecodable += 1;
        }
        let channel = match self.channels.get_mut(key) {
            Some(c) => c,
            None => {
                let id = add_verbatim_channel(
                    &mut self.writer,
                    &mut self.schemas,
                    key,
                    ours,
                    &item.encoding,
                )
                .with_context(|| context(&self.file))?;
                self.channels.entry(key.to_owned()).or_insert((id, 0))
            }
        };
        let publish_time = header.map_or(item.recv_ns, |h| h.stamp_ns);
        write_on(&mut self.writer, channel, item.recv_ns, publish_time, &bytes)
            .with_context(|| context(&self.file))?;
        self.write_foxglove(key, &bytes, item.recv_ns, publish_time)?;
        match self.stats.channels.get_mut(key) {
            Some(n) => *n += 1,
            None => {
                self.stats.channels.insert(key.to_owned(), 1);
            }
        }
        self.stats.messages += 1;
        self.stats.payload_bytes += bytes.len() as u64;
        if self.first_ns == 0 {
            self.first_ns = item.recv_ns;
        }
        self.last_ns = item.recv_ns;
        let opened = *self.chunk_opened.get_or_insert(busy);
        if opened.elapsed() >= self.flush_every {
            self.writer.flush().with_context(|| context(&self.file))?;
            self.chunk_opened = None;
        }
        self.stats.busy_s += busy.elapsed().as_secs_f64();
        Ok(())
    }

    /// Writes the Foxglove messages a sample on `key` translates into, each on its channel
    /// (declared, with its schema, on its first message), at the sample's times.
    fn write_foxglove(
        &mut self,
        key: &str,
        bytes: &[u8],
        log_time: u64,
        publish_time: u64,
    ) -> anyhow::Result<()> {
        let translated = self.translator.as_mut().map(|t| t.translate(key, bytes));
        for out in translated.unwrap_or_default() {
            let schema_id = match self.foxglove_schemas.get(&out.schema.name) {
                Some(id) => *id,
                None => {
                    let s = &out.schema;
                    let id = self
                        .writer
                        .add_schema(&s.name, &s.encoding, &s.data)
                        .with_context(|| context(&self.file))?;
                    self.foxglove_schemas.insert(s.name.clone(), id);
                    id
                }
            };
            let channel = match self.channels.get_mut(&out.topic) {
                Some(c) => c,
                None => {
                    let id = self
                        .writer
                        .add_channel(schema_id, &out.topic, &out.encoding, &BTreeMap::new())
                        .with_context(|| context(&self.file))?;
                    self.channels.entry(out.topic.clone()).or_insert((id, 0))
                }
            };
            write_on(&mut self.writer, channel, log_time, publish_time, &out.data)
                .with_context(|| context(&self.file))?;
            self.stats.foxglove_messages += 1;
        }
        Ok(())
    }

    /// Writes the summary and the footer, closes the file, and returns the stats with the
    /// thread's CPU time, the file's size and the span of the samples.
    fn finish(self) -> anyhow::Result<RecordStats> {
        let McapFile { mut writer, file, mut stats, first_ns, last_ns, .. } = self;
        writer.finish().with_context(|| context(&file))?;
        drop(writer);
        stats.cpu_s = thread_cpu_s();
        stats.file_bytes = std::fs::metadata(&file).map(|m| m.len()).unwrap_or(0);
        stats.span_s = last_ns.saturating_sub(first_ns) as f64 * 1e-9;
        Ok(stats)
    }
}

/// Declares the channel of a verbatim key on its first message: our message encoding and the
/// schema of its type (added on the type's first channel) for a key of ours, else the sample's
/// own Zenoh encoding without a schema. Returns the channel's id.
fn add_verbatim_channel(
    writer: &mut mcap::Writer<BufWriter<File>>,
    schemas: &mut HashMap<&'static str, u16>,
    key: &str,
    ours: Option<(&'static str, &'static str)>,
    encoding: &zenoh::bytes::Encoding,
) -> mcap::McapResult<u16> {
    let schema_id = match ours {
        Some((type_name, rule)) => match schemas.get(type_name) {
            Some(id) => *id,
            None => {
                let id = writer.add_schema(
                    &schema::schema_name(type_name),
                    SCHEMA_ENCODING,
                    schema::schema_data(rule).as_bytes(),
                )?;
                schemas.insert(type_name, id);
                id
            }
        },
        None => 0,
    };
    let theirs = encoding.to_string();
    let encoding = if ours.is_some() { MESSAGE_ENCODING } else { &theirs };
    writer.add_channel(schema_id, key, encoding, &BTreeMap::new())
}
