//! The `candump -L` log: `(1700000000.250000) can0 06E#00C8000000C80000`.
//!
//! 3 hex digits = standard id, 8 = extended; `#` then 0–8 data bytes in hex, or `R` (optionally
//! followed by a length digit) for a remote frame. An 8-digit id with bit 29 (0x20000000) set is
//! an error frame, as candump prints them.

use crate::{
    CutLastLine, Fault, LineError, LineReader, Micros, Skipped, decode_hex, encode_hex, err,
    split_line,
};
use std::io::BufRead;

/// CAN_EFF_FLAG: extended frame format.
pub const EFF_FLAG: u32 = 0x8000_0000;
/// CAN_RTR_FLAG: remote transmission request.
pub const RTR_FLAG: u32 = 0x4000_0000;
/// CAN_ERR_FLAG: error frame.
pub const ERR_FLAG: u32 = 0x2000_0000;

/// A classic CAN frame as in SocketCAN's `struct can_frame`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CanFrame {
    /// The 11- or 29-bit identifier (without flags); for error frames the error class bits.
    pub id: u32,
    /// Extended (29-bit) identifier.
    pub extended: bool,
    /// Remote frame.
    pub remote: bool,
    /// Error frame (id holds the error class, data the details).
    pub error: bool,
    /// Data length, 0–8.
    pub len: u8,
    /// Data bytes (only the first `len` are meaningful).
    pub data: [u8; 8],
}

impl CanFrame {
    /// A standard data frame.
    pub fn new(id: u32, data: &[u8]) -> Self {
        let mut f = CanFrame {
            id: id & 0x7FF,
            len: data.len().min(8) as u8,
            ..Default::default()
        };
        f.data[..f.len as usize].copy_from_slice(&data[..f.len as usize]);
        f
    }

    /// The data bytes.
    pub fn payload(&self) -> &[u8] {
        &self.data[..self.len as usize]
    }

    /// `can_id` with the SocketCAN flag bits.
    pub fn raw_id(&self) -> u32 {
        let mut id = self.id;
        if self.extended {
            id |= EFF_FLAG;
        }
        if self.remote {
            id |= RTR_FLAG;
        }
        if self.error {
            id |= ERR_FLAG;
        }
        id
    }

    /// From SocketCAN's `can_id` (with flags), length and data.
    pub fn from_raw(can_id: u32, len: u8, data: [u8; 8]) -> Self {
        let error = can_id & ERR_FLAG != 0;
        let extended = can_id & EFF_FLAG != 0;
        let id = if error || extended {
            can_id & 0x1FFF_FFFF
        } else {
            can_id & 0x7FF
        };
        CanFrame {
            id,
            extended,
            remote: can_id & RTR_FLAG != 0,
            error,
            len: len.min(8),
            data,
        }
    }

    /// The 16-byte SocketCAN `struct can_frame` (can_id u32 native-endian, len, 3 pad, 8 data).
    pub fn to_bytes(&self) -> [u8; 16] {
        let mut b = [0u8; 16];
        b[..4].copy_from_slice(&self.raw_id().to_ne_bytes());
        b[4] = self.len;
        b[8..16].copy_from_slice(&self.data);
        b
    }

    /// Parses a 16-byte `struct can_frame`; `None` when it is not 16 bytes.
    pub fn from_bytes(b: &[u8]) -> Option<Self> {
        if b.len() != 16 {
            return None;
        }
        let id = u32::from_ne_bytes(b[..4].try_into().ok()?);
        let mut data = [0u8; 8];
        data.copy_from_slice(&b[8..16]);
        Some(CanFrame::from_raw(id, b[4], data))
    }
}

/// One line of a candump log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record {
    /// Host receive time.
    pub t: Micros,
    /// Interface name (`can0`).
    pub iface: String,
    /// The frame.
    pub frame: CanFrame,
}

