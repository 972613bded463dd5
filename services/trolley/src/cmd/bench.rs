//! `trolley bench pipeline`: end-to-end latency across the real processes. This process is the
//! VN-300 (binary packets on a pseudo-terminal, IMU at `--rate`, INS 50 Hz, GNSS 5 Hz, from the
//! simulated cart) and the PacMOD (30 Hz reports on a unix CAN socket); `trolley-vn300`,
//! `trolley-pacmod` and `trolley-estimator` run as separate processes; this process is also the
//! pose consumer. Latency of an input = the moment this process holds the first pose that
//! includes it − the driver's host receive time of the packet (CLOCK_MONOTONIC is shared).
//! In the same run a child process publishes stamped samples at the same rate on a second
//! domain: the single-hop iceoryx2 event latency, the floor (the pipeline has two hops: driver →
//! estimator → consumer). CPU time and peak RSS per process come from `/proc`.

use crate::children::{Proc, RunDir, spawn, spawn_with_env, stop};
use crate::cmd::demo::{estimator_toml_for_sim, spawn_pacmod};
use crate::context::{Context, ExitCode, SUCCESS};
use crate::pty::Pty;
use std::io::Write;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use trolley_bus::process::Shutdown;
use trolley_bus::wait::{self, Input as WaitInput};
use trolley_bus::{Bus, BusConfig, Flow, Topic, Wake};
use trolley_capture::candump::CanFrame;
use trolley_msgs::{ImuSample, Pose, now_monotonic_ns, pose_inputs};
use trolley_sim::sensors::{Event, SensorConfig, Sensors, TICK_S};
use trolley_sim::{Scenario, World, WorldConfig, wire};

/// Arguments of `trolley bench pipeline`.
#[derive(clap::Args, Debug, Clone)]
pub struct PipelineArgs {
    /// IMU rate, Hz (100 = the golf-cart configuration; 1000 = the stress rate).
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
    /// Latency samples to collect (all inputs together).
    #[arg(long, default_value_t = 100_000)]
    pub samples: usize,
    /// Stop after this many seconds even with fewer samples.
    #[arg(long, default_value_t = 1200.0)]
    pub max_seconds: f64,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Who consumes the pose: `rust` (this process, through trolley-bus) or a pose listener of
    /// `examples/` in its own process (`c`, `cpp`, `python`: built by `examples/build.sh`).
    #[arg(long, value_enum, default_value_t = Consumer::Rust)]
    pub consumer: Consumer,
    /// Scheduling of every process of the run: `other` (default) or `fifo` (SCHED_FIFO at
    /// priority 50, inherited by the drivers, the estimator, the consumer and the hop, as
    /// `chrt -f 50` would; needs root or CAP_SYS_NICE).
    #[arg(long, value_enum, default_value_t = Sched::Other)]
    pub sched: Sched,
    /// Busy threads (SCHED_OTHER) loading the CPUs while the bench runs, to measure the tail
    /// on a busy computer.
    #[arg(long, default_value_t = 0)]
    pub load: usize,
}

/// `--sched`.
#[derive(clap::ValueEnum, Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Sched {
    /// The default time-sharing scheduler.
    #[default]
    Other,
    /// SCHED_FIFO, priority 50.
    Fifo,
}

/// The real-time priority of `--sched fifo`.
const FIFO_PRIORITY: u8 = 50;

/// `n` busy threads at SCHED_OTHER until `stop` (also the fault test's `TROLLEY_FAULT_LOAD`).
pub fn cpu_hogs(n: usize, stop: &Arc<AtomicBool>) -> Vec<std::thread::JoinHandle<()>> {
    (0..n)
        .map(|_| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                // Time-sharing whatever the bench itself runs with.
                let param = libc::sched_param { sched_priority: 0 };
                // SAFETY: plain system call on this thread.
                unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
                let mut x = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    for _ in 0..10_000 {
                        x = std::hint::black_box(
                            x.wrapping_mul(6364136223846793005).wrapping_add(1),
                        );
                    }
                }
            })
        })
        .collect()
}

/// The pose consumer of the benchmark.
#[derive(clap::ValueEnum, Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Consumer {
    /// This process, a trolley-bus subscriber.
    #[default]
    Rust,
    /// `target/examples/pose_listener_c` (libtrolley).
    C,
    /// `target/examples/pose_listener_cpp` (trolley.hpp over libtrolley).
    Cpp,
    /// `target/examples/pose_listener_py` (the Python package over libtrolley).
    Python,
}

