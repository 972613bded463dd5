//! A fake VN-300 on the master side of a pty: answers configuration commands as `docs/protocols.md#54-the-golf-cart-configuration` says
//! (with a `$VNERR` for the per-port ASCII-off write, as older firmware does) and, after
//! `$VNASY,1`, streams the golf-cart packets with known values at 100/50/5 Hz.

use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use trolley_vn300_proto::ascii::{Checksum, build};
use trolley_vn300_proto::{
    Attitude, Common, DeltaTheta, Dop, FrameKind, Framer, Gnss, Imu, Ins, Packet, TimeInfo,
};

/// The values streamed (wire units).
pub mod truth {
    /// Uncompensated accel, m/s², FRD.
    pub const ACCEL_FRD: [f32; 3] = [0.5, -0.25, -9.75];
    /// Uncompensated gyro, rad/s, FRD.
    pub const GYRO_FRD: [f32; 3] = [0.01, -0.02, 0.03];
    /// Yaw, pitch, roll, deg (NED).
    pub const YPR_DEG: [f32; 3] = [30.0, 2.0, -1.0];
    /// INS position.
    pub const LLA: [f64; 3] = [40.1164, -88.2434, 215.5];
    /// INS velocity, NED.
    pub const VEL_NED: [f32; 3] = [1.0, 2.0, 0.5];
    /// GNSS position σ (N, E, D).
    pub const POS_U: [f32; 3] = [1.5, 1.0, 3.0];
}

