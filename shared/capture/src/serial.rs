//! The timestamped serial capture: `(1700000000.250000) vn300 FA140E00…`, one line per chunk as
//! read from the port; the timestamp is the host receive time of the chunk's last byte. Every
//! reader also accepts a plain binary file of raw bytes (no timestamps): [`Reader::open`] tells
//! the two apart by the content of the file's head as a whole ([`detect`]), or takes the
//! format it is told.

use crate::{
    CutLastLine, Fault, LineError, LineReader, Micros, Skipped, decode_hex, encode_hex, is_ignored,
    split_line,
};
use std::io::{BufRead, BufReader, Read};

/// One chunk of a serial capture.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Chunk {
    /// Host receive time of the chunk's last byte (None for raw binary input).
    pub t: Option<Micros>,
    /// The bytes.
    pub bytes: Vec<u8>,
}

/// Formats one capture line (without newline).
pub fn format_line(t: Micros, iface: &str, bytes: &[u8]) -> String {
    let mut s = format!("({t}) {iface} ");
    encode_hex(bytes, &mut s);
    s
}

/// Parses one capture line.
pub fn parse_line(line: &str) -> Result<(Micros, String, Vec<u8>), LineError> {
    let (t, iface, hex) = split_line(line)?;
    let mut bytes = Vec::new();
    decode_hex(hex, &mut bytes)?;
    Ok((t, iface.to_string(), bytes))
}

/// What a VN-300 input file is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Format {
    /// Decide from the content ([`detect`]).
    #[default]
    Auto,
    /// The timestamped capture.
    Capture,
    /// Raw bytes as they came from the port.
    Raw,
}

impl Format {
    /// The format of its name (`auto`, `capture`, `raw`).
    pub fn parse(name: &str) -> Option<Format> {
        match name {
            "auto" => Some(Format::Auto),
            "capture" => Some(Format::Capture),
            "raw" => Some(Format::Raw),
            _ => None,
        }
    }
}

/// How much of a file's head [`detect`] looks at, bytes.
pub const DETECT_BYTES: usize = 64 * 1024;

/// The format of a file from its head (up to [`DETECT_BYTES`]): a capture when at least half of
/// the (first 200) meaningful lines parse as capture lines — so one bad first line, CR line
/// ends or a comment do not turn a capture into "raw binary" — raw binary otherwise. An empty
/// head is an (empty) capture.
pub fn detect(head: &[u8]) -> Format {
    let mut lines = LineReader::new(head);
    let (mut good, mut bad) = (0usize, 0usize);
    while let Some(l) = lines.next_line() {
        if good + bad >= 200 || (!l.terminated && head.len() >= DETECT_BYTES) {
            break; // enough, or a line cut by the end of the sample
        }
        match l.text {
            Ok(t) if is_ignored(t) => {}
            Ok(t) if parse_line(t).is_ok() => good += 1,
            _ => bad += 1,
        }
    }
    if good >= bad && (good > 0 || head.iter().all(|b| b.is_ascii())) {
        Format::Capture
    } else {
        Format::Raw
    }
}

/// The chunks of a VN-300 input as a stream: a capture's lines, or a raw file's bytes in blocks.
/// Bad capture lines are yielded as errors with their numbers and counted in
/// [`Reader::skipped`]; a last line cut short is [`Fault::Truncated`].
pub struct Reader<R> {
    inner: Inner<R>,
    /// The format read.
    pub format: Format,
    /// The capture lines that could not be read, by fault.
    pub skipped: Skipped,
    /// Chunks read.
    pub chunks: u64,
}

enum Inner<R> {
    Capture(LineReader<R>),
    Raw(R, Option<std::io::Error>),
}

/// Bytes per chunk of a raw binary file.
const RAW_BLOCK: usize = 64 * 1024;

impl<R: Read> Reader<BufReader<std::io::Chain<std::io::Cursor<Vec<u8>>, R>>> {
    /// Reads `inner` in `format` (`Auto`: detected from its first [`DETECT_BYTES`]).
    pub fn open(mut inner: R, format: Format) -> std::io::Result<Self> {
        let mut head = Vec::with_capacity(DETECT_BYTES);
        (&mut inner)
            .take(DETECT_BYTES as u64)
            .read_to_end(&mut head)?;
        let format = match format {
            Format::Auto => detect(&head),
            f => f,
        };
        let stream = BufReader::with_capacity(RAW_BLOCK, std::io::Cursor::new(head).chain(inner));
        Ok(Reader::with_format(stream, format))
    }
}

impl<R: BufRead> Reader<R> {
    /// Reads `inner`, known to be in `format` (`Auto` counts as a capture).
    pub fn with_format(inner: R, format: Format) -> Self {
        let (inner, format) = match format {
            Format::Raw => (Inner::Raw(inner, None), Format::Raw),
            _ => (Inner::Capture(LineReader::new(inner)), Format::Capture),
        };
        Reader {
            inner,
            format,
            skipped: Skipped::default(),
            chunks: 0,
        }
    }

    /// A read error that ended the stream early.
    pub fn take_io_error(&mut self) -> Option<std::io::Error> {
        match &mut self.inner {
            Inner::Capture(l) => l.take_io_error(),
            Inner::Raw(_, e) => e.take(),
        }
    }
}

