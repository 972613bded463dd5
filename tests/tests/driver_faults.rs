//! Hostile bytes and frames into the drivers, as processes:
//!
//! * `trolley-vn300` on a pty: bursts of random bytes, a wrong baud rate (nothing but garbage
//!   with sync bytes in it), a packet cut at every possible byte followed by a whole one, the
//!   port closed and reopened — the driver keeps running, counts, and publishes exactly the
//!   whole packets;
//! * `trolley-pacmod` on `unix:`: a 10 000 frames/s burst of reports mixed with unknown ids,
//!   truncated frames and error frames — the driver keeps running and counts each kind.

use std::io::Write;
use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};
use trolley_bus::{Bus, BusConfig, ProcessName, Topic};
use trolley_capture::candump::{CanFrame, ERR_FLAG};
use trolley_msgs::{Health, ImuSample, VehicleState};
use trolley_tests::pty::Pty;
use trolley_tests::{PATIENCE, Proc, Rng, workspace_bin};

/// The golf-cart IMU packet tagged with `tag` in accel x (FLU = FRD x), m/s².
fn tagged_imu(tag: u32) -> Vec<u8> {
    let mut m = ImuSample {
        accel: [tag as f64, 0.0, 9.8],
        gyro: [0.0, 0.0, 0.01],
        ..ImuSample::default()
    };
    m.header.sensor_time_ns = 1_000_000_000 + tag as u64 * 10_000_000;
    trolley_sim::wire::imu_packet(&m)
}

