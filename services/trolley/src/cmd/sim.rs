//! `trolley sim`: the simulated cart on real wire formats — VN-300 binary packets on a
//! pseudo-terminal (answering the driver's configuration), PacMOD 3 frames as 16-byte
//! `struct can_frame` datagrams on a Unix socket — plus the truth and what each sensor said, as
//! CSV, and the CAN capture (`candump -L`).

use crate::context::{Context, ExitCode, SUCCESS};
use crate::pty::{Pty, readable};
use anyhow::Context as _;
use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use trolley_bus::health::HealthReporter;
use trolley_bus::process::Shutdown;
use trolley_bus::{Bus, BusConfig, ProcessName};
use trolley_capture::Micros;
use trolley_capture::candump::{self, CanFrame};
use trolley_capture::serial;
use trolley_geo::Datum;
use trolley_msgs::now_realtime_ns;
use trolley_pacmod_proto::Profile;
use trolley_sim::sensors::{Event, SensorConfig, SensorProfile, Sensors, TICK_S};
use trolley_sim::{Scenario, Truth, World, WorldConfig, responder, wire};
use trolley_vn300_proto::{FrameKind, Framer};

/// Arguments of `trolley sim`.
#[derive(clap::Args, Debug, Clone)]
pub struct SimArgs {
    /// Where to put the VN-300's serial port (a symlink to the pseudo-terminal).
    #[arg(long, value_name = "PATH", required_unless_present = "fast")]
    pub vn300: Option<PathBuf>,
    /// The PacMOD driver's Unix datagram socket (`trolley-pacmod --can unix:PATH`).
    #[arg(long, value_name = "PATH", required_unless_present = "fast")]
    pub can: Option<PathBuf>,
    /// Offline, as fast as the CPU allows: no pty, no socket, no bus; writes the captures
    /// (`vn300.cap`, `pacmod.log`) stamped with simulated time from 1 700 000 000 s.
    #[arg(long, conflicts_with_all = ["vn300", "can"])]
    pub fast: bool,
    /// Simulated seconds (real time unless `--fast`).
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// PacMOD generation the simulated cart carries: 3 (DBC 12.3) or 2 (DBC 2.0.1).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(2..=3))]
    pub pacmod: u8,
    /// The sensors' error statistics: `realistic` (a real VN-300 on a cart in open sky) or
    /// `harsh` (rougher in every respect).
    #[arg(long, value_name = "realistic|harsh", default_value = "realistic", value_parser = sensor_profile)]
    pub sensor_profile: SensorProfile,
    /// A scenario file (TOML: `name`, then `[[segments]]` with `seconds`, `speed` m/s,
    /// `steering` rad of hand wheel, optional `gnss_outage`) instead of the campus loop.
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Directory for truth.csv, sensors.csv, pacmod.log (and vn300.cap with `--fast`).
    #[arg(long, value_name = "DIR", default_value = ".")]
    pub out: PathBuf,
}

