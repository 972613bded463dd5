//! The VN-300 ASCII protocol on arbitrary lines, with and without a valid checksum: no panic in
//! checking or parsing; a line rebuilt from a parsed reply's body with either checksum parses
//! to the same reply; a built line always verifies.
#![no_main]
use libfuzzer_sys::fuzz_target;
use trolley_vn300_proto::ascii::{self, Checksum};

fuzz_target!(|data: &[u8]| {
    for line in data.split(|&b| b == b'\n') {
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        let _ = ascii::verify_line(line);
        if let Ok(reply) = ascii::parse_reply(line) {
            let _ = format!("{reply:?}");
        }
        // The same body under both checksums the sensor speaks: the checks pass and the reply
        // does not depend on which one carried it.
        let Some(body) = line.strip_prefix(b"$") else { continue };
        let body = body.split(|&b| b == b'*').next().unwrap_or_default();
        let Ok(body) = std::str::from_utf8(body) else { continue };
        let xor = ascii::build(body, Checksum::Xor8);
        let crc = ascii::build(body, Checksum::Crc16);
        if !body.starts_with("VN") {
            continue;
        }
        let (xor, crc) = (unterminated(&xor), unterminated(&crc));
        assert_eq!(ascii::verify_line(xor), Ok(Checksum::Xor8), "{xor:?} verifies");
        assert_eq!(ascii::verify_line(crc), Ok(Checksum::Crc16), "{crc:?} verifies");
        let a = ascii::parse_reply(xor);
        let b = ascii::parse_reply(crc);
        assert_eq!(a, b, "the reply does not depend on the checksum");
    }
});

/// A built line without its `\r\n`, as the framer delivers it.
fn unterminated(line: &str) -> &[u8] {
    line.strip_suffix("\r\n").expect("built lines end in CRLF").as_bytes()
}
