//! The `trolley-vn300`: reads the VN-300 over serial, optionally configures it, frames and decodes
//! the binary output, converts to ENU/FLU once, and publishes IMU, GNSS and INS samples.

use crate::configure::{Dialogue, configure_sensor};
use crate::link::{Link, SerialLink};
use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use trolley_bus::diagnostic::DiagnosticFile;
use trolley_bus::health::{HealthReporter, RateMeter};
use trolley_bus::process::{self, Shutdown, SystemdNotify, usage};
use trolley_bus::trace::StageTrace;
use trolley_bus::{Bus, ProcessName, Publisher, Topic};
use trolley_capture::{Micros, serial};
use trolley_clock::SensorClock;
use trolley_config::TrolleyConfig;
use trolley_ingest::vn300::{Converted, HostTime, convert};
use trolley_msgs::{
    GnssFix, HealthState, ImuSample, InsSolution, now_monotonic_ns, now_realtime_ns,
};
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
    let mut out = Outputs {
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
    };
    let mut health = HealthReporter::new(&bus, ProcessName::Vn300)?;
    let mut framer = Framer::new();
    let timeout = Duration::from_secs_f64(cfg.serial.read_timeout_s);
    let (backoff_min, backoff_max) = (
        Duration::from_secs_f64(cfg.serial.reconnect_min_s),
        Duration::from_secs_f64(cfg.serial.reconnect_max_s),
    );
    let mut backoff = backoff_min;
    let mut next_attempt = Instant::now();
    let mut link: Option<Capturing<SerialLink>> = None;
    let mut reconnects = 0u64;
    let mut open_failed_logged = false;
    let mut buf = vec![0u8; 4096];
    tracing::info!(port = %cfg.serial.port, baud = cfg.serial.baud, configure = cfg.sensor.configure, "starting");

    let mut sd = SystemdNotify::from_env();
    while !shutdown.requested() {
        sd.watchdog();
        if out.rates.packets.total() > 0 {
            sd.ready(); // after the first valid packet
        }
        if link.is_none() && Instant::now() >= next_attempt {
            match SerialLink::open(&cfg.serial.port, cfg.serial.baud, timeout) {
                Ok(l) => {
                    tracing::info!(port = %cfg.serial.port, "serial port open");
                    open_failed_logged = false;
                    backoff = backoff_min;
                    reconnects += 1;
                    let mut l = Capturing {
                        inner: l,
                        capture: capture.clone(),
                    };
                    if cfg.sensor.configure {
                        let mut d = Dialogue::new(
                            &mut l,
                            &mut framer,
                            Duration::from_secs_f64(cfg.sensor.reply_timeout_s),
                            cfg.sensor.retries,
                        );
                        match configure_sensor(&mut d, &cfg.sensor) {
                            Ok(r) => {
                                tracing::info!(model = ?r.model, imu_rate_hz = r.imu_rate_hz, ascii_off_both_ports = r.ascii_off_both_ports, "sensor configured")
                            }
                            Err(e) => {
                                tracing::error!(error = %e, "configuration failed; reading the sensor's current output");
                                health.error(format!("configure: {e}"));
                            }
                        }
                    }
                    link = Some(l);
                    publish_health(
                        &mut health,
                        &mut out,
                        &framer,
                        &capture.borrow(),
                        true,
                        reconnects,
                        cfg.health.silence_timeout_s,
                    );
                }
                Err(e) => {
                    if !open_failed_logged {
                        tracing::warn!(port = %cfg.serial.port, error = %e, "cannot open the serial port; retrying");
                        health.error(format!("open {}: {e}", cfg.serial.port));
                        open_failed_logged = true;
                    }
                    next_attempt = Instant::now() + backoff;
                    backoff = (backoff * 2).min(backoff_max);
                }
            }
        }
        match link.as_mut() {
            Some(l) => match l.read(&mut buf) {
                Ok(0) => framer.flush(|f| out.on_frame(f, host_now())),
                Ok(n) => {
                    let t = host_now();
                    framer.push(&buf[..n], |f| out.on_frame(f, t));
                }
                Err(e) => {
                    tracing::warn!(port = %cfg.serial.port, error = %e, "serial port lost; reconnecting");
                    health.error(format!("read {}: {e}", cfg.serial.port));
                    link = None;
                    framer.flush(|f| out.on_frame(f, host_now()));
                    next_attempt = Instant::now() + backoff_min;
                    publish_health(
                        &mut health,
                        &mut out,
                        &framer,
                        &capture.borrow(),
                        false,
                        reconnects,
                        cfg.health.silence_timeout_s,
                    );
                }
            },
            None => std::thread::sleep(
                timeout.min(next_attempt.saturating_duration_since(Instant::now())),
            ),
        }
        if health.due() {
            let connected = link.is_some();
            let now = now_monotonic_ns();
            let r = &mut out.rates;
            sd.status(&format!(
                "port {} | imu {:.0} Hz, ins {:.0} Hz, gnss {:.0}/{:.0} Hz | crc failures {}",
                if connected { "open" } else { "closed" },
                r.imu.rate_hz(now),
                r.ins.rate_hz(now),
                r.gnss1.rate_hz(now),
                r.gnss2.rate_hz(now),
                framer.stats().crc_failures
            ));
            capture.borrow_mut().flush();
            if let Some(e) = capture.borrow_mut().take_failure() {
                health.error(e);
            }
            publish_health(
                &mut health,
                &mut out,
                &framer,
                &capture.borrow(),
                connected,
                reconnects,
                cfg.health.silence_timeout_s,
            );
        }
    }
    capture.borrow_mut().finish();
    if let Err(e) = out.imu_trace.finish() {
        tracing::warn!(error = %e, "stage trace not written");
    }
    sd.stopping();
    tracing::info!("stopped");
    Ok(())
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
