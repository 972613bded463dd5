//! The `trolley-estimator`: subscribes to IMU, GNSS, INS and vehicle state (WaitSet, deadlines, no
//! busy polling), runs the fusion library, publishes the pose at a fixed rate (predicted to
//! the publish time) and after each batch of fused inputs, and health once a second.

use crate::janitor::Janitor;
use anyhow::Context;
use clap::Parser;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use trolley_bus::health::{HealthReporter, RateMeter};
use trolley_bus::process::{self, Shutdown, SystemdNotify, usage};
use trolley_bus::wait::{self, Input as WaitInput};
use trolley_bus::{Bus, Flow, ProcessName, Publisher, Subscriber, Topic, Wake};
use trolley_config::{OutputTiming, TrolleyConfig};
use trolley_fusion::{Estimator, Input};
use trolley_ingest::record::{Event, RECORD_MAGIC};
use trolley_msgs::{
    GnssFix, HealthState, ImuSample, InsSolution, Pose, PoseMode, VehicleState, now_monotonic_ns,
    now_realtime_ns,
};

/// Fusion process: publishes trolley/estimator/pose and trolley/estimator/health.
#[derive(Parser, Debug)]
#[command(name = "trolley-estimator", version, about)]
struct Args {
    /// TOML configuration (every key optional; see deploy/config/).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Mode: auto, ins, raw, dead_reckoning (overrides estimator.mode).
    #[arg(long)]
    mode: Option<String>,
    /// Filter: 2 (planar) or 3 (strapdown; overrides estimator.dimensions).
    #[arg(long)]
    dimensions: Option<u8>,
    /// Record every input and publication instant (JSON Lines) for an exact
    /// `trolley replay --record FILE`.
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
}

/// Where the record goes (nothing without `--record`).
struct Recorder(Option<std::io::BufWriter<std::fs::File>>);

impl Recorder {
    fn create(path: &std::path::Path) -> std::io::Result<Self> {
        let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(w, "{RECORD_MAGIC}")?;
        Ok(Recorder(Some(w)))
    }

    fn event(&mut self, ev: impl FnOnce() -> Event) {
        if let Some(w) = self.0.as_mut() {
            let _ = writeln!(w, "{}", ev().to_line());
        }
    }

    fn flush(&mut self) {
        if let Some(w) = self.0.as_mut() {
            let _ = w.flush();
        }
    }
}

/// The configuration file with the flags applied; errors (bad usage) name the flag or key.
fn load(args: &Args) -> anyhow::Result<TrolleyConfig> {
    let mut cfg = TrolleyConfig::load(args.config.as_deref())
        .context("--config")
        .map_err(usage)?;
    cfg.estimator
        .apply_flags(args.mode.as_deref(), args.dimensions)
        .map_err(usage)?;
    cfg.validate_estimator().map_err(usage)?;
    cfg.process.apply("estimator").map_err(usage)?;
    Ok(cfg)
}

/// The command line's definition (for tests that sweep every flag).
pub fn command() -> clap::Command {
    <Args as clap::CommandFactory>::command()
}

/// Runs the process with `args` (argv, program name first); exits with the contract's codes.
pub fn main(args: impl IntoIterator<Item = String>) -> i32 {
    let args = Args::parse_from(args);
    process::init_logging();
    match start(&args) {
        Ok(()) => 0,
        Err(e) => process::report_failure("trolley-estimator", &e),
    }
}

fn start(args: &Args) -> anyhow::Result<()> {
    let cfg = load(args)?;
    let recorder = match &args.record {
        Some(path) => Recorder::create(path)
            .with_context(|| format!("--record {}", path.display()))
            .map_err(usage)?,
        None => Recorder(None),
    };
    run(&cfg, recorder)
}

struct Inputs {
    imu: Subscriber<ImuSample>,
    gnss: Subscriber<GnssFix>,
    ins: Subscriber<InsSolution>,
    vehicle: Subscriber<VehicleState>,
}

