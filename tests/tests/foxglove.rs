//! `trolley-foxglove` against an independent client: Python `websockets` + `protobuf` speak
//! `foxglove.websocket.v1` to the live server over a live estimator, decode every message with
//! the schema its channel advertised, and see the poses the bus carries; a client that vanishes
//! mid-stream does not disturb the others nor the server.

use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};
use trolley_tests::live::LiveDrive;
use trolley_tests::{Proc, python_venv, repo, workspace_bin};

/// A venv with the client's packages, made once under target/.
fn python() -> &'static Path {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| python_venv("foxglove", &["websockets>=12", "protobuf>=4"]))
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn client(url: &str, args: &[&str]) -> std::process::Child {
    Command::new(python())
        .arg(repo().join("tests/python/foxglove_client.py"))
        .arg(url)
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

fn lines(o: &std::process::Output) -> Vec<Value> {
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect()
}

#[test]
fn an_independent_client_sees_the_bus_in_foxglove_schemas() {
    python();
    let mut live = LiveDrive::start("foxglove", 25.0, "");
    let port = free_port();
    let listen = format!("127.0.0.1:{port}");
    let _server = Proc::spawn(
        &workspace_bin("trolley-foxglove"),
        &["--listen", &listen],
        &live.domain,
    );
    let t0 = Instant::now();
    while std::net::TcpStream::connect(&listen).is_err() {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "server not listening"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let url = format!("ws://{listen}");
    // The SDK's own subprotocol name works as well as the contract's.
    let vanishing = client(
        &url,
        &[
            "--vanish",
            "--count",
            "1000",
            "--protocol",
            "foxglove.sdk.v1",
        ],
    );
    let main = client(&url, &["--count", "100"]);
    let vanished = vanishing.wait_with_output().unwrap();
    assert!(vanished.status.success(), "{vanished:?}");
    let got = main.wait_with_output().unwrap();
    assert!(
        got.status.success(),
        "{}",
        String::from_utf8_lossy(&got.stderr)
    );
    // Later, a third client: the server still serves, and health channels have appeared.
    std::thread::sleep(Duration::from_secs(2));
    let late = client(&url, &["--count", "10"]).wait_with_output().unwrap();
    assert!(
        late.status.success(),
        "{}",
        String::from_utf8_lossy(&late.stderr)
    );
    let record = live.finish_record();

    let out = lines(&got);
    let advertised = &out[0]["advertised"];
    for (topic, schema) in [
        ("/trolley/pose", "foxglove.PoseInFrame"),
        ("/trolley/fix", "foxglove.LocationFix"),
        ("/trolley/gnss", "foxglove.LocationFix"),
        ("/trolley/ins", "foxglove.LocationFix"),
        ("/tf", "foxglove.FrameTransform"),
        ("/trolley/footprint", "foxglove.SceneUpdate"),
        ("/trolley/vehicle", "trolley.VehicleState"),
    ] {
        assert_eq!(advertised[topic], schema, "{topic} in {advertised}");
    }
    let late_ads = &lines(&late)[0]["advertised"];
    assert_eq!(
        late_ads["/trolley/health/estimator"], "trolley.Health",
        "{late_ads}"
    );

    // Every pose decoded from protobuf is one the bus carried, bit for bit, in frame `map`.
    let by_time: HashMap<u64, &trolley_msgs::Pose> =
        record.iter().map(|p| (p.header.host_real_ns, p)).collect();
    let poses: Vec<&Value> = out
        .iter()
        .filter(|v| v["topic"] == "/trolley/pose")
        .collect();
    assert_eq!(poses.len(), 100);
    for v in &poses {
        let t = v["log_time_ns"].as_u64().unwrap();
        let p = by_time
            .get(&t)
            .unwrap_or_else(|| panic!("pose at {t} not on the bus"));
        assert_eq!(v["frame"], "map");
        for (k, want) in ["x", "y", "z"].iter().zip(p.position_enu) {
            assert_eq!(
                v[*k].as_f64().unwrap().to_bits(),
                want.to_bits(),
                "{k} of {v}"
            );
        }
    }
    let fixes: Vec<&Value> = out
        .iter()
        .filter(|v| v["topic"] == "/trolley/fix")
        .collect();
    assert!(!fixes.is_empty());
    for f in fixes {
        let p = by_time[&f["log_time_ns"].as_u64().unwrap()];
        assert_eq!(f["lat"].as_f64().unwrap().to_bits(), p.lat_deg.to_bits());
        let cov: Vec<f64> = f["cov"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_f64().unwrap())
            .collect();
        assert_eq!(cov[0], p.pose_covariance[0][0], "east variance");
        assert_eq!(cov[4], p.pose_covariance[1][1], "north variance");
    }
    live.kill_estimator();
}

#[test]
fn remote_listening_is_an_explicit_choice() {
    let o = Command::new(workspace_bin("trolley-foxglove"))
        .args(["--listen", "0.0.0.0:8765"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("foxglove.allow_remote"), "{err}");
    let o = Command::new(workspace_bin("trolley-foxglove"))
        .args(["--listen", "nonsense"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--listen"));
}
