//! `trolley record --out FILE | --mcap FILE [--seconds S]`: a recording of the live bus.
//!
//! * `--out`: every IMU sample, GNSS fix, INS solution and vehicle state in the order this
//!   process received them, and the publication instant of every pose the live estimator
//!   published — in the estimator's record format (`trolley_ingest::record`).
//! * `--mcap`: the same record events on `/trolley/record`, plus the live view's channels
//!   (pose, fix, GNSS, INS, transforms, footprint, vehicle, every health topic) with
//!   Foxglove's schemas.
//!
//! `trolley replay --record FILE` / `--mcap FILE` runs the estimator over either; its poses
//! match the live ones closely but not bit for bit, because this process and the estimator see
//! the inputs interleave differently (the estimator's own `--record` is the exact one).

use crate::context::{Context, ExitCode, SUCCESS};
use crate::mcap::write::{McapOut, Profile};
use crate::outputs::{Output, Placement};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use trolley_bus::process::{Shutdown, usage};
use trolley_bus::wait;
use trolley_bus::{Bus, Flow};
use trolley_ingest::record::{Event, RECORD_MAGIC};
use trolley_msgs::{GnssFix, Health, ImuSample, InsSolution, Pose, VehicleState};
use trolley_viz::live::Tap;
use trolley_viz::raw::RawChannels;
use trolley_viz::{Channels, Mounts, Sink};

/// Arguments of `trolley record`.
#[derive(clap::Args, Debug, Clone)]
#[command(group = clap::ArgGroup::new("to").required(true).multiple(true).args(["out", "mcap"]))]
pub struct RecordArgs {
    /// Record file to write (JSON Lines).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// MCAP file to write (the record events and the live view's channels).
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    pub seconds: Option<f64>,
}

/// The real time of a pose's publication: its stamp is the real time of its filter instant.
fn publish_event(p: &Pose) -> Event {
    let lead = p
        .header
        .host_mono_ns
        .saturating_sub(p.header.sensor_time_ns);
    Event::Publish {
        mono_ns: p.header.host_mono_ns,
        real_ns: p.header.host_real_ns.saturating_add(lead),
    }
}

/// Where the recording goes: the record file, the MCAP file's channels, or both.
struct Recorder {
    out: Option<Output>,
    mcap: Option<(Channels, RawChannels)>,
    /// IMU, GNSS, INS, vehicle, poses recorded.
    counts: [u64; 5],
    failed: Option<anyhow::Error>,
}

impl Recorder {
    /// Records `ev` (of kind `k`); in the MCAP file at the time it was recorded.
    fn event(&mut self, k: usize, ev: Event) {
        if self.failed.is_some() {
            return;
        }
        self.counts[k] += 1;
        let line = ev.to_line();
        if let Some(out) = &mut self.out
            && let Err(e) = out.line(&line)
        {
            self.failed = Some(e);
        }
        if let Some((_, raw)) = &mut self.mcap {
            raw.record(&line, trolley_msgs::now_realtime_ns());
        }
    }

    fn view(&mut self) -> Option<&mut Channels> {
        self.mcap.as_mut().map(|(c, _)| c)
    }
}

impl Sink for Recorder {
    fn imu(&mut self, m: &ImuSample) {
        self.event(0, Event::Imu(*m));
    }
    fn gnss(&mut self, g: &GnssFix) {
        self.event(1, Event::Gnss(*g));
        if let Some(v) = self.view() {
            v.gnss(g);
        }
    }
    fn ins(&mut self, i: &InsSolution) {
        self.event(2, Event::Ins(*i));
        if let Some(v) = self.view() {
            v.ins(i);
        }
    }
    fn vehicle(&mut self, m: &VehicleState) {
        self.event(3, Event::Vehicle(*m));
        if let Some(v) = self.view() {
            v.vehicle(m);
        }
    }
    fn pose(&mut self, p: &Pose) {
        self.event(4, publish_event(p));
        if let Some(v) = self.view() {
            v.pose(p);
        }
    }
    fn health(&mut self, h: &Health) {
        if let Some(v) = self.view() {
            v.health(h);
        }
    }
}

/// Records until `--seconds` or SIGINT/SIGTERM; prints what it wrote.
pub fn run(ctx: &Context, args: &RecordArgs) -> anyhow::Result<ExitCode> {
    let config = &ctx.config;

    let duration = args
        .seconds
        .map(|s| crate::flags::seconds("--seconds", s, crate::flags::YEAR_S))
        .transpose()?;
    if args.out.is_some() && args.out == args.mcap {
        return Err(usage(anyhow::anyhow!(
            "--out and --mcap name the same file"
        )));
    }
    let shutdown = Shutdown::install()?;
    let bus = Bus::open("recorder", &config.bus.domain())?;
    let tap = Tap::open(&bus, true, None)?;
    let out = match &args.out {
        Some(p) => {
            let mut w = Output::create_as("--out", p, &[], Placement::InPlace)?;
            w.line(RECORD_MAGIC)?;
            Some(w)
        }
        None => None,
    };
    let mut mcap = match &args.mcap {
        Some(p) => Some(McapOut::create_as(
            "--mcap",
            p,
            &[],
            Profile::Foxglove,
            Placement::InPlace,
        )?),
        None => None,
    };
    let mut rec = Recorder {
        out,
        mcap: mcap.as_ref().map(|m| {
            (
                Channels::new(&m.ctx, Mounts::of(&config.estimator)),
                RawChannels::new(&m.ctx),
            )
        }),
        counts: [0; 5],
        failed: None,
    };
    let end = duration.map(|d| Instant::now() + d);
    let waits = tap.wait_inputs();
    wait::run(&waits, Some(Duration::from_millis(100)), &shutdown, |_| {
        tap.drain(&mut rec);
        // A kill loses at most the last second; a full disk stops the recording at once.
        if let Some(m) = mcap.as_mut()
            && let Err(e) = m.flush_due()
        {
            rec.failed.get_or_insert(e);
        }
        if let Some(w) = rec.out.as_mut()
            && let Err(e) = w.flush_due()
        {
            rec.failed.get_or_insert(e);
        }
        if rec.failed.is_some() || end.is_some_and(|e| Instant::now() >= e) {
            Flow::Stop
        } else {
            Flow::Continue
        }
    })?;
    if let Some(e) = rec.failed.take() {
        return Err(e);
    }
    drop(rec.mcap.take());
    if let Some(m) = mcap {
        m.finish()?;
    }
    if let Some(w) = rec.out.take() {
        w.finish()?;
    }
    let c = rec.counts;
    let to: Vec<String> = [&args.out, &args.mcap]
        .into_iter()
        .flatten()
        .map(|p| p.display().to_string())
        .collect();
    eprintln!(
        "recorded {} IMU, {} GNSS, {} INS, {} vehicle, {} poses → {}",
        c[0],
        c[1],
        c[2],
        c[3],
        c[4],
        to.join(" and ")
    );
    Ok(SUCCESS)
}
