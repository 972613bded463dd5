//! The `trolley-vn300`: reads the VN-300 over serial, optionally configures it, frames and decodes
//! the binary output, converts to ENU/FLU once, and publishes IMU, GNSS and INS samples.

use crate::configure::{Dialogue, configure_sensor};
use crate::link::{Link, SerialLink};
use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;
use std::time::Duration;
use trolley_bus::diagnostic::DiagnosticFile;
use trolley_bus::health::{HealthReporter, RateMeter};
use trolley_bus::process::{self, Shutdown, usage};
use trolley_bus::trace::StageTrace;
use trolley_bus::{Bus, ProcessName, Publisher, Topic};
use trolley_capture::{Micros, serial};
use trolley_clock::SensorClock;
use trolley_config::TrolleyConfig;
use trolley_ingest::vn300::{Converted, HostTime, convert};
use trolley_msgs::{
    GnssFix, HealthState, ImuSample, InsSolution, now_monotonic_ns, now_realtime_ns,
};
use trolley_service::{Backoff, Failure, Step};
use trolley_vn300_proto::{Frame, FrameKind, Framer};

/// VN-300 serial driver: publishes trolley/vn300/{imu,gnss,ins} and trolley/vn300/health.
#[derive(Parser, Debug)]
#[command(name = "trolley-vn300", version, about)]
struct Args {
    /// TOML configuration (every key optional; see deploy/config/).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Serial device (overrides serial.port).
    #[arg(long)]
    port: Option<String>,
    /// Baud rate (overrides serial.baud).
    #[arg(long)]
    baud: Option<u32>,
    /// Configure the sensor's binary outputs on start (overrides sensor.configure).
    #[arg(long)]
    configure: bool,
    /// Write everything read to FILE in the timestamped serial capture format.
    #[arg(long, value_name = "FILE")]
    capture: Option<PathBuf>,
}

/// The configuration file with the flags applied; errors (bad usage) name the flag or key.
fn load(args: &Args) -> anyhow::Result<TrolleyConfig> {
    let mut cfg = TrolleyConfig::load(args.config.as_deref())
        .context("--config")
        .map_err(usage)?;
    if let Some(p) = &args.port {
        cfg.serial.port = p.clone();
    }
    if let Some(b) = args.baud {
        cfg.serial.baud = b;
    }
    cfg.sensor.configure |= args.configure;
    match cfg.validate_vn300() {
        Err(e) if args.baud.is_some() && e.key() == Some("serial.baud") => Err(usage(
            anyhow::anyhow!("{}", e.to_string().replacen("serial.baud", "--baud", 1)),
        )),
        other => other.map_err(usage),
    }?;
    cfg.process.apply("vn300").map_err(usage)?;
    Ok(cfg)
}

/// The IMU trace's columns: the sample's seq, its read instant (`header.host_mono_ns`), the
/// publish call, the return from publish (sent and notified); CLOCK_MONOTONIC ns.
pub const IMU_TRACE_COLUMNS: &str = "imu_seq,read_ns,publish_ns,sent_ns";

/// Publishers and counters of the running driver.
struct Outputs {
    imu: Publisher<ImuSample>,
    gnss: Publisher<GnssFix>,
    ins: Publisher<InsSolution>,
    rates: Rates,
    undecodable: u64,
    publish_errors: u64,
    vn_errors: u64,
    /// IMU samples' instants for `trolley bench pipeline` (empty unless `TROLLEY_STAGE_TRACE`).
    imu_trace: StageTrace,
    /// The sensor's clock as the estimator maps it (the same code over the same stamps), for
    /// health: offset, jitter, re-locks.
    clock: SensorClock,
    /// The largest jitter since the last health report, ns.
    clock_jitter_max_ns: u64,
}

#[derive(Default)]
struct Rates {
    packets: RateMeter,
    imu: RateMeter,
    ins: RateMeter,
    gnss1: RateMeter,
    gnss2: RateMeter,
}

