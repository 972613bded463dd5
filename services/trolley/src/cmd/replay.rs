//! `trolley replay`: the estimator over recorded captures, as fast as the CPU allows, with the
//! live service's code (`trolley-fusion`; `trolley-ingest`'s VN-300 conversion and PacMOD core). Deterministic:
//! inputs are ordered by (time, source priority, arrival); poses are written every 10 ms of
//! data time; the same input gives byte-identical `poses.csv`.

use anyhow::Context;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use trolley_fusion::{Estimator, FusionConfig, Input};
use trolley_ingest::captures;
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
    /// After writing `--out`, also publish the captures' inputs on the drivers' topics at
    /// their recorded pace (restamped to this host's clocks), so that a live
    /// `trolley-estimator` and every other subscriber see the drive as if live. Ctrl-C stops.
    #[arg(long, conflicts_with = "record")]
    pub realtime: bool,
}

/// Replays a record of a live run: the live `poses.csv`, row for row (the consumer's rows are
/// stamped with each pose's real time).
pub fn replay_record(text: &str, cfg: FusionConfig) -> anyhow::Result<String> {
    let mut est = Estimator::new(cfg);
    let mut out = String::from(POSES_HEADER);
    out.push('\n');
    for (n, line) in text.lines().enumerate() {
        let Some(ev) = Event::parse(line) else {
            continue;
        };
        let ev = ev.with_context(|| format!("line {}", n + 1))?;
        match ev {
            Event::Publish { mono_ns, real_ns } => {
                if let Some(p) = est.publication(mono_ns, real_ns) {
                    out.push_str(&pose_row(p.header.host_real_ns as f64 * 1e-9, &p));
                    out.push('\n');
                }
            }
            input => {
                if let Some(i) = input.as_input() {
                    est.push(&i);
                }
            }
        }
    }
    Ok(out)
}

/// Reads the captures into time-ordered inputs (`trolley_ingest::captures`); errors name the
/// flag and the file.
pub fn load_inputs(
    vn300: Option<&Path>,
    can: Option<&Path>,
    vehicle: VehicleConfig,
) -> anyhow::Result<Vec<Input>> {
    let mut inputs: Vec<Input> = Vec::new();
    if let Some(path) = vn300 {
        let data = std::fs::read(path).with_context(|| format!("--vn300 {}", path.display()))?;
        inputs =
            captures::vn300_inputs(&data).with_context(|| format!("--vn300 {}", path.display()))?;
    }
    if let Some(path) = can {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("--can {}", path.display()))?;
        inputs.extend(
            captures::can_inputs(&text, vehicle)
                .with_context(|| format!("--can {}", path.display()))?,
        );
    }
    captures::order_by_time(&mut inputs);
    Ok(inputs)
}

/// Runs the estimator over `inputs`; returns `poses.csv` (header and one row per 10 ms).
/// Inputs are applied in order of their time of validity (per-sensor latency applied), so the
/// filter never has to roll back; the result is the same as the live order would give.
pub fn replay(inputs: &[Input], cfg: FusionConfig) -> String {
    let mut est = Estimator::new(cfg);
    let order = est.replay_order(inputs);
    let mut out = String::from(POSES_HEADER);
    out.push('\n');
    const STEP: u64 = 10_000_000;
    let mut next: Option<u64> = None;
    for i in &order {
        let t = est.validity_time(i);
        if let Some(mut n) = next {
            while n <= t {
                if let Some(p) = est.pose_at(n) {
                    out.push_str(&pose_row(n as f64 * 1e-9, &p));
                    out.push('\n');
                }
                n += STEP;
            }
            next = Some(n);
        } else {
            next = Some((t / STEP + 1) * STEP);
        }
        est.push(i);
    }
    out
}

/// Runs the command (`bus`: where `--realtime` publishes).
pub fn run(
    args: &ReplayArgs,
    cfg: FusionConfig,
    vehicle: VehicleConfig,
    bus: &trolley_bus::BusConfig,
) -> anyhow::Result<()> {
    if let Some(path) = &args.record {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("--record {}", path.display()))?;
        let csv =
            replay_record(&text, cfg).with_context(|| format!("--record {}", path.display()))?;
        std::fs::write(&args.out, csv).with_context(|| format!("--out {}", args.out.display()))?;
        return Ok(());
    }
    if args.vn300.is_none() && args.can.is_none() {
        return Err(trolley_bus::process::usage(anyhow::anyhow!(
            "give --vn300 and/or --can, or --record"
        )));
    }
    let inputs = load_inputs(args.vn300.as_deref(), args.can.as_deref(), vehicle)?;
    let csv = replay(&inputs, cfg);
    std::fs::write(&args.out, csv).with_context(|| format!("--out {}", args.out.display()))?;
    eprintln!("replayed {} inputs", inputs.len());
    if args.realtime {
        let shutdown = trolley_bus::process::Shutdown::install()?;
        let sent = publish_realtime(&inputs, bus, &shutdown)?;
        eprintln!("published {sent} inputs in real time");
    }
    Ok(())
}

/// Publishes `inputs` (time-ordered) on the drivers' topics at their recorded pace: each keeps
/// its offset from the first one, on this host's monotonic and real-time clocks; returns how
/// many were published (fewer when `shutdown` is requested).
pub fn publish_realtime(
    inputs: &[Input],
    domain: &trolley_bus::BusConfig,
    shutdown: &trolley_bus::process::Shutdown,
) -> anyhow::Result<usize> {
    use trolley_bus::{Bus, Topic};
    let bus = Bus::open("replay", domain)?;
    let mut imu = bus.publisher(Topic::Imu)?;
    let mut gnss = bus.publisher(Topic::Gnss)?;
    let mut ins = bus.publisher(Topic::Ins)?;
    let mut vehicle = bus.publisher(Topic::Vehicle)?;
    let Some(first) = inputs.first().map(|i| i.header().host_mono_ns) else {
        return Ok(0);
    };
    let (start, mono0, real0) = (
        std::time::Instant::now(),
        trolley_msgs::now_monotonic_ns(),
        trolley_msgs::now_realtime_ns(),
    );
    let mut sent = 0;
    for input in inputs {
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
        let mut input = *input;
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
