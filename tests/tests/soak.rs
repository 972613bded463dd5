//! Soak: an hour of simulated driving (`TROLLEY_SOAK_MINUTES`, default 60), faster than real
//! time, through the drivers' own decoding code (VN-300 framer and conversion, PacMOD core)
//! into the estimator, with faults injected at random: corrupted, dropped, truncated and
//! duplicated serial chunks, garbage bursts, NaN/∞/huge values on the wire, host time going
//! backwards or jumping an hour ahead, GNSS/INS outages, PacMOD silence, truncated, unknown and
//! error CAN frames. No panic, no NaN in any pose, resident memory flat, and the pose still
//! tracks the truth at the end.

use trolley_capture::candump::{CanFrame, ERR_FLAG};
use trolley_fusion::Dimensions;
use trolley_fusion::{Estimator, FusionConfig, Input, InputStatus, Nanos, Source};
use trolley_ingest::pacmod::Core;
use trolley_ingest::pacmod::Received;
use trolley_ingest::vn300::{HostTime, convert};
use trolley_pacmod_proto::vehicle::VehicleConfig;
use trolley_sim::sensors::{Event, SensorConfig, Sensors, TICK_S};
use trolley_sim::{Scenario, World, WorldConfig, wire};
use trolley_tests::Rng;
use trolley_vn300_proto::Framer;

fn resident_kib() -> u64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap_or_default();
    let pages: u64 = statm
        .split_whitespace()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    pages * 4
}

/// A hostile value for a field: NaN, ±∞, huge or denormal.
fn hostile(rng: &mut Rng) -> f64 {
    [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, 1e-310][rng.below(5)]
}

#[test]
fn an_hour_of_driving_with_random_faults_stays_finite_and_flat() {
    // The planar filter, then the 3D filter (one after the other: RSS is per process).
    soak(2);
    soak(3);
}

