//! The real SocketCAN path, on a kernel with vcan (run by `.ci/vcan-guest` inside a QEMU
//! guest where `vcan0` is up): `canplayer` replays a PacMOD 3 log segment onto vcan0 and
//! `trolley-pacmod --can vcan0` must publish what the log says; after detection the kernel's
//! exact-id filters drop the autonomy computer's command frames; a truncated report is
//! counted; the interface going down is reported and the driver recovers when it returns.
#![cfg(feature = "vcan-tests")]

use std::process::Command;
use std::time::{Duration, Instant};
use trolley_bus::{Bus, BusConfig, ProcessName, Topic};
use trolley_msgs::{Health, VehicleState};
use trolley_tests::{Proc, workspace_bin};

fn log_path() -> String {
    std::env::var("TROLLEY_VCAN_LOG").expect("TROLLEY_VCAN_LOG: the log segment to replay")
}

fn health_where(
    sub: &trolley_bus::Subscriber<Health>,
    what: &str,
    pred: impl Fn(&Health) -> bool,
) -> Health {
    let end = Instant::now() + Duration::from_secs(20);
    loop {
        let mut hit = None;
        sub.drain(|h| {
            if pred(h) {
                hit = Some(*h);
            }
        })
        .unwrap();
        if let Some(h) = hit {
            return h;
        }
        assert!(Instant::now() < end, "timed out waiting for health: {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn pacmod_driver_on_real_socketcan() {
    let domain = BusConfig::isolated();
    let bus = Bus::open("test_vcan", &domain).unwrap();
    let vehicle = bus.subscriber::<VehicleState>(Topic::Vehicle).unwrap();
    let health = bus
        .subscriber::<Health>(Topic::Health(ProcessName::Pacmod))
        .unwrap();
    let mut driver = Proc::spawn(
        &workspace_bin("trolley-pacmod"),
        &["--can", "vcan0"],
        &domain,
    );
    health_where(&health, "source open", |h| {
        h.get("source_open") == Some(1.0)
    });

    let mut player = Command::new("canplayer")
        .args(["-I", &log_path(), "vcan0=can0"])
        .spawn()
        .expect("canplayer");
    let mut states = Vec::new();
    let status = loop {
        vehicle.drain(|v| states.push(*v)).unwrap();
        if let Some(st) = player.try_wait().unwrap() {
            break st;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "canplayer failed");
    std::thread::sleep(Duration::from_millis(300));
    vehicle.drain(|v| states.push(*v)).unwrap();
    eprintln!("{} vehicle states", states.len());
    assert!(states.len() > 100, "{} states", states.len());
    assert!(states.iter().all(|s| s.protocol == 3));
    assert!(
        states.iter().any(|s| s.speed_mps > 3.0),
        "the log drives up to 5 m/s"
    );
    assert!(
        states.iter().any(|s| s.steering_wheel_manual_rad > 2.0)
            && states.iter().any(|s| s.steering_wheel_manual_rad < -2.0),
        "the ±3 rad sweep"
    );
    // Kernel timestamps: receive times are wall-clock and increase.
    assert!(
        states
            .windows(2)
            .all(|w| w[1].header.host_real_ns >= w[0].header.host_real_ns)
    );

    let h = health_where(&health, "all frames counted", |h| {
        h.get("malformed") == Some(1.0)
    });
    let lines = std::fs::read_to_string(log_path()).unwrap().lines().count() as f64;
    // Command frames of the autonomy computer in the segment (PacMOD 3 ids 0x080, 0x1xx).
    let commands_in_log = std::fs::read_to_string(log_path())
        .unwrap()
        .lines()
        .filter_map(|l| {
            l.split_whitespace()
                .nth(2)?
                .split_once('#')
                .map(|(id, _)| id.to_string())
        })
        .filter(|id| id == "080" || (id.len() == 3 && id.starts_with('1')))
        .count() as f64;
    eprintln!(
        "health: frames {:?} decoded {:?} commands {:?} (log: {lines} lines, {commands_in_log} commands)",
        h.get("frames"),
        h.get("decoded"),
        h.get("commands")
    );
    assert!(commands_in_log > 50.0);
    // Before detection every frame is read, commands too (how many depends on how fast the
    // guest replays: 12 in one CI run); after it the exact-id filter drops them, so only a few
    // of the log's commands may be counted.
    assert!(
        h.get("commands").unwrap() < commands_in_log * 0.05,
        "the exact-id filter must drop command frames after detection"
    );
    assert!(h.get("frames").unwrap() < lines - commands_in_log + 10.0);

    // Interface down: reported; up again: recovered without a restart.
    assert!(
        Command::new("ip")
            .args(["link", "set", "vcan0", "down"])
            .status()
            .unwrap()
            .success()
    );
    health_where(&health, "source closed", |h| {
        h.get("source_open") == Some(0.0)
    });
    assert!(
        Command::new("ip")
            .args(["link", "set", "vcan0", "up"])
            .status()
            .unwrap()
            .success()
    );
    health_where(&health, "source reopened", |h| {
        h.get("source_open") == Some(1.0)
    });
    driver.signal(libc::SIGTERM);
    assert!(
        driver
            .wait_exit(Duration::from_secs(5))
            .expect("exits")
            .success()
    );
}