/// Formats `(t) iface ID#DATA` (without newline).
pub fn format_line(t: Micros, iface: &str, f: &CanFrame) -> String {
    let mut s = if f.extended || f.error {
        let id = if f.error { f.id | ERR_FLAG } else { f.id };
        format!("({t}) {iface} {id:08X}#")
    } else {
        format!("({t}) {iface} {:03X}#", f.id)
    };
    if f.remote {
        s.push('R');
        if f.len > 0 {
            s.push_str(&f.len.to_string());
        }
    } else {
        encode_hex(f.payload(), &mut s);
    }
    s
}

/// Parses one candump line.
pub fn parse_line(line: &str) -> Result<Record, LineError> {
    let (t, iface, payload) = split_line(line)?;
    let (id_hex, data_hex) = payload
        .split_once('#')
        .ok_or_else(|| err("missing '#' between id and data"))?;
    if data_hex.starts_with('#') {
        return Err(LineError {
            fault: Fault::CanFd,
            ..err("a CAN FD frame (`##`): only classic CAN frames are read")
        });
    }
    let id = u32::from_str_radix(id_hex, 16).map_err(|_| err(format!("bad CAN id {id_hex:?}")))?;
    let mut frame = match id_hex.len() {
        3 if id <= 0x7FF => CanFrame {
            id,
            ..Default::default()
        },
        8 if id & ERR_FLAG != 0 => CanFrame {
            id: id & 0x1FFF_FFFF,
            error: true,
            ..Default::default()
        },
        8 if id <= 0x1FFF_FFFF => CanFrame {
            id,
            extended: true,
            ..Default::default()
        },
        _ => return Err(err(format!("bad CAN id {id_hex:?} (3 or 8 hex digits)"))),
    };
    if let Some(rest) = data_hex.strip_prefix('R') {
        frame.remote = true;
        frame.len = if rest.is_empty() {
            0
        } else {
            rest.parse().map_err(|_| err("bad remote length"))?
        };
        if frame.len > 8 {
            return Err(err("remote length above 8"));
        }
    } else {
        let mut bytes = Vec::with_capacity(8);
        decode_hex(data_hex, &mut bytes)?;
        if bytes.len() > 8 {
            return Err(err("more than 8 data bytes"));
        }
        frame.len = bytes.len() as u8;
        frame.data[..bytes.len()].copy_from_slice(&bytes);
    }
    Ok(Record {
        t,
        iface: iface.to_string(),
        frame,
    })
}

/// The records of a `candump -L` log as a stream. Bad lines are yielded as errors (with their
/// number) and counted in [`Reader::skipped`]; blank and `#` lines are skipped silently; a last
/// line without its line end is [`Fault::Truncated`] and skipped, even when what is left of it
/// parses (it may have lost data bytes).
#[derive(Debug)]
pub struct Reader<R> {
    lines: LineReader<R>,
    /// The lines that could not be read, by fault.
    pub skipped: Skipped,
    /// Records read.
    pub records: u64,
}

impl<R: BufRead> Reader<R> {
    /// Records of `inner`.
    pub fn new(inner: R) -> Self {
        Reader {
            lines: LineReader::new(inner),
            skipped: Skipped::default(),
            records: 0,
        }
    }

    /// A read error that ended the stream early.
    pub fn take_io_error(&mut self) -> Option<std::io::Error> {
        self.lines.take_io_error()
    }
}

impl<R: BufRead> Iterator for Reader<R> {
    type Item = Result<(usize, Record), LineError>;

    fn next(&mut self) -> Option<Self::Item> {
        // `candump -L` ends every line: one without an end was cut, and may still parse as a
        // frame with fewer data bytes than were sent.
        let r = self
            .lines
            .next_parsed(CutLastLine::Skip, &mut self.skipped, parse_line)?;
        self.records += u64::from(r.is_ok());
        Some(r)
    }
}

