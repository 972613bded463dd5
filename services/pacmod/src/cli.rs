//! The `trolley-pacmod`: reads PacMOD report frames (SocketCAN, a candump replay or a Unix datagram
//! socket), detects the generation, folds the reports into the vehicle view and publishes
//! `VehicleState` once per CAN burst, with health once a second.

use crate::source::{CandumpSource, Event, FrameSource, SocketCanSource, SourceSpec, UnixSource};
use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use trolley_bus::health::{HealthReporter, RateMeter};
use trolley_bus::process::{self, Shutdown, usage};
use trolley_bus::{Bus, ProcessName, Topic};
use trolley_config::{ProtocolSetting, TrolleyConfig};
use trolley_ingest::pacmod::Core;
use trolley_msgs::{HealthState, VehicleState, now_monotonic_ns};
use trolley_service::{Backoff, Failure, Step};

/// PacMOD CAN driver: publishes trolley/pacmod/vehicle and trolley/pacmod/health.
#[derive(Parser, Debug)]
#[command(name = "trolley-pacmod", version, about)]
struct Args {
    /// TOML configuration (every key optional; see deploy/config/).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Frame source: interface (`can0`), `candump:FILE` or `unix:PATH` (overrides can.source).
    #[arg(long)]
    can: Option<String>,
    /// Pace a candump replay by its timestamps.
    #[arg(long)]
    realtime: bool,
    /// `auto`, `pacmod2` or `pacmod3` (overrides pacmod.protocol).
    #[arg(long)]
    protocol: Option<String>,
}

/// The configuration file with the flags applied, and the frame source; errors (bad usage)
/// name the flag or key.
fn load(args: &Args) -> anyhow::Result<(TrolleyConfig, SourceSpec)> {
    let mut cfg = TrolleyConfig::load(args.config.as_deref())
        .context("--config")
        .map_err(usage)?;
    if let Some(c) = &args.can {
        cfg.can.source = c.clone();
    }
    cfg.can.realtime |= args.realtime;
    if let Some(p) = &args.protocol {
        cfg.pacmod.protocol =
            ProtocolSetting::parse(p).map_err(|e| usage(anyhow::anyhow!("--protocol {e}")))?;
    }
    cfg.validate_pacmod().map_err(usage)?;
    cfg.process.apply("pacmod").map_err(usage)?;
    let spec = SourceSpec::parse(&cfg.can.source).map_err(|e| {
        usage(if args.can.is_some() {
            anyhow::anyhow!("--can {e}")
        } else {
            anyhow::anyhow!("can.source {e}")
        })
    })?;
    Ok((cfg, spec))
}

fn open(spec: &SourceSpec, cfg: &TrolleyConfig) -> std::io::Result<Box<dyn FrameSource>> {
    let timeout = Duration::from_secs_f64(cfg.can.read_timeout_s);
    Ok(match spec {
        SourceSpec::Interface(i) => Box::new(SocketCanSource::open(
            i,
            timeout,
            cfg.can.recv_buffer_bytes,
        )?),
        SourceSpec::Candump(p) => {
            Box::new(CandumpSource::open(p.clone(), cfg.can.realtime, timeout)?)
        }
        SourceSpec::Unix(p) => Box::new(UnixSource::bind(p.clone(), timeout)?),
    })
}

fn now_us() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as i64)
        .unwrap_or(0)
}

/// The command line's definition (for tests that sweep every flag).
pub fn command() -> clap::Command {
    <Args as clap::CommandFactory>::command()
}

/// Runs the process with `args` (argv, program name first); exits with the contract's codes.
pub fn main(args: impl IntoIterator<Item = String>) -> i32 {
    let args: Args = process::parse_args("trolley-pacmod", args);
    process::init_logging();
    match start(&args) {
        Ok(()) => 0,
        Err(e) => process::report_failure("trolley-pacmod", &e),
    }
}

fn start(args: &Args) -> anyhow::Result<()> {
    let (cfg, spec) = load(args)?;
    if let SourceSpec::Candump(p) = &spec {
        match std::fs::metadata(p) {
            Err(_) => {
                return Err(usage(anyhow::anyhow!(
                    "--can candump:{}: no such file",
                    p.display()
                )));
            }
            Ok(m) if m.is_dir() => {
                return Err(usage(anyhow::anyhow!(
                    "--can candump:{}: a directory, not a log",
                    p.display()
                )));
            }
            Ok(_) => {}
        }
    }
    run(&cfg, &spec)
}

