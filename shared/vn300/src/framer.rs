//! Incremental framing of the VN-300 byte stream: binary packets, 0xFB split packets, ASCII.
//!
//! Feed chunks of any size with [`Framer::push`]; complete frames are handed to a callback as
//! borrowed slices (no allocation per packet). Every candidate is validated (CRC or checksum)
//! before it is trusted; on failure the framer advances one byte and rescans, so a false sync
//! byte or a truncated packet never swallows the good packet that follows.

use crate::ascii;
use crate::crc::crc16;
use crate::packet::{Parse, SYNC, parse_header, payload_len};

/// Longest binary packet accepted. RawMeas alone is up to 12 + 28·255 bytes per receiver.
pub const MAX_PACKET_LEN: usize = 16 * 1024;
/// Longest ASCII line accepted (the SDK's 320).
const MAX_ASCII_LEN: usize = 320;
/// Sync byte of a split-packet fragment.
const SPLIT_SYNC: u8 = 0xFB;

/// What a frame is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameKind {
    /// A binary packet with a valid CRC (decode it with `PacketView::parse`).
    Binary,
    /// An ASCII line `$VN…*cs` with a valid (or absent) checksum, without `\r\n`.
    Ascii,
}

/// One frame found in the stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// Binary or ASCII.
    pub kind: FrameKind,
    /// Byte offset of the frame's first byte in the whole stream.
    pub offset: u64,
    /// The frame's bytes (a binary packet from sync byte to CRC; an ASCII line without `\r\n`).
    pub bytes: &'a [u8],
}

impl<'a> Frame<'a> {
    /// The binary packet of this frame, ready to walk or decode (already validated by the
    /// framer: no second CRC pass). `None` for ASCII frames.
    pub fn packet(&self) -> Option<crate::PacketView<'a>> {
        match self.kind {
            FrameKind::Binary => crate::PacketView::trusted(self.bytes),
            FrameKind::Ascii => None,
        }
    }
}

/// Counters of the framer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct FramerStats {
    /// Bytes fed.
    pub bytes: u64,
    /// Binary packets with a valid CRC.
    pub packets: u64,
    /// Candidates that were complete but failed the CRC.
    pub crc_failures: u64,
    /// Candidates refused for their header (unknown group or field, too long).
    pub bad_headers: u64,
    /// Bytes not part of any valid frame.
    pub bytes_skipped: u64,
    /// Valid ASCII lines.
    pub ascii_lines: u64,
    /// ASCII lines with a wrong checksum.
    pub ascii_bad_checksum: u64,
    /// 0xFB split-packet fragments skipped.
    pub split_packets: u64,
}

/// The incremental framer.
#[derive(Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
    /// Stream offset of `buf[0]`.
    base: u64,
    /// The buffer length below which scanning again cannot decide the candidate at `buf[0]`
    /// (a packet whose length is known and not all here): pushes shorter than that only append,
    /// so a packet arriving a byte at a time costs linear, not quadratic, time.
    need: usize,
    stats: FramerStats,
}

enum Step {
    /// A frame of this kind and length at the scan position.
    Frame(FrameKind, usize),
    /// Skip this many bytes, which are valid but not delivered (split packets).
    SkipValid(usize),
    /// Not a frame here: skip one byte, counting why.
    Reject(Why),
    /// Cannot decide until the candidate has this many bytes (at least one more than now).
    NeedMore(usize),
}

/// Why a candidate at the scan position was rejected; each but `NoFrame` has a counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Why {
    /// Not the start of any frame (a sync byte inside data, a truncated tail at end of input).
    NoFrame,
    /// A binary or split-packet header that cannot be valid.
    BadHeader,
    /// A complete binary or split packet whose CRC does not check.
    BadCrc,
    /// A complete `$VN…` line whose checksum does not check.
    BadAsciiChecksum,
}

impl Framer {
    /// A new framer at stream offset 0.
    pub fn new() -> Self {
        Framer::default()
    }

    /// The counters so far.
    pub fn stats(&self) -> FramerStats {
        self.stats
    }

    /// Bytes buffered, waiting for the rest of a candidate frame.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }

