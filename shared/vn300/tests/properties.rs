//! Property tests: encode → frame → decode round-trips for random packets; no input panics the
//! framer or the decoder; a packet survives any garbage around it and any chunking.

use proptest::prelude::*;
use trolley_vn300_proto::*;

fn f32s<const N: usize>() -> impl Strategy<Value = [f32; N]> {
    proptest::array::uniform::<_, N>(-1e6f32..1e6f32)
}

fn packet() -> impl Strategy<Value = Packet> {
    (
        proptest::option::of((
            any::<u64>(),
            any::<u64>(),
            f32s::<3>(),
            f32s::<4>(),
            any::<u16>(),
        )),
        proptest::option::of((
            f32s::<3>(),
            f32s::<3>(),
            -50f32..80f32,
            f32s::<3>(),
            any::<u16>(),
        )),
        proptest::option::of((
            any::<u64>(),
            0u8..9,
            proptest::array::uniform3(-90f64..90f64),
            f32s::<3>(),
            proptest::collection::vec(any::<(u8, u8, u8, u8, u8, i8, i16)>(), 0..12),
            proptest::option::of(any::<u16>()),
        )),
        proptest::option::of((
            any::<u16>(),
            proptest::array::uniform3(-180f64..180f64),
            f32s::<3>(),
            0f32..10f32,
        )),
    )
        .prop_map(|(common, imu, gnss, ins)| {
            let mut p = Packet::default();
            if let Some((ts, tg, ypr, q, st)) = common {
                p.common = Some(Common {
                    time_startup: Some(ts),
                    time_gps: Some(tg),
                    ypr: Some(ypr),
                    quaternion: Some(q),
                    ins_status: Some(st),
                    ..Default::default()
                });
            }
            if let Some((a, g, t, dv, sat)) = imu {
                p.imu = Some(Imu {
                    uncomp_accel: Some(a),
                    uncomp_gyro: Some(g),
                    temp: Some(t),
                    delta_vel: Some(dv),
                    sens_sat: Some(sat),
                    ..Default::default()
                });
            }
            if let Some((tow, fix, lla, vel, sats, status)) = gnss {
                let sats: Vec<SatInfoEntry> = sats
                    .into_iter()
                    .map(|(sys, sv_id, flags, cno, qi, el, az)| SatInfoEntry {
                        sys,
                        sv_id,
                        flags,
                        cno,
                        qi,
                        el,
                        az,
                    })
                    .collect();
                p.gnss2 = Some(Gnss {
                    tow: Some(tow),
                    fix: Some(fix),
                    pos_lla: Some(lla),
                    vel_ned: Some(vel),
                    sat_info: Some(SatInfo {
                        num_sats: sats.len() as u8,
                        reserved: 0,
                        sats,
                    }),
                    status,
                    ..Default::default()
                });
            }
            if let Some((st, lla, v, u)) = ins {
                p.ins = Some(Ins {
                    ins_status: Some(st),
                    pos_lla: Some(lla),
                    vel_ned: Some(v),
                    pos_u: Some(u),
                    ..Default::default()
                });
            }
            p
        })
}

