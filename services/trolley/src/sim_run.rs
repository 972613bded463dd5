//! `trolley sim`: the simulated cart on real wire formats — VN-300 binary packets on a
//! pseudo-terminal (answering the driver's configuration), PacMOD 3 frames as 16-byte
//! `struct can_frame` datagrams on a Unix socket — plus the truth and what each sensor said, as
//! CSV, and the CAN capture (`candump -L`).

use crate::pty::{Pty, readable};
use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use trolley_bus::health::HealthReporter;
use trolley_bus::process::Shutdown;
use trolley_bus::{Bus, BusConfig, ProcessName};
use trolley_capture::Micros;
use trolley_capture::candump::{self, CanFrame};
use trolley_msgs::now_realtime_ns;
use trolley_sim::sensors::{Event, SensorConfig, Sensors, TICK_S};
use trolley_sim::{Scenario, World, WorldConfig, responder, wire};
use trolley_vn300_proto::{FrameKind, Framer};

/// Arguments of `trolley sim`.
#[derive(clap::Args, Debug, Clone)]
pub struct SimArgs {
    /// Where to put the VN-300's serial port (a symlink to the pseudo-terminal).
    #[arg(long, value_name = "PATH")]
    pub vn300: PathBuf,
    /// The PacMOD driver's Unix datagram socket (`trolley-pacmod --can unix:PATH`).
    #[arg(long, value_name = "PATH")]
    pub can: PathBuf,
    /// Simulated seconds (real time).
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Directory for truth.csv, sensors.csv and pacmod.log.
    #[arg(long, value_name = "DIR", default_value = ".")]
    pub out: PathBuf,
}

fn us_now() -> Micros {
    Micros::from_nanos(now_realtime_ns() as i128)
}

/// Answers ASCII commands on the master side; toggles streaming on `$VNASY`.
fn spawn_responder(
    mut master: File,
    writer: Arc<Mutex<File>>,
    streaming: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut framer = Framer::new();
        let mut buf = [0u8; 512];
        while !stop.load(Ordering::Relaxed) {
            if !readable(&master, 50) {
                continue;
            }
            let n = match master.read(&mut buf) {
                Ok(0) | Err(_) => {
                    std::thread::sleep(Duration::from_millis(20)); // nobody on the slave side yet
                    continue;
                }
                Ok(n) => n,
            };
            let mut replies = Vec::new();
            framer.push(&buf[..n], |f| {
                if f.kind == FrameKind::Ascii {
                    let line = String::from_utf8_lossy(f.bytes).to_string();
                    if responder::pauses_output(&line) {
                        streaming.store(false, Ordering::Relaxed);
                    }
                    if responder::resumes_output(&line) {
                        streaming.store(true, Ordering::Relaxed);
                    }
                    replies.extend(responder::reply_to(&line));
                }
            });
            let mut w = writer.lock().unwrap();
            for r in replies {
                let _ = w.write_all(r.as_bytes());
            }
        }
    })
}