fn latest_health(sub: &trolley_bus::Subscriber<Health>, until: impl Fn(&Health) -> bool) -> Health {
    let end = Instant::now() + PATIENCE;
    loop {
        let mut got = None;
        sub.drain(|h| got = Some(*h)).unwrap();
        if let Some(h) = got.filter(|h| until(h)) {
            return h;
        }
        assert!(Instant::now() < end, "no health report as expected");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn vn300_driver_survives_garbage_cut_packets_and_reopen_publishing_only_whole_packets() {
    let dir = std::env::temp_dir().join(format!("trolley-serial-faults-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("vectornav");
    let domain = BusConfig::isolated();
    let bus = Bus::open("serial_faults", &domain).unwrap();
    let imu = bus.subscriber::<ImuSample>(Topic::Imu).unwrap();
    let health = bus
        .subscriber::<Health>(Topic::Health(ProcessName::Vn300))
        .unwrap();
    let mut pty = Pty::open(&link).unwrap();
    let mut driver = Proc::spawn(
        &workspace_bin("trolley-vn300"),
        &["--port", link.to_str().unwrap()],
        &domain,
    );
    let mut published: Vec<u32> = Vec::new();
    let drain = |published: &mut Vec<u32>| {
        imu.drain(|m| published.push(m.accel[0] as u32)).unwrap();
    };
    // The driver opens the port: the first whole packet arrives.
    let mut sent: Vec<u32> = Vec::new();
    let mut tag = 0u32;
    let end = Instant::now() + PATIENCE;
    while published.is_empty() {
        assert!(Instant::now() < end, "the driver never published");
        tag += 1;
        let _ = pty.master.write_all(&tagged_imu(tag));
        sent.push(tag);
        std::thread::sleep(Duration::from_millis(20));
        drain(&mut published);
    }
    sent.retain(|t| published.contains(t) || *t > published[0]);
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let write_paced = |pty: &mut Pty, bytes: &[u8]| {
        for chunk in bytes.chunks(4096) {
            pty.master.write_all(chunk).unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
    };
    // 1. Bursts of random bytes between whole packets.
    for _ in 0..20 {
        let burst = rng.bytes(8192, 0);
        write_paced(&mut pty, &burst);
        tag += 1;
        write_paced(&mut pty, &tagged_imu(tag));
        sent.push(tag);
        drain(&mut published);
    }
    // 2. A wrong baud rate: garbage with a sync byte every 37 bytes, 256 KiB.
    let garbage = rng.bytes(256 * 1024, 37);
    write_paced(&mut pty, &garbage);
    // 3. A packet cut at every possible byte, each followed by a whole packet.
    let whole_len = tagged_imu(1).len();
    for cut in 1..whole_len {
        tag += 1;
        let p = tagged_imu(tag);
        write_paced(&mut pty, &p[..cut]);
        tag += 1;
        write_paced(&mut pty, &tagged_imu(tag));
        sent.push(tag);
        std::thread::sleep(Duration::from_millis(2));
        drain(&mut published);
    }
    // 4. The port closed and reopened (the adapter unplugged and plugged back).
    drop(pty);
    std::thread::sleep(Duration::from_millis(300));
    let mut pty = Pty::open(&link).unwrap();
    let end = Instant::now() + PATIENCE;
    let before = published.len();
    while published.len() == before {
        assert!(Instant::now() < end, "nothing after the port came back");
        tag += 1;
        let _ = pty.master.write_all(&tagged_imu(tag));
        sent.push(tag);
        std::thread::sleep(Duration::from_millis(50));
        drain(&mut published);
    }
    std::thread::sleep(Duration::from_millis(200));
    drain(&mut published);

    // Only whole packets were published, each once; none was lost after the first.
    let cut_tags: Vec<u32> = published
        .iter()
        .copied()
        .filter(|t| !sent.contains(t))
        .collect();
    assert!(cut_tags.is_empty(), "published cut packets {cut_tags:?}");
    let mut dedup = published.clone();
    dedup.dedup();
    assert_eq!(dedup.len(), published.len(), "a packet published twice");
    let missing: Vec<u32> = sent
        .iter()
        .copied()
        .filter(|t| *t >= published[0] && !published.contains(t))
        .collect();
    // Packets written while the port was closed cannot arrive; everything else must.
    assert!(
        missing.len() <= 3,
        "{} whole packets lost: {missing:?}",
        missing.len()
    );
    let h = latest_health(&health, |h| h.get("connects").unwrap_or(0.0) >= 2.0);
    eprintln!(
        "{whole_len}-byte packet cut at each position; published {} of {} whole packets; crc failures {:?}, bad headers {:?}, bytes skipped {:?}, connects {:?}",
        published.len(),
        sent.len(),
        h.get("crc_failures"),
        h.get("bad_headers"),
        h.get("bytes_skipped"),
        h.get("connects")
    );
    assert!(h.get("crc_failures").unwrap() + h.get("bad_headers").unwrap() > 100.0);
    assert!(h.get("bytes_skipped").unwrap() > 256.0 * 1024.0);
    assert!(
        driver.child.try_wait().unwrap().is_none(),
        "the driver is alive"
    );
    driver.signal(libc::SIGTERM);
    assert!(driver.wait_exit(PATIENCE).unwrap().success());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn pacmod_driver_counts_a_10k_frames_per_second_burst_of_mixed_frames() {
    let dir = std::env::temp_dir().join(format!("trolley-can-faults-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let sock = dir.join("can.sock");
    let domain = BusConfig::isolated();
    let bus = Bus::open("can_faults", &domain).unwrap();
    let vehicle = bus.subscriber::<VehicleState>(Topic::Vehicle).unwrap();
    let health = bus
        .subscriber::<Health>(Topic::Health(ProcessName::Pacmod))
        .unwrap();
    let arg = format!("unix:{}", sock.display());
    let mut driver = Proc::spawn(&workspace_bin("trolley-pacmod"), &["--can", &arg], &domain);
    let end = Instant::now() + PATIENCE;
    while !sock.exists() {
        assert!(Instant::now() < end, "no socket");
        std::thread::sleep(Duration::from_millis(10));
    }
    let tx = UnixDatagram::unbound().unwrap();
    let report = trolley_sim::wire::pacmod_frames(&trolley_sim::sensors::PacmodSample {
        steering_wheel: 1.0,
        speed: 3.0,
        gear: 3,
        shift_report: true,
    });
    let (mut reports, mut unknown, mut truncated, mut errors) = (0u64, 0u64, 0u64, 0u64);
    let mut rng = Rng(12345);
    let start = Instant::now();
    let total = 10_000u64;
    for k in 0..total {
        let frame = match rng.next_u64() % 10 {
            0 => {
                unknown += 1;
                CanFrame::new(0x6F0 + (k % 7) as u32, &[1, 2, 3])
            }
            1 => {
                truncated += 1;
                let (id, data) = &report[k as usize % report.len()];
                CanFrame::new(*id as u32, &data[..1])
            }
            2 => {
                errors += 1;
                CanFrame::from_raw(ERR_FLAG | 0x040, 8, [0; 8])
            }
            _ => {
                reports += 1;
                let (id, data) = &report[k as usize % report.len()];
                CanFrame::new(*id as u32, data)
            }
        };
        tx.send_to(&frame.to_bytes(), &sock).unwrap();
        // 10 000 frames/s: a batch of 100 every 10 ms.
        if k % 100 == 99 {
            let due = start + Duration::from_micros((k + 1) * 100);
            if let Some(w) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(w);
            }
        }
    }
    let took = start.elapsed();
    let h = latest_health(&health, |h| h.get("frames").unwrap_or(0.0) >= total as f64);
    let mut states = 0;
    vehicle.drain(|_| states += 1).unwrap();
    eprintln!(
        "{total} frames in {took:?}: frames {:?}, decoded {:?}, unknown {:?}, malformed {:?}, bus errors {:?}; {states} vehicle states",
        h.get("frames"),
        h.get("decoded"),
        h.get("unknown"),
        h.get("malformed"),
        h.get("bus_errors")
    );
    assert_eq!(h.get("frames"), Some(total as f64));
    assert_eq!(h.get("unknown"), Some(unknown as f64));
    assert_eq!(h.get("malformed"), Some(truncated as f64));
    assert_eq!(h.get("bus_errors"), Some(errors as f64));
    assert!(h.get("decoded").unwrap() >= reports as f64);
    assert!(states > 0, "vehicle states published during the burst");
    assert!(
        driver.child.try_wait().unwrap().is_none(),
        "the driver is alive"
    );
    driver.signal(libc::SIGTERM);
    assert!(driver.wait_exit(PATIENCE).unwrap().success());
    let _ = std::fs::remove_dir_all(&dir);
}

/// An IMU packet with the sensor time `sensor_ns` (TimeStartup).
fn imu_at(sensor_ns: u64) -> Vec<u8> {
    let mut m = ImuSample {
        accel: [0.0, 0.0, 9.8],
        ..ImuSample::default()
    };
    m.header.sensor_time_ns = sensor_ns;
    trolley_sim::wire::imu_packet(&m)
}

#[test]
fn vn300_health_reports_the_sensor_clock_its_jitter_and_a_reboot() {
    let dir = std::env::temp_dir().join(format!("trolley-serial-clock-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("vectornav");
    let domain = BusConfig::isolated();
    let bus = Bus::open("serial_clock", &domain).unwrap();
    let health = bus
        .subscriber::<Health>(Topic::Health(ProcessName::Vn300))
        .unwrap();
    let mut pty = Pty::open(&link).unwrap();
    let mut driver = Proc::spawn(
        &workspace_bin("trolley-vn300"),
        &["--port", link.to_str().unwrap()],
        &domain,
    );
    // 100 Hz for 2 s on time, then a 40 ms stall delivered in one burst (a USB adapter).
    let period = Duration::from_millis(10);
    let (start, boot) = (Instant::now(), 5_000_000_000u64);
    let mut k = 0u64;
    let send = |pty: &mut Pty, k: u64, base: u64| {
        let _ = pty.master.write_all(&imu_at(base + k * 10_000_000));
    };
    while start.elapsed() < Duration::from_secs(2) {
        send(&mut pty, k, boot);
        k += 1;
        std::thread::sleep(period);
    }
    std::thread::sleep(Duration::from_millis(40));
    for _ in 0..5 {
        send(&mut pty, k, boot);
        k += 1;
    }
    let h = latest_health(&health, |h| h.get("clock_jitter_ms").unwrap_or(0.0) > 20.0);
    assert_eq!(h.get("clock_relocks"), Some(0.0));
    let offset = h
        .get("clock_offset_s")
        .expect("the offset once packets came");
    // The sensor booted `boot` before its first packet; host − sensor is the host's monotonic
    // time of that boot (within the transport's least delay).
    let first_host_s =
        (trolley_msgs::now_monotonic_ns() as f64 * 1e-9) - start.elapsed().as_secs_f64();
    assert!(
        (offset - (first_host_s - boot as f64 * 1e-9)).abs() < 0.05,
        "offset {offset} s"
    );
    // The sensor reboots: its time starts again near 0.
    let reboot = Instant::now();
    let mut j = 0u64;
    while reboot.elapsed() < Duration::from_millis(1500) {
        send(&mut pty, j, 100_000_000);
        j += 1;
        std::thread::sleep(period);
    }
    let h = latest_health(&health, |h| h.get("clock_relocks").unwrap_or(0.0) >= 1.0);
    eprintln!(
        "vn300 clock: offset {:?} s, jitter {:?} ms, relocks {:?}, outliers {:?}",
        h.get("clock_offset_s"),
        h.get("clock_jitter_ms"),
        h.get("clock_relocks"),
        h.get("clock_outliers")
    );
    assert_eq!(
        h.get("clock_relocks"),
        Some(1.0),
        "one re-lock for one reboot"
    );
    driver.signal(libc::SIGTERM);
    assert!(driver.wait_exit(PATIENCE).unwrap().success());
    let _ = std::fs::remove_dir_all(&dir);
}