/// `--sensor-profile`'s value.
pub fn sensor_profile(name: &str) -> Result<SensorProfile, String> {
    SensorProfile::parse(name).ok_or_else(|| format!("{name:?}: realistic or harsh"))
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

/// Where a tick's VN-300 bytes and CAN frames go, and the CSV logs every mode writes.
struct Logs {
    /// Where they go (`--out`).
    dir: PathBuf,
    /// The PacMOD DBC the frames are encoded in.
    pacmod: Profile,
    truth: BufWriter<File>,
    sensors: BufWriter<File>,
    can: BufWriter<File>,
    /// The serial capture (offline mode only; live, the driver records what it reads).
    vn300: Option<BufWriter<File>>,
    last_ins_err: f64,
    last_gnss_err: f64,
    frames: u64,
}

impl Logs {
    fn create(dir: &Path, with_vn300: bool) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("--out {}", dir.display()))?;
        let create = |name: &str| {
            File::create(dir.join(name))
                .map(BufWriter::new)
                .with_context(|| format!("--out {}", dir.join(name).display()))
        };
        let mut logs = Logs {
            dir: dir.to_path_buf(),
            pacmod: Profile::Pacmod3V12_3_0,
            truth: create("truth.csv")?,
            sensors: create("sensors.csv")?,
            can: create("pacmod.log")?,
            vn300: if with_vn300 {
                Some(create("vn300.cap")?)
            } else {
                None
            },
            last_ins_err: 0.0,
            last_gnss_err: 0.0,
            frames: 0,
        };
        let headers = writeln!(logs.truth, "t,lat,lon,alt,east,north,up,yaw,speed")
            .and_then(|_| writeln!(logs.sensors, "t,source,east,north,error"));
        headers.with_context(|| format!("--out {}", dir.display()))?;
        Ok(logs)
    }

    /// Encodes one tick's sensor events at time `t`: returns the VN-300 bytes and the CAN
    /// frames, and logs what each sensor said (and its error against the truth).
    fn tick(
        &mut self,
        t: Micros,
        k: u64,
        truth: &Truth,
        events: Vec<Event>,
        scfg: &SensorConfig,
        datum: &Datum,
    ) -> (Vec<u8>, Vec<CanFrame>) {
        let point = |arm: [f64; 2]| {
            let (s, c) = truth.yaw.sin_cos();
            [
                truth.east + c * arm[0] - s * arm[1],
                truth.north + s * arm[0] + c * arm[1],
            ]
        };
        let mut bytes = Vec::with_capacity(512);
        let mut frames = Vec::new();
        let mut fixes = Vec::new();
        for ev in events {
            match ev {
                Event::Imu(m) => bytes.extend(wire::imu_packet(&m)),
                Event::Ins(m) => {
                    bytes.extend(wire::ins_packet(&m));
                    let e = datum.to_enu(m.lat_deg, m.lon_deg, m.alt_m);
                    let p = point(scfg.ins_point);
                    self.last_ins_err = (e[0] - p[0]).hypot(e[1] - p[1]);
                    let _ = writeln!(
                        self.sensors,
                        "{t},ins,{:.4},{:.4},{:.4}",
                        e[0], e[1], self.last_ins_err
                    );
                }
                Event::Gnss(m) => fixes.push(m),
                Event::Pacmod(p) => frames.extend(
                    wire::pacmod_frames_for(self.pacmod, &p)
                        .into_iter()
                        .map(|(id, data)| CanFrame::new(id as u32, &data)),
                ),
            }
        }
        if let Some(a) = fixes.iter().find(|f| f.header.source == 1) {
            bytes.extend(wire::gnss_packet(
                a,
                fixes.iter().find(|f| f.header.source == 2),
            ));
            let e = datum.to_enu(a.lat_deg, a.lon_deg, a.alt_m);
            let p = point(scfg.antenna_a);
            self.last_gnss_err = (e[0] - p[0]).hypot(e[1] - p[1]);
            let _ = writeln!(
                self.sensors,
                "{t},gnss,{:.4},{:.4},{:.4}",
                e[0], e[1], self.last_gnss_err
            );
        }
        if k.is_multiple_of(10) {
            let (lat, lon, alt) = datum.to_lla([truth.east, truth.north, 0.0]);
            let _ = writeln!(
                self.truth,
                "{t},{lat:.9},{lon:.9},{alt:.4},{:.4},{:.4},0.0,{:.6},{:.4}",
                truth.east, truth.north, truth.yaw, truth.speed
            );
        }
        (bytes, frames)
    }

    fn log_frame(&mut self, t: Micros, f: &CanFrame) {
        self.frames += 1;
        let _ = writeln!(self.can, "{}", candump::format_line(t, "can0", f));
    }

    /// Writes out every file; an error (a full disk) names the file.
    fn finish(mut self) -> anyhow::Result<()> {
        let files = [
            ("truth.csv", &mut self.truth),
            ("sensors.csv", &mut self.sensors),
            ("pacmod.log", &mut self.can),
        ];
        let vn300 = self.vn300.as_mut().map(|f| ("vn300.cap", f));
        for (name, f) in files.into_iter().chain(vn300) {
            let path = self.dir.join(name);
            f.flush()
                .with_context(|| format!("--out {}: writing failed", path.display()))?;
        }
        Ok(())
    }
}

