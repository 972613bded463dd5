//! `trolley replay`: the estimator over recorded captures, as fast as the CPU allows, with the
//! live service's code (`trolley-fusion`; `trolley-ingest`'s VN-300 conversion and PacMOD
//! core). Deterministic: inputs are ordered by (time, source priority, arrival); poses are
//! written every 10 ms of data time; the same input gives byte-identical `poses.csv`. The files
//! stream (memory bounded for any size); bad lines are skipped and counted.

use crate::captures::{Captures, Order, ReadArgs};
use crate::context::{Context, ExitCode, SUCCESS};
use crate::inputs::{open_input, report_skipped};
use crate::outputs::Output;
use std::fmt::Write as _;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use trolley_bus::process::usage;
use trolley_capture::{CutLastLine, Fault, LineError, LineReader, Skipped};
use trolley_fusion::{Estimator, FusionConfig, Input, Nanos};
use trolley_ingest::record::Event;
use trolley_msgs::{Pose, PoseMode, pose_flags};
use trolley_pacmod_proto::vehicle::VehicleConfig;

/// The `poses.csv` header (contract columns).
pub const POSES_HEADER: &str = "t,lat,lon,alt,east,north,up,yaw,pitch,roll,v_east,v_north,v_up,yaw_rate,std_east,std_north,std_yaw,mode,flags";

/// One `poses.csv` row for `pose` at time `t_s` (host time base of the captures, s).
pub fn pose_row(t_s: f64, p: &Pose) -> String {
    let mode = if p.flags & pose_flags::INITIALIZING != 0 {
        "initializing"
    } else {
        PoseMode::from_u8(p.mode).name()
    };
    let c = &p.pose_covariance;
    let mut s = String::with_capacity(200);
    let _ = write!(
        s,
        "{t_s:.6},{:.9},{:.9},{:.4},{:.4},{:.4},{:.4},{:.6},{:.6},{:.6},{:.4},{:.4},{:.4},{:.6},{:.4},{:.4},{:.6},{mode},{}",
        p.lat_deg,
        p.lon_deg,
        p.alt_m,
        p.position_enu[0],
        p.position_enu[1],
        p.position_enu[2],
        p.ypr[0],
        p.ypr[1],
        p.ypr[2],
        p.velocity_enu[0],
        p.velocity_enu[1],
        p.velocity_enu[2],
        p.angular_rate_body[2],
        c[0][0].max(0.0).sqrt(),
        c[1][1].max(0.0).sqrt(),
        c[5][5].max(0.0).sqrt(),
        p.flags
    );
    s
}

/// Arguments of `trolley replay`.
#[derive(clap::Args, Debug, Clone)]
pub struct ReplayArgs {
    /// VN-300 serial capture (or raw binary).
    #[arg(long, value_name = "CAPTURE")]
    pub vn300: Option<PathBuf>,
    /// PacMOD `candump -L` log.
    #[arg(long, value_name = "CANDUMP")]
    pub can: Option<PathBuf>,
    /// Output CSV.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Estimator mode (overrides the configuration).
    #[arg(long)]
    pub mode: Option<String>,
    /// Filter: 2 (planar) or 3 (strapdown; overrides estimator.dimensions).
    #[arg(long)]
    pub dimensions: Option<u8>,
    /// A record of a live run (`trolley-estimator --record`): its inputs in the order the
    /// filter took them and its publication instants; reproduces the live poses exactly.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["vn300", "can"])]
    pub record: Option<PathBuf>,
    /// An MCAP recording: from `trolley export` (its capture lines: the same poses as the
    /// captures it was made from) or `trolley record --mcap` (the live bus's inputs).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["vn300", "can", "record"])]
    pub mcap: Option<PathBuf>,
    /// After writing `--out`, also publish the captures' inputs on the drivers' topics at
    /// their recorded pace (restamped to this host's clocks), so that a live
    /// `trolley-estimator` and every other subscriber see the drive as if live. Ctrl-C stops.
    #[arg(long, conflicts_with = "record")]
    pub realtime: bool,
    /// How the captures are read.
    #[command(flatten)]
    pub read: ReadArgs,
}

/// Pose rows are written every this much data time, ns.
const STEP_NS: u64 = 10_000_000;

/// No rows are written through a gap of the inputs longer than this, ns (the pose there would
/// be the filter's prediction over nothing).
const GAP_NS: u64 = 10_000_000_000;

/// Runs the estimator over `inputs` (in replay order) and hands `row` the `poses.csv` lines:
/// the header, then one row per 10 ms of data time from the first input to the last (none
/// through gaps of more than 10 s). Returns the inputs pushed.
pub fn replay_rows(
    inputs: impl Iterator<Item = Input>,
    cfg: FusionConfig,
    mut row: impl FnMut(&str) -> anyhow::Result<()>,
) -> anyhow::Result<u64> {
    row(POSES_HEADER)?;
    replay_poses(inputs, cfg, |t, p| row(&pose_row(t as f64 * 1e-9, p)))
}