impl Outputs {
    fn on_frame(&mut self, frame: Frame<'_>, t: HostTime) {
        match frame.kind {
            FrameKind::Ascii => {
                if let Ok(trolley_vn300_proto::ascii::Reply::Error(e)) =
                    trolley_vn300_proto::ascii::parse_reply(frame.bytes)
                {
                    self.vn_errors += 1;
                    tracing::warn!(error = %e, "sensor reported an error");
                }
            }
            FrameKind::Binary => {
                let Some(Ok(packet)) = frame.packet().map(|v| v.decode()) else {
                    self.undecodable += 1;
                    return;
                };
                self.rates.packets.tick(t.mono_ns);
                let msgs = convert(&packet, t);
                self.follow_clock(&msgs);
                if let Some(imu) = msgs.imu {
                    self.rates.imu.tick(t.mono_ns);
                    let (seq, publish_ns) = (self.imu.published(), self.imu_trace.now());
                    match self.imu.publish(&imu) {
                        Ok(_) => self.imu_trace.record([
                            seq,
                            t.mono_ns,
                            publish_ns,
                            self.imu_trace.now(),
                        ]),
                        Err(_) => self.publish_errors += 1,
                    }
                }
                if let Some(ins) = msgs.ins {
                    self.rates.ins.tick(t.mono_ns);
                    self.publish_errors += self.ins.publish(&ins).is_err() as u64;
                }
                for fix in msgs.gnss.into_iter().flatten() {
                    match fix.header.source {
                        1 => self.rates.gnss1.tick(t.mono_ns),
                        _ => self.rates.gnss2.tick(t.mono_ns),
                    }
                    self.publish_errors += self.gnss.publish(&fix).is_err() as u64;
                }
            }
        }
    }

    /// Runs the packet's sensor time through the clock (once per packet: its messages share
    /// the stamps).
    fn follow_clock(&mut self, msgs: &Converted) {
        let header = msgs
            .imu
            .map(|m| m.header)
            .or(msgs.ins.map(|m| m.header))
            .or(msgs.gnss.iter().flatten().next().map(|m| m.header));
        if let Some(h) = header.filter(|h| h.sensor_time_ns != 0) {
            self.clock.map(h.sensor_time_ns, h.host_mono_ns);
            self.clock_jitter_max_ns = self.clock_jitter_max_ns.max(self.clock.jitter_ns);
        }
    }
}

/// A link that writes every chunk it reads into the capture (which never fails the read).
struct Capturing<L: Link> {
    inner: L,
    capture: Capture,
}

/// The capture, shared by the loop and the link that feeds it.
type Capture = std::rc::Rc<std::cell::RefCell<DiagnosticFile>>;

/// The capture's health metric: chunks lost after a write failure.
const CAPTURE_LOST: &str = "capture_lost_chunks";

impl<L: Link> Link for Capturing<L> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        if n > 0 {
            let t = Micros::from_nanos(now_realtime_ns() as i128);
            let chunk = &buf[..n];
            self.capture
                .borrow_mut()
                .line(|| serial::format_line(t, "vn300", chunk));
        }
        Ok(n)
    }
    fn write_all(&mut self, data: &[u8]) -> std::io::Result<()> {
        self.inner.write_all(data)
    }
}

/// The command line's definition (for tests that sweep every flag).
pub fn command() -> clap::Command {
    <Args as clap::CommandFactory>::command()
}

/// Runs the process with `args` (argv, program name first); exits with the contract's codes.
pub fn main(args: impl IntoIterator<Item = String>) -> i32 {
    let args: Args = process::parse_args("trolley-vn300", args);
    process::init_logging();
    match start(&args) {
        Ok(()) => 0,
        Err(e) => process::report_failure("trolley-vn300", &e),
    }
}

fn start(args: &Args) -> anyhow::Result<()> {
    let cfg = load(args)?;
    let capture = match &args.capture {
        Some(path) => DiagnosticFile::create("--capture", path, CAPTURE_LOST)
            .with_context(|| format!("--capture {}", path.display()))
            .map_err(usage)?,
        None => DiagnosticFile::default(),
    };
    run(&cfg, std::rc::Rc::new(std::cell::RefCell::new(capture)))
}