    /// Feeds a chunk; calls `on_frame` for each complete, valid frame in stream order.
    pub fn push(&mut self, data: &[u8], on_frame: impl FnMut(Frame<'_>)) {
        self.stats.bytes += data.len() as u64;
        self.buf.extend_from_slice(data);
        if self.buf.len() >= self.need {
            self.scan(false, on_frame);
        }
    }

    /// Gives up on the incomplete candidate frame that is buffered: its first byte is skipped
    /// and the rest rescanned (so a valid frame inside it is still delivered). Call it at the
    /// end of a stream, and whenever the line has been idle for longer than a packet takes to
    /// arrive (a few ms at 460800 baud): a false sync byte then cannot hold back the frames
    /// behind it until its claimed length is reached.
    pub fn flush(&mut self, on_frame: impl FnMut(Frame<'_>)) {
        self.scan(true, on_frame);
    }

    /// Scans the buffer; with `at_end`, a candidate that needs more bytes is rejected instead
    /// of waited for.
    fn scan(&mut self, at_end: bool, mut on_frame: impl FnMut(Frame<'_>)) {
        let mut pos = 0usize;
        let mut need = 0usize;
        let buf = &self.buf[..];
        let stats = &mut self.stats;
        while pos < buf.len() {
            // Fast skip to the next byte that can start a frame.
            match buf[pos..]
                .iter()
                .position(|&b| b == SYNC || b == SPLIT_SYNC || b == b'$')
            {
                Some(0) => {}
                Some(n) => {
                    stats.bytes_skipped += n as u64;
                    pos += n;
                }
                None => {
                    stats.bytes_skipped += (buf.len() - pos) as u64;
                    pos = buf.len();
                    break;
                }
            }
            let step = match examine(&buf[pos..]) {
                Step::NeedMore(_) if at_end => Step::Reject(Why::NoFrame),
                s => s,
            };
            match step {
                Step::Frame(kind, len) => {
                    match kind {
                        FrameKind::Binary => stats.packets += 1,
                        FrameKind::Ascii => stats.ascii_lines += 1,
                    }
                    let body = match kind {
                        FrameKind::Binary => &buf[pos..pos + len],
                        FrameKind::Ascii => trim_line_end(&buf[pos..pos + len]),
                    };
                    on_frame(Frame {
                        kind,
                        offset: self.base + pos as u64,
                        bytes: body,
                    });
                    pos += len;
                }
                Step::SkipValid(len) => {
                    stats.split_packets += 1;
                    pos += len;
                }
                Step::Reject(why) => {
                    match why {
                        Why::NoFrame => {}
                        Why::BadHeader => stats.bad_headers += 1,
                        Why::BadCrc => stats.crc_failures += 1,
                        Why::BadAsciiChecksum => stats.ascii_bad_checksum += 1,
                    }
                    stats.bytes_skipped += 1;
                    pos += 1;
                }
                Step::NeedMore(n) => {
                    need = n;
                    break;
                }
            }
        }
        self.buf.drain(..pos);
        self.base += pos as u64;
        self.need = need;
    }
}

fn trim_line_end(line: &[u8]) -> &[u8] {
    let mut end = line.len();
    while end > 0 && matches!(line[end - 1], b'\r' | b'\n') {
        end -= 1;
    }
    &line[..end]
}

/// Looks at a candidate starting at `b[0]` (0xFA, 0xFB or '$').
fn examine(b: &[u8]) -> Step {
    match b[0] {
        SYNC => examine_binary(b),
        SPLIT_SYNC => examine_split(b),
        _ => examine_ascii(b),
    }
}

fn examine_binary(b: &[u8]) -> Step {
    let header = match parse_header(b) {
        Parse::Done(h) => h,
        Parse::NeedMore => return Step::NeedMore(b.len() + 1),
        Parse::Invalid(_) => {
            return Step::Reject(Why::BadHeader);
        }
    };
    let payload = match payload_len(&header, &b[header.len..]) {
        Parse::Done(n) => n,
        Parse::NeedMore => return Step::NeedMore(b.len() + 1),
        Parse::Invalid(_) => {
            return Step::Reject(Why::BadHeader);
        }
    };
    let total = header.len + payload + 2;
    if total > MAX_PACKET_LEN {
        return Step::Reject(Why::BadHeader);
    }
    if b.len() < total {
        return Step::NeedMore(total);
    }
    if crc16(&b[1..total]) == 0 {
        Step::Frame(FrameKind::Binary, total)
    } else {
        Step::Reject(Why::BadCrc)
    }
}

fn examine_split(b: &[u8]) -> Step {
    // sync, messageType, messageId, packetCount, payloadLength (u16 LE), payload, CRC (BE)
    if b.len() < 6 {
        return Step::NeedMore(6);
    }
    let message_type = b[1];
    let count = b[3];
    let (total_frags, index) = (count >> 4, count & 0x0F);
    if message_type != 0 || total_frags == 0 || index == 0 || index > total_frags {
        return Step::Reject(Why::BadHeader);
    }
    let len = 6 + u16::from_le_bytes([b[4], b[5]]) as usize + 2;
    if len > MAX_PACKET_LEN {
        return Step::Reject(Why::BadHeader);
    }
    if b.len() < len {
        return Step::NeedMore(len);
    }
    if crc16(&b[1..len]) == 0 {
        Step::SkipValid(len)
    } else {
        Step::Reject(Why::BadCrc)
    }
}

fn examine_ascii(b: &[u8]) -> Step {
    // `$VN` + printable characters + `\r\n` (a lone `\n` is accepted too).
    for (i, &c) in b.iter().enumerate().take(MAX_ASCII_LEN + 2) {
        let ok_prefix = match i {
            1 => c == b'V',
            2 => c == b'N',
            _ => true,
        };
        if !ok_prefix {
            return Step::Reject(Why::NoFrame);
        }
        if c == b'\n' {
            let line = trim_line_end(&b[..i + 1]);
            return if ascii::verify_line(line).is_ok() {
                Step::Frame(FrameKind::Ascii, i + 1)
            } else {
                Step::Reject(Why::BadAsciiChecksum)
            };
        }
        if i > 0 && c != b'\r' && !(0x20..=0x7E).contains(&c) {
            return Step::Reject(Why::NoFrame);
        }
        if i > 0 && c == b'$' {
            return Step::Reject(Why::NoFrame);
        }
    }
    if b.len() > MAX_ASCII_LEN + 1 {
        Step::Reject(Why::NoFrame)
    } else {
        Step::NeedMore(b.len() + 1)
    }
}
