//! `trolley demo`: the whole pipeline against the simulated cart, as separate OS processes —
//! simulator, `trolley-vn300`, `trolley-pacmod`, `trolley-estimator` and a pose consumer — with a
//! live status line, then a summary against the truth.

use crate::children::{Proc, RunDir, spawn, stop};
use crate::cmd::replay::{POSES_HEADER, load_inputs, pose_row, replay};
use crate::context::{Context, ExitCode, SUCCESS};
use anyhow::Context as _;
use std::collections::VecDeque;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use trolley_bus::process::Shutdown;
use trolley_bus::wait::{self, Input as WaitInput};
use trolley_bus::{Bus, BusConfig, Flow, ProcessName, Topic, Wake};
use trolley_fusion::{Dimensions, FusionConfig, ModeSetting};
use trolley_msgs::{Health, Pose, now_monotonic_ns, pose_inputs};
use trolley_pacmod_proto::vehicle::VehicleConfig;
use trolley_sim::sensors::SensorConfig;
use trolley_sim::world::WorldConfig;

/// Arguments of `trolley demo`.
#[derive(clap::Args, Debug, Clone)]
pub struct DemoArgs {
    /// Seconds of simulated driving (real time).
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Output directory.
    #[arg(long, default_value = "trolley-demo")]
    pub out: PathBuf,
    /// Estimator mode of the live estimator (`raw` is also evaluated offline on the captures).
    #[arg(long, default_value = "auto")]
    pub mode: String,
    /// No live status line (CI).
    #[arg(long)]
    pub quiet: bool,
    /// PacMOD generation of the simulated cart (the driver detects it): 3 or 2.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(2..=3))]
    pub pacmod: u8,
    /// The simulated sensors' error statistics: `realistic` or `harsh` (`trolley sim`).
    #[arg(long, value_name = "realistic|harsh", default_value = "realistic", value_parser = super::sim::sensor_profile)]
    pub sensor_profile: trolley_sim::sensors::SensorProfile,
}

/// Arguments of the hidden pose consumer.
#[derive(clap::Args, Debug, Clone)]
pub struct ConsumerArgs {
    /// poses.csv to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Latency samples: `source,µs` per line (source = `pose_inputs` index).
    #[arg(long)]
    pub latency: PathBuf,
}

/// The pose consumer: writes every pose and the end-to-end latency of each newly included input
/// (driver receipt of the packet → this process holding the pose).
pub fn consume(ctx: &Context, args: &ConsumerArgs) -> anyhow::Result<ExitCode> {
    let bus_cfg = &ctx.bus();

    let shutdown = Shutdown::install()?;
    let bus = Bus::open("pose_consumer", bus_cfg)?;
    let sub = bus.subscriber::<Pose>(Topic::Pose)?;
    let mut csv = std::io::BufWriter::new(std::fs::File::create(&args.out)?);
    let mut lat = std::io::BufWriter::new(std::fs::File::create(&args.latency)?);
    writeln!(csv, "{POSES_HEADER}")?;
    let mut seen = [u64::MAX; 4];
    let inputs = [WaitInput {
        listener: sub.listener(),
        deadline: None,
    }];
    wait::run(&inputs, None, &shutdown, |w| {
        if let Wake::Data(_) = w {
            let _ = sub.drain(|p| {
                let now = now_monotonic_ns();
                for k in [
                    pose_inputs::IMU,
                    pose_inputs::GNSS,
                    pose_inputs::INS,
                    pose_inputs::VEHICLE,
                ] {
                    if p.input_seq[k] != seen[k] && p.input_host_mono_ns[k] != 0 {
                        if seen[k] != u64::MAX {
                            let _ = writeln!(
                                lat,
                                "{k},{}",
                                now.saturating_sub(p.input_host_mono_ns[k]) / 1000
                            );
                        }
                        seen[k] = p.input_seq[k];
                    }
                }
                let _ = writeln!(csv, "{}", pose_row(p.header.host_real_ns as f64 * 1e-9, p));
            });
        }
        Flow::Continue
    })?;
    csv.flush()?;
    lat.flush()?;
    Ok(SUCCESS)
}

/// `trolley-pacmod` on the unix CAN socket `sock`, once the socket exists (at most 10 s).
pub(crate) fn spawn_pacmod(sock: &Path, domain: &BusConfig, logs: &Path) -> anyhow::Result<Proc> {
    let p = spawn(
        "pacmod",
        &[
            s("exec"),
            s("trolley-pacmod"),
            s("--can"),
            format!("unix:{}", sock.display()),
        ],
        domain,
        logs,
    )?;
    let t0 = Instant::now();
    while !sock.exists() && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(p)
}