fn run(cfg: &TrolleyConfig, spec: &SourceSpec) -> anyhow::Result<()> {
    let shutdown = Shutdown::install().context("signal handlers")?;
    let bus = Bus::open("pacmod", &cfg.bus.domain())?;
    // One pacmod per domain: a second is refused, naming the first.
    let _instance = trolley_bus::instance::Instance::acquire(&cfg.bus.domain(), "pacmod")?;
    let mut health = HealthReporter::new(&bus, ProcessName::Pacmod)?;
    let replay = matches!(spec, SourceSpec::Candump(_));
    let mut driver = Driver {
        spec,
        cfg,
        publisher: bus.publisher::<VehicleState>(Topic::Vehicle)?,
        core: Core::new(
            cfg.fixed_profile(),
            cfg.vehicle_config(),
            (cfg.can.burst_gap_s * 1e6) as i64,
        ),
        out: Vec::new(),
        meters: Meters {
            replay,
            ..Meters::default()
        },
    };
    tracing::info!(source = ?spec, protocol = cfg.pacmod.protocol.name(), "starting");
    let reconnect = Duration::from_secs_f64(cfg.can.reconnect_s);
    trolley_service::supervise(
        &mut driver,
        Backoff::new(reconnect, reconnect),
        Duration::from_secs_f64(cfg.can.read_timeout_s),
        &mut health,
        &|| shutdown.requested(),
    )?;
    tracing::info!(counters = ?driver.core.counters(), "stopped");
    Ok(())
}

/// The PacMOD driver: the frame source, the core that turns frames into vehicle states, and
/// what it publishes.
struct Driver<'a> {
    spec: &'a SourceSpec,
    cfg: &'a TrolleyConfig,
    publisher: trolley_bus::Publisher<VehicleState>,
    core: Core,
    out: Vec<VehicleState>,
    meters: Meters,
}

impl Driver<'_> {
    fn publish(&mut self) {
        let m = &mut self.meters;
        publish_all(
            &mut self.publisher,
            &mut self.out,
            &mut m.updates,
            &mut m.publish_errors,
        );
    }
}

impl trolley_service::Device for Driver<'_> {
    type Port = Box<dyn FrameSource>;

    fn describe(&self) -> String {
        format!("frame source {}", self.spec)
    }

    /// A log file that cannot be opened is fatal (it is read once); a socket or an interface
    /// is retried.
    fn open(&mut self) -> Result<Self::Port, Failure> {
        open(self.spec, self.cfg).map_err(|e| {
            self.core.set_bus_error(true);
            if matches!(self.spec, SourceSpec::Candump(_)) {
                Failure::fatal(e)
            } else {
                Failure::retry(e)
            }
        })
    }

    fn opened(&mut self, port: &mut Self::Port, _: &mut HealthReporter) {
        self.core.set_bus_error(false);
        if let Some(p) = self.core.profile() {
            narrow(port.as_mut(), p);
        }
    }

    fn read(&mut self, port: &mut Self::Port) -> Result<Step, Failure> {
        let step = match port.next() {
            Ok(Event::Frame(rx)) => {
                self.meters.frames.tick(now_monotonic_ns());
                self.meters.last_frame_us = rx.t_us;
                if self.core.on_frame(rx, &mut self.out)
                    && let Some(p) = self.core.profile()
                {
                    tracing::info!(protocol = ?p.protocol(), dbc = p.dbc(), "PacMOD protocol detected");
                    narrow(port.as_mut(), p);
                }
                Step::Data
            }
            Ok(Event::Idle) => {
                let now = if self.meters.replay {
                    self.meters.last_frame_us + 1_000_000
                } else {
                    now_us()
                };
                self.core.on_idle(now, &mut self.out);
                Step::Idle
            }
            Ok(Event::End) => {
                if let Some(sk) = port.lines_skipped() {
                    self.meters.lines_skipped = sk.total();
                    if sk.total() > 0 {
                        tracing::warn!(skipped = sk.total(), kinds = %sk.summary(), "lines of the log skipped");
                    }
                }
                self.core.flush(&mut self.out);
                self.publish();
                tracing::info!(counters = ?self.core.counters(), "end of the candump replay");
                return Ok(Step::End);
            }
            Err(e) if port.is_file() => {
                return Err(Failure::fatal(
                    anyhow::Error::from(e).context("reading the candump log"),
                ));
            }
            Err(e) => return Err(Failure::retry(e)),
        };
        self.publish();
        Ok(step)
    }

    fn lost(&mut self) {
        self.core.set_bus_error(true);
    }

    fn report(&mut self, health: &mut HealthReporter, connected: bool) {
        self.meters.report(health, &self.core, connected);
    }

    fn status(&mut self, connected: bool) -> String {
        let now = now_monotonic_ns();
        format!(
            "{} | {:.0} frames/s, {:.0} updates/s | malformed {}, bus errors {}",
            if connected {
                "source open"
            } else {
                "source closed"
            },
            self.meters.frames.rate_hz(now),
            self.meters.updates.rate_hz(now),
            self.core.counters().malformed,
            self.core.counters().bus_errors
        )
    }

    fn producing(&self) -> bool {
        self.meters.updates.total() > 0
    }

    fn periodic(&mut self, port: Option<&mut Self::Port>, _: &mut HealthReporter) {
        if let Some(sk) = port.and_then(|s| s.lines_skipped()) {
            self.meters.lines_skipped = sk.total();
        }
    }
}