impl Consumer {
    /// The listener of `examples/`, beside this binary's target directory.
    fn listener(self) -> anyhow::Result<Option<PathBuf>> {
        let name = match self {
            Consumer::Rust => return Ok(None),
            Consumer::C => "pose_listener_c",
            Consumer::Cpp => "pose_listener_cpp",
            Consumer::Python => "pose_listener_py",
        };
        let exe = std::env::current_exe()?;
        let path = exe
            .parent()
            .and_then(|d| d.parent())
            .map(|t| t.join("examples").join(name))
            .filter(|p| p.exists())
            .ok_or_else(|| {
                trolley_bus::process::usage(anyhow::anyhow!(
                    "--consumer: {name} not built (run examples/build.sh)"
                ))
            })?;
        Ok(Some(path))
    }
}

/// A pose listener in its own process: what it printed, as (`seq`, `age_s`) when it read it.
struct ExternalConsumer {
    child: std::process::Child,
    reads: std::sync::mpsc::Receiver<(u64, f64)>,
}

impl ExternalConsumer {
    fn spawn(path: &Path, domain: &BusConfig) -> anyhow::Result<Self> {
        use std::io::BufRead;
        let mut cmd = std::process::Command::new(path);
        cmd.args(["--count", "1000000000", "--timeout", "60", "--stale", "60"])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null());
        domain.apply_to(&mut cmd);
        crate::children::dies_with_parent(&mut cmd, libc::SIGTERM);
        let mut child = cmd
            .spawn()
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let stdout = child.stdout.take().expect("piped");
        let (tx, reads) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(stdout)
                .lines()
                .map_while(Result::ok)
            {
                let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) else {
                    continue;
                };
                if let (Some(seq), Some(age)) = (v["seq"].as_u64(), v["age_s"].as_f64())
                    && tx.send((seq, age)).is_err()
                {
                    break;
                }
            }
        });
        Ok(ExternalConsumer { child, reads })
    }
}

impl Drop for ExternalConsumer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Arguments of the hidden single-hop publisher.
#[derive(clap::Args, Debug, Clone)]
pub struct HopArgs {
    /// Samples per second.
    #[arg(long)]
    pub rate: f64,
}

/// The child of the floor measurement: publishes `ImuSample`s stamped with CLOCK_MONOTONIC at
/// the publish call, at `rate`, until SIGTERM.
pub fn hop_publisher(ctx: &Context, args: &HopArgs) -> anyhow::Result<ExitCode> {
    let bus_cfg = &ctx.bus();

    crate::flags::within("--rate", args.rate, 10.0, 5000.0, "Hz")?;
    let shutdown = Shutdown::install()?;
    let bus = Bus::open("bench_hop", bus_cfg)?;
    let mut publisher = bus.publisher::<ImuSample>(Topic::Imu)?;
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let start = Instant::now();
    let mut k = 0u32;
    while !shutdown.requested() {
        k += 1;
        if let Some(w) = (start + period * k).checked_duration_since(Instant::now()) {
            std::thread::sleep(w);
        }
        let _ = publisher.publish_with(|m| m.header.host_mono_ns = now_monotonic_ns());
    }
    Ok(SUCCESS)
}

/// Latency statistics, µs.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Percentiles {
    /// Samples.
    pub n: usize,
    /// Median, µs.
    pub p50: f64,
    /// 99th percentile, µs.
    pub p99: f64,
    /// 99.9th percentile, µs.
    pub p999: f64,
    /// Largest, µs.
    pub max: f64,
}

impl Percentiles {
    /// From samples in µs.
    pub fn of(mut v: Vec<f64>) -> Self {
        v.sort_by(f64::total_cmp);
        let q = |q: f64| crate::report::percentile(&v, q);
        Percentiles {
            n: v.len(),
            p50: q(0.5),
            p99: q(0.99),
            p999: q(0.999),
            max: v.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// CPU use and peak memory of one process over the measurement.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ProcessCost {
    /// Process name.
    pub name: String,
    /// CPU time / wall time over the measurement, % of one core.
    pub cpu_percent: f64,
    /// Peak resident set (VmHWM), MiB.
    pub peak_rss_mib: f64,
}

/// (utime + stime) of `pid`, s.
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the ")" of the command name: state is field 3; utime 14, stime 15.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // SAFETY: sysconf has no memory effects.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    (tick(11) + tick(12)) / hz.max(1.0)
}

fn peak_rss_mib(pid: u32) -> f64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |kib| kib / 1024.0)
}