/// The simulated world and sensors of `trolley sim` (default cart, campus loop).
pub fn default_world(seed: u64, profile: SensorProfile) -> (World, Sensors) {
    world_with(Scenario::campus_loop(), seed, profile)
}

fn world_with(scenario: Scenario, seed: u64, profile: SensorProfile) -> (World, Sensors) {
    let wcfg = WorldConfig::default();
    (
        World::new(wcfg, scenario),
        Sensors::new(profile.config(), wcfg, seed),
    )
}

/// A scenario from a TOML file; the error names the file and the problem.
pub fn load_scenario(path: &Path) -> anyhow::Result<Scenario> {
    let text = crate::inputs::read_text("--scenario", path)?;
    let s: Scenario =
        toml::from_str(&text).with_context(|| format!("--scenario {}", path.display()))?;
    if s.segments.is_empty()
        || s.segments.iter().any(|g| {
            !(g.seconds > 0.0
                && g.seconds.is_finite()
                && g.speed.is_finite()
                && g.steering.is_finite())
        })
    {
        anyhow::bail!(
            "--scenario {}: needs segments with positive seconds and finite speed and steering",
            path.display()
        );
    }
    Ok(s)
}

fn profile_of(generation: u8) -> Profile {
    if generation == 2 {
        Profile::Pacmod2V2_0_1
    } else {
        Profile::Pacmod3V12_3_0
    }
}

/// First timestamp of an offline run: 1 700 000 000 s (CLOCK_REALTIME µs, as captures use).
pub const OFFLINE_EPOCH_US: i64 = 1_700_000_000_000_000;

/// Simulates `seconds` offline as fast as the CPU allows and writes `truth.csv`,
/// `sensors.csv`, `vn300.cap` and `pacmod.log` into `dir`, stamped with simulated time from
/// [`OFFLINE_EPOCH_US`]. Deterministic for a given world, sensors and seed.
pub fn write_offline(
    dir: &Path,
    seconds: f64,
    world: World,
    sensors: Sensors,
) -> anyhow::Result<()> {
    write_offline_with(dir, seconds, world, sensors, Profile::Pacmod3V12_3_0)
}

/// [`write_offline`] with the PacMOD frames in the DBC of `pacmod`.
pub fn write_offline_with(
    dir: &Path,
    seconds: f64,
    world: World,
    sensors: Sensors,
    pacmod: Profile,
) -> anyhow::Result<()> {
    write_offline_until(dir, seconds, world, sensors, pacmod, None)
}

/// [`write_offline_with`], ending early (the files complete up to there) on `shutdown`.
fn write_offline_until(
    dir: &Path,
    seconds: f64,
    mut world: World,
    mut sensors: Sensors,
    pacmod: Profile,
    shutdown: Option<&Shutdown>,
) -> anyhow::Result<()> {
    let mut logs = Logs::create(dir, true)?;
    logs.pacmod = pacmod;
    let datum = sensors.datum();
    let scfg = sensors.cfg;
    let ticks = (seconds / TICK_S).round() as u64;
    let mut line = String::new();
    for k in 0..ticks {
        if k % 1000 == 0 && shutdown.is_some_and(Shutdown::requested) {
            eprintln!("stopped after {:.1} s of {seconds} s", k as f64 * TICK_S);
            break;
        }
        world.step(TICK_S);
        let truth = world.truth();
        let t = Micros(OFFLINE_EPOCH_US + (truth.t * 1e6).round() as i64);
        let events = sensors.step(&truth);
        let (bytes, frames) = logs.tick(t, k, &truth, events, &scfg, &datum);
        for f in &frames {
            logs.log_frame(t, f);
        }
        if let Some(cap) = logs.vn300.as_mut()
            && !bytes.is_empty()
        {
            let received = Micros(t.0 + (sensors.transport_delay_s() * 1e6).round() as i64);
            line.clear();
            line.push_str(&serial::format_line(received, "vn300", &bytes));
            if let Err(e) = writeln!(cap, "{line}") {
                let path = logs.dir.join("vn300.cap");
                return Err(anyhow::Error::from(e)
                    .context(format!("--out {}: writing failed", path.display())));
            }
        }
    }
    logs.finish()
}

