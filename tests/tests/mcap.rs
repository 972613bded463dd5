//! MCAP files against independent readers, and back through the estimator:
//!
//! * `trolley export` over the real VN-310 capture, a PacMOD log and a simulated drive: an
//!   independent reader (PyPI `mcap` with its protobuf and ROS 2 decoders, `jsonschema`,
//!   `rosbags`; `tests/python/mcap_check.py`) validates CRCs, the summary, zstd chunks with
//!   their indexes, and decodes every message with its channel's schema; the counts match what
//!   was published; `trolley replay --mcap` gives a `poses.csv` byte-identical to `trolley
//!   replay` over the captures.
//! * `--profile ros2`: CDR that rosbags' own ROS 2 Humble types decode to the same values.
//! * `trolley record --mcap` from a live bus, replayed.
//! * A cut, a corrupt and a foreign file: what is readable is replayed, the rest is refused with
//!   the flag named.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;
use trolley_tests::live::LiveDrive;
use trolley_tests::{python_venv, repo, workspace_bin};

fn python() -> &'static Path {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| {
        python_venv(
            "mcap",
            &[
                "mcap>=1.2",
                "mcap-protobuf-support>=0.5",
                "mcap-ros2-support>=0.5",
                "zstandard",
                "jsonschema>=4",
                "rosbags>=0.10",
            ],
        )
    })
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("trolley-mcap-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn trolley(args: &[&str]) -> Output {
    Command::new(workspace_bin("trolley"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(o: Output, what: &str) -> Output {
    assert!(
        o.status.success(),
        "{what}: {:?}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// The independent reader's report on `file`.
fn check(file: &Path) -> Value {
    let o = Command::new(python())
        .arg(repo().join("tests/python/mcap_check.py"))
        .arg(file)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "mcap_check.py {}: {}",
        file.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

fn count(report: &Value, topic: &str) -> u64 {
    report["topics"][topic]["count"].as_u64().unwrap_or(0)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Lines of a capture that carry data (not blank, not comments).
fn data_lines(path: &Path) -> u64 {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .count() as u64
}

/// A simulated drive's captures (`trolley sim --fast`) in `dir`.
fn simulate(dir: &Path, seconds: u32) -> (PathBuf, PathBuf) {
    ok(
        trolley(&[
            "sim",
            "--fast",
            "--seconds",
            &seconds.to_string(),
            "--out",
            s(dir),
        ]),
        "trolley sim",
    );
    (dir.join("vn300.cap"), dir.join("pacmod.log"))
}

/// Exports `inputs` (`--vn300`/`--can` pairs) to `mcap`, replays both, checks the two
/// `poses.csv` are the same bytes and the file against the independent reader; returns the
/// reader's report and the poses.
fn export_and_replay(dir: &Path, inputs: &[(&str, &Path)], profile: &str) -> (Value, String) {
    let mcap = dir.join(format!("{profile}.mcap"));
    let mut args: Vec<&str> = vec!["export"];
    for (flag, p) in inputs {
        args.extend([*flag, s(p)]);
    }
    args.extend(["--mcap", s(&mcap), "--profile", profile]);
    let o = ok(trolley(&args), "trolley export");
    let written: Value = serde_json::from_slice(&o.stdout).unwrap();

    let direct = dir.join("direct.csv");
    let mut args: Vec<&str> = vec!["replay"];
    for (flag, p) in inputs {
        args.extend([*flag, s(p)]);
    }
    args.extend(["--out", s(&direct)]);
    ok(trolley(&args), "trolley replay (captures)");
    let poses = std::fs::read_to_string(&direct).unwrap();

    let report = check(&mcap);
    for (topic, n) in written["messages"].as_object().unwrap() {
        assert_eq!(count(&report, topic), n.as_u64().unwrap(), "{topic}");
    }
    if profile == "foxglove" {
        let via = dir.join("via_mcap.csv");
        ok(
            trolley(&["replay", "--mcap", s(&mcap), "--out", s(&via)]),
            "trolley replay --mcap",
        );
        assert!(
            std::fs::read(&via).unwrap() == poses.as_bytes(),
            "replay --mcap differs from replay of the captures ({inputs:?})"
        );
    }
    (report, poses)
}

/// The last row's `east, north`.
fn last_east_north(poses: &str) -> [f64; 2] {
    let last: Vec<&str> = poses.lines().last().unwrap().split(',').collect();
    [last[4].parse().unwrap(), last[5].parse().unwrap()]
}

fn close_to_row(xy: &Value, row: [f64; 2]) {
    let xy = [xy[0].as_f64().unwrap(), xy[1].as_f64().unwrap()];
    // poses.csv rounds to 0.1 mm.
    assert!(
        (xy[0] - row[0]).abs() < 1e-4 && (xy[1] - row[1]).abs() < 1e-4,
        "{xy:?} vs {row:?}"
    );
}

#[test]
fn the_real_vn310_capture_exports_and_replays_byte_identical() {
    let dir = scratch("vn310");
    let cap = trolley_testdata::path("vn300/instinct_vn310_gnss_ins_rebuilt.bin");
    let (report, poses) = export_and_replay(&dir, &[("--vn300", &cap)], "foxglove");
    assert!(poses.lines().count() > 100, "the capture gives poses");
    assert_eq!(report["compression"], serde_json::json!(["zstd"]));
    assert_eq!(
        count(&report, "/trolley/pose"),
        poses.lines().count() as u64 - 1
    );
    assert_eq!(
        report["topics"]["/trolley/pose"]["schema"],
        "foxglove.PoseInFrame"
    );
    assert_eq!(
        report["topics"]["/trolley/gnss"]["schema"],
        "foxglove.LocationFix"
    );
    assert!(count(&report, "/trolley/gnss") > 0 && count(&report, "/trolley/ins") > 0);
    // A raw binary file: blocks without receive times, every byte kept.
    let chunk = &report["first_vn300_chunk"];
    assert!(chunk["receive_time_us"].is_null());
    close_to_row(&report["last_pose_xy"], last_east_north(&poses));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_pacmod_log_exports_and_replays_byte_identical() {
    let dir = scratch("pacmod");
    let log = trolley_testdata::path("pacmod/logs/synthetic_gem_pacmod3_dbc12.3.0.log");
    // No position without the VN-300: the replay has no rows, and the export no poses.
    let (report, poses) = export_and_replay(&dir, &[("--can", &log)], "foxglove");
    assert_eq!(poses.lines().count(), 1, "the header only");
    assert_eq!(count(&report, "/trolley/pose"), 0);
    assert_eq!(count(&report, "/trolley/raw/can"), data_lines(&log));
    assert!(count(&report, "/trolley/vehicle") > 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_drive_exports_and_replays_byte_identical_and_as_ros2() {
    let dir = scratch("drive");
    let (vn, can) = simulate(&dir, 30);
    let inputs = [("--vn300", vn.as_path()), ("--can", can.as_path())];
    let (report, poses) = export_and_replay(&dir, &inputs, "foxglove");
    let rows = poses.lines().count() as u64 - 1;
    assert!(rows > 2000, "{rows} poses");
    assert_eq!(count(&report, "/trolley/pose"), rows);
    assert_eq!(count(&report, "/trolley/fix"), rows);
    // map → base_link and the three mounts, per pose.
    assert_eq!(count(&report, "/tf"), 4 * rows);
    assert_eq!(count(&report, "/trolley/raw/vn300"), data_lines(&vn));
    assert_eq!(count(&report, "/trolley/raw/can"), data_lines(&can));
    assert_eq!(
        report["topics"]["/trolley/vehicle"]["schema"],
        "trolley.VehicleState"
    );
    assert!(
        report["chunks"].as_u64().unwrap() > 1,
        "chunked for seeking"
    );
    close_to_row(&report["last_pose_xy"], last_east_north(&poses));
    let cov = report["last_fix_covariance"].as_array().unwrap();
    assert_eq!(cov.len(), 9);
    assert!(
        cov[0].as_f64().unwrap() > 0.0,
        "the fused fix carries its covariance"
    );

    let (ros, _) = export_and_replay(&dir, &inputs, "ros2");
    assert_eq!(ros["profile"], "ros2");
    assert_eq!(
        ros["topics"]["/trolley/odom"]["schema"],
        "nav_msgs/msg/Odometry"
    );
    assert_eq!(ros["topics"]["/trolley/odom"]["message_encoding"], "cdr");
    assert_eq!(
        ros["topics"]["/trolley/gnss"]["schema"],
        "sensor_msgs/msg/NavSatFix"
    );
    assert_eq!(
        ros["topics"]["/trolley/imu"]["schema"],
        "sensor_msgs/msg/Imu"
    );
    assert_eq!(ros["topics"]["/tf"]["schema"], "tf2_msgs/msg/TFMessage");
    assert_eq!(count(&ros, "/trolley/odom"), rows);
    assert_eq!(count(&ros, "/tf_static"), 1);
    assert_eq!(ros["odom_frames"], serde_json::json!(["map", "base_link"]));
    assert_eq!(
        ros["tf_static_children"],
        serde_json::json!(["gnss_a", "ins", "imu"])
    );
    close_to_row(&ros["last_odom_xy"], last_east_north(&poses));
    // Only ROS 2 messages: nothing to replay.
    let o = trolley(&[
        "replay",
        "--mcap",
        s(&dir.join("ros2.mcap")),
        "--out",
        s(&dir.join("x.csv")),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--mcap"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_cut_or_corrupt_recording_replays_what_is_readable() {
    let dir = scratch("damaged");
    let (vn, can) = simulate(&dir, 30);
    let mcap = dir.join("drive.mcap");
    ok(
        trolley(&[
            "export",
            "--vn300",
            s(&vn),
            "--can",
            s(&can),
            "--mcap",
            s(&mcap),
        ]),
        "export",
    );
    let full_csv = dir.join("full.csv");
    ok(
        trolley(&["replay", "--mcap", s(&mcap), "--out", s(&full_csv)]),
        "replay",
    );
    let full = std::fs::read_to_string(&full_csv).unwrap();
    let bytes = std::fs::read(&mcap).unwrap();

    // Cut at 20 % (inside the raw inputs, which come first): the summary is gone; what
    // precedes the cut replays the same.
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 5]).unwrap();
    let out = dir.join("cut.csv");
    let o = ok(
        trolley(&["replay", "--mcap", s(&cut), "--out", s(&out)]),
        "replay of a cut file",
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("reading stopped"));
    let got = std::fs::read_to_string(&out).unwrap();
    let (n_full, n_got) = (full.lines().count(), got.lines().count());
    assert!(n_got > 100 && n_got < n_full, "{n_got} of {n_full} rows");
    let same = got
        .lines()
        .zip(full.lines())
        .take_while(|(a, b)| a == b)
        .count();
    assert!(
        same >= n_got / 2,
        "only {same} of {n_got} rows as in the whole file"
    );

    // Damaged bytes inside the raw inputs' chunks: reported naming the file, no panic, and
    // the chunks around them still replay.
    let mut bad = bytes.clone();
    let n = bad.len();
    for b in &mut bad[n / 5..n * 3 / 10] {
        *b ^= 0x5A;
    }
    let damaged = dir.join("damaged.mcap");
    std::fs::write(&damaged, &bad).unwrap();
    let o = trolley(&["replay", "--mcap", s(&damaged), "--out", s(&out)]);
    assert_ne!(o.status.code(), Some(101), "a panic");
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(said.contains(s(&damaged)), "{said}");
    assert!(
        o.status.success(),
        "the chunks around the damage replay: {said}"
    );
    let rows = std::fs::read_to_string(&out).unwrap().lines().count();
    assert!(rows > 1, "nothing replayed around the damage: {said}");

    // An export whose input is missing fails naming it, and writes nothing.
    let nothing = dir.join("nothing.mcap");
    let o = trolley(&[
        "export",
        "--vn300",
        "/nonexistent.cap",
        "--mcap",
        s(&nothing),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--vn300"));
    assert!(!nothing.exists(), "an output was created");

    // Not MCAP at all.
    let o = trolley(&["replay", "--mcap", s(&vn), "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--mcap"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_recording_of_the_live_bus_validates_and_replays() {
    let live = LiveDrive::start("mcap-record", 30.0, "");
    let mcap = live.dir.join("live.mcap");
    let mut cmd = Command::new(workspace_bin("trolley"));
    cmd.args(["record", "--mcap", s(&mcap), "--seconds", "4"]);
    live.domain.apply_to(&mut cmd);
    let o = ok(cmd.output().unwrap(), "trolley record --mcap");
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(said.contains("recorded"), "{said}");

    let report = check(&mcap);
    let poses = count(&report, "/trolley/pose");
    assert!(poses > 200, "{poses} poses in 4 s");
    assert!(
        count(&report, "/trolley/record") > poses,
        "inputs and publications"
    );
    assert!(count(&report, "/trolley/gnss") > 0 && count(&report, "/trolley/vehicle") > 0);
    assert!(count(&report, "/trolley/health/estimator") >= 2);
    assert_eq!(count(&report, "/tf"), 4 * poses);

    // The shipped Foxglove layout shows only topics a recording (or the live view) has, and
    // every panel it places is configured.
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(repo().join("deploy/foxglove/trolley.layout.json")).unwrap(),
    )
    .unwrap();
    let mut referenced = Vec::new();
    layout_topics(&layout["configById"], &mut referenced);
    assert!(referenced.len() >= 8, "{referenced:?}");
    for t in &referenced {
        assert!(
            count(&report, t) > 0,
            "the layout shows {t}, which has no messages"
        );
    }
    let mut panels = Vec::new();
    layout_leaves(&layout["layout"], &mut panels);
    for p in &panels {
        assert!(
            layout["configById"].get(p).is_some(),
            "panel {p} not configured"
        );
    }
    assert!(
        panels.iter().any(|p| p.starts_with("map!")) && panels.iter().any(|p| p.starts_with("3D!"))
    );

    let out = live.dir.join("replayed.csv");
    ok(
        trolley(&["replay", "--mcap", s(&mcap), "--out", s(&out)]),
        "replay --mcap of a live recording",
    );
    let rows = std::fs::read_to_string(&out).unwrap().lines().count() as u64 - 1;
    // One row per publication once the replayed filter is initialised.
    assert!(
        rows + 100 >= poses && rows <= poses,
        "{rows} rows, {poses} poses"
    );
}

/// The topics a layout's panels read: message paths (`/topic.field`), topic paths, followed
/// topics, per-topic settings.
fn layout_topics(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                if k.starts_with('/') {
                    out.push(k.clone());
                }
                match (k.as_str(), x) {
                    ("value" | "topicPath" | "followTopic", Value::String(p)) => {
                        out.push(p.split('.').next().unwrap().to_string())
                    }
                    _ => layout_topics(x, out),
                }
            }
        }
        Value::Array(a) => a.iter().for_each(|x| layout_topics(x, out)),
        _ => {}
    }
}

/// The panel ids placed in a layout tree.
fn layout_leaves(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::String(id) => out.push(id.clone()),
        Value::Object(m) => {
            for k in ["first", "second"] {
                if let Some(x) = m.get(k) {
                    layout_leaves(x, out);
                }
            }
        }
        _ => {}
    }
}