fn run(cfg: &TrolleyConfig, capture: Capture) -> anyhow::Result<()> {
    let shutdown = Shutdown::install().context("signal handlers")?;
    let bus = Bus::open("vn300", &cfg.bus.domain())?;
    // One vn300 per domain: a second is refused, naming the first.
    let _instance = trolley_bus::instance::Instance::acquire(&cfg.bus.domain(), "vn300")?;
    let mut health = HealthReporter::new(&bus, ProcessName::Vn300)?;
    let timeout = Duration::from_secs_f64(cfg.serial.read_timeout_s);
    let mut driver = Driver {
        cfg,
        out: Outputs {
            imu: bus.publisher(Topic::Imu)?,
            gnss: bus.publisher(Topic::Gnss)?,
            ins: bus.publisher(Topic::Ins)?,
            rates: Rates::default(),
            undecodable: 0,
            publish_errors: 0,
            vn_errors: 0,
            imu_trace: StageTrace::from_env("vn300-imu", IMU_TRACE_COLUMNS),
            clock: SensorClock::default(),
            clock_jitter_max_ns: 0,
        },
        framer: Framer::new(),
        capture,
        timeout,
        reconnects: 0,
        buf: vec![0u8; 4096],
    };
    tracing::info!(port = %cfg.serial.port, baud = cfg.serial.baud, configure = cfg.sensor.configure, "starting");
    let backoff = Backoff::new(
        Duration::from_secs_f64(cfg.serial.reconnect_min_s),
        Duration::from_secs_f64(cfg.serial.reconnect_max_s),
    );
    trolley_service::supervise(&mut driver, backoff, timeout, &mut health, &|| {
        shutdown.requested()
    })?;
    driver.capture.borrow_mut().finish();
    if let Err(e) = driver.out.imu_trace.finish() {
        tracing::warn!(error = %e, "stage trace not written");
    }
    tracing::info!("stopped");
    Ok(())
}

/// The VN-300 driver: the framer, the conversion and the publishers, the capture.
struct Driver<'a> {
    cfg: &'a TrolleyConfig,
    out: Outputs,
    framer: Framer,
    capture: Capture,
    timeout: Duration,
    reconnects: u64,
    buf: Vec<u8>,
}

impl trolley_service::Device for Driver<'_> {
    type Port = Capturing<SerialLink>;

    fn describe(&self) -> String {
        format!("serial port {}", self.cfg.serial.port)
    }

    fn open(&mut self) -> Result<Self::Port, Failure> {
        let s = &self.cfg.serial;
        let link = SerialLink::open(&s.port, s.baud, self.timeout).map_err(Failure::retry)?;
        Ok(Capturing {
            inner: link,
            capture: self.capture.clone(),
        })
    }

    /// Counts the connect and, with `sensor.configure`, writes the golf-cart configuration
    /// (a failure is reported; the sensor's current output is read).
    fn opened(&mut self, port: &mut Self::Port, health: &mut HealthReporter) {
        self.reconnects += 1;
        let sensor = &self.cfg.sensor;
        if sensor.configure {
            let mut d = Dialogue::new(
                port,
                &mut self.framer,
                Duration::from_secs_f64(sensor.reply_timeout_s),
                sensor.retries,
            );
            match configure_sensor(&mut d, sensor) {
                Ok(r) => {
                    tracing::info!(model = ?r.model, imu_rate_hz = r.imu_rate_hz, ascii_off_both_ports = r.ascii_off_both_ports, "sensor configured")
                }
                Err(e) => {
                    tracing::error!(error = %e, "configuration failed; reading the sensor's current output");
                    health.error(format!("configure: {e}"));
                }
            }
        }
    }

    fn read(&mut self, port: &mut Self::Port) -> Result<Step, Failure> {
        let out = &mut self.out;
        match port.read(&mut self.buf) {
            Ok(0) => {
                self.framer.flush(|f| out.on_frame(f, host_now()));
                Ok(Step::Idle)
            }
            Ok(n) => {
                let t = host_now();
                self.framer.push(&self.buf[..n], |f| out.on_frame(f, t));
                Ok(Step::Data)
            }
            Err(e) => Err(Failure::retry(e)),
        }
    }

    /// What the framer held of the lost port's last packet goes out (or is counted).
    fn lost(&mut self) {
        let out = &mut self.out;
        self.framer.flush(|f| out.on_frame(f, host_now()));
    }

    fn report(&mut self, health: &mut HealthReporter, connected: bool) {
        publish_health(
            health,
            &mut self.out,
            &self.framer,
            &self.capture.borrow(),
            connected,
            self.reconnects,
            self.cfg.health.silence_timeout_s,
        );
    }

    fn status(&mut self, connected: bool) -> String {
        let now = now_monotonic_ns();
        let r = &mut self.out.rates;
        format!(
            "port {} | imu {:.0} Hz, ins {:.0} Hz, gnss {:.0}/{:.0} Hz | crc failures {}",
            if connected { "open" } else { "closed" },
            r.imu.rate_hz(now),
            r.ins.rate_hz(now),
            r.gnss1.rate_hz(now),
            r.gnss2.rate_hz(now),
            self.framer.stats().crc_failures
        )
    }

    fn producing(&self) -> bool {
        self.out.rates.packets.total() > 0
    }

    /// The capture's buffer goes out; a failure of it is the health's error text.
    fn periodic(&mut self, _: Option<&mut Self::Port>, health: &mut HealthReporter) {
        let mut c = self.capture.borrow_mut();
        c.flush();
        if let Some(e) = c.take_failure() {
            health.error(e);
        }
    }
}

