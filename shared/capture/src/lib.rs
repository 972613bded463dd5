//! Capture files share one line shape: `(<seconds>.<6 digits>) <interface> <payload>`.
//!
//! * [`candump`]: the SocketCAN `candump -L` log (`(1700000000.250000) can0 06E#00C8…`);
//! * [`serial`]: trolley's timestamped serial capture (`(1700000000.250000) vn300 FA14…`), one
//!   line per chunk as read from the port.
//!
//! Timestamps are kept as integer microseconds ([`Micros`]) so a file round-trips exactly.
//! Blank lines and lines starting with `#` are ignored by the readers.
//!
//! The readers stream (memory bounded for any file size, [`lines`]) and never give up on a bad
//! line: they skip it and count why ([`Skipped`]); a caller that wants `--strict` stops at the
//! first one.
//!
//! ```
//! use trolley_capture::{Fault, candump};
//!
//! let log = "(1700000000.250000) can0 06E#00C8\n\
//!            (1700000000.260000) can0 06E#zz\n\
//!            (1700000000.270000) can0 06E#00C9";
//! let mut reader = candump::Reader::new(log.as_bytes());
//! let frames: Vec<_> = reader.by_ref().filter_map(Result::ok).collect();
//! assert_eq!(frames.len(), 1); // line 2 is malformed, line 3 was cut before its end
//! assert_eq!(frames[0].1.frame.payload(), [0x00, 0xC8]);
//! assert_eq!(reader.skipped.count(Fault::Malformed), 1);
//! assert_eq!(reader.skipped.count(Fault::Truncated), 1);
//! assert_eq!(reader.skipped.first[0].line, 2);
//! ```

pub mod candump;
pub mod lines;
pub mod serial;

pub use lines::{CutLastLine, Fault, Line, LineError, LineReader, Skipped};
use std::fmt;

/// A capture timestamp: microseconds since the Unix epoch (CLOCK_REALTIME of the host).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Micros(pub i64);

impl Micros {
    /// Seconds as f64.
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-6
    }

    /// From nanoseconds, truncated to microseconds.
    pub fn from_nanos(ns: i128) -> Self {
        Micros((ns.div_euclid(1000)) as i64)
    }
}

impl fmt::Display for Micros {
    /// `seconds.micros` with exactly 6 decimals.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = self.0.div_euclid(1_000_000);
        let us = self.0.rem_euclid(1_000_000);
        write!(f, "{s}.{us:06}")
    }
}

fn err(reason: impl Into<String>) -> LineError {
    LineError {
        line: 0,
        fault: Fault::Malformed,
        reason: reason.into(),
    }
}

/// True for lines the readers skip (blank or `#` comments).
pub fn is_ignored(line: &str) -> bool {
    let t = line.trim();
    t.is_empty() || t.starts_with('#')
}

/// Splits `(<t>) <iface> <payload>` into its parts.
pub(crate) fn split_line(line: &str) -> Result<(Micros, &str, &str), LineError> {
    let line = line.trim_end_matches(['\r', '\n']);
    let rest = line
        .strip_prefix('(')
        .ok_or_else(|| err("expected '(' and a timestamp"))?;
    let close = rest
        .find(')')
        .ok_or_else(|| err("missing ')' after the timestamp"))?;
    let t = parse_timestamp(&rest[..close])?;
    let mut parts = rest[close + 1..].split_ascii_whitespace();
    let iface = parts.next().ok_or_else(|| err("missing interface name"))?;
    let payload = parts.next().ok_or_else(|| err("missing payload"))?;
    if parts.next().is_some() {
        return Err(err("unexpected text after the payload"));
    }
    Ok((t, iface, payload))
}

/// The latest stamp a capture may carry, µs: its nanoseconds still fit an `i64` (2262-04-11).
pub const MAX_STAMP_US: i64 = i64::MAX / 1000;

/// Parses `seconds.micros` (exactly 6 decimals, as candump writes; fewer are accepted), at most
/// [`MAX_STAMP_US`].
pub fn parse_timestamp(s: &str) -> Result<Micros, LineError> {
    let (sec, frac) = s.split_once('.').unwrap_or((s, ""));
    if sec.is_empty()
        || !sec.bytes().all(|b| b.is_ascii_digit())
        || frac.len() > 6
        || !frac.bytes().all(|b| b.is_ascii_digit())
    {
        return Err(err(format!("bad timestamp {s:?}")));
    }
    let secs: i64 = sec
        .parse()
        .map_err(|_| err(format!("bad timestamp {s:?}")))?;
    let mut us: i64 = if frac.is_empty() {
        0
    } else {
        frac.parse().map_err(|_| err("bad timestamp"))?
    };
    for _ in frac.len()..6 {
        us *= 10;
    }
    secs.checked_mul(1_000_000)
        .and_then(|v| v.checked_add(us))
        .filter(|&us| us <= MAX_STAMP_US)
        .map(Micros)
        .ok_or_else(|| err(format!("timestamp {s} out of range")))
}

/// Decodes hex digits (upper or lower case) into bytes.
pub fn decode_hex(s: &str, out: &mut Vec<u8>) -> Result<(), LineError> {
    if !s.len().is_multiple_of(2) {
        return Err(err("odd number of hex digits"));
    }
    let b = s.as_bytes();
    out.reserve(b.len() / 2);
    for pair in b.chunks_exact(2) {
        let hi =
            hex_val(pair[0]).ok_or_else(|| err(format!("bad hex digit {:?}", pair[0] as char)))?;
        let lo =
            hex_val(pair[1]).ok_or_else(|| err(format!("bad hex digit {:?}", pair[1] as char)))?;
        out.push(hi << 4 | lo);
    }
    Ok(())
}

fn hex_val(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

/// Appends bytes as upper-case hex.
pub fn encode_hex(bytes: &[u8], out: &mut String) {
    const D: &[u8; 16] = b"0123456789ABCDEF";
    out.reserve(bytes.len() * 2);
    for &b in bytes {
        out.push(D[(b >> 4) as usize] as char);
        out.push(D[(b & 15) as usize] as char);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_round_trip_exactly() {
        for s in ["1700000000.250000", "0.000001", "123.000000"] {
            assert_eq!(parse_timestamp(s).unwrap().to_string(), s);
        }
        assert_eq!(parse_timestamp("5.25").unwrap(), Micros(5_250_000));
        assert!(parse_timestamp("5.1234567").is_err());
        assert!(parse_timestamp("-5.0").is_err());
        // The last stamp whose nanoseconds fit an i64, and one past it.
        assert_eq!(
            parse_timestamp("9223372036.854775").unwrap(),
            Micros(MAX_STAMP_US)
        );
        assert!(parse_timestamp("9223372036.854776").is_err());
        assert!(parse_timestamp("x").is_err());
    }

    #[test]
    fn hex_both_cases() {
        let mut v = Vec::new();
        decode_hex("fA0b", &mut v).unwrap();
        assert_eq!(v, [0xFA, 0x0B]);
        let mut s = String::new();
        encode_hex(&v, &mut s);
        assert_eq!(s, "FA0B");
        assert!(decode_hex("F", &mut v).is_err());
        assert!(decode_hex("GG", &mut v).is_err());
    }
}
