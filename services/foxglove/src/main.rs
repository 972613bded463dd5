//! `trolley-foxglove`: the live view. Subscribes to the pose, GNSS, INS, vehicle state and every
//! health topic like any consumer, and serves them over WebSocket (`foxglove.websocket.v1`) with
//! Foxglove's well-known schemas (`trolley_viz::Channels`), so that Foxglove's Map, 3D, Plot and
//! Raw Messages panels work with no setup.
//!
//! It never slows the bus: it is one more subscriber (safe overflow: the publishers never wait
//! for it), and each WebSocket client has a bounded queue (`foxglove.client_backlog`) from which
//! the oldest messages are dropped when the client is slow or gone.

mod compat;

use anyhow::Context as _;
use clap::Parser;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use trolley_bus::health::{HealthReporter, RateMeter};
use trolley_bus::process::{self, Shutdown, SystemdNotify, usage};
use trolley_bus::wait::{self, Input as WaitInput};
use trolley_bus::{Bus, Flow, ProcessName, Topic};
use trolley_config::TrolleyConfig;
use trolley_msgs::{GnssFix, Health, InsSolution, Pose, VehicleState, now_monotonic_ns};
use trolley_viz::{Channels, Mounts};

/// Live view for Foxglove: a WebSocket server (foxglove.websocket.v1) over trolley's bus.
#[derive(Parser, Debug)]
#[command(name = "trolley-foxglove", version, about)]
struct Args {
    /// TOML configuration (every key optional; `[foxglove]`, `[estimator]` lever arms, `[bus]`).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Listen on ADDR:PORT (overrides foxglove.listen; default 127.0.0.1:8765).
    #[arg(long, value_name = "ADDR:PORT")]
    listen: Option<String>,
}

/// Counts WebSocket clients for the health topic.
#[derive(Default)]
struct ClientCounter {
    connected: AtomicU64,
    connections: AtomicU64,
    subscriptions: AtomicU64,
}

impl foxglove::websocket::ServerListener for ClientCounter {
    fn on_client_connect(&self) {
        self.connected.fetch_add(1, Ordering::Relaxed);
        self.connections.fetch_add(1, Ordering::Relaxed);
    }
    fn on_client_disconnect(&self) {
        self.connected.fetch_sub(1, Ordering::Relaxed);
    }
    fn on_subscribe(
        &self,
        _client: foxglove::websocket::Client,
        _channel: foxglove::websocket::ChannelView<'_>,
    ) {
        self.subscriptions.fetch_add(1, Ordering::Relaxed);
    }
}

fn mounts(cfg: &TrolleyConfig) -> Mounts {
    let e = &cfg.estimator;
    Mounts {
        frames: vec![
            (
                "gnss_a".into(),
                [
                    e.gnss_lever_arm_m[0],
                    e.gnss_lever_arm_m[1],
                    e.gnss_lever_arm_up_m,
                ],
            ),
            (
                "ins".into(),
                [
                    e.ins_lever_arm_m[0],
                    e.ins_lever_arm_m[1],
                    e.ins_lever_arm_up_m,
                ],
            ),
            ("imu".into(), e.imu_lever_arm_m),
        ],
        ..Mounts::default()
    }
}

fn main() {
    let args = Args::parse();
    process::init_logging();
    let code = match run(&args) {
        Ok(()) => 0,
        Err(e) => process::report_failure("trolley-foxglove", &e),
    };
    std::process::exit(code);
}