/// The fake sensor's shared state.
pub struct FakeVn300 {
    /// Commands received (lines without `\r\n`).
    pub commands: Arc<Mutex<Vec<String>>>,
    /// Packets sent.
    pub sent: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

/// The golf-cart BO1 packet at sensor time `t_ns`.
pub fn bo1(t_ns: u64) -> Packet {
    Packet {
        common: Some(Common {
            time_startup: Some(t_ns),
            time_gps: Some(1_400_000_000_000_000_000 + t_ns),
            ..Default::default()
        }),
        imu: Some(Imu {
            uncomp_accel: Some(truth::ACCEL_FRD),
            uncomp_gyro: Some(truth::GYRO_FRD),
            temp: Some(35.0),
            delta_theta: Some(DeltaTheta {
                dtime: 0.01,
                dtheta: [0.1, 0.2, 0.3],
            }),
            delta_vel: Some([0.005, -0.0025, -0.0975]),
            accel: Some(truth::ACCEL_FRD),
            angular_rate: Some(truth::GYRO_FRD),
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// The golf-cart BO2 packet.
pub fn bo2(t_ns: u64) -> Packet {
    Packet {
        common: Some(Common {
            time_startup: Some(t_ns),
            time_gps: Some(1_400_000_000_000_000_000 + t_ns),
            ..Default::default()
        }),
        attitude: Some(Attitude {
            ypr: Some(truth::YPR_DEG),
            quaternion: None,
            linear_accel_body: Some([0.0, 0.0, 0.0]),
            ypr_u: Some([0.5, 0.1, 0.2]),
            ..Default::default()
        }),
        ins: Some(Ins {
            ins_status: Some(0x0206),
            pos_lla: Some(truth::LLA),
            vel_body: Some([2.0, 0.1, 0.0]),
            vel_ned: Some(truth::VEL_NED),
            pos_u: Some(0.4),
            vel_u: Some(0.05),
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// The golf-cart BO3 packet.
pub fn bo3(t_ns: u64) -> Packet {
    let g = |sats: u8| Gnss {
        tow: Some(t_ns),
        week: Some(2345),
        num_sats: Some(sats),
        fix: Some(3),
        pos_lla: Some(truth::LLA),
        vel_ned: Some(truth::VEL_NED),
        pos_u: Some(truth::POS_U),
        vel_u: Some(0.1),
        time_info: Some(TimeInfo {
            status: 7,
            leap_seconds: 18,
        }),
        dop: Some(Dop {
            gdop: 1.8,
            pdop: 1.5,
            tdop: 0.9,
            vdop: 1.2,
            hdop: 0.9,
            ndop: 0.7,
            edop: 0.6,
        }),
        ..Default::default()
    };
    let g2 = g(10);
    Packet {
        common: Some(Common {
            time_startup: Some(t_ns),
            time_gps: Some(1_400_000_000_000_000_000 + t_ns),
            ..Default::default()
        }),
        gnss1: Some(g(12)),
        gnss2: Some(Gnss {
            tow: g2.tow,
            num_sats: g2.num_sats,
            fix: g2.fix,
            pos_lla: g2.pos_lla,
            ..Default::default()
        }),
        ..Default::default()
    }
}

fn reply_to(line: &str) -> String {
    let body = &line[1..line.find('*').unwrap_or(line.len())];
    match body {
        "VNRRG,01" => build("VNRRG,01,VN-300-SMD", Checksum::Xor8),
        // Older firmware refuses the port argument of register 6: "invalid parameter".
        b if b.starts_with("VNWRG,06,0,") => "$VNERR,07*76\r\n".into(),
        b => build(b, Checksum::Xor8),
    }
}

impl FakeVn300 {
    /// Starts answering and (after `$VNASY,1`) streaming on `master`. With `stream_at_once` it
    /// streams without waiting for the configuration.
    pub fn start(master: std::fs::File, stream_at_once: bool) -> FakeVn300 {
        let commands = Arc::new(Mutex::new(Vec::new()));
        let sent = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let streaming = Arc::new(AtomicBool::new(stream_at_once));
        let writer = Arc::new(Mutex::new(master.try_clone().unwrap()));
        let mut threads = Vec::new();
        {
            let (commands, stop, streaming, writer) = (
                commands.clone(),
                stop.clone(),
                streaming.clone(),
                writer.clone(),
            );
            let mut reader = master;
            threads.push(std::thread::spawn(move || {
                let mut framer = Framer::new();
                let mut buf = [0u8; 512];
                while !stop.load(Ordering::Relaxed) {
                    if !crate::pty::readable(&reader, 50) {
                        continue;
                    }
                    let n = match reader.read(&mut buf) {
                        Ok(0) | Err(_) => break,
                        Ok(n) => n,
                    };
                    let mut replies = Vec::new();
                    framer.push(&buf[..n], |f| {
                        if f.kind == FrameKind::Ascii {
                            let line = String::from_utf8_lossy(f.bytes).to_string();
                            replies.push(reply_to(&line));
                            if line.starts_with("$VNASY,0") {
                                streaming.store(false, Ordering::Relaxed);
                            }
                            if line.starts_with("$VNASY,1") {
                                streaming.store(true, Ordering::Relaxed);
                            }
                            commands.lock().unwrap().push(line);
                        }
                    });
                    let mut w = writer.lock().unwrap();
                    for r in replies {
                        let _ = w.write_all(r.as_bytes());
                    }
                }
            }));
        }
        {
            let (stop, sent) = (stop.clone(), sent.clone());
            threads.push(std::thread::spawn(move || {
                let mut tick = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(10));
                    if !streaming.load(Ordering::Relaxed) {
                        continue;
                    }
                    let t = 1_000_000_000 + tick * 10_000_000;
                    let mut bytes = bo1(t).encode();
                    if tick.is_multiple_of(2) {
                        bo2(t).encode_into(&mut bytes);
                    }
                    if tick.is_multiple_of(20) {
                        bo3(t).encode_into(&mut bytes);
                    }
                    if writer.lock().unwrap().write_all(&bytes).is_err() {
                        break;
                    }
                    sent.fetch_add(
                        1 + tick.is_multiple_of(2) as u64 + tick.is_multiple_of(20) as u64,
                        Ordering::Relaxed,
                    );
                    tick += 1;
                }
            }));
        }
        FakeVn300 {
            commands,
            sent,
            stop,
            threads,
        }
    }

    /// Stops both threads and closes the master side (the line hangs up).
    pub fn unplug(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