/// The result of one run.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct PipelineReport {
    /// IMU rate, Hz.
    pub imu_rate_hz: f64,
    /// Seconds measured.
    pub seconds: f64,
    /// End to end, every input.
    pub end_to_end_us: Percentiles,
    /// End to end per input (`imu`, `gnss`, `ins`, `vehicle`).
    pub per_input_us: Vec<(String, Percentiles)>,
    /// The IMU path stage by stage (`driver`, `hop1`, `hop1_wake`, `estimator`, `hop2`), from
    /// the processes' stage traces joined by sequence number; the stages except `hop1_wake`
    /// (part of `hop1`) add up to the IMU's end-to-end latency sample by sample.
    pub imu_stages_us: Vec<(String, Percentiles)>,
    /// The iceoryx2 single hop in the same run.
    pub single_hop_us: Percentiles,
    /// End-to-end p50 / (2 × single-hop p50) of the IMU path.
    pub imu_p50_over_two_hops: f64,
    /// Processes.
    pub processes: Vec<ProcessCost>,
    /// Who consumed the pose.
    pub consumer: Consumer,
    /// The scheduling of every process.
    pub sched: Sched,
    /// Busy threads loading the CPUs.
    pub load: usize,
}

/// Writes the sensors' wire formats until `stop`: IMU at `rate`, the rest at their own rates.
fn feed_sensors(mut pty: Pty, can: PathBuf, rate: f64, stop: Arc<AtomicBool>) {
    let w = WorldConfig::default();
    let mut world = World::new(w, Scenario::campus_loop());
    let mut sensors = Sensors::new(SensorConfig::harsh(), w, 3);
    let tx = UnixDatagram::unbound().expect("unix socket");
    let period = Duration::from_secs_f64(1.0 / rate);
    let per_tick = (TICK_S * rate).round().max(1.0) as u64;
    let start = Instant::now();
    let mut last_imu: Option<ImuSample> = None;
    let mut k = 0u64;
    while !stop.load(Ordering::Relaxed) {
        if let Some(wait) = (start + period * k as u32).checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let mut bytes = Vec::with_capacity(512);
        // Every packet on one sensor clock (TimeStartup): the IMU's, at `rate`.
        let sensor_ns = 1_000_000_000 + (k as f64 / rate * 1e9) as u64;
        if k.is_multiple_of(per_tick) {
            world.step(TICK_S);
            let truth = world.truth();
            let mut fixes = Vec::new();
            for ev in sensors.step(&truth) {
                match ev {
                    Event::Imu(m) => last_imu = Some(m),
                    Event::Ins(mut m) => {
                        m.header.sensor_time_ns = sensor_ns;
                        bytes.extend(wire::ins_packet(&m))
                    }
                    Event::Gnss(mut m) => {
                        m.header.sensor_time_ns = sensor_ns;
                        fixes.push(m)
                    }
                    Event::Pacmod(p) => {
                        for (id, data) in wire::pacmod_frames(&p) {
                            let _ = tx.send_to(&CanFrame::new(id as u32, &data).to_bytes(), &can);
                        }
                    }
                }
            }
            if let Some(a) = fixes.iter().find(|f| f.header.source == 1) {
                bytes.extend(wire::gnss_packet(
                    a,
                    fixes.iter().find(|f| f.header.source == 2),
                ));
            }
        }
        if let Some(mut m) = last_imu {
            m.header.sensor_time_ns = sensor_ns;
            bytes.extend(wire::imu_packet(&m));
        }
        let _ = pty.master.write_all(&bytes);
        k += 1;
    }
    let _ = pty.master.flush();
}

/// Sets the flags when dropped (stops the bench's threads on every exit path).
struct StopOnDrop(Vec<Arc<AtomicBool>>);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        for f in &self.0 {
            f.store(true, Ordering::Relaxed);
        }
    }
}

/// Runs the benchmark.
/// `trolley bench pipeline`: runs it, prints the report (JSON with `--json`).
pub fn pipeline(_: &Context, args: &PipelineArgs) -> anyhow::Result<ExitCode> {
    let r = run_pipeline(args)?;
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        print(&r);
    }
    Ok(SUCCESS)
}

