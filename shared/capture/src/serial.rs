//! The timestamped serial capture: `(1700000000.250000) vn300 FA140E00…`, one line per chunk as
//! read from the port; the timestamp is the host receive time of the chunk's last byte. Every
//! reader also accepts a plain binary file of raw bytes (no timestamps).

use crate::{LineError, Micros, decode_hex, encode_hex, is_ignored, split_line};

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

/// True when `data` looks like a text capture (its first meaningful line parses), false for
/// raw binary.
pub fn is_text_capture(data: &[u8]) -> bool {
    let head = &data[..data.len().min(4096)];
    let Ok(text) =
        std::str::from_utf8(head).or_else(|e| std::str::from_utf8(&head[..e.valid_up_to()]))
    else {
        return false;
    };
    text.lines()
        .find(|l| !is_ignored(l))
        .is_some_and(|l| parse_line(l).is_ok())
}

/// Reads a whole serial input: a text capture (chunks with timestamps) or raw binary (one chunk,
/// no timestamp). Line errors name the line.
pub fn read_all(data: &[u8]) -> Result<Vec<Chunk>, LineError> {
    if !is_text_capture(data) {
        return Ok(vec![Chunk {
            t: None,
            bytes: data.to_vec(),
        }]);
    }
    let text = std::str::from_utf8(data).map_err(|e| LineError {
        line: 0,
        reason: format!("not UTF-8: {e}"),
    })?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if is_ignored(line) {
            continue;
        }
        let (t, _, bytes) = parse_line(line).map_err(|e| LineError { line: i + 1, ..e })?;
        out.push(Chunk { t: Some(t), bytes });
    }
    Ok(out)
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
    fn errors_name_the_line() {
        let e = read_all(b"(1.000000) vn300 FA00\n(2.000000) vn300 XYZ\n").unwrap_err();
        assert_eq!(e.line, 2);
    }
}
