//! `ascii_vectors.tsv`: the 31 good lines are accepted with the right checksum kind, the 5
//! `BAD-*` lines are rejected (and their stated correct checksum is what we compute).

use trolley_vn300_proto::ascii::{AsciiError, Checksum, verify_line};
use trolley_vn300_proto::{FrameKind, Framer};

#[test]
fn every_ascii_vector() {
    let text = trolley_testdata::read_to_string("vn300/ascii_vectors.tsv");
    let (mut good, mut bad) = (0, 0);
    for row in text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        let cols: Vec<&str> = row.split('\t').collect();
        let (line, kind, correct) = (cols[0], cols[1], cols[2]);
        let result = verify_line(line.as_bytes());
        match kind {
            "xor8" => assert_eq!(result, Ok(Checksum::Xor8), "{line}"),
            "crc16" => assert_eq!(result, Ok(Checksum::Crc16), "{line}"),
            k if k.starts_with("BAD-") => match result {
                Err(AsciiError::Mismatch(expected, _)) => assert_eq!(expected, correct, "{line}"),
                other => panic!("{line}: must be rejected, got {other:?}"),
            },
            k => panic!("unknown kind {k}"),
        }
        // Through the framer too: a good line is delivered, a bad one only counted.
        let mut framer = Framer::new();
        let mut delivered = Vec::new();
        framer.push(format!("{line}\r\n").as_bytes(), |f| {
            assert_eq!(f.kind, FrameKind::Ascii);
            delivered.push(f.bytes.to_vec());
        });
        if kind.starts_with("BAD-") {
            assert!(delivered.is_empty(), "{line}");
            assert_eq!(framer.stats().ascii_bad_checksum, 1);
            bad += 1;
        } else {
            assert_eq!(delivered, vec![line.as_bytes().to_vec()]);
            good += 1;
        }
    }
    assert_eq!((good, bad), (31, 5));
}