fn frames_of(bytes: &[u8], chunk: usize) -> Vec<(u64, Vec<u8>)> {
    let mut f = Framer::new();
    let mut out = Vec::new();
    let mut on = |fr: Frame<'_>| {
        if fr.kind == FrameKind::Binary {
            out.push((fr.offset, fr.bytes.to_vec()))
        }
    };
    for c in bytes.chunks(chunk.max(1)) {
        f.push(c, &mut on);
    }
    // End of stream: a false sync still waiting for its claimed length is given up.
    f.flush(&mut on);
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn encode_decode_round_trip(p in packet()) {
        let bytes = p.encode();
        let back = Packet::decode(&bytes).unwrap();
        prop_assert_eq!(&back, &p);
        prop_assert_eq!(back.encode(), bytes);
    }

    #[test]
    fn packet_is_found_inside_garbage_in_any_chunking(
        p in packet(),
        before in proptest::collection::vec(any::<u8>(), 0..300),
        after in proptest::collection::vec(any::<u8>(), 0..64),
        chunk in 1usize..200,
    ) {
        let packet = p.encode();
        let mut stream = before.clone();
        stream.extend_from_slice(&packet);
        // Two copies: a garbage prefix can hold a false sync whose claimed length swallows the
        // first copy's start; the framer must still give the second copy at its offset.
        stream.extend_from_slice(&packet);
        stream.extend_from_slice(&after);
        let found = frames_of(&stream, chunk);
        let second = (before.len() + packet.len()) as u64;
        prop_assert!(found.iter().any(|(o, b)| *o == second && *b == packet), "second copy not found");
        for (_, b) in &found {
            // Everything delivered has a valid CRC, so it parses as a packet (it decodes unless
            // garbage happened to form a packet with an undecodable field).
            prop_assert!(PacketView::parse(b).is_ok());
        }
    }

    #[test]
    fn no_byte_sequence_panics(bytes in proptest::collection::vec(any::<u8>(), 0..2048), chunk in 1usize..300) {
        let mut f = Framer::new();
        for c in bytes.chunks(chunk) {
            f.push(c, |fr| { let _ = PacketView::parse(fr.bytes).map(|v| v.decode()); });
        }
        f.flush(|_| {});
        let _ = Packet::decode(&bytes);
        let _ = ascii::parse_reply(&bytes);
        prop_assert_eq!(f.stats().bytes, bytes.len() as u64);
    }

    #[test]
    fn sync_heavy_garbage_is_accounted_for_byte_by_byte(bytes in proptest::collection::vec(prop_oneof![Just(0xFAu8), Just(0xFB), Just(b'$'), Just(0x80), any::<u8>()], 0..1024), split in 0usize..1024) {
        // Every byte fed is in a delivered frame (ASCII lines without their \r\n) or counted as
        // skipped; frames do not overlap; the same stream cut in two gives the same frames.
        let run = |chunks: &[&[u8]]| {
            let mut f = Framer::new();
            let mut frames: Vec<(u64, usize, FrameKind)> = Vec::new();
            for c in chunks {
                f.push(c, |fr| {
                    if fr.kind == FrameKind::Binary {
                        let _ = PacketView::parse(fr.bytes).map(|v| v.decode());
                    }
                    frames.push((fr.offset, fr.bytes.len(), fr.kind));
                });
            }
            f.flush(|fr| frames.push((fr.offset, fr.bytes.len(), fr.kind)));
            (frames, f.stats())
        };
        let (frames, st) = run(&[&bytes]);
        let cut = split.min(bytes.len());
        let (frames2, st2) = run(&[&bytes[..cut], &bytes[cut..]]);
        prop_assert_eq!(&frames, &frames2);
        prop_assert_eq!(st, st2);
        prop_assert_eq!(st.bytes, bytes.len() as u64);
        let binary = frames.iter().filter(|f| f.2 == FrameKind::Binary).count() as u64;
        let ascii = frames.iter().filter(|f| f.2 == FrameKind::Ascii).count() as u64;
        prop_assert_eq!((st.packets, st.ascii_lines), (binary, ascii));
        let in_frames: u64 = frames.iter().map(|f| f.1 as u64).sum();
        prop_assert_eq!(st.bytes_skipped + in_frames + 2 * ascii, bytes.len() as u64, "{:?}", st);
        for w in frames.windows(2) {
            prop_assert!(w[0].0 + w[0].1 as u64 <= w[1].0, "frames overlap: {:?}", w);
        }
    }

    #[test]
    fn every_truncation_is_rejected(p in packet()) {
        let bytes = p.encode();
        for cut in 0..bytes.len() {
            prop_assert!(Packet::decode(&bytes[..cut]).is_err());
        }
    }
}

/// A packet's bytes with its CRC recomputed (sync, then `body`, then the big-endian CRC16).
fn with_crc(body: &[u8]) -> Vec<u8> {
    let mut out = vec![0xFA];
    out.extend_from_slice(body);
    out.extend_from_slice(&crc::crc16(body).to_be_bytes());
    out
}

/// Found by the `vn300_stream` fuzz target's hour-long run (2026-12-18): a header whose group
/// byte announced an extension byte that was 0 decoded, but encoded back without it, so the
/// bytes did not round-trip. Such headers (and an extension field word of 0) are refused.
#[test]
fn empty_extension_group_bytes_and_field_words_are_refused() {
    // Group Time (bit 1) with TimeStartup (field 0) and an empty extension group byte.
    let canonical = with_crc(&[0x02, 0x01, 0x00, 1, 2, 3, 4, 5, 6, 7, 8]);
    let p = Packet::decode(&canonical).unwrap();
    assert_eq!(p.encode(), canonical);
    let empty_group_byte = with_crc(&[0x82, 0x00, 0x01, 0x00, 1, 2, 3, 4, 5, 6, 7, 8]);
    assert_eq!(
        Packet::decode(&empty_group_byte),
        Err(DecodeError::BadHeader)
    );
    let empty_field_word = with_crc(&[0x02, 0x01, 0x80, 0x00, 0x00, 1, 2, 3, 4, 5, 6, 7, 8]);
    assert_eq!(
        Packet::decode(&empty_field_word),
        Err(DecodeError::BadHeader)
    );
    // The fuzzer's input itself: framed, nothing it delivers fails the round trip.
    let crash = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fuzz/corpus/vn300_stream/regression-empty-extension-group-byte"
    ))
    .unwrap();
    let mut framer = Framer::new();
    let mut binary = 0;
    framer.push(&crash[1..], |f| {
        if f.kind == FrameKind::Binary {
            binary += 1;
            if let Ok(p) = PacketView::parse(f.bytes).unwrap().decode() {
                assert_eq!(p.encode(), f.bytes);
            }
        }
    });
    // Its header announces an extension byte of 0: refused, never delivered.
    assert!(
        framer.stats().bad_headers > 0 && binary == 0,
        "{:?}, {binary} binary",
        framer.stats()
    );
}
