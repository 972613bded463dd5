//! `trolley-pacmod --can unix:PATH` fed with a synthetic log as `struct can_frame` datagrams:
//! published states, health counters, SIGKILL and restart (stale socket file), bad usage.

use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::time::{Duration, Instant};
use trolley_bus::{Bus, BusConfig, ProcessName, Topic};
use trolley_capture::candump;
use trolley_msgs::{Health, VehicleState, vehicle_flags};
use trolley_tests::{PATIENCE, Proc, workspace_bin};

fn log(name: &str) -> Vec<candump::Record> {
    candump::read_all(&trolley_testdata::read_to_string(&format!(
        "pacmod/logs/{name}"
    )))
    .unwrap()
}

fn wait_socket(path: &Path) {
    let end = Instant::now() + PATIENCE;
    while !path.exists() {
        assert!(
            Instant::now() < end,
            "driver never bound {}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Sends the records as datagrams, 2× faster than recorded (bursts stay apart).
fn play(records: &[candump::Record], to: &Path) {
    let tx = UnixDatagram::unbound().unwrap();
    let start = Instant::now();
    let t0 = records[0].t.0;
    for r in records {
        let due = Duration::from_micros(((r.t.0 - t0) / 2) as u64);
        if let Some(wait) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        tx.send_to(&r.frame.to_bytes(), to).unwrap();
    }
}

#[test]
fn unix_source_publishes_vehicle_state_and_survives_restart() {
    let records = log("synthetic_gem_pacmod3_dbc12.3.0.log");
    let dir = std::env::temp_dir().join(format!("trolley-pacmod-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let sock = dir.join("can.sock");
    let domain = BusConfig::isolated();
    let bus = Bus::open("test_pacmod", &domain).unwrap();
    let vehicle = bus.subscriber::<VehicleState>(Topic::Vehicle).unwrap();
    let health = bus
        .subscriber::<Health>(Topic::Health(ProcessName::Pacmod))
        .unwrap();
    let arg = format!("unix:{}", sock.display());

    let driver = Proc::spawn(&workspace_bin("trolley-pacmod"), &["--can", &arg], &domain);
    wait_socket(&sock);
    // Split at t = 8 s: the injected faults (truncated frame 9.02 s, error frame 10 s) reach the
    // restarted driver.
    let split = records
        .iter()
        .position(|r| r.t.0 >= 1_700_000_008_000_000)
        .unwrap();
    let mut states = Vec::new();
    let (a, b) = records.split_at(split);
    let done = std::sync::atomic::AtomicBool::new(false);
    std::thread::scope(|s| {
        s.spawn(|| {
            play(a, &sock);
            done.store(true, std::sync::atomic::Ordering::Relaxed);
        });
        let end = Instant::now() + 2 * PATIENCE;
        while Instant::now() < end && !done.load(std::sync::atomic::Ordering::Relaxed) {
            vehicle.drain(|v| states.push(*v)).unwrap();
            std::thread::sleep(Duration::from_millis(5));
        }
    });
    std::thread::sleep(Duration::from_millis(50));
    vehicle.drain(|v| states.push(*v)).unwrap();
    assert!(states.len() >= 115, "{} states", states.len());
    assert!(states.iter().all(|s| s.protocol == 3));
    assert!(
        states
            .iter()
            .any(|s| s.speed_mps > 1.0 && s.flags & vehicle_flags::SPEED_VALID != 0)
    );
    assert!(
        states
            .iter()
            .any(|s| s.steering_wheel_manual_rad.abs() > 1.0),
        "the steering sweep"
    );

    // SIGKILL: the socket file stays behind; the restarted driver must bind anyway.
    driver.signal(libc::SIGKILL);
    drop(driver);
    assert!(sock.exists(), "stale socket file left by the crash");
    let mut driver = Proc::spawn(&workspace_bin("trolley-pacmod"), &["--can", &arg], &domain);
    std::thread::sleep(Duration::from_millis(300));
    play(b, &sock);
    let mut last = None;
    let end = Instant::now() + PATIENCE;
    while Instant::now() < end {
        vehicle.drain(|v| last = Some(*v)).unwrap();
        if last.is_some_and(|v: VehicleState| {
            v.gear == trolley_msgs::Gear::Park as u8 && v.speed_mps == 0.0 && v.header.seq > 100
        }) {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let last = last.expect("states after restart");
    assert_eq!(
        (last.gear, last.speed_mps),
        (trolley_msgs::Gear::Park as u8, 0.0),
        "parked at the end of the run"
    );

    // Health counts the bad frames of the second half (truncated frame at 9.02 s, error frame at 10 s).
    let mut steering_hz = 0.0f64;
    let h = {
        let end = Instant::now() + PATIENCE;
        loop {
            let mut got = None;
            health
                .drain(|h| {
                    steering_hz = steering_hz.max(h.get("hz_steering_rpt").unwrap_or(0.0));
                    got = Some(*h);
                })
                .unwrap();
            if let Some(h) = got.filter(|h| h.get("frames").unwrap_or(0.0) >= b.len() as f64) {
                break h;
            }
            assert!(Instant::now() < end, "no health with all frames");
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    assert!(
        steering_hz > 20.0,
        "per-id rate of the steering report: {steering_hz} Hz (≈ 60 at 2× replay)"
    );
    assert_eq!(h.get("malformed"), Some(1.0));
    assert_eq!(h.get("bus_errors"), Some(1.0));
    assert!(h.get("commands").unwrap() > 0.0);
    assert_eq!(h.get("protocol"), Some(3.0));
    driver.signal(libc::SIGTERM);
    assert!(driver.wait_exit(PATIENCE).unwrap().success());
    assert!(!sock.exists(), "socket removed on clean exit");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn candump_replay_ends_cleanly_and_bad_usage_exits_2() {
    let log = trolley_testdata::path("pacmod/logs/synthetic_gem_pacmod2_dbc2.0.1.log");
    let domain = BusConfig::isolated();
    let mut p = Proc::spawn(
        &workspace_bin("trolley-pacmod"),
        &["--can", &format!("candump:{}", log.display())],
        &domain,
    );
    assert!(p.wait_exit(PATIENCE).expect("replay ends").success());
    for (args, needle) in [
        (vec!["--can", "bad/name"], "--can"),
        (vec!["--protocol", "pacmod9"], "--protocol"),
        (vec!["--can", "candump:/no/such/file.log"], "no such file"),
    ] {
        let out = std::process::Command::new(workspace_bin("trolley-pacmod"))
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(needle) && err.trim().lines().count() == 1,
            "{args:?}: {err}"
        );
    }
}

#[test]
fn pacmod_decode_cli_follows_the_contract() {
    let log = trolley_testdata::path("pacmod/logs/synthetic_gem_pacmod2_dbc2.0.1.log");
    let out = std::process::Command::new(workspace_bin("trolley"))
        .args(["pacmod", "decode", log.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success());
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(trolley_tests::json)
        .collect();
    assert_eq!(lines.len(), 4320);
    let steer = lines
        .iter()
        .find(|l| l["msg"] == "steering_rpt" && l["manual_input"].as_f64().unwrap() > 1.0)
        .unwrap();
    assert_eq!(steer["id"], 110);
    assert!(steer["t"].as_f64().unwrap() > 1.7e9);
    let global = lines.iter().find(|l| l["msg"] == "global_rpt").unwrap();
    assert!(global["pacmod_status"].is_boolean());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("frames 4923 decoded 4320 unknown 1 malformed 1"),
        "{err}"
    );
    let out = std::process::Command::new(workspace_bin("trolley"))
        .args([
            "pacmod",
            "decode",
            "--protocol",
            "pacmod3",
            log.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(
        String::from_utf8(out.stdout).unwrap().lines().count() < 100,
        "PacMOD 2 ids under the PacMOD 3 map decode (almost) nothing"
    );
}