/// The configuration that matches the simulated cart: its datum (so that `truth.csv` and the
/// poses share the ENU origin), its antenna and VN-300 mounts, and `mode`.
pub fn estimator_toml_for_sim(mode: &str) -> String {
    let w = WorldConfig::default();
    let sc = SensorConfig::harsh();
    format!(
        "[vehicle.mounts]\ngnss_m = [{}, {}, 0.0]\nins_m = [{}, {}, 0.0]\n\n[estimator]\nmode = \"{mode}\"\n\n[estimator.datum]\nlat_deg = {}\nlon_deg = {}\nalt_m = {}\n",
        sc.antenna_a[0],
        sc.antenna_a[1],
        sc.ins_point[0],
        sc.ins_point[1],
        w.datum[0],
        w.datum[1],
        w.datum[2],
    )
}

fn s(v: impl ToString) -> String {
    v.to_string()
}

/// The demo's bus is private to the run (its own prefix and root, so that demos and tests never
/// meet): says how to join it from another terminal — on stderr, even with `--quiet`, and as
/// `DIR/bus.env` for scripts (`. DIR/bus.env`).
fn announce_domain(domain: &BusConfig, out: &Path) -> anyhow::Result<()> {
    let exports = format!(
        "export {}={} {}={}",
        trolley_bus::ENV_PREFIX,
        domain.prefix,
        trolley_bus::ENV_ROOT,
        domain.root_path()
    );
    eprintln!(
        "demo: this run's bus is private; attach from another terminal with\n  {exports}\n  trolley echo estimator/pose      (or trolley hz estimator/pose, a pose listener, ...)"
    );
    let env = out.join("bus.env");
    std::fs::write(&env, format!("{exports}\n")).with_context(|| env.display().to_string())?;
    Ok(())
}

/// `DIR/demo.mcap`: the run's captures exported (raw inputs, sensors, the replay's poses with
/// the demo's estimator configuration), to open in Foxglove.
fn write_mcap(out: &Path, fusion: &FusionConfig) -> anyhow::Result<()> {
    use crate::mcap::write::{McapOut, Profile};
    let (vn300, can) = (out.join("vn300.cap"), out.join("pacmod.log"));
    let mcap = McapOut::create("--out", &out.join("demo.mcap"), &[], Profile::Foxglove)?;
    super::export::export(
        Some(&vn300),
        Some(&can),
        &crate::captures::ReadArgs::default(),
        Profile::Foxglove,
        fusion.clone(),
        VehicleConfig::default(),
        &mcap,
    )?;
    mcap.finish()
}

