//! Test helper: publishes `Pose` samples (position east = sample number) at a fixed rate until
//! SIGINT/SIGTERM, in the domain given by TROLLEY_BUS_PREFIX / TROLLEY_BUS_ROOT. Prints
//! `published N` after each sample when `--verbose`. With `--foreign-layout` it publishes a
//! different `Pose` layout (`trolley::Pose/v2`, another size) on the same service name, as a
//! host running another trolley version would.

use clap::Parser;
use iceoryx2::prelude::ZeroCopySend;
use std::time::{Duration, Instant};
use trolley_bus::process::Shutdown;
use trolley_bus::{Bus, BusConfig, Topic};
use trolley_msgs::{Header, Pose};

#[derive(Parser)]
struct Args {
    /// Samples per second.
    #[arg(long, default_value_t = 100.0)]
    rate: f64,
    /// Stop publishing after this many samples (keep running, serving history).
    #[arg(long)]
    count: Option<u64>,
    /// Print a line per sample.
    #[arg(long)]
    verbose: bool,
    /// Publish `trolley::Pose/v2`, a layout this trolley does not know, instead.
    #[arg(long)]
    foreign_layout: bool,
}

/// A pose of another layout version: same service name, another type name and size.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("trolley::Pose/v2")]
struct PoseV2 {
    header: Header,
    position_enu: [f64; 3],
    covariance: [f64; 36],
}

/// Publishes [`PoseV2`] at `rate` until shutdown, straight on iceoryx2 (our bus refuses the
/// type by design).
fn publish_foreign(rate: f64, shutdown: &Shutdown) {
    use iceoryx2::prelude::{NodeBuilder, ServiceName, SignalHandlingMode, ipc};
    let config = BusConfig::from_env().iceoryx2().expect("domain");
    let node = NodeBuilder::new()
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .expect("node");
    let name = ServiceName::new(&BusConfig::from_env().service_name(Topic::Pose)).unwrap();
    let s = Topic::Pose.settings();
    let service = node
        .service_builder(&name)
        .publish_subscribe::<PoseV2>()
        .history_size(s.history)
        .subscriber_max_buffer_size(s.buffer)
        .max_subscribers(s.max_subscribers)
        .max_publishers(s.max_publishers)
        .open_or_create()
        .expect("service");
    let publisher = service.publisher_builder().create().expect("publisher");
    println!("ready");
    let mut n = 0u64;
    while !shutdown.requested() {
        let pose = PoseV2 {
            header: Header::stamped_now(0),
            position_enu: [n as f64, 0.0, 0.0],
            covariance: [1.0; 36],
        };
        publisher.send_copy(pose).expect("send");
        n += 1;
        std::thread::sleep(Duration::from_secs_f64(1.0 / rate));
    }
}

fn main() {
    let args = Args::parse();
    let shutdown = Shutdown::install().expect("signals");
    if args.foreign_layout {
        return publish_foreign(args.rate, &shutdown);
    }
    let bus = Bus::open("test_publisher", &BusConfig::from_env()).expect("bus");
    let mut publisher = bus.publisher::<Pose>(Topic::Pose).expect("publisher");
    println!("ready");
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let mut next = Instant::now();
    let mut n = 0u64;
    while !shutdown.requested() {
        if args.count.is_none_or(|c| n < c) {
            publisher
                .publish_with(|p| {
                    p.header = Header::stamped_now(0);
                    p.position_enu = [n as f64, 0.0, 0.0];
                    p.mode = 1;
                })
                .expect("publish");
            n += 1;
            if args.verbose {
                println!("published {n}");
            }
        } else {
            publisher.update_connections();
        }
        next += period;
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        } else {
            next = Instant::now();
        }
    }
}
