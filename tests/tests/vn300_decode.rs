//! `trolley vn300 decode` on the shipped vectors: raw binary and a timestamped capture of the
//! same bytes give the same packets; keys follow the contract; the summary goes to stderr.

use std::path::PathBuf;
use trolley_tests::{json, workspace_bin};

fn data(name: &str) -> PathBuf {
    trolley_testdata::path(&format!("vn300/{name}"))
}

fn decode(path: &std::path::Path) -> (Vec<serde_json::Value>, String) {
    let out = std::process::Command::new(workspace_bin("trolley"))
        .args(["vn300", "decode", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(json)
        .collect();
    (lines, String::from_utf8(out.stderr).unwrap())
}

#[test]
fn raw_and_capture_inputs_agree_and_follow_the_contract() {
    let bin = data("stream_mixed.bin");
    let (raw, summary) = decode(&bin);
    assert_eq!(
        raw.iter()
            .map(|v| v["offset"].as_u64().unwrap())
            .collect::<Vec<_>>(),
        [30, 221, 907, 983, 1109, 1442]
    );
    assert!(
        summary.contains("packets 6 bytes 1937 crc_failures 2"),
        "{summary}"
    );
    assert!(raw.iter().all(|v| v["t_host"].is_null()));
    let vn100 = &raw[2];
    assert_eq!(vn100["len"], 62);
    assert!(
        vn100["common"]["ypr"].is_array() && vn100["common"]["mag_pres"]["temp"].is_number(),
        "{vn100}"
    );
    let gnss = &raw[1];
    for key in ["time", "gnss1", "attitude", "ins", "gnss2"] {
        assert!(gnss.get(key).is_some(), "{key} missing");
    }
    assert_eq!(gnss["ins"]["ins_status"], 517);
    assert!(gnss["gnss1"]["pos_lla"].is_array() && gnss["gnss1"]["num_sats"].is_number());

    // The same bytes as a capture in 37-byte chunks with timestamps.
    let bytes = std::fs::read(&bin).unwrap();
    let mut text = String::new();
    for (i, c) in bytes.chunks(37).enumerate() {
        let t = trolley_capture::Micros(1_700_000_000_000_000 + i as i64 * 1000);
        text.push_str(&trolley_capture::serial::format_line(t, "vn300", c));
        text.push('\n');
    }
    let cap = std::env::temp_dir().join(format!("trolley-decode-{}.cap", std::process::id()));
    std::fs::write(&cap, text).unwrap();
    let (timed, _) = decode(&cap);
    let _ = std::fs::remove_file(&cap);
    assert_eq!(timed.len(), raw.len());
    for (a, b) in raw.iter().zip(&timed) {
        let mut a = a.clone();
        a["t_host"] = b["t_host"].clone();
        assert_eq!(&a, b);
    }
    // t_host = the chunk holding the packet's last byte.
    let first = &timed[0];
    let end = first["offset"].as_u64().unwrap() + first["len"].as_u64().unwrap() - 1;
    let want = 1_700_000_000.0 + (end / 37) as f64 * 0.001;
    assert!((first["t_host"].as_f64().unwrap() - want).abs() < 1e-6);
}
