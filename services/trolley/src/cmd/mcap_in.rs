//! An MCAP recording read back as a drive: which raw inputs it holds, and each raw topic as the
//! text of the capture file it came from — the same lines, so `trolley replay --mcap` runs the
//! captures' own readers over them — or as the live estimator's record events. Streams: memory
//! stays bounded by a chunk whatever the file's size.

use super::files::open_input;
use anyhow::Context as _;
use mcap::records::{ChunkHeader, Record};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufReader, Read, Seek};
use std::path::Path;
use trolley_viz::raw::{self, CanFrame, SerialChunk};

/// What a recording holds to be replayed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Contents {
    /// Capture lines (`trolley export`): the VN-300's and/or the CAN bus's.
    Captures {
        /// Has [`raw::topics::VN300`].
        vn300: bool,
        /// Has [`raw::topics::CAN`].
        can: bool,
    },
    /// The live estimator's inputs and publication instants (`trolley record --mcap`).
    Record,
}

/// The topics of the file's channels: from its summary, or (a file cut short, without one)
/// from reading it through.
pub fn topics(flag: &str, path: &Path) -> anyhow::Result<BTreeSet<String>> {
    let mut file = open_input(flag, path)?;
    let what = || format!("{flag} {}", path.display());
    if let Some(summary) = read_summary(&mut file).with_context(what)? {
        return Ok(summary.channels.values().map(|c| c.topic.clone()).collect());
    }
    // A cut file: what can be read is what it has.
    let mut scan = TopicMessages::open(flag, path, "")?;
    scan.by_ref().for_each(drop);
    Ok(scan.topics)
}

/// Messages per topic, from the file's summary statistics (an error when it has none).
pub fn summary(flag: &str, path: &Path) -> anyhow::Result<BTreeMap<String, u64>> {
    let what = || format!("{flag} {}", path.display());
    let summary = read_summary(&mut open_input(flag, path)?)
        .with_context(what)?
        .ok_or_else(|| anyhow::anyhow!("no summary section").context(what()))?;
    let stats = summary
        .stats
        .ok_or_else(|| anyhow::anyhow!("no statistics record").context(what()))?;
    let mut counts = BTreeMap::new();
    for (id, channel) in &summary.channels {
        let n = stats.channel_message_counts.get(id).copied().unwrap_or(0);
        *counts.entry(channel.topic.clone()).or_insert(0) += n;
    }
    Ok(counts)
}

fn read_summary(file: &mut File) -> anyhow::Result<Option<mcap::Summary>> {
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default().with_record_length_limit(RECORD_LIMIT),
    );
    while let Some(event) = reader.next_event() {
        match event {
            Ok(SummaryReadEvent::ReadRequest(n)) => {
                let got = file.read(reader.insert(n))?;
                reader.notify_read(got);
            }
            Ok(SummaryReadEvent::SeekRequest(to)) => {
                reader.notify_seeked(file.seek(to)?);
            }
            // Not an MCAP file with a footer: tell it from a cut one by reading it through.
            Err(_) => return Ok(None),
        }
    }
    Ok(reader.finish())
}

/// What [`contents`] finds in a file.
pub fn contents(flag: &str, path: &Path) -> anyhow::Result<Contents> {
    let t = topics(flag, path)?;
    let (vn300, can) = (t.contains(raw::topics::VN300), t.contains(raw::topics::CAN));
    if vn300 || can {
        Ok(Contents::Captures { vn300, can })
    } else if t.contains(raw::topics::RECORD) {
        Ok(Contents::Record)
    } else {
        Err(trolley_bus::process::usage(anyhow::anyhow!(
            "{flag} {}: no raw inputs ({}, {} or {}): not written by trolley export or trolley record --mcap",
            path.display(),
            raw::topics::VN300,
            raw::topics::CAN,
            raw::topics::RECORD
        )))
    }
}

/// The messages of one topic, in file order. Chunk by chunk: where a chunk stops decompressing
/// or parsing (damaged), the rest of it is skipped, counted and reported on stderr, and reading
/// goes on with the next chunk; an error in the file's framing (a cut file, a damaged record length) ends the
/// messages there, with a warning naming the file.
pub struct TopicMessages {
    reader: LinearReader,
    file: BufReader<File>,
    topic: &'static str,
    /// Channel ids of `topic`.
    ids: BTreeSet<u16>,
    /// The topics of every channel seen so far.
    pub topics: BTreeSet<String>,
    /// Messages of the chunk being read.
    pending: std::collections::VecDeque<Vec<u8>>,
    label: String,
    done: bool,
    /// Damaged chunks skipped.
    pub damaged_chunks: u64,
}