impl Inputs {
    /// Drains every subscriber into the estimator; returns how many inputs were fused.
    fn drain_all(
        &self,
        est: &mut Estimator,
        rates: &mut [RateMeter; 4],
        rec: &mut Recorder,
    ) -> usize {
        let now = now_monotonic_ns();
        let mut n = 0;
        let mut feed = |i: Input, k: usize| {
            rates[k].tick(now);
            rec.event(|| Event::input(&i));
            est.push(&i);
            n += 1;
        };
        // Fixed order (deterministic for equal arrival): IMU, vehicle, INS, GNSS.
        let _ = self.imu.drain(|m| feed(Input::Imu(*m), 0));
        let _ = self.vehicle.drain(|m| feed(Input::Vehicle(*m), 3));
        let _ = self.ins.drain(|m| feed(Input::Ins(*m), 2));
        let _ = self.gnss.drain(|m| feed(Input::Gnss(*m), 1));
        n
    }
}

fn publish(
    est: &Estimator,
    publisher: &mut Publisher<Pose>,
    rate: &mut RateMeter,
    rec: &mut Recorder,
) -> bool {
    let (mono_ns, real_ns) = (now_monotonic_ns(), now_realtime_ns());
    let Some(pose) = est.publication(mono_ns, real_ns) else {
        return false;
    };
    rec.event(|| Event::Publish { mono_ns, real_ns });
    if publisher.publish(&pose).is_ok() {
        rate.tick(mono_ns);
        true
    } else {
        false
    }
}