fn narrow(source: &mut dyn FrameSource, p: trolley_pacmod_proto::Profile) {
    let ids: Vec<u16> = p.report_ids().collect();
    if let Err(e) = source.narrow_to(&ids) {
        tracing::warn!(error = %e, "cannot set the report filters; reading all frames");
    }
}

fn publish_all(
    publisher: &mut trolley_bus::Publisher<VehicleState>,
    out: &mut Vec<VehicleState>,
    rate: &mut RateMeter,
    errors: &mut u64,
) {
    for s in out.drain(..) {
        let mut s = s;
        if s.header.host_mono_ns == 0 {
            s.header.host_mono_ns = now_monotonic_ns();
        }
        match publisher.publish(&s) {
            Ok(_) => rate.tick(now_monotonic_ns()),
            Err(e) => {
                *errors += 1;
                tracing::debug!(error = %e, "publish failed");
            }
        }
    }
}

/// Rates and counters of the running driver, and the health report built from them.
#[derive(Default)]
struct Meters {
    frames: RateMeter,
    updates: RateMeter,
    publish_errors: u64,
    /// Per-id frame counts at the previous report, and its time (for per-id rates).
    per_id_prev: (std::collections::BTreeMap<u16, u64>, Option<Instant>),
    last_frame_us: i64,
    replay: bool,
    /// Lines of a candump log that could not be read.
    lines_skipped: u64,
}

impl Meters {
    /// Publishes the health report now.
    fn report(&mut self, health: &mut HealthReporter, core: &Core, source_open: bool) {
        let (frames, updates, publish_errors, per_id_prev, last_frame_us, replay, lines_skipped) = (
            &mut self.frames,
            &mut self.updates,
            self.publish_errors,
            &mut self.per_id_prev,
            self.last_frame_us,
            self.replay,
            self.lines_skipped,
        );
        let now = now_monotonic_ns();
        let c = core.counters();
        let stale = core.stale_mask(if replay { last_frame_us } else { now_us() });
        let age = frames.age_s(now);
        let state = match (source_open, age) {
            (false, _) => HealthState::Failed,
            (true, None) => HealthState::Starting,
            (true, Some(a)) if a > 0.2 || stale != 0 => HealthState::Degraded,
            _ => HealthState::Ok,
        };
        let _ = health.publish(|h| {
            h.state = state as u32;
            h.set("source_open", source_open as u8 as f64);
            h.set(
                "protocol",
                core.profile().map_or(0.0, |p| {
                    if p.protocol() == trolley_pacmod_proto::Protocol::Pacmod2 {
                        2.0
                    } else {
                        3.0
                    }
                }),
            );
            h.set("frames_hz", frames.rate_hz(now));
            h.set("updates_hz", updates.rate_hz(now));
            h.set("data_age_s", age.unwrap_or(-1.0));
            h.set("frames", c.frames as f64);
            h.set("decoded", c.decoded as f64);
            h.set("malformed", c.malformed as f64);
            h.set("unknown", c.unknown as f64);
            h.set("commands", c.commands as f64);
            h.set("bus_errors", c.bus_errors as f64);
            h.set("lines_skipped", lines_skipped as f64);
            h.set("bus_off", c.bus_off as f64);
            h.set("stale_mask", stale as f64);
            h.set("stale_signals", stale.count_ones() as f64);
            h.set("publish_errors", publish_errors as f64);
            if let Some(p) = core.profile() {
                // Frame count and rate (Hz, since the previous report) of each core report seen.
                let now = Instant::now();
                let dt = per_id_prev
                    .1
                    .map_or(0.0, |t: Instant| (now - t).as_secs_f64());
                for id in [
                    0x010u16, 0x22C, 0x400, 0x228, 0x200, 0x204, 0x407, 0x40D, 0x06A, 0x06E, 0x06F,
                    0x066, 0x068, 0x06C,
                ] {
                    if let (Some(def), Some(n)) = (p.message(id), core.per_id().get(&id)) {
                        h.set(&format!("n_{}", def.key), *n as f64);
                        let before = per_id_prev.0.get(&id).copied().unwrap_or(*n);
                        if dt > 0.0 {
                            h.set(&format!("hz_{}", def.key), (n - before) as f64 / dt);
                        }
                    }
                }
                per_id_prev.0 = core.per_id().clone();
                per_id_prev.1 = Some(now);
            }
        });
    }
}