/// Runs the pipeline benchmark.
pub fn run_pipeline(args: &PipelineArgs) -> anyhow::Result<PipelineReport> {
    crate::flags::within("--rate", args.rate, 10.0, 5000.0, "Hz")?;
    crate::flags::count("--samples", args.samples as u64, 100, 100_000_000)?;
    let max = crate::flags::seconds("--max-seconds", args.max_seconds, crate::flags::DAY_S)?;
    crate::flags::count("--load", args.load as u64, 0, 256)?;
    // The load first (its threads stay SCHED_OTHER), then this thread's policy, which every
    // thread and process started from here inherits.
    let stop_load = Arc::new(AtomicBool::new(false));
    let _stop_load = StopOnDrop(vec![stop_load.clone()]);
    let _hogs = cpu_hogs(args.load, &stop_load);
    if args.sched == Sched::Fifo {
        trolley_bus::realtime::Realtime {
            scheduling: trolley_bus::realtime::Policy::Fifo,
            priority: FIFO_PRIORITY,
            ..Default::default()
        }
        .apply("--sched fifo")
        .map_err(trolley_bus::process::usage)?;
    }
    let shutdown = Shutdown::install()?;
    let mut run = RunDir::create("bench")?;
    let (domain, hop_domain) = (run.domain("bench"), run.domain("hop"));
    let run_dir = &run.0;
    let logs = run_dir.join("logs");
    std::fs::create_dir_all(&logs)?;
    let (link, sock) = (run_dir.join("vectornav"), run_dir.join("can.sock"));
    let est_cfg = run_dir.join("estimator.toml");
    std::fs::write(&est_cfg, estimator_toml_for_sim("auto"))?;
    let p = |x: &Path| x.display().to_string();
    let s = |x: &str| x.to_string();

    let bus = Bus::open("bench_consumer", &domain)?;
    let poses = bus.subscriber::<Pose>(Topic::Pose)?;
    let pty = Pty::open(&link)?;
    let traces = run_dir.join("trace");
    std::fs::create_dir_all(&traces)?;
    let trace_env = stage_trace_env(&traces, args);
    let estimator = spawn_with_env(
        "estimator",
        &[
            s("exec"),
            s("trolley-estimator"),
            s("--config"),
            p(&est_cfg),
        ],
        &domain,
        &logs,
        &trace_env,
    )?;
    let pacmod = spawn_pacmod(&sock, &domain, &logs)?;
    let vn300 = spawn_with_env(
        "vn300",
        &[s("exec"), s("trolley-vn300"), s("--port"), p(&link)],
        &domain,
        &logs,
        &trace_env,
    )?;
    let hop = spawn(
        "hop-publisher",
        &[s("bench-hop"), s("--rate"), args.rate.to_string()],
        &hop_domain,
        &logs,
    )?;
    let mut procs: Vec<Proc> = vec![estimator, pacmod, vn300, hop];
    let stop_feed = Arc::new(AtomicBool::new(false));
    let stop_hop = Arc::new(AtomicBool::new(false));
    // Whatever ends this function (an error, a panic), the threads stop first, then the
    // children (`Proc`), then the run directory goes (`RunDir`).
    let _stop_threads = StopOnDrop(vec![stop_feed.clone(), stop_hop.clone()]);
    let feeder = {
        let (stop, can, rate) = (stop_feed.clone(), sock.clone(), args.rate);
        std::thread::spawn(move || feed_sensors(pty, can, rate, stop))
    };
    // The floor: the single hop, in a thread of this process with its own node.
    let hops = Arc::new(Mutex::new(Vec::<f64>::new()));
    let hop_thread = {
        let (hops, stop, domain) = (hops.clone(), stop_hop.clone(), hop_domain.clone());
        std::thread::spawn(move || -> anyhow::Result<()> {
            let bus = Bus::open("bench_hop_rx", &domain)?;
            let sub = bus.subscriber::<ImuSample>(Topic::Imu)?;
            let inputs = [WaitInput {
                listener: sub.listener(),
                deadline: None,
            }];
            let never = Shutdown::new();
            wait::run(&inputs, Some(Duration::from_millis(50)), &never, |_| {
                let _ = sub.drain(|m| {
                    let now = now_monotonic_ns();
                    hops.lock()
                        .unwrap()
                        .push(now.saturating_sub(m.header.host_mono_ns) as f64 * 1e-3);
                });
                if stop.load(Ordering::Relaxed) {
                    Flow::Stop
                } else {
                    Flow::Continue
                }
            })?;
            Ok(())
        })
    };

    let external = match args.consumer.listener()? {
        Some(path) => Some(ExternalConsumer::spawn(&path, &domain)?),
        None => None,
    };
    // Warm-up: the estimator initialises; then measure.
    std::thread::sleep(Duration::from_secs(3));
    let _ = poses.drain(|_| {});
    if let Some(x) = &external {
        while x.reads.try_recv().is_ok() {}
    }
    // With an external consumer this process still sees every pose (its inputs' stamps); the
    // consumer's read instant is the pose's publish stamp plus the age it printed.
    let mut published: std::collections::VecDeque<Pose> = Default::default();
    hops.lock().unwrap().clear();
    let cpu0: Vec<f64> = procs.iter().map(|p| cpu_seconds(p.child.id())).collect();
    let started = Instant::now();
    let mut per_input: [Vec<f64>; 4] = Default::default();
    // (pose seq, read instant) of each pose that was the first to include an IMU sample.
    let mut imu_reads: Vec<(u64, u64)> = Vec::new();
    let mut seen = [u64::MAX; 4];
    let inputs = [WaitInput {
        listener: poses.listener(),
        deadline: None,
    }];
    wait::run(
        &inputs,
        Some(Duration::from_millis(100)),
        &shutdown,
        |wake| {
            if let Wake::Data(_) = wake {
                let mut account = |pz: &Pose, read_ns: u64| {
                    for (k, samples) in per_input.iter_mut().enumerate() {
                        if pz.input_seq[k] != seen[k] && pz.input_host_mono_ns[k] != 0 {
                            if seen[k] != u64::MAX {
                                samples.push(
                                    read_ns.saturating_sub(pz.input_host_mono_ns[k]) as f64 * 1e-3,
                                );
                                if k == pose_inputs::IMU {
                                    imu_reads.push((pz.header.seq, read_ns));
                                }
                            }
                            seen[k] = pz.input_seq[k];
                        }
                    }
                };
                match &external {
                    None => {
                        let _ = poses.drain(|pz| account(pz, now_monotonic_ns()));
                    }
                    Some(x) => {
                        let _ = poses.drain(|pz| {
                            published.push_back(*pz);
                            if published.len() > 4096 {
                                published.pop_front();
                            }
                        });
                        while let Ok((seq, age_s)) = x.reads.try_recv() {
                            // Newest first: the listener reads what was just published.
                            if let Some(pz) = published.iter().rev().find(|p| p.header.seq == seq) {
                                let read_ns = pz.header.host_mono_ns + (age_s * 1e9) as u64;
                                account(pz, read_ns);
                            }
                        }
                    }
                }
            }
            let n: usize = per_input.iter().map(Vec::len).sum();
            if n >= args.samples || started.elapsed() >= max {
                Flow::Stop
            } else {
                Flow::Continue
            }
        },
    )?;
    let seconds = started.elapsed().as_secs_f64();
    let processes: Vec<ProcessCost> = procs
        .iter()
        .zip(&cpu0)
        .map(|(p, c0)| ProcessCost {
            name: p.name.to_string(),
            cpu_percent: (cpu_seconds(p.child.id()) - c0) / seconds * 100.0,
            peak_rss_mib: peak_rss_mib(p.child.id()),
        })
        .collect();
    stop_feed.store(true, Ordering::Relaxed);
    stop_hop.store(true, Ordering::Relaxed);
    let _ = feeder.join();
    let _ = hop_thread.join();
    for pr in procs.iter_mut().rev() {
        stop(pr);
    }
    drop(external);
    // The traces are written by the processes' clean exits.
    let imu_stages = imu_stages(&traces, &imu_reads)?;
    drop((poses, bus, procs, run));

    let names = ["imu", "gnss", "ins", "vehicle"];
    debug_assert_eq!(pose_inputs::VEHICLE, 3);
    let all: Vec<f64> = per_input.iter().flatten().copied().collect();
    let single_hop = Percentiles::of(std::mem::take(&mut *hops.lock().unwrap()));
    let per: Vec<(String, Percentiles)> = names
        .iter()
        .zip(per_input)
        .map(|(n, v)| (n.to_string(), Percentiles::of(v)))
        .collect();
    let imu_p50 = per[0].1.p50;
    Ok(PipelineReport {
        imu_rate_hz: args.rate,
        seconds,
        end_to_end_us: Percentiles::of(all),
        imu_p50_over_two_hops: imu_p50 / (2.0 * single_hop.p50),
        per_input_us: per,
        imu_stages_us: imu_stages,
        single_hop_us: single_hop,
        processes,
        consumer: args.consumer,
        sched: args.sched,
        load: args.load,
    })
}