/// Runs the simulator until `seconds` have passed or shutdown.
pub fn run(args: &SimArgs, bus_cfg: &BusConfig, shutdown: &Shutdown) -> Result<(), String> {
    std::fs::create_dir_all(&args.out).map_err(|e| format!("--out {}: {e}", args.out.display()))?;
    let pty = Pty::open(&args.vn300);
    let writer = Arc::new(Mutex::new(
        pty.master.try_clone().map_err(|e| e.to_string())?,
    ));
    let streaming = Arc::new(AtomicBool::new(true));
    let stop = Arc::new(AtomicBool::new(false));
    let responder = spawn_responder(pty.master, writer.clone(), streaming.clone(), stop.clone());
    let can = UnixDatagram::unbound().map_err(|e| e.to_string())?;
    let create = |name: &str| {
        File::create(args.out.join(name))
            .map(BufWriter::new)
            .map_err(|e| format!("{name}: {e}"))
    };
    let mut truth_csv = create("truth.csv")?;
    let mut sensors_csv = create("sensors.csv")?;
    let mut can_log = create("pacmod.log")?;
    writeln!(truth_csv, "t,lat,lon,alt,east,north,up,yaw,speed").map_err(|e| e.to_string())?;
    writeln!(sensors_csv, "t,source,east,north,error").map_err(|e| e.to_string())?;

    let bus = Bus::open("sim", bus_cfg).map_err(|e| e.to_string())?;
    let mut health = HealthReporter::new(&bus, ProcessName::Sim).map_err(|e| e.to_string())?;
    let wcfg = WorldConfig::default();
    let scfg = SensorConfig::default();
    let mut world = World::new(wcfg, Scenario::campus_loop());
    let mut sensors = Sensors::new(scfg, wcfg, args.seed);
    let datum = sensors.datum();
    let start = Instant::now();
    let ticks = (args.seconds / TICK_S).round() as u64;
    let (mut last_ins_err, mut last_gnss_err) = (0.0f64, 0.0f64);
    let mut frames_sent = 0u64;
    for k in 0..ticks {
        if shutdown.requested() {
            break;
        }
        let due = start + Duration::from_secs_f64(k as f64 * TICK_S);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        world.step(TICK_S);
        let truth = world.truth();
        let t = us_now();
        let point = |arm: [f64; 2]| {
            let (s, c) = truth.yaw.sin_cos();
            [
                truth.east + c * arm[0] - s * arm[1],
                truth.north + s * arm[0] + c * arm[1],
            ]
        };
        let mut bytes = Vec::with_capacity(512);
        let mut fixes = Vec::new();
        for ev in sensors.step(&truth) {
            match ev {
                Event::Imu(m) => bytes.extend(wire::imu_packet(&m)),
                Event::Ins(m) => {
                    bytes.extend(wire::ins_packet(&m));
                    let e = datum.to_enu(m.lat_deg, m.lon_deg, m.alt_m);
                    let p = point(scfg.ins_point);
                    last_ins_err = (e[0] - p[0]).hypot(e[1] - p[1]);
                    let _ = writeln!(
                        sensors_csv,
                        "{t},ins,{:.4},{:.4},{last_ins_err:.4}",
                        e[0], e[1]
                    );
                }
                Event::Gnss(m) => fixes.push(m),
                Event::Pacmod(p) => {
                    for (id, data) in wire::pacmod_frames(&p) {
                        let f = CanFrame::new(id as u32, &data);
                        if can.send_to(&f.to_bytes(), &args.can).is_ok() {
                            frames_sent += 1;
                            let _ =
                                writeln!(can_log, "{}", candump::format_line(us_now(), "can0", &f));
                        }
                    }
                }
            }
        }
        if let Some(a) = fixes.iter().find(|f| f.header.source == 1) {
            bytes.extend(wire::gnss_packet(
                a,
                fixes.iter().find(|f| f.header.source == 2),
            ));
            let e = datum.to_enu(a.lat_deg, a.lon_deg, a.alt_m);
            let p = point(scfg.antenna_a);
            last_gnss_err = (e[0] - p[0]).hypot(e[1] - p[1]);
            let _ = writeln!(
                sensors_csv,
                "{t},gnss,{:.4},{:.4},{last_gnss_err:.4}",
                e[0], e[1]
            );
        }
        if streaming.load(Ordering::Relaxed) {
            let _ = writer.lock().unwrap().write_all(&bytes);
        }
        if k % 10 == 0 {
            let (lat, lon, alt) = datum.to_lla([truth.east, truth.north, 0.0]);
            let _ = writeln!(
                truth_csv,
                "{t},{lat:.9},{lon:.9},{alt:.4},{:.4},{:.4},0.0,{:.6},{:.4}",
                truth.east, truth.north, truth.yaw, truth.speed
            );
        }
        if health.due() {
            let _ = health.publish(|h| {
                h.set("sim_t_s", truth.t);
                h.set("truth_east", truth.east);
                h.set("truth_north", truth.north);
                h.set("speed", truth.speed);
                h.set("ins_error_m", last_ins_err);
                h.set("gnss_error_m", last_gnss_err);
                h.set("can_frames", frames_sent as f64);
            });
            let _ = truth_csv.flush();
        }
    }
    stop.store(true, Ordering::Relaxed);
    let _ = responder.join();
    for f in [&mut truth_csv, &mut sensors_csv, &mut can_log] {
        f.flush().map_err(|e| e.to_string())?;
    }
    let _ = std::fs::remove_file(&args.vn300);
    Ok(())
}
