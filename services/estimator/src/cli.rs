//! The `trolley-estimator`: subscribes to IMU, GNSS, INS and vehicle state (WaitSet, deadlines, no
//! busy polling), runs the fusion library, publishes the pose at a fixed rate (predicted to
//! the publish time) and after each batch of fused inputs, and health once a second.

use crate::janitor::Janitor;
use crate::schedule::{Action, Schedule};
use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;
use std::time::Duration;
use trolley_bus::diagnostic::DiagnosticFile;
use trolley_bus::health::{HealthReporter, RateMeter};
use trolley_bus::process::{self, Shutdown, SystemdNotify, usage};
use trolley_bus::timer::GridTimer;
use trolley_bus::trace::StageTrace;
use trolley_bus::wait::{self, Input as WaitInput};
use trolley_bus::{Bus, Flow, ProcessName, Publisher, Subscriber, Topic, Wake};
use trolley_config::TrolleyConfig;
use trolley_fusion::{Aid, Estimator, Input, Nanos, PerSource, Source};
use trolley_ingest::record::{Event, RECORD_MAGIC};
use trolley_msgs::{
    EstimatorStatus, GnssFix, HealthState, ImuSample, InsSolution, Pose, PoseMode, VehicleState,
    now_monotonic_ns, now_realtime_ns, pose_inputs,
};

/// Fusion process: publishes trolley/estimator/pose, trolley/estimator/health and
/// trolley/estimator/status.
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

/// Where the record goes (nothing without `--record`): a diagnostic file, which stops on a
/// write failure (a full disk) and never stops the estimator.
struct Recorder(DiagnosticFile);

/// The record's health metric: events lost after a write failure.
const RECORD_LOST: &str = "record_lost_events";

impl Recorder {
    fn create(path: &std::path::Path) -> std::io::Result<Self> {
        let mut f = DiagnosticFile::create("--record", path, RECORD_LOST)?;
        f.line(|| RECORD_MAGIC.to_string());
        Ok(Recorder(f))
    }

    fn event(&mut self, ev: impl FnOnce() -> Event) {
        self.0.line(|| ev().to_line());
    }

    fn flush(&mut self) {
        self.0.flush();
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
    let args: Args = process::parse_args("trolley-estimator", args);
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
        None => Recorder(DiagnosticFile::default()),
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
    /// Consumes input `k`'s notifications (the index of `waits` and of the pose's inputs): the
    /// one system call a wake-up costs per input that woke the loop.
    fn consume_notifications(&self, k: usize) {
        let _ = match k {
            0 => self.imu.consume_notifications(),
            1 => self.gnss.consume_notifications(),
            2 => self.ins.consume_notifications(),
            _ => self.vehicle.consume_notifications(),
        };
    }

    /// Takes every waiting sample of every input (shared memory only) into the estimator;
    /// returns how many were fused; `wake_ns` is when the loop woke (for the stage trace).
    /// Inputs that arrived together are fused together and give one pose; their notifications,
    /// still pending, wake the loop again with nothing to take.
    fn drain_samples(&self, sink: &mut Sink, wake_ns: u64) -> usize {
        let now = now_monotonic_ns();
        let before = sink.fused;
        // Fixed order (deterministic for equal arrival): IMU, vehicle, INS, GNSS.
        let _ = self.imu.drain_samples(|m| {
            sink.trace.imu.record([m.header.seq, wake_ns, now, 0]);
            sink.feed(Input::Imu(*m), now)
        });
        let _ = self
            .vehicle
            .drain_samples(|m| sink.feed(Input::Vehicle(*m), now));
        let _ = self.ins.drain_samples(|m| sink.feed(Input::Ins(*m), now));
        let _ = self.gnss.drain_samples(|m| sink.feed(Input::Gnss(*m), now));
        sink.fused - before
    }
}

/// Where drained inputs go: the estimator, the input rates, the record and the stage trace.
struct Sink {
    est: Estimator,
    rates: PerSource<RateMeter>,
    rec: Recorder,
    trace: Traces,
    /// Inputs fused so far.
    fused: usize,
}

impl Sink {
    fn feed(&mut self, i: Input, now: u64) {
        self.rates[i.source()].tick(now);
        self.rec.event(|| Event::input(&i));
        self.est.push(&i);
        self.fused += 1;
    }
}

fn publish(sink: &mut Sink, publisher: &mut Publisher<Pose>, rate: &mut RateMeter) -> bool {
    let (mono_ns, real_ns) = (now_monotonic_ns(), now_realtime_ns());
    let Some(pose) = sink.est.publication(Nanos(mono_ns), Nanos(real_ns)) else {
        return false;
    };
    sink.rec.event(|| Event::Publish { mono_ns, real_ns });
    let trace = &mut sink.trace.pose;
    let (seq, publish_ns) = (publisher.published(), trace.now());
    if publisher.publish(&pose).is_ok() {
        rate.tick(mono_ns);
        let imu_seq = pose.input_seq[pose_inputs::IMU];
        trace.record([seq, imu_seq, publish_ns, trace.now()]);
        true
    } else {
        false
    }
}

/// The trace's columns: an IMU sample's seq, when the loop woke, when it was taken from the
/// subscriber (CLOCK_MONOTONIC ns; the last column is unused).
pub const IMU_TRACE_COLUMNS: &str = "imu_seq,wake_ns,take_ns,unused";
/// The trace's columns: a pose's seq, the newest IMU sample it includes, the publish call and
/// the return from publish (CLOCK_MONOTONIC ns).
pub const POSE_TRACE_COLUMNS: &str = "pose_seq,imu_seq,publish_ns,sent_ns";

/// Stage instants for `trolley bench pipeline` (empty unless `TROLLEY_STAGE_TRACE` is set).
struct Traces {
    imu: StageTrace,
    pose: StageTrace,
}

impl Traces {
    fn from_env() -> Self {
        Traces {
            imu: StageTrace::from_env("estimator-imu", IMU_TRACE_COLUMNS),
            pose: StageTrace::from_env("estimator-pose", POSE_TRACE_COLUMNS),
        }
    }