/// Runs the simulator until `seconds` have passed or shutdown (or, with `--fast`, offline).
pub fn run(ctx: &Context, args: &SimArgs) -> anyhow::Result<ExitCode> {
    let shutdown = &Shutdown::install()?;
    let bus_cfg = &ctx.bus();

    crate::flags::seconds("--seconds", args.seconds, crate::flags::DAY_S)?;
    let scenario = match &args.scenario {
        Some(p) => load_scenario(p)?,
        None => Scenario::campus_loop(),
    };
    let (world, sensors) = world_with(scenario, args.seed, args.sensor_profile);
    let (Some(vn300), Some(can_path)) = (&args.vn300, &args.can) else {
        return write_offline_until(
            &args.out,
            args.seconds,
            world,
            sensors,
            profile_of(args.pacmod),
            Some(shutdown),
        )
        .map(|()| SUCCESS);
    };
    run_live(args, vn300, can_path, bus_cfg, shutdown, world, sensors)?;
    Ok(SUCCESS)
}

fn run_live(
    args: &SimArgs,
    vn300: &Path,
    can_path: &Path,
    bus_cfg: &BusConfig,
    shutdown: &Shutdown,
    mut world: World,
    mut sensors: Sensors,
) -> anyhow::Result<()> {
    let mut logs = Logs::create(&args.out, false)?;
    logs.pacmod = profile_of(args.pacmod);
    let pty = Pty::open(vn300)
        .map_err(|e| trolley_bus::process::usage(anyhow::anyhow!("--vn300 {e}")))?;
    pty.dropping_unread()?;
    let slave = pty.slave_path.clone();
    let writer = Arc::new(Mutex::new(pty.master.try_clone()?));
    let streaming = Arc::new(AtomicBool::new(true));
    let stop = Arc::new(AtomicBool::new(false));
    let responder = spawn_responder(pty.master, writer.clone(), streaming.clone(), stop.clone());
    let can = UnixDatagram::unbound()?;
    let bus = Bus::open("sim", bus_cfg)?;
    let mut health = HealthReporter::new(&bus, ProcessName::Sim)?;
    let datum = sensors.datum();
    let scfg = sensors.cfg;
    let start = Instant::now();
    let ticks = (args.seconds / TICK_S).round() as u64;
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
        let events = sensors.step(&truth);
        let (bytes, frames) = logs.tick(us_now(), k, &truth, events, &scfg, &datum);
        for f in &frames {
            if can.send_to(&f.to_bytes(), can_path).is_ok() {
                logs.log_frame(us_now(), f);
            }
        }
        if streaming.load(Ordering::Relaxed) {
            let delay = sensors.transport_delay_s();
            if delay > 0.0 {
                std::thread::sleep(Duration::from_secs_f64(delay));
            }
            let _ = writer.lock().unwrap().write_all(&bytes);
        }
        if health.due() {
            let _ = health.publish(|h| {
                h.set("sim_t_s", truth.t);
                h.set("truth_east", truth.east);
                h.set("truth_north", truth.north);
                h.set("speed", truth.speed);
                h.set("ins_error_m", logs.last_ins_err);
                h.set("gnss_error_m", logs.last_gnss_err);
                h.set("can_frames", logs.frames as f64);
            });
            let _ = logs.truth.flush();
        }
    }
    stop.store(true, Ordering::Relaxed);
    let _ = responder.join();
    crate::pty::remove_link(vn300, &slave);
    logs.finish()
}