fn host_now() -> HostTime {
    HostTime {
        mono_ns: now_monotonic_ns(),
        real_ns: now_realtime_ns(),
    }
}

fn publish_health(
    health: &mut HealthReporter,
    out: &mut Outputs,
    framer: &Framer,
    capture: &DiagnosticFile,
    connected: bool,
    reconnects: u64,
    silence_s: f64,
) {
    let now = now_monotonic_ns();
    let s = framer.stats();
    let age = out.rates.packets.age_s(now);
    let state = match (connected, age) {
        (false, _) => HealthState::Failed,
        (true, None) => HealthState::Starting,
        (true, Some(a)) if a > silence_s => HealthState::Degraded,
        _ if s.crc_failures > 0 && out.rates.packets.total() == 0 => HealthState::Degraded,
        _ => HealthState::Ok,
    };
    let r = &mut out.rates;
    let metrics = [
        ("port_open", connected as u8 as f64),
        ("packets_hz", r.packets.rate_hz(now)),
        ("imu_hz", r.imu.rate_hz(now)),
        ("ins_hz", r.ins.rate_hz(now)),
        ("gnss1_hz", r.gnss1.rate_hz(now)),
        ("gnss2_hz", r.gnss2.rate_hz(now)),
        ("data_age_s", age.unwrap_or(-1.0)),
        ("packets", s.packets as f64),
        ("bytes", s.bytes as f64),
        ("crc_failures", s.crc_failures as f64),
        ("bad_headers", s.bad_headers as f64),
        ("bytes_skipped", s.bytes_skipped as f64),
        ("ascii_lines", s.ascii_lines as f64),
        ("ascii_bad_checksum", s.ascii_bad_checksum as f64),
        ("split_packets", s.split_packets as f64),
        ("undecodable", out.undecodable as f64),
        ("sensor_errors", out.vn_errors as f64),
        ("publish_errors", out.publish_errors as f64),
        ("connects", reconnects as f64),
        // The sensor's clock: the largest delay beyond the envelope since the last report,
        // re-locks, far-off receipts (and below, once known, host − sensor time: the clocks'
        // offset plus the transport's least delay).
        (
            "clock_jitter_ms",
            std::mem::take(&mut out.clock_jitter_max_ns) as f64 * 1e-6,
        ),
        ("clock_relocks", out.clock.relocks as f64),
        ("clock_outliers", out.clock.outliers as f64),
    ];
    let offset = out.clock.offset_ns();
    let _ = health.publish(|h| {
        h.state = state as u32;
        for (k, v) in metrics.into_iter().chain(capture.metric()) {
            h.set(k, v);
        }
        if let Some(o) = offset {
            h.set("clock_offset_s", o as f64 * 1e-9);
        }
    });
}
