//! Test helper: publishes `Pose` samples (position east = sample number) at a fixed rate until
//! SIGINT/SIGTERM, in the domain given by TROLLEY_BUS_PREFIX / TROLLEY_BUS_ROOT. Prints
//! `published N` after each sample when `--verbose`.

use clap::Parser;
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
}

fn main() {
    let args = Args::parse();
    let shutdown = Shutdown::install().expect("signals");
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
