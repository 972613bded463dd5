//! Reading trolley's MCAP files back: the messages of one topic in file order, chunk by chunk —
//! each chunk decompressed and checked against its CRC before a record of it is parsed, a
//! damaged chunk skipped and reported, a record or chunk over [`RECORD_LIMIT`] an error rather
//! than an allocation — and the raw topics ([`crate::raw`]) as the text of the capture files
//! they came from, so that the captures' own readers replay them. Over any `Read` (no I/O of
//! its own); memory stays bounded by a chunk whatever the file's size.

use crate::raw::{CanFrame, SerialChunk};
use mcap::records::{ChunkHeader, Record};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::BTreeSet;
use std::io::{Read, Seek};

pub use crate::raw::topics;

/// The messages of one topic, in file order. Chunk by chunk: where a chunk stops decompressing
/// or parsing (damaged), the rest of it is skipped, counted and reported, and reading goes on
/// with the next chunk; an error in the file's framing (a cut file, a damaged record length)
/// ends the messages there, reported too.
pub struct TopicMessages<R> {
    reader: LinearReader,
    source: R,
    topic: &'static str,
    /// Channel ids of `topic`.
    ids: BTreeSet<u16>,
    /// The topics of every channel seen so far.
    pub topics: BTreeSet<String>,
    /// Messages of the chunk being read.
    pending: std::collections::VecDeque<Vec<u8>>,
    report: Box<dyn FnMut(&str)>,
    done: bool,
    /// Damaged chunks skipped.
    pub damaged_chunks: u64,
    /// Why reading stopped before the end of the file, if it did.
    pub stopped: Option<String>,
}

impl<R: Read> TopicMessages<R> {
    /// The messages of `topic` in `source` (an MCAP file's bytes); `report` is told of damage
    /// and of an early end, in words (`a damaged chunk skipped: …`, `reading stopped at: …`).
    pub fn new(source: R, topic: &'static str, report: impl FnMut(&str) + 'static) -> Self {
        TopicMessages {
            reader: LinearReader::new_with_options(
                LinearReaderOptions::default()
                    .with_emit_chunks(true)
                    .with_record_length_limit(RECORD_LIMIT),
            ),
            source,
            topic,
            ids: BTreeSet::new(),
            topics: BTreeSet::new(),
            pending: Default::default(),
            report: Box::new(report),
            done: false,
            damaged_chunks: 0,
            stopped: None,
        }
    }

    fn stop(&mut self, why: impl std::fmt::Display) {
        let why = format!("reading stopped at: {why}");
        (self.report)(&why);
        self.stopped = Some(why);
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
                        match r.and_then(|(op, body)| needed(op, body)) {
                            Ok(Some(r @ (Record::Channel(_) | Record::Message { .. }))) => {
                                self.take(r)
                            }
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
        (self.report)(&format!("a damaged chunk skipped: {e}"));
    }
}

/// The largest record (or uncompressed chunk) read, bytes: a damaged length field is an error,
/// not an allocation of exabytes. trolley writes 1 MiB chunks.
pub const RECORD_LIMIT: usize = 256 << 20;

/// A chunk's records, decompressed and checked against the chunk's CRC (when it has one)
/// before any is parsed.
fn chunk_content(h: &ChunkHeader, data: &[u8]) -> Result<Vec<u8>, String> {
    let size = usize::try_from(h.uncompressed_size)
        .ok()
        .filter(|n| *n <= RECORD_LIMIT)
        .ok_or_else(|| format!("a chunk of {} bytes", h.uncompressed_size))?;
    // Decompressed as a stream into a buffer that grows with what actually comes out (at most
    // one byte past the claim, to see a chunk longer than it says): reserving the claimed size
    // up front let a 4 KB chunk claiming 256 MiB cost 540 MB of memory and 1.5 s (the
    // `mcap_read` fuzz target's hour, 2026-12-18).
    let mut content = Vec::with_capacity(size.min(data.len().saturating_mul(4)));
    let limit = size as u64 + 1;
    match h.compression.as_str() {
        "" => content.extend_from_slice(data),
        "zstd" => {
            zstd::stream::read::Decoder::with_buffer(data)
                .and_then(|d| d.take(limit).read_to_end(&mut content))
                .map_err(|e| e.to_string())?;
        }
        "lz4" => {
            lz4::Decoder::new(data)
                .and_then(|d| d.take(limit).read_to_end(&mut content))
                .map_err(|e| e.to_string())?;
        }
        other => return Err(format!("compression {other:?} not supported")),
    }
    if content.len() != size {
        return Err(format!(
            "{} bytes where the chunk says {size}",
            content.len()
        ));
    }
    let crc = crc32fast::hash(&content);
    if h.uncompressed_crc != 0 && crc != h.uncompressed_crc {
        return Err(format!(
            "CRC {crc:08x}, the chunk says {:08x}",
            h.uncompressed_crc
        ));
    }
    Ok(content)
}

/// The records of a chunk's content: (opcode, body); a length beyond the content is an error
/// (and the end).
struct ChunkRecords<'a>(&'a [u8]);

