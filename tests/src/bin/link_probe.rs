//! Test helper: a consumer of the pose and the estimator's health, as a second computer runs
//! it, in the domain of TROLLEY_BUS_PREFIX / TROLLEY_BUS_ROOT / TROLLEY_BUS_NAMESPACE. Prints
//! one JSON line per message and per freshness change, until SIGINT/SIGTERM:
//!
//! * `{"pose": {…}, "lat_us": X}`: every pose (`lat_us`: now − `header.host_mono_ns`, which
//!   only means something where both clocks are one: processes on one host, or network
//!   namespaces);
//! * `{"health": {…}}`: every estimator health message;
//! * `{"stale_ms": T, "at_ns": N}` when no pose arrived for `--stale-ms`,
//!   `{"resumed_after_ms": T, "at_ns": N}` at the first pose after that (`at_ns`:
//!   CLOCK_MONOTONIC).

use clap::Parser;
use std::time::{Duration, Instant};
use trolley_bus::process::Shutdown;
use trolley_client::{Client, Health, ProcessName, Topic, now_monotonic_ns};

#[derive(Parser)]
struct Args {
    /// A pose gap longer than this is reported as stale, ms.
    #[arg(long, default_value_t = 100)]
    stale_ms: u64,
}

fn main() {
    let args = Args::parse();
    let shutdown = Shutdown::install().expect("signals");
    let client = Client::join("link_probe").expect("join the bus");
    let mut poses = client.pose().expect("pose reader");
    let mut health = client
        .subscribe::<Health>(Topic::Health(ProcessName::Estimator))
        .expect("health reader");
    println!("ready");
    let stale_after = Duration::from_millis(args.stale_ms);
    let mut last_pose: Option<Instant> = None;
    let mut stale = false;
    while !shutdown.requested() {
        let mut next = poses.wait(Duration::from_millis(5)).expect("read poses");
        while let Some(pose) = next {
            let lat_us = now_monotonic_ns().saturating_sub(pose.header.host_mono_ns) as f64 / 1e3;
            if stale && let Some(t) = last_pose {
                let v = serde_json::json!({
                    "resumed_after_ms": t.elapsed().as_millis() as u64,
                    "at_ns": now_monotonic_ns(),
                });
                println!("{v}");
                stale = false;
            }
            last_pose = Some(Instant::now());
            println!("{}", serde_json::json!({"pose": pose, "lat_us": lat_us}));
            next = poses.try_next().expect("read poses");
        }
        while let Some(h) = health.try_next().expect("read health") {
            println!("{}", serde_json::json!({"health": h}));
        }
        if !stale && let Some(t) = last_pose.filter(|t| t.elapsed() > stale_after) {
            let v = serde_json::json!({
                "stale_ms": t.elapsed().as_millis() as u64,
                "at_ns": now_monotonic_ns(),
            });
            println!("{v}");
            stale = true;
        }
    }
}