impl<R: BufRead> Iterator for Reader<R> {
    type Item = Result<(usize, Chunk), LineError>;

    fn next(&mut self) -> Option<Self::Item> {
        let lines = match &mut self.inner {
            Inner::Raw(r, io_error) => {
                let mut bytes = vec![0u8; RAW_BLOCK];
                let mut n = 0;
                while n < RAW_BLOCK {
                    match r.read(&mut bytes[n..]) {
                        Ok(0) => break,
                        Ok(k) => n += k,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                        Err(e) => {
                            *io_error = Some(e);
                            break;
                        }
                    }
                }
                if n == 0 {
                    return None;
                }
                bytes.truncate(n);
                self.chunks += 1;
                return Some(Ok((0, Chunk { t: None, bytes })));
            }
            Inner::Capture(lines) => lines,
        };
        let r = lines.next_parsed(CutLastLine::Parse, &mut self.skipped, parse_line)?;
        self.chunks += u64::from(r.is_ok());
        Some(r.map(|(n, (t, _, bytes))| (n, Chunk { t: Some(t), bytes })))
    }
}

/// True when `data` looks like a text capture ([`detect`]), false for raw binary.
pub fn is_text_capture(data: &[u8]) -> bool {
    detect(&data[..data.len().min(DETECT_BYTES)]) == Format::Capture
}

/// Reads a whole serial input (a capture or raw binary, detected), refusing the first bad line.
pub fn read_all(data: &[u8]) -> Result<Vec<Chunk>, LineError> {
    let reader = Reader::open(data, Format::Auto).map_err(|e| LineError {
        line: 0,
        fault: Fault::NotText,
        reason: e.to_string(),
    })?;
    if reader.format == Format::Raw {
        return Ok(vec![Chunk {
            t: None,
            bytes: data.to_vec(),
        }]);
    }
    reader.map(|r| r.map(|(_, c)| c)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_round_trip() {
        let l = format_line(Micros(1_700_000_000_250_000), "vn300", &[0xFA, 0x14, 0x0E]);
        assert_eq!(l, "(1700000000.250000) vn300 FA140E");
        assert_eq!(
            parse_line(&l).unwrap(),
            (
                Micros(1_700_000_000_250_000),
                "vn300".into(),
                vec![0xFA, 0x14, 0x0E]
            )
        );
        assert_eq!(
            parse_line("(1.000000) vn300 fa0e").unwrap().2,
            vec![0xFA, 0x0E]
        );
    }

    #[test]
    fn detects_text_and_raw() {
        let text = b"# comment\n(1.000000) vn300 FA00\n(1.000100) vn300 0000\n";
        assert!(is_text_capture(text));
        let chunks = read_all(text).unwrap();
        assert_eq!(chunks.len(), 2);
        assert_eq!(chunks[1].t, Some(Micros(1_000_100)));
        let raw = [0xFAu8, 0x01, 0x09, 0x00];
        assert!(!is_text_capture(&raw));
        assert_eq!(
            read_all(&raw).unwrap(),
            vec![Chunk {
                t: None,
                bytes: raw.to_vec()
            }]
        );
    }

    #[test]
    fn a_bad_or_cr_terminated_first_line_does_not_make_a_capture_raw() {
        let bad_first = b"(1.000000) vn300 F\n(1.000100) vn300 FA00\n(1.000200) vn300 0000\n";
        assert_eq!(detect(bad_first), Format::Capture);
        let cr = b"(1.000000) vn300 FA00\r(1.000100) vn300 0000\r";
        assert_eq!(detect(cr), Format::Capture);
        let mut r = Reader::open(&cr[..], Format::Auto).unwrap();
        assert_eq!(r.by_ref().filter_map(Result::ok).count(), 2);
        let mut r = Reader::open(&bad_first[..], Format::Auto).unwrap();
        let good = r.by_ref().filter(Result::is_ok).count();
        assert_eq!((good, r.skipped.count(Fault::Malformed)), (2, 1));
    }

    #[test]
    fn raw_files_stream_in_blocks_whatever_their_size() {
        let data: Vec<u8> = (0..200_000u32).map(|i| (i * 7 + 0xFA) as u8).collect();
        let r = Reader::open(&data[..], Format::Auto).unwrap();
        assert_eq!(r.format, Format::Raw);
        let chunks: Vec<Chunk> = r.map(|c| c.unwrap().1).collect();
        assert!(
            chunks
                .iter()
                .all(|c| c.t.is_none() && c.bytes.len() <= RAW_BLOCK)
        );
        assert_eq!(chunks.concat_bytes(), data);
    }

    trait Concat {
        fn concat_bytes(&self) -> Vec<u8>;
    }
    impl Concat for Vec<Chunk> {
        fn concat_bytes(&self) -> Vec<u8> {
            self.iter().flat_map(|c| c.bytes.clone()).collect()
        }
    }

    #[test]
    fn errors_name_the_line() {
        let e = read_all(b"(1.000000) vn300 FA00\n(2.000000) vn300 XYZ\n(3.000000) vn300 FA00\n")
            .unwrap_err();
        assert_eq!(e.line, 2);
    }
}
