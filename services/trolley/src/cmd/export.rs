//! `trolley export --vn300 CAP --can LOG --mcap FILE`: a recorded drive as MCAP — the capture
//! lines themselves (`/trolley/raw/vn300`, `/trolley/raw/can`: `trolley replay --mcap` reads
//! them back into the same inputs, so its `poses.csv` is byte-identical to the captures'), the
//! sensors' messages, and the replay's fused poses on the live view's channels (or, with
//! `--profile ros2`, as ROS 2 messages in CDR).

use super::replay::replay_poses;
use crate::captures::{Captures, Order, ReadArgs};
use crate::context::{Context, ExitCode, SUCCESS};
use crate::mcap::write::{McapOut, Profile};
use std::io::BufReader;
use std::path::{Path, PathBuf};
use trolley_bus::process::usage;
use trolley_capture::candump;
use trolley_capture::serial;
use trolley_fusion::FusionConfig;
use trolley_msgs::Input;
use trolley_pacmod_proto::vehicle::VehicleConfig;
use trolley_viz::raw::{CanFrame, RawChannels, SerialChunk};
use trolley_viz::ros2::Ros2Channels;
use trolley_viz::{Channels, Mounts, Sink};

/// Arguments of `trolley export`.
#[derive(clap::Args, Debug, Clone)]
pub struct ExportArgs {
    /// VN-300 serial capture (or raw binary).
    #[arg(long, value_name = "CAPTURE")]
    pub vn300: Option<PathBuf>,
    /// PacMOD `candump -L` log.
    #[arg(long, value_name = "CANDUMP")]
    pub can: Option<PathBuf>,
    /// The MCAP file to write.
    #[arg(long, value_name = "FILE")]
    pub mcap: PathBuf,
    /// `foxglove`: Foxglove's schemas and the raw inputs (replayable); `ros2`: ROS 2 messages
    /// in CDR only, for `ros2 bag play`.
    #[arg(long, value_enum, default_value_t = Profile::Foxglove)]
    pub profile: Profile,
    /// Estimator mode for the fused poses (overrides the configuration).
    #[arg(long)]
    pub mode: Option<String>,
    /// How the captures are read.
    #[command(flatten)]
    pub read: ReadArgs,
}

/// Runs the command; prints what was written.
pub fn run(ctx: &Context, args: &ExportArgs) -> anyhow::Result<ExitCode> {
    let cfg = ctx.fusion(args.mode.as_deref(), None)?;
    let vehicle = ctx.vehicle();

    let (vn300, can) = (args.vn300.as_deref(), args.can.as_deref());
    if vn300.is_none() && can.is_none() {
        return Err(usage(anyhow::anyhow!("give --vn300 and/or --can")));
    }
    // The inputs are checked before the output is created: a bad flag leaves no file behind.
    // They are read in three passes: a FIFO or a process substitution is read once, into a
    // temporary file.
    args.read.format()?;
    let open = |flag, path: Option<&Path>| {
        path.map(|p| crate::inputs::Rereadable::open(flag, p))
            .transpose()
    };
    let (vn300_in, can_in) = (open("--vn300", vn300)?, open("--can", can)?);
    let inputs: Vec<&Path> = vn300.into_iter().chain(can).collect();
    let out = McapOut::create("--mcap", &args.mcap, &inputs, args.profile)?;
    let (vn300, can) = (
        vn300_in.as_ref().map(|r| r.path()),
        can_in.as_ref().map(|r| r.path()),
    );
    export(vn300, can, &args.read, args.profile, cfg, vehicle, &out)?;
    out.finish()?;
    if !std::fs::metadata(&args.mcap).is_ok_and(|m| m.is_file()) {
        // A device or a pipe: nothing to read back.
        eprintln!("wrote {}", args.mcap.display());
        return Ok(SUCCESS);
    }
    let summary = crate::mcap::read::summary("--mcap", &args.mcap)?;
    eprintln!(
        "wrote {}: {} messages on {} topics",
        args.mcap.display(),
        summary.values().sum::<u64>(),
        summary.len()
    );
    println!("{}", serde_json::json!({ "messages": summary }));
    Ok(SUCCESS)
}

