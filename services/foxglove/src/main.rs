//! `trolley-foxglove`: the live view. Subscribes to the pose, GNSS, INS, vehicle state and every
//! health topic like any consumer, and serves them over WebSocket (`foxglove.websocket.v1`) with
//! Foxglove's well-known schemas (`trolley_viz::Channels`), so that Foxglove's Map, 3D, Plot and
//! Raw Messages panels work with no setup.
//!
//! It never slows the bus: it is one more subscriber (safe overflow: the publishers never wait
//! for it), and each WebSocket client has a bounded queue (`foxglove.client_backlog`) from which
//! the oldest messages are dropped when the client is slow or gone.

mod compat;
mod throttle;

use anyhow::Context as _;
use clap::Parser;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use trolley_bus::health::{HealthReporter, RateMeter};
use trolley_bus::process::{self, Shutdown, SystemdNotify, usage};
use trolley_bus::wait;
use trolley_bus::{Bus, Flow, ProcessName};
use trolley_config::TrolleyConfig;
use trolley_msgs::{Pose, now_monotonic_ns};
use trolley_viz::live::{Sink, Tap};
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

/// How often the bus is drained.
const DRAIN_PERIOD: Duration = Duration::from_millis(20);

/// The channels, the pose rate for the health topic, and the limits of what is sent (poses,
/// INS solutions, vehicle states).
struct View {
    channels: Channels,
    pose_rate: RateMeter,
    limits: [throttle::Throttle; 3],
}

impl View {
    fn held_back(&self) -> u64 {
        self.limits.iter().map(|t| t.skipped).sum()
    }
}

impl Sink for View {
    fn pose(&mut self, p: &Pose) {
        self.pose_rate.tick(now_monotonic_ns());
        if self.limits[0].admit(p.header.host_mono_ns) {
            self.channels.pose(p);
        }
    }
    fn gnss(&mut self, g: &trolley_msgs::GnssFix) {
        self.channels.gnss(g);
    }
    fn ins(&mut self, i: &trolley_msgs::InsSolution) {
        if self.limits[1].admit(i.header.host_mono_ns) {
            self.channels.ins(i);
        }
    }
    fn vehicle(&mut self, v: &trolley_msgs::VehicleState) {
        if self.limits[2].admit(v.header.host_mono_ns) {
            self.channels.vehicle(v);
        }
    }
    fn health(&mut self, h: &trolley_msgs::Health) {
        self.channels.health(h);
    }
}

fn main() {
    let args: Args = process::parse_args("trolley-foxglove", std::env::args_os());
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
    cfg.process.apply("foxglove").map_err(usage)?;
    let shutdown = Shutdown::install().context("signal handlers")?;
    let bus = Bus::open("foxglove", &cfg.bus.domain())?;
    let tap = Tap::open(&bus, false, Some(ProcessName::Foxglove))?;
    let mut reporter = HealthReporter::new(&bus, ProcessName::Foxglove)?;

    let ctx = foxglove::Context::new();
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

    let mut view = View {
        channels: Channels::new(&ctx, Mounts::of(&cfg.estimator)),
        pose_rate: RateMeter::default(),
        limits: std::array::from_fn(|_| throttle::Throttle::new(cfg.foxglove.rate_hz)),
    };
    let mut sd = SystemdNotify::from_env();
    sd.ready();
    let mut lost = 0u64;
    // Drained on a 20 ms tick, not woken per sample: a viewer needs no less, and the bus's
    // queues hold more than 20 ms of every topic (woken per sample, the idle server cost
    // 1.7 % of a core at the cart's rates; see docs/foxglove.md).
    wait::run(&[], Some(DRAIN_PERIOD), &shutdown, |_| {
        sd.watchdog();
        lost += tap.drain(&mut view);
        if reporter.due() {
            let now = now_monotonic_ns();
            let _ = reporter.publish(|h| {
                h.set("pose_hz", view.pose_rate.rate_hz(now));
                h.set("clients", clients.connected.load(Ordering::Relaxed) as f64);
                h.set(
                    "connections",
                    clients.connections.load(Ordering::Relaxed) as f64,
                );
                h.set(
                    "subscriptions",
                    clients.subscriptions.load(Ordering::Relaxed) as f64,
                );
                h.set("messages_logged", view.channels.logged as f64);
                h.set("held_back", view.held_back() as f64);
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