fn run(cfg: &TrolleyConfig, mut rec: Recorder) -> anyhow::Result<()> {
    let shutdown = Shutdown::install().context("signal handlers")?;
    let bus = Bus::open("estimator", &cfg.bus.domain())?;
    let inputs = Inputs {
        imu: bus.subscriber(Topic::Imu)?,
        gnss: bus.subscriber(Topic::Gnss)?,
        ins: bus.subscriber(Topic::Ins)?,
        vehicle: bus.subscriber(Topic::Vehicle)?,
    };
    let mut publisher = bus.publisher::<Pose>(Topic::Pose)?;
    let mut health = HealthReporter::new(&bus, ProcessName::Estimator)?;
    // Dead drivers' nodes are removed on another thread, off the publish path.
    let janitor = Janitor::spawn(&cfg.bus.domain(), Duration::from_secs(1))?;
    let mut est = Estimator::new(cfg.estimator.clone());
    let mut rates: [RateMeter; 4] = Default::default();
    let mut pose_rate = RateMeter::default();
    let period = Duration::from_secs_f64(1.0 / cfg.output.rate_hz);
    let mut last_publish = Instant::now();
    let mut missed = [0u64; 4];
    tracing::info!(mode = ?cfg.estimator.mode, rate_hz = cfg.output.rate_hz, timing = ?cfg.output.timing, "starting");
    let waits = [
        WaitInput {
            listener: inputs.imu.listener(),
            deadline: Some(Duration::from_millis(100)),
        },
        WaitInput {
            listener: inputs.gnss.listener(),
            deadline: Some(Duration::from_millis(1000)),
        },
        WaitInput {
            listener: inputs.ins.listener(),
            deadline: Some(Duration::from_millis(200)),
        },
        WaitInput {
            listener: inputs.vehicle.listener(),
            deadline: Some(Duration::from_millis(200)),
        },
    ];
    let mut sd = SystemdNotify::from_env();
    wait::run(&waits, Some(period), &shutdown, |wake| {
        sd.watchdog();
        if pose_rate.total() > 0 {
            sd.ready(); // after the first pose
        }
        match wake {
            Wake::Data(_) => {
                if inputs.drain_all(&mut est, &mut rates, &mut rec) > 0
                    && cfg.output.publishes_on_input()
                    && publish(&est, &mut publisher, &mut pose_rate, &mut rec)
                {
                    last_publish = Instant::now();
                }
            }
            Wake::Deadline(i) => missed[i] += 1,
            Wake::Tick | Wake::Idle => {
                // A restarted driver is picked up here even before its first notification.
                inputs.drain_all(&mut est, &mut rates, &mut rec);
                // Fixed timing publishes on the grid's ticks only. Event timing publishes on a
                // tick too unless an input's pose went out less than ¾ of a period ago: with an
                // input missing (a driver restarting) the poses keep coming at least every 1.75
                // periods, under two with a late tick's jitter.
                let due = match cfg.output.timing {
                    OutputTiming::Fixed => wake == Wake::Tick,
                    OutputTiming::Event => last_publish.elapsed() >= period.mul_f64(0.75),
                };
                if due && publish(&est, &mut publisher, &mut pose_rate, &mut rec) {
                    last_publish = Instant::now();
                }
            }
        }
        if health.due() {
            rec.flush();
            let now = now_monotonic_ns();
            sd.status(&format!(
                "mode {} | pose {:.0} Hz | imu {:.0}, gnss {:.0}, ins {:.0}, vehicle {:.0} Hz",
                est.mode().name(),
                pose_rate.rate_hz(now),
                rates[0].rate_hz(now),
                rates[1].rate_hz(now),
                rates[2].rate_hz(now),
                rates[3].rate_hz(now)
            ));
            let lost =
                inputs.imu.lost() + inputs.gnss.lost() + inputs.ins.lost() + inputs.vehicle.lost();
            publish_health(
                &mut health,
                &est,
                &mut rates,
                &mut pose_rate,
                &missed,
                &janitor,
                lost,
            );
        }
        Flow::Continue
    })?;
    rec.flush();
    sd.stopping();
    tracing::info!(stats = ?est.stats(), "stopped");
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn publish_health(
    health: &mut HealthReporter,
    est: &Estimator,
    rates: &mut [RateMeter; 4],
    pose_rate: &mut RateMeter,
    missed: &[u64; 4],
    janitor: &Janitor,
    lost: u64,
) {
    let now = now_monotonic_ns();
    let s = est.stats();
    let mode = est.mode();
    let state = match mode {
        PoseMode::Initializing => HealthState::Starting,
        PoseMode::DeadReckoning => HealthState::Degraded,
        _ => HealthState::Ok,
    };
    let names = ["imu", "gnss", "ins", "vehicle"];
    let _ = health.publish(|h| {
        h.state = state as u32;
        h.set("mode", mode as u8 as f64);
        h.set("dimensions", est.config().dimensions.number() as f64);
        h.set("pose_hz", pose_rate.rate_hz(now));
        for (k, n) in names.iter().enumerate() {
            h.set(&format!("{n}_hz"), rates[k].rate_hz(now));
            h.set(&format!("{n}_age_s"), rates[k].age_s(now).unwrap_or(-1.0));
            h.set(&format!("{n}_deadline_missed"), missed[k] as f64);
        }
        h.set("invalid_inputs", s.invalid.iter().sum::<u64>() as f64);
        h.set("too_old", s.too_old.iter().sum::<u64>() as f64);
        h.set("from_future", s.from_future.iter().sum::<u64>() as f64);
        h.set("time_jumps", s.time_jumps as f64);
        h.set("rolled_back", s.rolled_back as f64);
        h.set("gnss_rejected", s.gnss_pos.rejected as f64);
        h.set("ins_rejected", s.ins.rejected as f64);
        h.set("gnss_nis", s.gnss_pos.nis_mean());
        h.set("ins_nis", s.ins.nis_mean());
        h.set("reanchors", s.reanchors as f64);
        h.set("nhc_rejected", s.nhc.rejected as f64);
        h.set("held_at_rest", s.held_at_rest as f64);
        h.set("stationary", est.stationary() as u8 as f64);
        h.set("dead_nodes", janitor.dead() as f64);
        h.set("cleanup_ms_max", janitor.slowest_ms());
        h.set("inputs_received", s.received.iter().sum::<u64>() as f64);
        // The last metric: a full table (`MAX_METRICS`) would drop it silently.
        let room = h.set("lost_inputs", lost as f64);
        debug_assert!(room, "health metrics table full");
        if !room {
            tracing::warn!("health metrics table full: lost_inputs not published");
        }
    });
}