impl TopicMessages {
    /// Opens `path` (the file of `flag`) for the messages of `topic`.
    pub fn open(flag: &str, path: &Path, topic: &'static str) -> anyhow::Result<Self> {
        let f = open_input(flag, path)?;
        Ok(TopicMessages {
            reader: LinearReader::new_with_options(
                LinearReaderOptions::default()
                    .with_emit_chunks(true)
                    .with_record_length_limit(RECORD_LIMIT),
            ),
            file: BufReader::with_capacity(1 << 16, f),
            topic,
            ids: BTreeSet::new(),
            topics: BTreeSet::new(),
            pending: Default::default(),
            label: format!("{flag} {}", path.display()),
            done: false,
            damaged_chunks: 0,
        })
    }

    fn stop(&mut self, why: impl std::fmt::Display) {
        eprintln!("{}: reading stopped at: {why}", self.label);
        self.done = true;
    }

    /// Takes one record: a channel of the topic, a message of it, or a chunk of them.
    fn take(&mut self, record: Record<'_>) {
        match record {
            Record::Channel(c) => {
                if c.topic == self.topic {
                    self.ids.insert(c.id);
                }
                self.topics.insert(c.topic);
            }
            Record::Message { header, data } if self.ids.contains(&header.channel_id) => {
                self.pending.push_back(data.into_owned());
            }
            Record::Chunk { header, data } => match chunk_content(&header, &data) {
                Ok(content) => {
                    for r in ChunkRecords(&content) {
                        match r {
                            Ok(r @ (Record::Channel(_) | Record::Message { .. })) => self.take(r),
                            Ok(_) => {}
                            Err(e) => return self.damaged(e),
                        }
                    }
                }
                Err(e) => self.damaged(e),
            },
            _ => {}
        }
    }

    /// Counts a damaged chunk (records before the damage are kept).
    fn damaged(&mut self, e: impl std::fmt::Display) {
        self.damaged_chunks += 1;
        eprintln!("{}: a damaged chunk skipped: {e}", self.label);
    }
}

/// The largest record (or uncompressed chunk) read, bytes: a damaged length field is an error,
/// not an allocation of exabytes. trolley writes 1 MiB chunks.
const RECORD_LIMIT: usize = 256 << 20;

/// A chunk's records, decompressed and checked against the chunk's CRC (when it has one)
/// before any is parsed.
fn chunk_content(h: &ChunkHeader, data: &[u8]) -> anyhow::Result<Vec<u8>> {
    let size = usize::try_from(h.uncompressed_size)
        .ok()
        .filter(|n| *n <= RECORD_LIMIT)
        .ok_or_else(|| anyhow::anyhow!("a chunk of {} bytes", h.uncompressed_size))?;
    let content = match h.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => zstd::bulk::decompress(data, size)?,
        "lz4" => {
            let mut out = Vec::with_capacity(size);
            lz4::Decoder::new(data)?
                .take(size as u64 + 1)
                .read_to_end(&mut out)?;
            out
        }
        other => anyhow::bail!("compression {other:?} not supported"),
    };
    anyhow::ensure!(
        content.len() == size,
        "{} bytes where the chunk says {size}",
        content.len()
    );
    if h.uncompressed_crc != 0 {
        let crc = crc32fast::hash(&content);
        anyhow::ensure!(
            crc == h.uncompressed_crc,
            "CRC {crc:08x}, the chunk says {:08x}",
            h.uncompressed_crc
        );
    }
    Ok(content)
}

/// The records of a chunk's content: opcode, u64 length, body; a length beyond the content is
/// an error (and the end).
struct ChunkRecords<'a>(&'a [u8]);

impl<'a> Iterator for ChunkRecords<'a> {
    type Item = mcap::McapResult<Record<'a>>;

    fn next(&mut self) -> Option<Self::Item> {
        let b = self.0;
        if b.is_empty() {
            return None;
        }
        let len = b
            .get(1..9)
            .map(|l| u64::from_le_bytes(l.try_into().expect("8 bytes")))
            .and_then(|l| usize::try_from(l).ok())
            .filter(|l| *l <= b.len() - 9.min(b.len()));
        let Some(len) = len else {
            self.0 = &[];
            return Some(Err(mcap::McapError::UnexpectedEoc));
        };
        let (op, body) = (b[0], &b[9..9 + len]);
        self.0 = &b[9 + len..];
        Some(mcap::parse_record(op, body))
    }
}

