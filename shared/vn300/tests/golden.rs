//! Every vector in `testdata/vn300` decodes to its expected values: the reference decodes
//! (`*.expected.jsonl`, exact), INSTINCT's independent CSV decode (8 significant digits), the
//! resynchronisation stream, whole files and random chunk sizes.

use serde_json::Value;
use std::path::PathBuf;
use trolley_vn300_proto::{Frame, FrameKind, Framer, Packet, PacketView};

fn data_dir() -> PathBuf {
    trolley_testdata::path("vn300")
}

struct Found {
    kind: FrameKind,
    offset: u64,
    bytes: Vec<u8>,
}

fn frame_all(
    data: &[u8],
    chunks: &mut dyn FnMut() -> usize,
) -> (Vec<Found>, trolley_vn300_proto::FramerStats) {
    let mut framer = Framer::new();
    let mut out = Vec::new();
    let mut on = |f: Frame<'_>| {
        out.push(Found {
            kind: f.kind,
            offset: f.offset,
            bytes: f.bytes.to_vec(),
        })
    };
    let mut pos = 0;
    while pos < data.len() {
        let n = chunks().clamp(1, data.len() - pos);
        framer.push(&data[pos..pos + n], &mut on);
        pos += n;
    }
    framer.flush(&mut on);
    (out, framer.stats())
}

/// A small deterministic generator of chunk sizes (1..=max).
fn lcg_chunks(seed: u64, max: usize) -> impl FnMut() -> usize {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        1 + ((s >> 33) as usize % max)
    }
}

fn snake(name: &str) -> String {
    if name == "YawPitchRoll" {
        return "ypr".into();
    }
    let mut out = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_ascii_uppercase() {
            let prev_upper = name
                .chars()
                .nth(i - usize::from(i > 0))
                .is_some_and(|p| p.is_ascii_uppercase());
            if i > 0 && !prev_upper {
                out.push('_');
            }
            out.push(c.to_ascii_lowercase());
        } else {
            out.push(c);
        }
    }
    out
}

fn flatten(v: &Value, out: &mut Vec<Value>) {
    match v {
        Value::Array(a) => a.iter().for_each(|x| flatten(x, out)),
        Value::Object(o) => o.values().for_each(|x| flatten(x, out)),
        x => out.push(x.clone()),
    }
}

/// Exact comparison: integers exactly, floats bit for bit (our f32 widened to f64 equals the
/// reference's widened value).
fn same_number(mine: &Value, expected: &Value) -> bool {
    if let (Some(a), Some(b)) = (mine.as_u64(), expected.as_u64()) {
        return a == b;
    }
    if let (Some(a), Some(b)) = (mine.as_i64(), expected.as_i64()) {
        return a == b;
    }
    let (a, b) = (mine.as_f64().unwrap(), expected.as_f64().unwrap());
    a.to_bits() == b.to_bits()
}

fn check_expected(stem: &str) {
    let dir = data_dir();
    let data = std::fs::read(dir.join(format!("{stem}.bin"))).unwrap();
    let expected: Vec<Value> = std::fs::read_to_string(dir.join(format!("{stem}.expected.jsonl")))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let (frames, stats) = frame_all(&data, &mut || usize::MAX);
    let packets: Vec<&Found> = frames
        .iter()
        .filter(|f| f.kind == FrameKind::Binary)
        .collect();
    assert_eq!(packets.len(), expected.len(), "{stem}: packet count");
    assert_eq!(stats.crc_failures, 0);
    assert_eq!(stats.bytes_skipped, 0);
    let mut fields_checked = 0;
    for (p, e) in packets.iter().zip(&expected) {
        assert_eq!(p.offset, e["offset"].as_u64().unwrap(), "{stem}: offset");
        assert_eq!(p.bytes.len() as u64, e["length"].as_u64().unwrap());
        let view = PacketView::parse(&p.bytes).unwrap();
        let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
        assert_eq!(hex(view.header_bytes()), e["header_hex"].as_str().unwrap());
        assert_eq!(
            hex(&p.bytes[p.bytes.len() - 2..]),
            e["crc_hex"].as_str().unwrap()
        );
        let packet = view.decode().unwrap();
        let json = serde_json::to_value(&packet).unwrap();
        let mut n_fields = 0;
        for (key, want) in e["fields"].as_object().unwrap() {
            let mut parts = key.split('.');
            let (group, _num, name) = (
                parts.next().unwrap(),
                parts.next().unwrap(),
                parts.next().unwrap(),
            );
            let got = &json[group.to_lowercase()][snake(name)];
            assert!(
                !got.is_null(),
                "{stem} @{}: {key} missing in {json}",
                p.offset
            );
            let (mut g, mut w) = (Vec::new(), Vec::new());
            flatten(got, &mut g);
            flatten(want, &mut w);
            assert_eq!(g.len(), w.len(), "{stem} @{}: {key} arity", p.offset);
            for (a, b) in g.iter().zip(&w) {
                assert!(same_number(a, b), "{stem} @{}: {key}: {a} != {b}", p.offset);
            }
            n_fields += 1;
        }
        // Nothing decoded that the reference does not list.
        assert_eq!(
            view.fields()
                .filter(|f| !trolley_vn300_proto::field_name(f.group, f.field)
                    .unwrap()
                    .starts_with("Internal"))
                .count(),
            n_fields
        );
        // Re-encoding gives the original bytes.
        assert_eq!(packet.encode(), p.bytes, "{stem} @{}: re-encode", p.offset);
        fields_checked += n_fields;
    }
    assert!(fields_checked > 0);
    // Same frames whatever the chunking.
    for (seed, max) in [(1, 1), (2, 3), (3, 17), (4, 64), (5, 500)] {
        let (again, _) = frame_all(&data, &mut lcg_chunks(seed, max));
        let a: Vec<_> = again.iter().map(|f| (f.offset, f.bytes.clone())).collect();
        let b: Vec<_> = frames.iter().map(|f| (f.offset, f.bytes.clone())).collect();
        assert_eq!(a, b, "{stem}: chunks of up to {max}");
    }
}

