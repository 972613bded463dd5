//! The `trolley` tools around the pipeline: `bench pipeline` runs the real processes and
//! reports latency, the floor, CPU and RSS (no timing is asserted: machines are noisy);
//! `record` writes what is on the bus in the record format `replay --record` reads; `plot`
//! draws a poses.csv with the truth and the sensors.

use std::process::Command;
use std::time::{Duration, Instant};
use trolley_bus::{Bus, BusConfig, Topic};
use trolley_ingest::record::Event;
use trolley_msgs::{ImuSample, Pose};
use trolley_tests::{PATIENCE, Proc, workspace_bin};

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("trolley-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn bench_pipeline_reports_every_figure() {
    let child = Command::new(workspace_bin("trolley"))
        .args(["bench", "pipeline", "--samples", "400", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let out = child.wait_with_output().unwrap();
    // Its private domains leave nothing in /dev/shm, not even iceoryx2's management segment.
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().to_string()))
        .filter(|n| n.starts_with(&format!("bench{pid}_")) || n.starts_with(&format!("hop{pid}_")))
        .collect();
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("{r}");
    assert!(r["end_to_end_us"]["n"].as_u64().unwrap() >= 400);
    for k in ["p50", "p99", "p999", "max"] {
        let v = r["end_to_end_us"][k].as_f64().unwrap();
        assert!(v > 0.0 && v < 5e6, "{k} = {v}");
    }
    assert!(r["single_hop_us"]["n"].as_u64().unwrap() > 10);
    assert!(r["imu_p50_over_two_hops"].as_f64().unwrap() > 0.0);
    let procs = r["processes"].as_array().unwrap();
    let names: Vec<&str> = procs.iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["estimator", "pacmod", "vn300", "hop-publisher"]);
    assert!(
        procs
            .iter()
            .all(|p| p["peak_rss_mib"].as_f64().unwrap() > 1.0)
    );
    assert_eq!(
        (r["sched"].as_str(), r["load"].as_u64()),
        (Some("other"), Some(0))
    );
    let bad = Command::new(workspace_bin("trolley"))
        .args(["bench", "pipeline", "--rate", "0"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--rate"));
}

/// `--sched fifo --load N`: every process of the run is SCHED_FIFO (seen in the report and in
/// `/proc` while it runs), with N busy threads beside them.
#[test]
fn bench_pipeline_runs_under_sched_fifo_with_load() {
    if !trolley_tests::root_or_skip("SCHED_FIFO for the pipeline bench") {
        return;
    }
    let out = Command::new(workspace_bin("trolley"))
        .args([
            "bench",
            "pipeline",
            "--samples",
            "300",
            "--sched",
            "fifo",
            "--load",
            "1",
        ])
        .args(["--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        (r["sched"].as_str(), r["load"].as_u64()),
        (Some("fifo"), Some(1))
    );
    assert!(r["per_input_us"][0][1]["n"].as_u64().unwrap() > 0);
    // The IMU path stage by stage, from the processes' stage traces joined by seq: every stage
    // has the same samples, and the stages (the wake-up is part of hop 1) add up to at least
    // the end to end's median (medians of parts are not the part of the median, but no stage
    // is missing: their sum bounds it from above at the 99th percentile).
    let stages = r["imu_stages_us"].as_array().unwrap();
    let names: Vec<&str> = stages.iter().map(|s| s[0].as_str().unwrap()).collect();
    assert_eq!(names, ["driver", "hop1", "hop1_wake", "estimator", "hop2"]);
    let stat = |k: usize, q: &str| stages[k][1][q].as_f64().unwrap();
    let n = stages[0][1]["n"].as_u64().unwrap();
    assert!(n > 0 && stages.iter().all(|s| s[1]["n"].as_u64() == Some(n)));
    assert!(
        stat(2, "p50") <= stat(1, "p50"),
        "the wake-up is part of hop 1"
    );
    let p99_sum: f64 = [0, 1, 3, 4].iter().map(|&k| stat(k, "p99")).sum();
    let imu_p50 = r["per_input_us"][0][1]["p50"].as_f64().unwrap();
    assert!(
        imu_p50 <= p99_sum,
        "IMU p50 {imu_p50} µs, stages' p99 sum {p99_sum} µs"
    );
    // Refused clearly without the privilege.
    let o = Command::new("setpriv")
        .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
        .arg(workspace_bin("trolley"))
        .args(["bench", "pipeline", "--samples", "300", "--sched", "fifo"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--sched fifo") && err.contains("CAP_SYS_NICE"),
        "{err}"
    );
}

#[test]
fn record_writes_the_bus_in_the_replay_format() {
    let dir = tmp("record");
    let file = dir.join("bus.rec");
    let domain = BusConfig::isolated();
    let mut rec = Proc::spawn(
        &workspace_bin("trolley"),
        &["record", "--out", file.to_str().unwrap(), "--seconds", "2"],
        &domain,
    );
    let bus = Bus::open("record_test", &domain).unwrap();
    let mut imu = bus.publisher::<ImuSample>(Topic::Imu).unwrap();
    let mut pose = bus.publisher::<Pose>(Topic::Pose).unwrap();
    std::thread::sleep(Duration::from_millis(500)); // the recorder subscribes
    let t0 = Instant::now();
    for k in 0..50 {
        imu.publish_with(|m| m.accel = [k as f64, 0.0, 9.8])
            .unwrap();
        if k % 10 == 0 {
            pose.publish_with(|p| {
                p.header.host_mono_ns = 2_000;
                p.header.sensor_time_ns = 1_500;
                p.header.host_real_ns = 10_000;
            })
            .unwrap();
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(t0.elapsed() < Duration::from_secs(2), "published in time");
    assert!(rec.wait_exit(PATIENCE).unwrap().success());
    let text = std::fs::read_to_string(&file).unwrap();
    let events: Vec<Event> = text
        .lines()
        .filter_map(Event::parse)
        .map(Result::unwrap)
        .collect();
    let imus: Vec<f64> = events
        .iter()
        .filter_map(|e| match e {
            Event::Imu(m) => Some(m.accel[0]),
            _ => None,
        })
        .collect();
    assert_eq!(imus, (0..50).map(f64::from).collect::<Vec<_>>());
    let publishes: Vec<&Event> = events
        .iter()
        .filter(|e| matches!(e, Event::Publish { .. }))
        .collect();
    assert_eq!(publishes.len(), 5);
    assert_eq!(
        publishes[0],
        &Event::Publish {
            mono_ns: 2_000,
            real_ns: 10_500
        },
        "the publication's real time is the pose stamp plus its lead"
    );
    let st = Command::new(workspace_bin("trolley"))
        .args(["replay", "--record", file.to_str().unwrap(), "--out"])
        .arg(dir.join("p.csv"))
        .status()
        .unwrap();
    assert!(st.success());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn plot_draws_a_png_of_poses_truth_and_sensors() {
    let dir = tmp("plot");
    let run = |args: &[&str]| {
        let st = Command::new(workspace_bin("trolley"))
            .args(args)
            .status()
            .unwrap();
        assert!(st.success(), "{args:?}");
    };
    let d = dir.to_str().unwrap();
    run(&["sim", "--fast", "--seconds", "20", "--out", d]);
    let (cap, log, poses) = (
        dir.join("vn300.cap"),
        dir.join("pacmod.log"),
        dir.join("poses.csv"),
    );
    run(&[
        "replay",
        "--vn300",
        cap.to_str().unwrap(),
        "--can",
        log.to_str().unwrap(),
        "--out",
        poses.to_str().unwrap(),
    ]);
    let (svg, png) = (dir.join("map.svg"), dir.join("map.png"));
    for out in [&svg, &png] {
        run(&[
            "plot",
            "--poses",
            poses.to_str().unwrap(),
            "--truth",
            dir.join("truth.csv").to_str().unwrap(),
            "--sensors",
            dir.join("sensors.csv").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
    }
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("east [m]") && text.contains("truth") && text.contains("fused"));
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.len() > 10_000 && bytes.starts_with(b"\x89PNG"));
    let bad = Command::new(workspace_bin("trolley"))
        .args(["plot", "--poses", "/nonexistent.csv", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A recording killed with SIGKILL keeps all but its last second: the MCAP recorder finishes
/// its chunk every second (a 1 MiB chunk held minutes of a quiet bus), and what it wrote
/// replays.
#[test]
fn a_killed_mcap_recording_loses_at_most_its_last_second() {
    let dir = tmp("record-kill");
    let file = dir.join("bus.mcap");
    let domain = BusConfig::isolated();
    let mut rec = Proc::spawn(
        &workspace_bin("trolley"),
        &[
            "record",
            "--mcap",
            file.to_str().unwrap(),
            "--seconds",
            "60",
        ],
        &domain,
    );
    let bus = Bus::open("record_kill_test", &domain).unwrap();
    let mut imu = bus.publisher::<ImuSample>(Topic::Imu).unwrap();
    std::thread::sleep(Duration::from_millis(500)); // the recorder subscribes
    let rate_hz = 100u64;
    let seconds = 4u64;
    let t0 = Instant::now();
    for k in 0..rate_hz * seconds {
        imu.publish_with(|m| m.accel = [k as f64, 0.0, 9.8])
            .unwrap();
        let due = t0 + Duration::from_millis(1000 * (k + 1) / rate_hz);
        if let Some(w) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(w);
        }
    }
    rec.signal(libc::SIGKILL);
    let _ = rec.wait_exit(PATIENCE);
    let out = Command::new(workspace_bin("trolley"))
        .args(["replay", "--mcap", file.to_str().unwrap(), "--out"])
        .arg(dir.join("p.csv"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let events: u64 = stderr
        .split("replayed ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{stderr}"));
    eprintln!(
        "{events} of {} IMU samples in the killed recording",
        rate_hz * seconds
    );
    // The last second (and the chunk being made when the kill came) may be lost.
    assert!(
        events + rate_hz * 3 / 2 >= rate_hz * seconds,
        "{events} of {}: {stderr}",
        rate_hz * seconds
    );
    let _ = std::fs::remove_dir_all(&dir);
}