impl Iterator for TopicMessages {
    type Item = Vec<u8>;

    fn next(&mut self) -> Option<Vec<u8>> {
        loop {
            if let Some(m) = self.pending.pop_front() {
                return Some(m);
            }
            if self.done {
                return None;
            }
            match self.reader.next_event() {
                None => self.done = true,
                Some(Err(e)) => self.stop(e),
                Some(Ok(LinearReadEvent::ReadRequest(n))) => {
                    match self.file.read(self.reader.insert(n)) {
                        Ok(got) => self.reader.notify_read(got),
                        Err(e) => self.stop(e),
                    }
                }
                Some(Ok(LinearReadEvent::Record { opcode, data })) => {
                    match mcap::parse_record(opcode, data) {
                        Ok(r) => {
                            let r = r.into_owned();
                            self.take(r);
                        }
                        Err(e) => self.stop(e),
                    }
                }
            }
        }
    }
}

/// What a message that does not decode turns into: a line that no capture, candump or record
/// reader accepts, so it is skipped and counted like any bad line of the file it stands for.
const UNDECODABLE: &[u8] = b"!undecodable MCAP message\n";

/// Whether the VN-300 topic of `path` holds raw binary blocks (no receive times) rather than
/// capture lines: decided by its first message.
pub fn vn300_is_raw(flag: &str, path: &Path) -> anyhow::Result<bool> {
    let first = TopicMessages::open(flag, path, raw::topics::VN300)?.next();
    Ok(first
        .and_then(|d| serde_json::from_slice::<SerialChunk>(&d).ok())
        .is_some_and(|c| c.receive_time_us.is_none()))
}

/// The VN-300 capture (`trolley.SerialChunk` messages) of `path`, as the capture file's text.
pub fn vn300_text(flag: &str, path: &Path) -> anyhow::Result<impl Read + use<>> {
    topic_text(flag, path, raw::topics::VN300, |d| {
        serde_json::from_slice::<SerialChunk>(d)
            .ok()
            .and_then(|c| c.capture_line())
    })
}

/// The VN-300 raw binary file (`trolley.SerialChunk` blocks without receive times) of `path`:
/// its bytes. A message that does not decode is left out (raw bytes have no lines to count).
pub fn vn300_bytes(flag: &str, path: &Path) -> anyhow::Result<impl Read + use<>> {
    let messages = TopicMessages::open(flag, path, raw::topics::VN300)?;
    Ok(LinesRead {
        lines: messages.filter_map(|d| {
            serde_json::from_slice::<SerialChunk>(&d)
                .ok()
                .map(|c| c.data)
        }),
        line: Vec::new(),
        pos: 0,
    })
}

/// The candump log (`trolley.CanFrame` messages) of `path`, as the log's text.
pub fn can_text(flag: &str, path: &Path) -> anyhow::Result<impl Read + use<>> {
    topic_text(flag, path, raw::topics::CAN, |d| {
        serde_json::from_slice::<CanFrame>(d)
            .ok()
            .and_then(|f| f.candump_line())
    })
}

/// The record events of `path`, as a record file's text (`trolley_ingest::record`).
pub fn record_text(flag: &str, path: &Path) -> anyhow::Result<impl Read + use<>> {
    topic_text(flag, path, raw::topics::RECORD, |d| {
        std::str::from_utf8(d).ok().map(str::to_string)
    })
}

/// The messages of `topic`, one line each (`line_of` the message's line, without newline).
fn topic_text(
    flag: &str,
    path: &Path,
    topic: &'static str,
    line_of: fn(&[u8]) -> Option<String>,
) -> anyhow::Result<impl Read + use<>> {
    let messages = TopicMessages::open(flag, path, topic)?;
    Ok(LinesRead {
        lines: messages.map(move |data| match line_of(&data) {
            Some(mut l) if !l.contains('\n') => {
                l.push('\n');
                l.into_bytes()
            }
            _ => UNDECODABLE.to_vec(),
        }),
        line: Vec::new(),
        pos: 0,
    })
}

/// Lines as a byte stream.
struct LinesRead<I> {
    lines: I,
    line: Vec<u8>,
    pos: usize,
}

impl<I: Iterator<Item = Vec<u8>>> Read for LinesRead<I> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        while self.pos == self.line.len() {
            let Some(l) = self.lines.next() else {
                return Ok(0);
            };
            self.line = l;
            self.pos = 0;
        }
        let n = out.len().min(self.line.len() - self.pos);
        out[..n].copy_from_slice(&self.line[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}