fn soak(dimensions: u8) {
    let minutes: f64 = std::env::var("TROLLEY_SOAK_MINUTES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(60.0);
    let w = WorldConfig::default();
    let mut world = World::new(w, Scenario::campus_loop());
    let mut sensors = Sensors::new(SensorConfig::harsh(), w, 77);
    let mut est = Estimator::new(FusionConfig {
        dimensions: Dimensions::from_number(dimensions).unwrap(),
        datum: trolley_fusion::config::DatumSection::at(w.datum),
        ..FusionConfig::default()
    });
    let mut framer = Framer::new();
    let mut core = Core::new(None, VehicleConfig::default(), 5_000);
    let mut rng = Rng(0xdead_beef_cafe_f00d);
    let epoch_ns: u64 = 1_700_000_000_000_000_000;
    let ticks = (minutes * 60.0 / TICK_S) as u64;
    let (mut faults, mut poses, mut inputs) = (0u64, 0u64, 0u64);
    // Faults injected, by kind: hostile IMU and INS values, inputs stamped an hour ahead.
    let (mut imu_faults, mut ins_faults, mut ahead_inputs) = (0u64, 0u64, 0u64);
    let mut behind_inputs = 0u64;
    let mut serial_bytes = 0u64;
    let (mut rss_10min, mut worst_err_end) = (0u64, 0.0f64);
    let mut states = Vec::new();
    for k in 0..ticks {
        world.step(TICK_S);
        let truth = world.truth();
        let t_ns = epoch_ns + (truth.t * 1e9) as u64;
        let minute = truth.t / 60.0;
        // Outages: 30 s without GNSS or INS every 10 min, 6 s without PacMOD every 15 min
        // (not at the same time: the IMU alone is no position sensor).
        let gnss_ins_out = (minute % 10.0) > 9.5;
        let pacmod_out = (7.0..7.1).contains(&(minute % 15.0));
        let mut bytes = Vec::with_capacity(512);
        let mut fixes = Vec::new();
        for ev in sensors.step(&truth) {
            match ev {
                Event::Imu(mut m) => {
                    if rng.chance(1e-3) {
                        m.accel[rng.below(3)] = hostile(&mut rng);
                        faults += 1;
                        imu_faults += 1;
                    }
                    bytes.extend(wire::imu_packet(&m));
                }
                Event::Ins(mut m) if !gnss_ins_out => {
                    if rng.chance(2e-3) {
                        m.lat_deg = hostile(&mut rng);
                        faults += 1;
                        ins_faults += 1;
                    }
                    bytes.extend(wire::ins_packet(&m));
                }
                Event::Gnss(m) if !gnss_ins_out => fixes.push(m),
                Event::Pacmod(p) if !pacmod_out => {
                    for (id, data) in wire::pacmod_frames(&p) {
                        let mut f = CanFrame::new(id as u32, &data);
                        match rng.below(1000) {
                            0..=4 => f = CanFrame::new(id as u32, &data[..1]),
                            5..=9 => f = CanFrame::new(0x6F0, &data),
                            10..=11 => f = CanFrame::from_raw(ERR_FLAG | 0x004, 8, [0; 8]),
                            12 => continue,
                            _ => {}
                        }
                        let rx = Received {
                            t_us: (t_ns / 1000) as i64,
                            mono_ns: 0,
                            frame: f,
                        };
                        core.on_frame(rx, &mut states);
                    }
                }
                _ => {}
            }
        }
        if let Some(a) = fixes.iter().find(|f| f.header.source == 1) {
            bytes.extend(wire::gnss_packet(
                a,
                fixes.iter().find(|f| f.header.source == 2),
            ));
        }
        // Serial faults on this tick's chunk.
        match rng.below(10_000) {
            0..=19 => {
                let n = bytes.len().max(1);
                for _ in 0..1 + rng.below(4) {
                    let i = rng.below(n);
                    if let Some(b) = bytes.get_mut(i) {
                        *b ^= 1 << rng.below(8);
                    }
                }
            }
            20..=29 => bytes.clear(),
            30..=39 => {
                let cut = rng.below(bytes.len());
                bytes.truncate(cut);
            }
            40..=49 => {
                let burst: Vec<u8> = (0..1 + rng.below(500))
                    .map(|_| rng.next_u64() as u8)
                    .collect();
                bytes.splice(0..0, burst);
            }
            50..=59 => {
                let copy = bytes.clone();
                bytes.extend(copy);
            }
            _ => {}
        }
        // Host time faults: one chunk an hour ahead or a second behind.
        let host = match rng.below(100_000) {
            0..=1 => t_ns + 3_600_000_000_000,
            2..=9 => t_ns - 1_000_000_000,
            _ => t_ns,
        };
        if host != t_ns {
            faults += 1;
        }
        let ht = HostTime {
            mono_ns: host,
            real_ns: host,
        };
        serial_bytes += bytes.len() as u64;
        framer.push(&bytes, |f| {
            if let Some(Ok(p)) = f.packet().map(|v| v.decode()) {
                let c = convert(&p, ht);
                for i in c
                    .imu
                    .map(Input::Imu)
                    .into_iter()
                    .chain(c.ins.map(Input::Ins))
                    .chain(c.gnss.into_iter().flatten().map(Input::Gnss))
                {
                    est.push(&i);
                    inputs += 1;
                    ahead_inputs += (host > t_ns + 1_000_000_000) as u64;
                    behind_inputs += (host < t_ns) as u64;
                }
            }
        });
        for mut s in states.drain(..) {
            s.header.host_mono_ns = s.header.sensor_time_ns;
            est.push(&Input::Vehicle(s));
            inputs += 1;
        }
        if let Some(p) = est.pose_at(Nanos(t_ns)) {
            poses += 1;
            assert!(
                p.position_enu
                    .iter()
                    .chain(&p.velocity_enu)
                    .chain(&p.ypr)
                    .chain(p.pose_covariance.iter().flatten())
                    .all(|x| x.is_finite()),
                "non-finite pose at {:.1} min: {p:?}",
                minute
            );
            let e = (p.position_enu[0] - truth.east).hypot(p.position_enu[1] - truth.north);
            let settled = (minute % 10.0) < 9.5 && (minute % 10.0) > 10.0 / 60.0;
            if minutes - minute < 1.0 && settled {
                worst_err_end = worst_err_end.max(e);
            }
        }
        if k == (10.0 * 60.0 / TICK_S) as u64 {
            rss_10min = resident_kib();
        }
    }
    let rss_end = resident_kib();
    let s = est.stats();
    let per = |f: fn(&InputStatus) -> u64| Source::ALL.map(|src| f(&s.inputs[src]));
    let (invalid, too_old, from_future) = (
        per(|i| i.invalid),
        per(|i| i.too_old),
        per(|i| i.from_future),
    );
    eprintln!(
        "{dimensions}D: {minutes} min simulated: {inputs} inputs, {faults} value/time faults injected ({imu_faults} IMU, {ins_faults} INS values, {ahead_inputs} inputs an hour ahead; + serial and CAN faults), \
         {poses} poses; refused invalid {:?}, too old {:?}, from the future {:?} ({} stream jumps followed); framer: {:?}; PacMOD: {:?}; \
         worst error in the last minute {worst_err_end:.2} m; RSS {rss_10min} KiB at 10 min → {rss_end} KiB",
        invalid,
        too_old,
        from_future,
        s.time_jumps,
        framer.stats(),
        core.counters(),
    );
    assert!(
        poses as f64 > 0.9 * ticks as f64,
        "poses in {poses} of {ticks} ticks"
    );
    // Every fault was seen where it belongs. Hostile IMU values: four of the five kinds are
    // refused (a denormal is a valid number); a few are lost to serial faults first.
    let inv = invalid;
    assert!(
        inv[0] <= imu_faults && inv[0] as f64 >= 0.6 * imu_faults as f64,
        "IMU refused {} of {imu_faults} hostile samples",
        inv[0]
    );
    assert!(
        inv[2] > 0 && inv[2] <= ins_faults,
        "INS refused {} of {ins_faults}",
        inv[2]
    );
    // The VN-300's messages carry their sensor time: one stamped an hour ahead or a second
    // behind on the host clock is placed at its sensor instant (the sensor clock counts it as
    // an outlier) instead of being lost.
    let clock = est.sensor_clock();
    eprintln!("{dimensions}D sensor clock: {clock:?}");
    assert_eq!(
        from_future.iter().sum::<u64>(),
        0,
        "stamps an hour ahead placed by their sensor time"
    );
    // Every input stamped off the host clock, and only those, is an outlier of the sensor
    // clock.
    if minutes >= 20.0 {
        assert!(
            ahead_inputs > 0 && behind_inputs > 0,
            "the clock faults were injected"
        );
    }
    assert_eq!(
        clock.outliers,
        ahead_inputs + behind_inputs,
        "{clock:?}, {ahead_inputs} inputs an hour ahead, {behind_inputs} a second behind"
    );
    assert_eq!(clock.relocks, 0, "{clock:?}");
    assert_eq!(
        s.time_jumps, 0,
        "single stamps ahead are faults, not a jump of the stream"
    );
    assert_eq!(
        too_old[..3].iter().sum::<u64>(),
        0,
        "VN-300 chunks a second behind placed by their sensor time"
    );
    let fs = framer.stats();
    assert_eq!(fs.bytes, serial_bytes, "the framer saw every byte");
    assert!(fs.crc_failures > 0 && fs.bytes_skipped > 0, "{fs:?}");
    let c = core.counters();
    assert!(
        c.malformed > 0 && c.unknown > 0 && c.bus_errors > 0,
        "{c:?}"
    );
    assert!(c.decoded as f64 > 0.98 * c.frames as f64, "{c:?}");
    // The default hour: measured 0.61 m with either filter (the drive is seeded), bounded at
    // 1.5 × that; another length ends elsewhere in the loop.
    let bound = if minutes == 60.0 { 0.92 } else { 5.0 };
    assert!(
        worst_err_end < bound,
        "the pose lost the truth: {worst_err_end:.2} m (bound {bound} m)"
    );
    if minutes >= 20.0 {
        assert!(
            rss_end < rss_10min + 8 * 1024,
            "resident memory grew {rss_10min} → {rss_end} KiB"
        );
    }
}
