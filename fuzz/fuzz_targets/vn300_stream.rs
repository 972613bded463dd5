//! Framer + decoder + ASCII parser on arbitrary bytes, fed in chunks whose sizes come from the
//! input itself. Invariants: no panic; every delivered binary frame parses; byte counts add up.
#![no_main]
use libfuzzer_sys::fuzz_target;
use trolley_vn300_proto::{FrameKind, Framer, Packet, PacketView, ascii};

fuzz_target!(|data: &[u8]| {
    let Some((&split, rest)) = data.split_first() else { return };
    let chunk = 1 + split as usize;
    let mut framer = Framer::new();
    let mut delivered = 0u64;
    let mut on = |f: trolley_vn300_proto::Frame<'_>| {
        delivered += f.bytes.len() as u64;
        match f.kind {
            FrameKind::Binary => {
                let view = PacketView::parse(f.bytes).expect("framer delivers only valid packets");
                if let Ok(p) = view.decode() {
                    assert_eq!(p.encode(), f.bytes, "decode/encode round trip");
                }
                let _ = view.fields().count();
            }
            FrameKind::Ascii => {
                let _ = ascii::parse_reply(f.bytes);
            }
        }
    };
    for c in rest.chunks(chunk) {
        framer.push(c, &mut on);
    }
    framer.flush(&mut on);
    let s = framer.stats();
    assert_eq!(s.bytes, rest.len() as u64);
    assert!(delivered + s.bytes_skipped <= s.bytes);
    let _ = Packet::decode(rest);
});