fn run(args: &Args) -> anyhow::Result<()> {
    let mut cfg = TrolleyConfig::load(args.config.as_deref())
        .context("--config")
        .map_err(usage)?;
    if let Some(l) = &args.listen {
        cfg.foxglove.listen = l.clone();
    }
    let addr = cfg
        .foxglove
        .address()
        .map_err(|e| usage(anyhow::anyhow!(e)))
        .with_context(|| {
            if args.listen.is_some() {
                "--listen"
            } else {
                "--config"
            }
        })?;
    let shutdown = Shutdown::install().context("signal handlers")?;
    let bus = Bus::open("foxglove", &cfg.bus.domain())?;
    let poses = bus.subscriber::<Pose>(Topic::Pose)?;
    let gnss = bus.subscriber::<GnssFix>(Topic::Gnss)?;
    let ins = bus.subscriber::<InsSolution>(Topic::Ins)?;
    let vehicle = bus.subscriber::<VehicleState>(Topic::Vehicle)?;
    let healths = ProcessName::ALL
        .iter()
        .filter(|p| **p != ProcessName::Foxglove)
        .map(|p| bus.subscriber::<Health>(Topic::Health(*p)))
        .collect::<Result<Vec<_>, _>>()?;
    let mut reporter = HealthReporter::new(&bus, ProcessName::Foxglove)?;

    let ctx = foxglove::Context::new();
    let mut channels = Channels::new(&ctx, mounts(&cfg));
    let clients = Arc::new(ClientCounter::default());
    let server = foxglove::WebSocketServer::new()
        .name("trolley")
        .context(&ctx)
        // The SDK listens on an ephemeral loopback port; the public listener (`compat`) in
        // front of it also accepts the protocol's original subprotocol name.
        .bind("127.0.0.1", 0)
        .message_backlog_size(cfg.foxglove.client_backlog)
        .listener(clients.clone())
        .start_blocking()
        .context("start the WebSocket server")?;
    let inner = std::net::SocketAddr::from(([127, 0, 0, 1], server.port()));
    let (bound, handshakes) =
        compat::spawn(addr, inner).with_context(|| format!("listen on {addr}"))?;
    tracing::info!(url = %format!("ws://{bound}"), "serving");

    let mut waits = vec![
        WaitInput {
            listener: poses.listener(),
            deadline: None,
        },
        WaitInput {
            listener: gnss.listener(),
            deadline: None,
        },
        WaitInput {
            listener: ins.listener(),
            deadline: None,
        },
        WaitInput {
            listener: vehicle.listener(),
            deadline: None,
        },
    ];
    waits.extend(healths.iter().map(|h| WaitInput {
        listener: h.listener(),
        deadline: None,
    }));
    let mut pose_rate = RateMeter::default();
    let mut lost = 0u64;
    let mut sd = SystemdNotify::from_env();
    sd.ready();
    wait::run(&waits, Some(Duration::from_secs(1)), &shutdown, |_| {
        sd.watchdog();
        // Every input is drained on every wake; losses are summed without allocating.
        let drained = [
            poses.drain(|p| {
                pose_rate.tick(now_monotonic_ns());
                channels.pose(p);
            }),
            gnss.drain(|g| channels.gnss(g)),
            ins.drain(|i| channels.ins(i)),
            vehicle.drain(|v| channels.vehicle(v)),
        ];
        lost += drained.iter().flatten().map(|d| d.lost).sum::<u64>();
        for h in &healths {
            lost += h.drain(|m| channels.health(m)).map_or(0, |d| d.lost);
        }
        if reporter.due() {
            let now = now_monotonic_ns();
            let _ = reporter.publish(|h| {
                h.set("pose_hz", pose_rate.rate_hz(now));
                h.set("clients", clients.connected.load(Ordering::Relaxed) as f64);
                h.set(
                    "connections",
                    clients.connections.load(Ordering::Relaxed) as f64,
                );
                h.set(
                    "subscriptions",
                    clients.subscriptions.load(Ordering::Relaxed) as f64,
                );
                h.set("messages_logged", channels.logged as f64);
                h.set("lost_inputs", lost as f64);
                h.set(
                    "bad_handshakes",
                    handshakes.bad_handshakes.load(Ordering::Relaxed) as f64,
                );
            });
        }
        Flow::Continue
    })?;
    sd.stopping();
    server.stop().wait_blocking();
    tracing::info!("stopped");
    Ok(())
}