/// The stages of the IMU path: key (JSON) and label (table).
const STAGES: [(&str, &str); 5] = [
    ("driver", "driver: read → publish"),
    ("hop1", "hop 1 → estimator"),
    ("hop1_wake", "  of it: wake-up"),
    ("estimator", "estimator → publish"),
    ("hop2", "hop 2 → consumer"),
];

/// The environment that makes the driver and the estimator keep stage traces in `dir`, with
/// room for the whole run.
fn stage_trace_env(dir: &Path, args: &PipelineArgs) -> Vec<(String, String)> {
    // Every sample of the run, plus the warm-up and a margin.
    let rows = (args.samples as f64 + args.rate * 10.0).min(1e6) as usize;
    vec![
        (
            trolley_bus::trace::ENV_STAGE_TRACE.to_string(),
            dir.display().to_string(),
        ),
        (
            trolley_bus::trace::ENV_STAGE_TRACE_ROWS.to_string(),
            rows.to_string(),
        ),
    ]
}

/// Joins the traces by sequence number: for each pose that was the first to include an IMU
/// sample (`reads`: its seq and when this process held it), the sample's way through the
/// stages. Rows the rings no longer hold are left out.
fn imu_stages(dir: &Path, reads: &[(u64, u64)]) -> anyhow::Result<Vec<(String, Percentiles)>> {
    use std::collections::HashMap;
    let load = |name: &str| -> anyhow::Result<HashMap<u64, [u64; 4]>> {
        let path = dir.join(format!("{name}.csv"));
        let rows = trolley_bus::trace::read(&path)
            .map_err(|e| anyhow::anyhow!("stage trace {}: {e}", path.display()))?;
        Ok(rows.into_iter().map(|r| (r[0], r)).collect())
    };
    let (driver, est_imu, est_pose) = (
        load("vn300-imu")?,
        load("estimator-imu")?,
        load("estimator-pose")?,
    );
    let mut stages: [Vec<f64>; 5] = Default::default();
    let us = |a: u64, b: u64| b.saturating_sub(a) as f64 * 1e-3;
    for &(pose_seq, read_ns) in reads {
        let Some(&[_, imu_seq, pose_publish, _]) = est_pose.get(&pose_seq) else {
            continue;
        };
        let (Some(&[_, rx, drv_publish, _]), Some(&[_, wake, take, _])) =
            (driver.get(&imu_seq), est_imu.get(&imu_seq))
        else {
            continue;
        };
        for (v, x) in stages.iter_mut().zip([
            us(rx, drv_publish),
            us(drv_publish, take),
            us(drv_publish, wake),
            us(take, pose_publish),
            us(pose_publish, read_ns),
        ]) {
            v.push(x);
        }
    }
    Ok(STAGES
        .iter()
        .zip(stages)
        .map(|((k, _), v)| (k.to_string(), Percentiles::of(v)))
        .collect())
}