/// Parses a whole log, refusing the first bad line; blank and `#` lines are skipped.
pub fn read_all(text: &str) -> Result<Vec<Record>, LineError> {
    Reader::new(text.as_bytes())
        .map(|r| r.map(|(_, rec)| rec))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standard_extended_remote_error_round_trip() {
        for l in [
            "(1700000000.250000) can0 06E#00C8000000C80000",
            "(1700000000.250001) can0 06E#",
            "(1.000000) vcan0 1ABCDEF0#0102",
            "(1.000000) can0 123#R",
            "(1.000000) can0 123#R4",
            "(1700000010.000000) can0 20000004#000C000000000000",
        ] {
            let r = parse_line(l).unwrap();
            assert_eq!(format_line(r.t, &r.iface, &r.frame), l);
        }
        let e = parse_line("(1.000000) can0 20000004#000C000000000000")
            .unwrap()
            .frame;
        assert!(e.error && e.id == 4);
    }

    #[test]
    fn lower_case_hex_is_read() {
        let r = parse_line("(1.000000) can0 06e#0a0b").unwrap();
        assert_eq!((r.frame.id, r.frame.payload()), (0x6E, &[0x0A, 0x0B][..]));
    }

    #[test]
    fn bad_lines_are_errors() {
        for l in [
            "can0 06E#00",
            "(1.0) can0 06E",
            "(1.0) can0 6E#00",
            "(1.0) can0 800#00",
            "(1.0) can0 06E#001122334455667788",
            "(1.0) can0 06E##00",
        ] {
            assert!(parse_line(l).is_err(), "{l}");
        }
        assert_eq!(
            read_all("\n# x\n(1.0) can0 06E#00\n(2.0) can0 zz#\n")
                .unwrap_err()
                .line,
            4
        );
    }

    #[test]
    fn the_reader_skips_and_counts_bad_lines_and_keeps_the_good_ones() {
        let log = "(1.0) can0 06E#00\r\n(2.0) can0 zz#\n(3.0) can0 123##0011\n\u{ff}\n(4.0) can0 06E#01\n(5.0) can0 06";
        let mut r = Reader::new(log.as_bytes());
        let good: Vec<usize> = r.by_ref().filter_map(Result::ok).map(|(n, _)| n).collect();
        assert_eq!(good, [1, 5]);
        assert_eq!(r.records, 2);
        assert_eq!(r.skipped.count(Fault::Malformed), 2, "{:?}", r.skipped);
        assert_eq!(r.skipped.count(Fault::CanFd), 1);
        assert_eq!(r.skipped.count(Fault::Truncated), 1);
        assert_eq!(r.skipped.first[0].line, 2);
    }

    #[test]
    fn a_last_line_without_its_end_is_skipped_even_when_it_parses() {
        // Cut after two of its eight data bytes: it would parse as a two-byte frame.
        let log = "(1.0) can0 06E#0011223344556677\n(2.0) can0 06E#0011";
        let mut r = Reader::new(log.as_bytes());
        let good: Vec<usize> = r.by_ref().filter_map(Result::ok).map(|(n, _)| n).collect();
        assert_eq!(good, [1]);
        assert_eq!(r.skipped.count(Fault::Truncated), 1);
        assert_eq!(r.skipped.first[0].line, 2);
        // A last line with its end (and an ignored line without one) is fine.
        let mut r = Reader::new("(1.0) can0 06E#00\n# end".as_bytes());
        assert_eq!(r.by_ref().filter(Result::is_ok).count(), 1);
        assert_eq!(r.skipped.total(), 0);
    }

    #[test]
    fn struct_can_frame_bytes_round_trip() {
        let f = CanFrame::new(0x6E, &[1, 2, 3]);
        assert_eq!(CanFrame::from_bytes(&f.to_bytes()), Some(f));
        let e = parse_line("(1.0) can0 20000004#000C000000000000")
            .unwrap()
            .frame;
        let back = CanFrame::from_bytes(&e.to_bytes()).unwrap();
        assert!(back.error);
        assert_eq!(back.id, 4);
        assert_eq!(CanFrame::from_bytes(&[0; 15]), None);
    }
}