/// Writes a drive's captures into `out`: the raw capture lines (profile `foxglove`), the
/// sensors' messages in arrival order, the replay's poses.
pub fn export(
    vn300: Option<&Path>,
    can: Option<&Path>,
    read: &ReadArgs,
    profile: Profile,
    cfg: FusionConfig,
    vehicle: VehicleConfig,
    out: &McapOut,
) -> anyhow::Result<()> {
    let mounts = Mounts::of(&cfg);
    let mut sink: Box<dyn Sink> = match profile {
        Profile::Foxglove => {
            let mut raw = RawChannels::new(&out.ctx);
            raw_lines(vn300, can, read, &mut raw)?;
            Box::new(Channels::new(&out.ctx, mounts))
        }
        Profile::Ros2 => Box::new(Ros2Channels::new(&out.ctx, mounts)),
    };
    // The sensors' messages as they arrived (vehicle reports whole, not split for the filter).
    let mut caps = Captures::open(vn300, can, read, vehicle.clone())?;
    out.check()?;
    for (k, input) in caps.ordered(Order::Arrival)?.enumerate() {
        // A full disk stops the export at once (its first error, reported once).
        if k % 4096 == 0 {
            out.check()?;
        }
        match &input {
            Input::Imu(m) => sink.imu(m),
            Input::Gnss(m) => sink.gnss(m),
            Input::Ins(m) => sink.ins(m),
            Input::Vehicle(m) => sink.vehicle(m),
        }
    }
    caps.finish()?;
    // The fused poses, exactly `trolley replay`'s, stamped with their instant.
    let mut caps = Captures::open(vn300, can, read, vehicle)?;
    replay_poses(caps.ordered(Order::Replay(&cfg))?, cfg.clone(), |t, p| {
        let mut p = *p;
        p.header.host_mono_ns = t;
        p.header.host_real_ns = t;
        sink.pose(&p);
        out.check()
    })?;
    caps.finish_quietly()?;
    Ok(())
}

/// The capture files' lines as raw-input messages, the two files merged by receive time.
/// Bad lines are skipped (the captures' readers count and report them in the passes after).
fn raw_lines(
    vn300: Option<&Path>,
    can: Option<&Path>,
    read: &ReadArgs,
    raw: &mut RawChannels,
) -> anyhow::Result<()> {
    let chunks: Box<dyn Iterator<Item = SerialChunk>> = match vn300 {
        Some(p) => {
            let f = crate::inputs::open_input("--vn300", p)?;
            let reader = serial::Reader::open(f, read.format()?).map_err(|e| {
                usage(anyhow::Error::from(e).context(format!("--vn300 {}", p.display())))
            })?;
            Box::new(reader.filter_map(|r| {
                let (_, c) = r.ok()?;
                Some(SerialChunk {
                    receive_time_us: c.t.map(|t| t.0),
                    port: "vn300".into(),
                    data: c.bytes,
                })
            }))
        }
        None => Box::new(std::iter::empty()),
    };
    let frames: Box<dyn Iterator<Item = CanFrame>> = match can {
        Some(p) => {
            let f = crate::inputs::open_input("--can", p)?;
            let reader = candump::Reader::new(BufReader::with_capacity(1 << 16, f));
            Box::new(reader.filter_map(|r| r.ok().map(|(_, rec)| CanFrame::from_record(&rec))))
        }
        None => Box::new(std::iter::empty()),
    };
    let (mut chunks, mut frames) = (chunks.peekable(), frames.peekable());
    loop {
        let vn_first = match (chunks.peek(), frames.peek()) {
            (None, None) => return Ok(()),
            (Some(c), Some(f)) => c.receive_time_us.unwrap_or(i64::MIN) <= f.receive_time_us,
            (c, _) => c.is_some(),
        };
        if vn_first {
            raw.serial(&chunks.next().expect("peeked"));
        } else {
            raw.can(&frames.next().expect("peeked"));
        }
    }
}