#[test]
fn vn100_common_packet() {
    check_expected("uworbital_vn100_common_0528");
}

#[test]
fn vnproglib_mock_packet() {
    check_expected("vnproglib_mock_common_0009");
}

#[test]
fn vn310_imu_packets() {
    check_expected("instinct_vn310_imu_rebuilt");
}

#[test]
fn vn310_gnss_ins_packets() {
    check_expected("instinct_vn310_gnss_ins_rebuilt");
}

#[test]
fn stream_mixed_gives_exactly_the_manifests_packets() {
    let dir = data_dir();
    let data = std::fs::read(dir.join("stream_mixed.bin")).unwrap();
    let manifest: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("stream_mixed.manifest.json")).unwrap(),
    )
    .unwrap();
    let want_binary: Vec<u64> = manifest
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["kind"] == "binary" && s["valid"] == true)
        .map(|s| s["offset"].as_u64().unwrap())
        .collect();
    let want_ascii: Vec<u64> = manifest
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["kind"] == "ascii")
        .map(|s| s["offset"].as_u64().unwrap())
        .collect();
    assert_eq!(want_binary, [30, 221, 907, 983, 1109, 1442]);
    for (seed, max) in [(0, usize::MAX), (7, 1), (8, 5), (9, 40), (10, 300)] {
        let (frames, stats) = if max == usize::MAX {
            frame_all(&data, &mut || usize::MAX)
        } else {
            frame_all(&data, &mut lcg_chunks(seed, max))
        };
        let bin: Vec<u64> = frames
            .iter()
            .filter(|f| f.kind == FrameKind::Binary)
            .map(|f| f.offset)
            .collect();
        let asc: Vec<u64> = frames
            .iter()
            .filter(|f| f.kind == FrameKind::Ascii)
            .map(|f| f.offset)
            .collect();
        assert_eq!(bin, want_binary, "chunks up to {max}");
        assert_eq!(asc, want_ascii, "chunks up to {max}");
        assert!(
            stats.crc_failures >= 2,
            "the bit-flipped and the truncated packet: {stats:?}"
        );
        let accepted: u64 = frames.iter().map(|f| f.bytes.len() as u64).sum();
        // Skipped = everything not in an accepted frame (ASCII frames are delivered without \r\n).
        let crlf = 2 * asc.len() as u64;
        assert_eq!(
            stats.bytes_skipped + accepted + crlf,
            data.len() as u64,
            "{stats:?}"
        );
        for f in frames.iter().filter(|f| f.kind == FrameKind::Binary) {
            Packet::decode(&f.bytes).unwrap();
        }
    }
}