/// Prints the report.
pub fn print(r: &PipelineReport) {
    println!(
        "trolley bench pipeline: IMU {} Hz, {:.1} s, {} samples, consumer {:?}, scheduling {:?}, load {}",
        r.imu_rate_hz, r.seconds, r.end_to_end_us.n, r.consumer, r.sched, r.load
    );
    println!(
        " {:<22} {:>8} {:>9} {:>9} {:>9} {:>9}",
        "latency [µs]", "n", "p50", "p99", "p99.9", "max"
    );
    let row = |name: &str, p: &Percentiles| {
        println!(
            " {name:<22} {:>8} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            p.n, p.p50, p.p99, p.p999, p.max
        )
    };
    row("end to end, all", &r.end_to_end_us);
    for (n, p) in &r.per_input_us {
        row(&format!("  {n}"), p);
    }
    println!(" IMU path by stage:");
    for (n, p) in &r.imu_stages_us {
        let label = STAGES
            .iter()
            .find(|(k, _)| k == n)
            .map_or(n.as_str(), |s| s.1);
        row(&format!("  {label}"), p);
    }
    row("iceoryx2 single hop", &r.single_hop_us);
    println!(
        " IMU p50 / (2 × single hop p50) = {:.2}",
        r.imu_p50_over_two_hops
    );
    println!(" {:<22} {:>8} {:>12}", "process", "CPU %", "peak RSS MiB");
    for p in &r.processes {
        println!(
            " {:<22} {:>8.2} {:>12.1}",
            p.name, p.cpu_percent, p.peak_rss_mib
        );
    }
}