/// Runs the estimator over `inputs` (in replay order) and hands `pose` each pose of the
/// replay: one per 10 ms of data time (`t` ns, host time base of the captures) from the first
/// input to the last, none through gaps of more than 10 s. Returns the inputs pushed.
pub fn replay_poses(
    inputs: impl Iterator<Item = Input>,
    cfg: FusionConfig,
    mut pose: impl FnMut(u64, &Pose) -> anyhow::Result<()>,
) -> anyhow::Result<u64> {
    let mut est = Estimator::new(cfg);
    let mut next: Option<u64> = None;
    let mut last: Option<u64> = None;
    let mut pushed = 0;
    for i in inputs {
        let t = est.validity_time(&i).ns();
        if last.is_some_and(|l| t > l.saturating_add(GAP_NS)) {
            next = Some((t / STEP_NS + 1) * STEP_NS);
        } else if let Some(mut n) = next {
            while n <= t {
                if let Some(p) = est.pose_at(Nanos(n)) {
                    pose(n, &p)?;
                }
                n += STEP_NS;
            }
            next = Some(n);
        } else {
            next = Some((t / STEP_NS + 1) * STEP_NS);
        }
        last = Some(last.map_or(t, |l| l.max(t)));
        est.push(&i);
        pushed += 1;
    }
    Ok(pushed)
}

/// Runs the estimator over `inputs` (time-ordered, as [`load_inputs`] gives them); returns
/// `poses.csv` (header and one row per 10 ms).
pub fn replay(inputs: &[Input], cfg: FusionConfig) -> String {
    let mut out = String::new();
    let order = Estimator::new(cfg.clone()).replay_order(inputs);
    replay_rows(order.into_iter(), cfg, |r| {
        out.push_str(r);
        out.push('\n');
        Ok(())
    })
    .expect("writing to a string");
    out
}

/// Reads the captures into time-ordered inputs (arrival order: host time, source priority),
/// reporting skipped lines on stderr; errors name the flag and the file.
pub fn load_inputs(
    vn300: Option<&Path>,
    can: Option<&Path>,
    read: &ReadArgs,
    vehicle: VehicleConfig,
) -> anyhow::Result<Vec<Input>> {
    let mut caps = Captures::open(vn300, can, read, vehicle)?;
    let inputs: Vec<Input> = caps.ordered(Order::Arrival)?.collect();
    caps.finish()?;
    Ok(inputs)
}

/// Replays a record of a live run into `row` (the consumer's rows are stamped with each
/// pose's real time): the live `poses.csv`, row for row. Bad lines are skipped and counted (a
/// record cut by a killed estimator ends in a cut line).
pub fn replay_record_rows(
    lines: &mut LineReader<impl std::io::BufRead>,
    cfg: FusionConfig,
    skipped: &mut Skipped,
    mut row: impl FnMut(&str) -> anyhow::Result<()>,
) -> anyhow::Result<u64> {
    let mut est = Estimator::new(cfg);
    row(POSES_HEADER)?;
    let mut events = 0;
    // A record ends every line: one without an end was cut, and what is left may still parse.
    while let Some(parsed) = lines.next_parsed(CutLastLine::Skip, skipped, |t| {
        Event::from_line(t).map_err(|e| LineError {
            line: 0,
            fault: Fault::Malformed,
            reason: e.to_string(),
        })
    }) {
        let Ok((_, ev)) = parsed else { continue };
        events += 1;
        match ev {
            Event::Publish { mono_ns, real_ns } => {
                if let Some(p) = est.publication(Nanos(mono_ns), Nanos(real_ns)) {
                    row(&pose_row(p.header.host_real_ns as f64 * 1e-9, &p))?;
                }
            }
            input => {
                if let Some(i) = input.as_input() {
                    est.push(&i);
                }
            }
        }
    }
    Ok(events)
}

/// Replays a record of a live run held in memory (see [`replay_record_rows`]).
pub fn replay_record(text: &str, cfg: FusionConfig) -> anyhow::Result<String> {
    let mut out = String::new();
    let mut skipped = Skipped::default();
    replay_record_rows(
        &mut LineReader::new(text.as_bytes()),
        cfg,
        &mut skipped,
        |r| {
            out.push_str(r);
            out.push('\n');
            Ok(())
        },
    )?;
    Ok(out)
}

/// The captures of `--mcap` or `--vn300`/`--can`.
fn open_captures(args: &ReplayArgs, vehicle: VehicleConfig) -> anyhow::Result<Captures> {
    match &args.mcap {
        Some(path) => Captures::open_mcap(path, &args.read, vehicle),
        None if args.vn300.is_none() && args.can.is_none() => Err(usage(anyhow::anyhow!(
            "give --vn300 and/or --can, --record or --mcap"
        ))),
        None => Captures::open(
            args.vn300.as_deref(),
            args.can.as_deref(),
            &args.read,
            vehicle,
        ),
    }
}