/// Runs the demo.
pub fn run(_: &Context, args: &DemoArgs) -> anyhow::Result<ExitCode> {
    crate::flags::seconds("--seconds", args.seconds, crate::flags::DAY_S)?;
    let shutdown = Shutdown::install()?;
    let out = &args.out;
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("--out {}", out.display()))?;
    let mut run = RunDir::create("demo")?;
    let domain = run.domain("demo");
    let run_dir = &run.0;
    announce_domain(&domain, out)?;
    let (link, sock) = (run_dir.join("vectornav"), run_dir.join("can.sock"));

    let est_cfg = estimator_toml_for_sim(&args.mode);
    let est_path = out.join("estimator.toml");
    std::fs::write(&est_path, &est_cfg)?;
    let fusion: FusionConfig = trolley_config::parse::<trolley_config::TrolleyConfig>(&est_cfg)
        .context("--mode")
        .map_err(trolley_bus::process::usage)?
        .estimator;
    fusion.validate().map_err(trolley_bus::process::usage)?;

    let bus = Bus::open("demo", &domain)?;
    let poses = bus.subscriber::<Pose>(Topic::Pose)?;
    let health = [
        ProcessName::Vn300,
        ProcessName::Pacmod,
        ProcessName::Estimator,
        ProcessName::Sim,
    ]
    .map(|p| bus.subscriber::<Health>(Topic::Health(p)));
    let [h_vn, h_pm, h_est, h_sim] = health;
    let (h_vn, h_pm, h_est, h_sim) = (h_vn?, h_pm?, h_est?, h_sim?);

    let p = |x: &Path| x.display().to_string();
    let mut consumer = spawn(
        "consumer",
        &[
            s("demo-consumer"),
            s("--out"),
            p(&out.join("poses.csv")),
            s("--latency"),
            p(&out.join("latency_us.txt")),
        ],
        &domain,
        &logs,
    )?;
    let mut estimator = spawn(
        "estimator",
        &[
            s("exec"),
            s("trolley-estimator"),
            s("--config"),
            p(&est_path),
            s("--record"),
            p(&out.join("estimator.rec")),
        ],
        &domain,
        &logs,
    )?;
    let mut pacmod = spawn_pacmod(&sock, &domain, &logs)?;
    let t0 = Instant::now();
    let mut sim = spawn(
        "sim",
        &[
            s("sim"),
            s("--vn300"),
            p(&link),
            s("--can"),
            p(&sock),
            s("--seconds"),
            s(args.seconds),
            s("--pacmod"),
            s(args.pacmod),
            s("--sensor-profile"),
            s(args.sensor_profile),
            s("--out"),
            p(out),
        ],
        &domain,
        &logs,
    )?;
    while !link.exists() && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut vn300 = spawn(
        "vn300",
        &[
            s("exec"),
            s("trolley-vn300"),
            s("--port"),
            p(&link),
            s("--configure"),
            s("--capture"),
            p(&out.join("vn300.cap")),
        ],
        &domain,
        &logs,
    )?;

    // Live status until the simulator ends (or Ctrl-C).
    let mut recent: VecDeque<Pose> = VecDeque::new();
    let mut last = [None::<Health>, None, None, None];
    let mut err_now = (f64::NAN, f64::NAN);
    let inputs = [WaitInput {
        listener: poses.listener(),
        deadline: None,
    }];
    let _ = wait::run(&inputs, Some(Duration::from_millis(500)), &shutdown, |_| {
        let _ = poses.drain(|pz| {
            recent.push_back(*pz);
            if recent.len() > 300 {
                recent.pop_front();
            }
        });
        for (slot, sub) in last.iter_mut().zip([&h_vn, &h_pm, &h_est, &h_sim]) {
            if let Ok(Some(h)) = sub.latest() {
                if std::ptr::eq(sub, &h_sim)
                    && let Some(pz) = recent
                        .iter()
                        .min_by_key(|pz| pz.header.host_mono_ns.abs_diff(h.header.host_mono_ns))
                    && let (Some(e), Some(n)) = (h.get("truth_east"), h.get("truth_north"))
                {
                    err_now = (
                        (pz.position_enu[0] - e).hypot(pz.position_enu[1] - n),
                        h.get("ins_error_m").unwrap_or(f64::NAN),
                    );
                }
                *slot = Some(h);
            }
        }
        if !args.quiet {
            let g = |i: usize, k: &str| last[i].as_ref().and_then(|h| h.get(k)).unwrap_or(f64::NAN);
            let mode = recent
                .back()
                .map_or("-", |pz| trolley_msgs::PoseMode::from_u8(pz.mode).name());
            eprint!(
                "\rt {:5.1}/{:.0} s | imu {:3.0} ins {:2.0} gnss {:2.0} Hz | can {:4.0} fr/s | pose {:3.0} Hz {mode:<14} | error fused {:5.2} m, INS {:5.2} m   ",
                g(3, "sim_t_s"),
                args.seconds,
                g(0, "imu_hz"),
                g(0, "ins_hz"),
                g(0, "gnss1_hz"),
                g(1, "frames_hz"),
                g(2, "pose_hz"),
                err_now.0,
                err_now.1
            );
        }
        if let Ok(Some(_)) = sim.child.try_wait() {
            Flow::Stop
        } else {
            Flow::Continue
        }
    });
    if !args.quiet {
        eprintln!();
    }
    let est_health = last[2];
    for pr in [&mut sim, &mut vn300, &mut pacmod, &mut estimator] {
        stop(pr);
    }
    std::thread::sleep(Duration::from_millis(100));
    stop(&mut consumer);
    drop((poses, h_vn, h_pm, h_est, h_sim, bus));
    drop((sim, vn300, pacmod, estimator, consumer));
    drop(run);

    // The raw mode, offline over the captures of this run (same code as the live estimator).
    let inputs = load_inputs(
        Some(&out.join("vn300.cap")),
        Some(&out.join("pacmod.log")),
        &crate::captures::ReadArgs::default(),
        VehicleConfig::default(),
    )?;
    // The raw mode, offline, with the planar and with the 3D filter.
    for (file, dimensions) in [
        ("poses_raw.csv", Dimensions::Planar),
        ("poses_raw_3d.csv", Dimensions::Spatial),
    ] {
        let raw = replay(
            &inputs,
            FusionConfig {
                mode: ModeSetting::Raw,
                dimensions,
                ..fusion.clone()
            },
        );
        std::fs::write(out.join(file), &raw)?;
    }
    write_mcap(out, &fusion)?;
    crate::report::report(out, args.seconds, est_health.as_ref())?;
    Ok(SUCCESS)
}