/// INSTINCT's CSV: "GROUP::Field[::Sub] [unit]" → the value in our decode.
fn instinct_value(packet: &Value, column: &str) -> Option<f64> {
    let name = column.split(" [").next().unwrap();
    let parts: Vec<&str> = name.split("::").collect();
    let group = match parts[0] {
        "Time" => "time",
        "IMU" => "imu",
        "GNSS1" => "gnss1",
        "GNSS2" => "gnss2",
        "Att" => "attitude",
        "INS" => "ins",
        _ => return None,
    };
    let g = &packet[group];
    let axis = |s: &str| match s {
        "X" | "N" | "Y" if false => None,
        "X" | "N" | "latitude" | "g" => Some(0),
        "Y" | "E" | "longitude" | "p" => Some(1),
        "Z" | "D" | "altitude" | "t" => Some(2),
        _ => None,
    };
    let bit = |v: &Value, b: u32| v.as_u64().map(|x| ((x >> b) & 1) as f64);
    Some(
        match (parts[1], parts.get(2).copied(), parts.get(3).copied()) {
            ("DeltaTime", None, _) => g["delta_theta"]["dtime"].as_f64()?,
            ("DeltaTheta", Some(a), _) => g["delta_theta"]["dtheta"][axis(a)?].as_f64()?,
            ("YawPitchRoll" | "YprU", Some(a), _) => {
                let key = if parts[1] == "YprU" { "ypr_u" } else { "ypr" };
                g[key][["Y", "P", "R"].iter().position(|x| *x == a)?].as_f64()?
            }
            ("Quaternion", Some(a), _) => {
                g["quaternion"][["x", "y", "z", "w"].iter().position(|x| *x == a)?].as_f64()?
            }
            ("TimeStatus", Some(s), _) => bit(
                &g["time_status"],
                ["timeOk", "dateOk", "utcTimeValid"]
                    .iter()
                    .position(|x| *x == s)? as u32,
            )?,
            ("TimeInfo", Some("Status"), Some(s)) => bit(
                &g["time_info"]["status"],
                ["timeOk", "dateOk", "utcTimeValid"]
                    .iter()
                    .position(|x| *x == s)? as u32,
            )?,
            ("TimeInfo", Some("LeapSeconds"), _) => g["time_info"]["leap_seconds"].as_f64()?,
            ("UTC", Some(s), _) => {
                let k = match s {
                    "min" => "minute",
                    "sec" => "second",
                    x => x,
                };
                g["time_utc"][k].as_f64()?
            }
            ("DOP", Some(s), _) => g["dop"][format!("{s}dop")].as_f64()?,
            ("InsStatus", Some(s), sub) => {
                let raw = g["ins_status"].as_u64()?;
                match (s, sub) {
                    ("Mode", _) => (raw & 3) as f64,
                    ("GpsFix", _) => ((raw >> 2) & 1) as f64,
                    ("Error", Some("IMU")) => ((raw >> 4) & 1) as f64,
                    ("Error", Some("MagPres")) => ((raw >> 5) & 1) as f64,
                    ("Error", Some("GNSS")) => ((raw >> 6) & 1) as f64,
                    ("GpsHeadingIns", _) => ((raw >> 8) & 1) as f64,
                    ("GpsCompass", _) => ((raw >> 9) & 1) as f64,
                    _ => return None,
                }
            }
            (field, Some(a), _) => g[snake(field)][axis(a)?].as_f64()?,
            (field, None, _) => g[snake(field)].as_f64()?,
        },
    )
}

fn check_instinct(stem: &str, csv: &str, rows: usize) {
    let dir = data_dir();
    let data = std::fs::read(dir.join(format!("{stem}.bin"))).unwrap();
    let (frames, _) = frame_all(&data, &mut || usize::MAX);
    let text = std::fs::read_to_string(dir.join(csv)).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let mut compared = 0;
    for (line, frame) in lines.take(rows).zip(&frames) {
        let packet = serde_json::to_value(Packet::decode(&frame.bytes).unwrap()).unwrap();
        for (col, cell) in header.iter().zip(line.split(',')) {
            if cell.is_empty() {
                continue;
            }
            let Some(mine) = instinct_value(&packet, col) else {
                continue;
            };
            let theirs: f64 = cell.parse().unwrap();
            let tol = 1e-7 * theirs.abs().max(1e-30) + 1e-37;
            assert!(
                (mine - theirs).abs() <= tol.max(theirs.abs() * 2e-7),
                "{csv} {col}: ours {mine}, INSTINCT {theirs}"
            );
            compared += 1;
        }
    }
    assert!(compared > rows * 30, "only {compared} values compared");
}

#[test]
fn vn310_imu_matches_instinct() {
    // The upstream CSV's last line is cut off: use its first 18 data rows.
    check_instinct(
        "instinct_vn310_imu_rebuilt",
        "instinct_vn310_imu.instinct.csv",
        18,
    );
}

#[test]
fn vn310_gnss_ins_matches_instinct() {
    check_instinct(
        "instinct_vn310_gnss_ins_rebuilt",
        "instinct_vn310_gnss_ins.instinct.csv",
        12,
    );
}
