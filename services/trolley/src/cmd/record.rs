//! `trolley record --out FILE [--seconds S]`: a recording of the live bus — every IMU sample,
//! GNSS fix, INS solution and vehicle state in the order this process received them, and the
//! publication instant of every pose the live estimator published — in the estimator's record
//! format (`trolley_ingest::record`). `trolley replay --record FILE` runs the estimator over
//! it; its poses match the live ones closely but not bit for bit, because this process and
//! the estimator see the inputs interleave differently (the estimator's own `--record` is the
//! exact one).

use std::path::PathBuf;
use std::time::{Duration, Instant};
use trolley_bus::process::Shutdown;
use trolley_bus::wait::{self, Input as WaitInput};
use trolley_bus::{Bus, BusConfig, Flow, Topic};
use trolley_ingest::record::{Event, RECORD_MAGIC};
use trolley_msgs::{GnssFix, ImuSample, InsSolution, Pose, VehicleState};

/// Arguments of `trolley record`.
#[derive(clap::Args, Debug, Clone)]
pub struct RecordArgs {
    /// Record file to write (JSON Lines).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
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

/// Records until `--seconds` or SIGINT/SIGTERM; prints what it wrote.
pub fn run(args: &RecordArgs, bus_cfg: &BusConfig) -> anyhow::Result<()> {
    let duration = args
        .seconds
        .map(|s| super::checks::seconds("--seconds", s, super::checks::YEAR_S))
        .transpose()?;
    let shutdown = Shutdown::install()?;
    let bus = Bus::open("recorder", bus_cfg)?;
    let imu = bus.subscriber::<ImuSample>(Topic::Imu)?;
    let gnss = bus.subscriber::<GnssFix>(Topic::Gnss)?;
    let ins = bus.subscriber::<InsSolution>(Topic::Ins)?;
    let vehicle = bus.subscriber::<VehicleState>(Topic::Vehicle)?;
    let poses = bus.subscriber::<Pose>(Topic::Pose)?;
    let mut w = super::files::Output::create("--out", &args.out, &[])?;
    w.line(RECORD_MAGIC)?;
    let inputs = [
        imu.listener(),
        gnss.listener(),
        ins.listener(),
        vehicle.listener(),
        poses.listener(),
    ]
    .map(|listener| WaitInput {
        listener,
        deadline: None,
    });
    let end = duration.map(|d| Instant::now() + d);
    let mut counts = [0u64; 5];
    let failed: std::cell::RefCell<Option<anyhow::Error>> = Default::default();
    let mut put = |w: &mut super::files::Output, k: usize, ev: Event| {
        if failed.borrow().is_none() {
            counts[k] += 1;
            if let Err(e) = w.line(&ev.to_line()) {
                *failed.borrow_mut() = Some(e);
            }
        }
    };
    wait::run(&inputs, Some(Duration::from_millis(100)), &shutdown, |_| {
        let _ = imu.drain(|m| put(&mut w, 0, Event::Imu(*m)));
        let _ = vehicle.drain(|m| put(&mut w, 3, Event::Vehicle(*m)));
        let _ = ins.drain(|m| put(&mut w, 2, Event::Ins(*m)));
        let _ = gnss.drain(|m| put(&mut w, 1, Event::Gnss(*m)));
        let _ = poses.drain(|p| put(&mut w, 4, publish_event(p)));
        if failed.borrow().is_some() || end.is_some_and(|e| Instant::now() >= e) {
            Flow::Stop
        } else {
            Flow::Continue
        }
    })?;
    if let Some(e) = failed.into_inner() {
        return Err(e);
    }
    w.finish()?;
    eprintln!(
        "recorded {} IMU, {} GNSS, {} INS, {} vehicle, {} poses → {}",
        counts[0],
        counts[1],
        counts[2],
        counts[3],
        counts[4],
        args.out.display()
    );
    Ok(())
}
