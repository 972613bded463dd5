//! `trolley-vn300` against a fake VN-300 on a pseudo-terminal: configuration dialogue (with a
//! `$VNERR`), published values and frames, unplug and reconnect, clean shutdown.

use std::time::{Duration, Instant};
use trolley_bus::{Bus, BusConfig, ProcessName, Topic};
use trolley_msgs::{GnssFix, Health, ImuSample, InsSolution, gnss_valid, imu_valid, ins_valid};
use trolley_tests::fake_vn300::{FakeVn300, truth};
use trolley_tests::pty::Pty;
use trolley_tests::{PATIENCE, Proc, workspace_bin};

fn wait_for<T>(what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let end = Instant::now() + PATIENCE;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < end, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The newest health report that `ok` accepts, waiting for one.
fn newest_health(
    what: &str,
    health: &trolley_bus::Subscriber<Health>,
    ok: impl Fn(&Health) -> bool,
) -> Health {
    wait_for(what, || {
        let mut last = None;
        health.drain(|h| last = Some(*h)).unwrap();
        last.filter(|h| ok(h))
    })
}

/// SIGTERM ends the driver with success.
fn stops_cleanly(driver: &mut Proc) {
    driver.signal(libc::SIGTERM);
    assert!(
        driver
            .wait_exit(PATIENCE)
            .expect("exits on SIGTERM")
            .success()
    );
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn configures_publishes_converted_values_and_survives_unplug() {
    let dir = std::env::temp_dir().join(format!("trolley-vn300-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("vectornav");
    let capture = dir.join("vn300.cap");
    let domain = BusConfig::isolated();
    let bus = Bus::open("test_vn300", &domain).unwrap();
    let imu = bus.subscriber::<ImuSample>(Topic::Imu).unwrap();
    let ins = bus.subscriber::<InsSolution>(Topic::Ins).unwrap();
    let gnss = bus.subscriber::<GnssFix>(Topic::Gnss).unwrap();
    let health = bus
        .subscriber::<Health>(Topic::Health(ProcessName::Vn300))
        .unwrap();

    let pty = Pty::open(&link).unwrap();
    let sensor = FakeVn300::start(pty.master, false);
    let mut driver = Proc::spawn(
        &workspace_bin("trolley-vn300"),
        &[
            "--port",
            link.to_str().unwrap(),
            "--configure",
            "--capture",
            capture.to_str().unwrap(),
        ],
        &domain,
    );

    // The configuration dialogue (`docs/protocols.md#54-the-golf-cart-configuration`), with
    // the fallback after $VNERR.
    let s = wait_for("IMU samples", || imu.latest().unwrap());
    let cmds = sensor.commands.lock().unwrap().clone();
    for want in [
        "$VNASY,0*4F",
        "$VNWRG,06,0,1*71",
        "$VNWRG,06,0*6C",
        "$VNWRG,75,1,4,05,0003,06DC*5A",
        "$VNWRG,76,1,8,31,0003,0146,061B*09",
        "$VNWRG,77,1,80,49,0003,36BE,003A*31",
        "$VNASY,1*4E",
    ] {
        assert!(cmds.iter().any(|c| c == want), "{want} not sent: {cmds:?}");
    }

    // IMU: FRD → FLU, uncompensated, deltas in rad.
    assert!(
        s.header
            .has(imu_valid::ACCEL | imu_valid::GYRO | imu_valid::DELTAS | imu_valid::TEMPERATURE)
    );
    assert!(!s.header.has(imu_valid::COMPENSATED));
    let a = truth::ACCEL_FRD.map(|x| x as f64);
    assert_eq!(s.accel, [a[0], -a[1], -a[2]]);
    assert!(close(
        s.delta_theta[1],
        -(0.2f32 as f64).to_radians(),
        1e-12
    ));
    assert!(s.header.sensor_time_ns >= 1_000_000_000);
    assert!(s.header.host_mono_ns > 0 && s.header.host_real_ns > 0);

    // INS: yaw 30° from north → 60° from east; pitch sign flips; velocity NED → ENU.
    let i = wait_for("INS", || ins.latest().unwrap());
    assert!(
        i.header.has(
            ins_valid::ATTITUDE | ins_valid::POSITION | ins_valid::VELOCITY | ins_valid::STATUS
        )
    );
    assert!(
        close(i.ypr[0], 60f64.to_radians(), 1e-6),
        "yaw {}",
        i.ypr[0]
    );
    assert!(close(i.ypr[1], -2f64.to_radians(), 1e-6));
    assert!(close(i.ypr[2], -1f64.to_radians(), 1e-6));
    assert_eq!(i.velocity_enu, [2.0, 1.0, -0.5]);
    assert_eq!(
        (i.lat_deg, i.lon_deg, i.alt_m),
        (truth::LLA[0], truth::LLA[1], truth::LLA[2])
    );
    assert_eq!(i.mode, 2);
    assert!(close(i.attitude_std_rpy[2], 0.5f64.to_radians(), 1e-7));

    // GNSS: both receivers, σ reordered to ENU.
    let mut fixes = Vec::new();
    wait_for("both receivers", || {
        gnss.drain(|f| fixes.push(*f)).unwrap();
        (fixes.iter().any(|f| f.header.source == 1) && fixes.iter().any(|f| f.header.source == 2))
            .then_some(())
    });
    let g1 = fixes.iter().find(|f| f.header.source == 1).unwrap();
    assert!(g1.header.has(
        gnss_valid::POSITION | gnss_valid::VELOCITY | gnss_valid::POSITION_STD | gnss_valid::TIME
    ));
    assert_eq!(g1.position_std_enu, [1.0, 1.5, 3.0]);
    assert_eq!((g1.num_sats, g1.fix_type, g1.week), (12, 3, 2345));

    // Unplug: health shows it, nothing is published; plug a new "device" under the same name.
    sensor.unplug();
    std::fs::remove_file(&link).unwrap(); // udev removes /dev/vectornav on unplug
    wait_for("health: port closed", || {
        let mut closed = None;
        health
            .drain(|h| closed = Some(h.get("port_open") == Some(0.0)))
            .unwrap();
        closed.filter(|c| *c)
    });
    std::thread::sleep(Duration::from_millis(200));
    imu.drain(|_| {}).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(
        imu.drain(|_| {}).unwrap().samples,
        0,
        "nothing stale is published while unplugged"
    );

    let pty2 = Pty::open(&link).unwrap();
    let sensor2 = FakeVn300::start(pty2.master, false);
    wait_for("IMU after reconnect", || imu.latest().unwrap());
    assert!(
        sensor2
            .commands
            .lock()
            .unwrap()
            .iter()
            .any(|c| c.starts_with("$VNASY,1")),
        "reconfigured"
    );
    let h = newest_health("health after reconnect", &health, |h| {
        h.get("port_open") == Some(1.0) && h.get("imu_hz").unwrap_or(0.0) > 0.0
    });
    assert!(h.get("connects").unwrap() >= 2.0);
    assert!(
        h.last_error_text().contains("read") || h.last_error_text().contains("open"),
        "{}",
        h.last_error_text()
    );

    stops_cleanly(&mut driver);
    sensor2.unplug();

    // The capture reads back through the decoder: every chunk has a timestamp.
    let text = std::fs::read_to_string(&capture).unwrap();
    let chunks = trolley_capture::serial::read_all(text.as_bytes()).unwrap();
    assert!(chunks.len() > 10 && chunks.iter().all(|c| c.t.is_some()));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_flags_and_config_exit_2_naming_them() {
    let out = std::process::Command::new(workspace_bin("trolley-vn300"))
        .args(["--baud", "12345"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--baud"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dir = std::env::temp_dir().join(format!("trolley-vn300-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("bad.toml");
    std::fs::write(&cfg, "[sensor]\nimu_output_hz = 10\n").unwrap();
    let out = std::process::Command::new(workspace_bin("trolley-vn300"))
        .args(["--config", cfg.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("sensor.imu_output_hz") && err.trim().lines().count() == 1,
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A full disk under `--capture` (here /dev/full) stops the capture, never the driver: the IMU
/// keeps coming, the health says the capture failed, SIGTERM ends it cleanly.
#[test]
fn a_full_disk_under_the_capture_costs_the_capture_not_the_driver() {
    let dir = std::env::temp_dir().join(format!("trolley-vn300-full-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("vectornav");
    let domain = BusConfig::isolated();
    let bus = Bus::open("test_vn300_full", &domain).unwrap();
    let imu = bus.subscriber::<ImuSample>(Topic::Imu).unwrap();
    let health = bus
        .subscriber::<Health>(Topic::Health(ProcessName::Vn300))
        .unwrap();
    let pty = Pty::open(&link).unwrap();
    let sensor = FakeVn300::start(pty.master, true);
    let mut driver = Proc::spawn(
        &workspace_bin("trolley-vn300"),
        &["--port", link.to_str().unwrap(), "--capture", "/dev/full"],
        &domain,
    );
    wait_for("health: capture failed", || {
        let mut failed = None;
        health
            .drain(|h| failed = Some(h.get("capture_lost_chunks").unwrap_or(0.0) > 0.0))
            .unwrap();
        failed.filter(|f| *f)
    });
    let before = wait_for("IMU", || imu.latest().unwrap()).header.seq;
    let after = wait_for("IMU after the failure", || {
        imu.latest().unwrap().filter(|s| s.header.seq > before + 50)
    });
    assert!(after.header.seq > before);
    let h = newest_health("health", &health, |_| true);
    assert_eq!(h.get("port_open"), Some(1.0), "the port stayed open");
    assert_eq!(h.get("connects"), Some(1.0), "no reconnect");
    assert!(h.get("capture_lost_chunks").unwrap_or(0.0) > 0.0);
    assert!(
        h.last_error_text().contains("--capture /dev/full"),
        "{}",
        h.last_error_text()
    );
    stops_cleanly(&mut driver);
    sensor.unplug();
    let _ = std::fs::remove_dir_all(&dir);
}