impl<'a> Iterator for ChunkRecords<'a> {
    type Item = Result<(u8, &'a [u8]), String>;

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
            return Some(Err("a record runs past the end of its chunk".into()));
        };
        let (op, body) = (b[0], &b[9..9 + len]);
        self.0 = &b[9 + len..];
        Some(Ok((op, body)))
    }
}

/// The end of a length-prefixed (u32) field of `b` at `at`, when it fits in `b`.
fn field_end(b: &[u8], at: usize) -> Option<usize> {
    let len = u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?) as usize;
    let end = at.checked_add(4)?.checked_add(len)?;
    (end <= b.len()).then_some(end)
}

/// Whether every length field of a record the reader parses fits in its body: the mcap crate
/// reserves a string's claimed length before reading it, so a damaged length of 2.7 GB inside a
/// small record would be an allocation of 2.7 GB (found by the fuzz target).
fn lengths_fit(op: u8, b: &[u8]) -> bool {
    match op {
        mcap::records::op::CHANNEL => (|| {
            // id u16, schema id u16, topic, message encoding, metadata (u32 bytes of pairs).
            let after_encoding = field_end(b, field_end(b, 4)?)?;
            let map_end = field_end(b, after_encoding)?;
            let mut at = after_encoding + 4;
            while at < map_end {
                at = field_end(&b[..map_end], field_end(&b[..map_end], at)?)?;
            }
            Some(at == map_end)
        })()
        .unwrap_or(false),
        // start, end, uncompressed size, crc, compression, compressed size, records.
        mcap::records::op::CHUNK => field_end(b, 28).is_some_and(|end| end + 8 <= b.len()),
        // channel id, sequence, log time, publish time, data (the rest).
        mcap::records::op::MESSAGE => b.len() >= 22,
        _ => false,
    }
}

/// The record of `op` when the reader needs it (a channel, a message, a chunk), parsed once its
/// length fields are known to fit; `Ok(None)` for every other record (not parsed at all).
fn needed(op: u8, body: &[u8]) -> Result<Option<Record<'_>>, String> {
    use mcap::records::op;
    if !matches!(op, op::CHANNEL | op::MESSAGE | op::CHUNK) {
        return Ok(None);
    }
    if !lengths_fit(op, body) {
        return Err(format!(
            "a record (opcode {op:#04x}) with lengths beyond its end"
        ));
    }
    mcap::parse_record(op, body)
        .map(Some)
        .map_err(|e| e.to_string())
}

impl<R: Read> Iterator for TopicMessages<R> {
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
                    match self.source.read(self.reader.insert(n)) {
                        Ok(got) => self.reader.notify_read(got),
                        Err(e) => self.stop(e),
                    }
                }
                Some(Ok(LinearReadEvent::Record { opcode, data })) => match needed(opcode, data) {
                    Ok(Some(r)) => {
                        let r = r.into_owned();
                        self.take(r);
                    }
                    Ok(None) => {}
                    Err(e) => self.stop(e),
                },
            }
        }
    }
}

/// What a message that does not decode turns into: a line that no capture, candump or record
/// reader accepts, so it is skipped and counted like any bad line of the file it stands for.
const UNDECODABLE: &[u8] = b"!undecodable MCAP message\n";

/// Whether a VN-300 topic's first message is a raw binary block (no receive time) rather than
/// a capture line.
pub fn is_raw_block(first: &[u8]) -> bool {
    serde_json::from_slice::<SerialChunk>(first).is_ok_and(|c| c.receive_time_us.is_none())
}

/// The VN-300 capture (`trolley.SerialChunk` messages of [`topics::VN300`]) as the capture
/// file's text.
pub fn vn300_text<R: Read>(messages: TopicMessages<R>) -> impl Read {
    topic_text(messages, |d| {
        serde_json::from_slice::<SerialChunk>(d)
            .ok()
            .and_then(|c| c.capture_line())
    })
}

/// The VN-300 raw binary file (`trolley.SerialChunk` blocks without receive times): its bytes.
/// A message that does not decode is left out (raw bytes have no lines to count).
pub fn vn300_bytes<R: Read>(messages: TopicMessages<R>) -> impl Read {
    LinesRead {
        lines: messages.filter_map(|d| {
            serde_json::from_slice::<SerialChunk>(&d)
                .ok()
                .map(|c| c.data)
        }),
        line: Vec::new(),
        pos: 0,
    }
}

/// The candump log (`trolley.CanFrame` messages of [`topics::CAN`]) as the log's text.
pub fn can_text<R: Read>(messages: TopicMessages<R>) -> impl Read {
    topic_text(messages, |d| {
        serde_json::from_slice::<CanFrame>(d)
            .ok()
            .and_then(|f| f.candump_line())
    })
}

/// The record events ([`topics::RECORD`]) as a record file's text (`trolley_ingest::record`).
pub fn record_text<R: Read>(messages: TopicMessages<R>) -> impl Read {
    topic_text(messages, |d| {
        std::str::from_utf8(d).ok().map(str::to_string)
    })
}