/// Replays the record text `f` (of `flag path`) into `--out`.
fn replay_record_file(
    args: &ReplayArgs,
    cfg: FusionConfig,
    flag: &str,
    path: &Path,
    f: impl std::io::Read,
) -> anyhow::Result<()> {
    let mut out = Output::create("--out", &args.out, &[path])?;
    let mut lines = LineReader::new(BufReader::with_capacity(1 << 16, f));
    let mut skipped = Skipped::default();
    let events = replay_record_rows(&mut lines, cfg, &mut skipped, |r| out.line(r))?;
    if let Some(e) = lines.take_io_error() {
        return Err(anyhow::Error::from(e).context(format!("{flag} {}", path.display())));
    }
    report_skipped(flag, path, &skipped);
    if args.read.strict {
        crate::inputs::check_strict(flag, path, &skipped)?;
    }
    if events == 0 {
        // Dropped unfinished: an existing --out keeps what it had.
        anyhow::bail!("{flag} {}: nothing valid was read", path.display());
    }
    let rows = out.finish()?;
    eprintln!(
        "replayed {events} record events, {} poses",
        rows.saturating_sub(1)
    );
    Ok(())
}

/// Runs the command (`bus`: where `--realtime` publishes).
pub fn run(ctx: &Context, args: &ReplayArgs) -> anyhow::Result<ExitCode> {
    let cfg = ctx.fusion(args.mode.as_deref(), args.dimensions)?;
    let vehicle = ctx.vehicle();
    let bus = &ctx.bus();

    if let Some(path) = &args.record {
        let f = open_input("--record", path)?;
        return replay_record_file(args, cfg, "--record", path, f).map(|()| SUCCESS);
    }
    if let Some(path) = &args.mcap
        && crate::mcap::read::contents("--mcap", path)? == crate::mcap::read::Contents::Record
    {
        let text = crate::mcap::read::record_text("--mcap", path)?;
        return replay_record_file(args, cfg, "--mcap", path, text).map(|()| SUCCESS);
    }
    let mut caps = open_captures(args, vehicle.clone())?;
    let mut out = Output::create("--out", &args.out, &caps.paths())?;
    let pulled = {
        let mut ordered = caps.ordered(Order::Replay(&cfg))?;
        replay_rows(ordered.by_ref(), cfg.clone(), |r| out.line(r))?;
        ordered.pulled_by_source()
    };
    caps.finish()?;
    let rows = out.finish()?;
    let [imu, gnss, ins, veh] = pulled.0;
    eprintln!(
        "replayed {} inputs (IMU {imu}, GNSS {gnss}, INS {ins}, vehicle {veh}), {} poses",
        pulled.total(),
        rows.saturating_sub(1)
    );
    if args.realtime {
        let shutdown = trolley_bus::process::Shutdown::install()?;
        let mut caps = open_captures(args, vehicle)?;
        let sent = publish_realtime(caps.ordered(Order::Arrival)?, bus, &shutdown)?;
        eprintln!("published {sent} inputs in real time");
    }
    Ok(SUCCESS)
}

/// Publishes `inputs` (time-ordered) on the drivers' topics at their recorded pace: each keeps
/// its offset from the first one, on this host's monotonic and real-time clocks; returns how
/// many were published (fewer when `shutdown` is requested).
pub fn publish_realtime(
    inputs: impl IntoIterator<Item = Input>,
    domain: &trolley_bus::BusConfig,
    shutdown: &trolley_bus::process::Shutdown,
) -> anyhow::Result<usize> {
    use trolley_bus::{Bus, Topic};
    let bus = Bus::open("replay", domain)?;
    let mut imu = bus.publisher(Topic::Imu)?;
    let mut gnss = bus.publisher(Topic::Gnss)?;
    let mut ins = bus.publisher(Topic::Ins)?;
    let mut vehicle = bus.publisher(Topic::Vehicle)?;
    let mut inputs = inputs.into_iter().peekable();
    let Some(first) = inputs.peek().map(|i| i.header().host_mono_ns) else {
        return Ok(0);
    };
    let (start, mono0, real0) = (
        std::time::Instant::now(),
        trolley_msgs::now_monotonic_ns(),
        trolley_msgs::now_realtime_ns(),
    );
    let mut sent = 0;
    for mut input in inputs {
        let offset = input.header().host_mono_ns.saturating_sub(first);
        let due = start + std::time::Duration::from_nanos(offset);
        loop {
            if shutdown.requested() {
                return Ok(sent);
            }
            let now = std::time::Instant::now();
            if now >= due {
                break;
            }
            std::thread::sleep((due - now).min(std::time::Duration::from_millis(100)));
        }
        let h = input.header_mut();
        h.host_mono_ns = mono0 + offset;
        h.host_real_ns = real0 + offset;
        match &input {
            Input::Imu(m) => imu.publish(m),
            Input::Gnss(m) => gnss.publish(m),
            Input::Ins(m) => ins.publish(m),
            Input::Vehicle(m) => vehicle.publish(m),
        }?;
        sent += 1;
    }
    Ok(sent)
}