    fn finish(&self) {
        for t in [&self.imu, &self.pose] {
            if let Err(e) = t.finish() {
                tracing::warn!(error = %e, "stage trace not written");
            }
        }
    }
}

fn run(cfg: &TrolleyConfig, rec: Recorder) -> anyhow::Result<()> {
    let shutdown = Shutdown::install().context("signal handlers")?;
    let bus = Bus::open("estimator", &cfg.bus.domain())?;
    // One estimator per domain: a second is refused, naming the first.
    let _instance = trolley_bus::instance::Instance::acquire(&cfg.bus.domain(), "estimator")?;
    let inputs = Inputs {
        imu: bus.subscriber(Topic::Imu)?,
        gnss: bus.subscriber(Topic::Gnss)?,
        ins: bus.subscriber(Topic::Ins)?,
        vehicle: bus.subscriber(Topic::Vehicle)?,
    };
    let mut publisher = bus.publisher::<Pose>(Topic::Pose)?;
    let mut health = HealthReporter::new(&bus, ProcessName::Estimator)?;
    // Beside the health, once a second: per input stream and per kind of update, what the
    // estimator did (why an input was refused).
    let mut status = bus.publisher::<EstimatorStatus>(Topic::Status)?;
    // Dead drivers' nodes are removed on another thread, off the publish path.
    let janitor = Janitor::spawn(&cfg.bus.domain(), Duration::from_secs(1))?;
    let mut sink = Sink {
        est: Estimator::new(cfg.estimator.clone()),
        rates: Default::default(),
        rec,
        trace: Traces::from_env(),
        fused: 0,
    };
    let mut pose_rate = RateMeter::default();
    let mut schedule = Schedule::new(&cfg.output, now_monotonic_ns());
    let period = Duration::from_nanos(schedule.period_ns());
    // The output timer: the grid in fixed timing; moved by the schedule in event timing.
    let tick = GridTimer::new(period)?;
    let mut missed = PerSource::<u64>::default();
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
    wait::run_with_timer(&waits, Some(&tick), &shutdown, |wake| {
        let wake_ns = sink.trace.imu.now();
        sd.watchdog();
        if pose_rate.total() > 0 {
            sd.ready(); // after the first pose
        }
        match wake {
            Wake::Data(k) => {
                inputs.consume_notifications(k);
                if inputs.drain_samples(&mut sink, wake_ns) > 0
                    && schedule.on_input() == Action::Publish
                    && publish(&mut sink, &mut publisher, &mut pose_rate)
                {
                    schedule.published(now_monotonic_ns());
                }
            }
            Wake::Deadline(i) => missed[Source::ALL[i]] += 1,
            Wake::Tick | Wake::Idle => {
                // A restarted driver is picked up here even before its first notification
                // (the history a new subscriber gets comes without one). Pending notifications
                // are left to their own wake-up, which is already due.
                inputs.drain_samples(&mut sink, wake_ns);
                match schedule.on_wake(now_monotonic_ns(), wake == Wake::Tick) {
                    // Nothing to publish yet (initialising) keeps the schedule as it is.
                    Action::Publish => {
                        if publish(&mut sink, &mut publisher, &mut pose_rate) {
                            schedule.published(now_monotonic_ns());
                        }
                    }
                    Action::MoveTimer(from) => {
                        if let Err(e) = tick.restart_from(from) {
                            tracing::debug!(error = %e, "output timer not moved");
                        }
                    }
                    Action::Wait => {}
                }
            }
        }
        if health.due() {
            sink.rec.flush();
            if let Some(e) = sink.rec.0.take_failure() {
                health.error(e);
            }
            let now = now_monotonic_ns();
            sd.status(&format!(
                "mode {} | pose {:.0} Hz | imu {:.0}, gnss {:.0}, ins {:.0}, vehicle {:.0} Hz",
                sink.est.mode().name(),
                pose_rate.rate_hz(now),
                sink.rates[Source::Imu].rate_hz(now),
                sink.rates[Source::Gnss].rate_hz(now),
                sink.rates[Source::Ins].rate_hz(now),
                sink.rates[Source::Vehicle].rate_hz(now)
            ));
            let mut st = sink.est.status(Nanos(now));
            let publishers = PerSource([
                inputs.imu.publishers(),
                inputs.gnss.publishers(),
                inputs.ins.publishers(),
                inputs.vehicle.publishers(),
            ]);
            for (src, &n) in publishers.iter() {
                st.inputs[src.index()].publishers = n as u32;
                if n > 1 {
                    // Named in the error text too: a second driver or a replay beside the one.
                    let e = format!(
                        "{n} publishers on the {src:?} input this second: a second driver or a replay on this bus domain"
                    );
                    tracing::warn!("{e}");
                    health.error(e);
                }
            }
            if let Err(e) = status.publish(&st) {
                tracing::debug!(error = %e, "status not published");
            }
            let lost =
                inputs.imu.lost() + inputs.gnss.lost() + inputs.ins.lost() + inputs.vehicle.lost();
            publish_health(
                &mut health,
                &sink.est,
                &mut sink.rates,
                &mut pose_rate,
                &missed,
                &janitor,
                &sink.rec.0,
                lost,
            );
        }
        Flow::Continue
    })?;
    sink.rec.0.finish();
    sink.trace.finish();
    sd.stopping();
    tracing::info!(stats = ?sink.est.stats(), "stopped");
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn publish_health(
    health: &mut HealthReporter,
    est: &Estimator,
    rates: &mut PerSource<RateMeter>,
    pose_rate: &mut RateMeter,
    missed: &PerSource<u64>,
    janitor: &Janitor,
    record: &DiagnosticFile,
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
    // Per input: rate, age, deadlines missed (static names: nothing is formatted per report).
    const PER_INPUT: PerSource<[&str; 3]> = PerSource([
        ["imu_hz", "imu_age_s", "imu_deadline_missed"],
        ["gnss_hz", "gnss_age_s", "gnss_deadline_missed"],
        ["ins_hz", "ins_age_s", "ins_deadline_missed"],
        ["vehicle_hz", "vehicle_age_s", "vehicle_deadline_missed"],
    ]);
    let inputs = &s.inputs;
    let total = |f: fn(&trolley_fusion::InputStatus) -> u64| inputs.values().map(f).sum::<u64>();
    let _ = health.publish(|h| {
        h.state = state as u32;
        h.set("mode", mode as u8 as f64);
        h.set("pose_hz", pose_rate.rate_hz(now));
        for (src, [hz, age, late]) in PER_INPUT.iter() {
            h.set(hz, rates[src].rate_hz(now));
            h.set(age, rates[src].age_s(now).unwrap_or(-1.0));
            h.set(late, missed[src] as f64);
        }
        h.set("invalid_inputs", total(|i| i.invalid) as f64);
        h.set("too_old", total(|i| i.too_old) as f64);
        h.set("from_future", total(|i| i.from_future) as f64);
        h.set("time_jumps", s.time_jumps as f64);
        h.set("rolled_back", s.rolled_back as f64);
        let (gnss, ins) = (&s.aids[Aid::GnssPosition], &s.aids[Aid::InsPosition]);
        h.set("gnss_rejected", gnss.rejected as f64);
        h.set("ins_rejected", ins.rejected as f64);
        h.set("gnss_nis", gnss.nis_mean());
        h.set("ins_nis", ins.nis_mean());
        h.set("reanchors", s.reanchors as f64);
        h.set("nhc_rejected", s.aids[Aid::Nhc].rejected as f64);
        h.set("held_at_rest", s.held_at_rest as f64);
        h.set("stationary", est.stationary() as u8 as f64);
        h.set("dead_nodes", janitor.dead() as f64);
        h.set("cleanup_ms_max", janitor.slowest_ms());
        h.set("inputs_received", total(|i| i.received) as f64);
        if let Some((k, v)) = record.metric() {
            h.set(k, v);
        }
        // The last metric: a full table (`MAX_METRICS`) would drop it silently.
        let room = h.set("lost_inputs", lost as f64);
        debug_assert!(room, "health metrics table full");
        if !room {
            tracing::warn!("health metrics table full: lost_inputs not published");
        }
    });
}