/// The messages, one line each (`line_of` the message's line, without newline).
fn topic_text<R: Read>(
    messages: TopicMessages<R>,
    line_of: fn(&[u8]) -> Option<String>,
) -> impl Read {
    LinesRead {
        lines: messages.map(move |data| match line_of(&data) {
            Some(mut l) if !l.contains('\n') => {
                l.push('\n');
                l.into_bytes()
            }
            _ => UNDECODABLE.to_vec(),
        }),
        line: Vec::new(),
        pos: 0,
    }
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

/// The summary section of an MCAP file (`None` when it has none: cut, or not MCAP). Through the
/// mcap crate's own summary reader, which reserves whatever a length field claims: for files
/// this process wrote, not for untrusted ones ([`TopicMessages`] is the defensive reader).
pub fn read_summary<F: Read + Seek>(file: &mut F) -> std::io::Result<Option<mcap::Summary>> {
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

#[cfg(all(test, feature = "foxglove"))]
mod tests {
    use super::*;
    use crate::raw::RawChannels;
    use foxglove::{McapCompression, McapWriteOptions, McapWriter};
    use proptest::prelude::*;
    use std::io::Cursor;

    /// An MCAP file of `n` serial chunks and `n` CAN frames in small zstd chunks.
    fn file(n: i64) -> Vec<u8> {
        let ctx = foxglove::Context::new();
        let opts = McapWriteOptions::new()
            .compression(Some(McapCompression::Zstd))
            .chunk_size(Some(2048));
        let w = McapWriter::with_options(opts)
            .context(&ctx)
            .create(Cursor::new(Vec::new()))
            .unwrap();
        let mut raw = RawChannels::new(&ctx);
        for k in 0..n {
            raw.serial(&SerialChunk {
                receive_time_us: Some(1_700_000_000_000_000 + k * 1000),
                port: "vn300".into(),
                data: vec![0xFA, k as u8, 2, 3],
            });
            raw.can(&CanFrame {
                receive_time_us: 1_700_000_000_000_000 + k * 1000,
                interface: "can0".into(),
                id: 0x6A,
                extended: false,
                remote: false,
                error: false,
                data: vec![k as u8; 8],
            });
        }
        w.close().unwrap().into_inner()
    }

    fn read_all(bytes: &[u8], topic: &'static str) -> (Vec<Vec<u8>>, u64, Option<String>) {
        let mut m = TopicMessages::new(bytes, topic, |_| {});
        let got: Vec<Vec<u8>> = m.by_ref().collect();
        (got, m.damaged_chunks, m.stopped)
    }

    #[test]
    fn every_message_of_a_topic_comes_back_in_order() {
        let f = file(300);
        let (vn, damaged, stopped) = read_all(&f, topics::VN300);
        assert_eq!((vn.len(), damaged, stopped), (300, 0, None));
        let first: SerialChunk = serde_json::from_slice(&vn[0]).unwrap();
        assert_eq!(first.data, [0xFA, 0, 2, 3]);
        let mut text = String::new();
        can_text(TopicMessages::new(&f[..], topics::CAN, |_| {}))
            .read_to_string(&mut text)
            .unwrap();
        assert_eq!(text.lines().count(), 300);
        assert!(text.starts_with("(1700000000.000000) can0 06A#0000000000000000\n"));
        let summary = read_summary(&mut Cursor::new(&f)).unwrap().unwrap();
        assert_eq!(summary.channels.len(), 2);
    }

    #[test]
    fn a_damaged_chunk_is_skipped_and_the_rest_read() {
        let f = file(300);
        let mut bad = f.clone();
        let mid = bad.len() / 2;
        for b in &mut bad[mid..mid + 16] {
            *b ^= 0xFF;
        }
        let (vn, damaged, _) = read_all(&bad, topics::VN300);
        let (can, _, _) = read_all(&bad, topics::CAN);
        assert!(
            damaged >= 1 || vn.len() + can.len() == 600,
            "damage noticed"
        );
        assert!(
            vn.len() > 100 && can.len() > 100,
            "{} {}",
            vn.len(),
            can.len()
        );
    }

    #[test]
    fn a_cut_file_ends_with_its_reason() {
        let f = file(300);
        let (vn, _, stopped) = read_all(&f[..f.len() / 2], topics::VN300);
        assert!(!vn.is_empty() && vn.len() < 300);
        assert!(stopped.is_some());
        assert!(
            read_summary(&mut Cursor::new(&f[..f.len() / 2]))
                .unwrap()
                .is_none()
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Whatever the bytes, reading ends without a panic and without a huge allocation.
        #[test]
        fn damaged_files_never_panic(cuts in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..24), len in any::<prop::sample::Index>()) {
            let mut f = file(60);
            for (at, x) in cuts {
                let i = at.index(f.len());
                f[i] ^= x;
            }
            let keep = len.index(f.len() + 1);
            for topic in [topics::VN300, topics::CAN, topics::RECORD] {
                let _ = read_all(&f[..keep], topic);
            }
        }

        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
            let mut with_magic = b"\x89MCAP0\r\n".to_vec();
            with_magic.extend_from_slice(&bytes);
            let _ = read_all(&with_magic, topics::VN300);
            let _ = read_all(&bytes, topics::CAN);
        }
    }
}
