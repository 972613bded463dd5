//! Prints every fused pose as one JSON line (contract: `docs/interfaces.md#6-consumers`).
//!
//!     pose_listener [--count N] [--timeout S] [--stale S]
//!
//! Exit 0 after N poses (default 10), 3 when no pose arrives for S seconds (default 5), 2 on bad
//! usage, 1 when the bus cannot be joined. When the poses stop for `--stale` seconds (default
//! 0.03: three periods of the 100 Hz output) it says so on stderr, and again when they resume.

use std::process::ExitCode;
use std::time::{Duration, Instant};
use trolley_client::{Client, Pose, PoseMode, age};

struct Args {
    count: u64,
    timeout: f64,
    stale: f64,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        count: 10,
        timeout: 5.0,
        stale: 0.03,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--count" => args.count = parse(&flag, &value()?)?,
            "--timeout" => args.timeout = parse(&flag, &value()?)?,
            "--stale" => args.stale = parse(&flag, &value()?)?,
            _ => return Err(format!("unknown argument {flag}")),
        }
    }
    if !(args.timeout > 0.0 && args.stale > 0.0) {
        return Err("--timeout and --stale must be > 0".into());
    }
    Ok(args)
}

fn parse<T: std::str::FromStr>(flag: &str, v: &str) -> Result<T, String> {
    v.parse()
        .map_err(|_| format!("{flag} {v:?}: not a valid number"))
}

/// One JSON line; floats in Rust's shortest round-trip form, so every value is bit-exact.
fn json_line(p: &Pose) -> String {
    let (ve, vn) = (p.velocity_enu[0], p.velocity_enu[1]);
    format!(
        "{{\"seq\": {}, \"t\": {}, \"lat\": {}, \"lon\": {}, \"east\": {}, \"north\": {}, \"yaw\": {}, \"speed\": {}, \"mode\": \"{}\", \"flags\": {}, \"age_s\": {}}}",
        p.header.seq,
        num(p.header.host_real_ns as f64 / 1e9),
        num(p.lat_deg),
        num(p.lon_deg),
        num(p.position_enu[0]),
        num(p.position_enu[1]),
        num(p.ypr[0]),
        num((ve * ve + vn * vn).sqrt()),
        PoseMode::from_u8(p.mode).name(),
        p.flags,
        num(age(&p.header).as_secs_f64()),
    )
}

fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:?}")
    } else {
        "null".into()
    }
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("pose_listener: {e}");
            eprintln!("usage: pose_listener [--count N] [--timeout S] [--stale S]");
            return ExitCode::from(2);
        }
    };
    let client = match Client::join(&format!("pose_listener_rs_{}", std::process::id())) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("pose_listener: {e}");
            return ExitCode::from(1);
        }
    };
    let mut poses = match client.pose() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("pose_listener: {e}");
            return ExitCode::from(1);
        }
    };
    let stale = Duration::from_secs_f64(args.stale);
    let timeout = Duration::from_secs_f64(args.timeout);
    let mut last_pose = Instant::now();
    let mut is_stale = false;
    let mut printed = 0;
    while printed < args.count {
        // Wake at the stale threshold (or the timeout), so that silence is noticed on time.
        let silent = last_pose.elapsed();
        let until = if is_stale { timeout } else { stale };
        let slice = until.saturating_sub(silent).max(Duration::from_micros(100));
        match poses.wait(slice) {
            Ok(Some(p)) => {
                if is_stale {
                    eprintln!(
                        "{{\"event\": \"resumed\", \"seq\": {}, \"silent_s\": {}}}",
                        p.header.seq,
                        num(last_pose.elapsed().as_secs_f64())
                    );
                    is_stale = false;
                }
                last_pose = Instant::now();
                println!("{}", json_line(&p));
                printed += 1;
            }
            Ok(None) => {
                let silent = last_pose.elapsed();
                if silent >= timeout {
                    eprintln!("pose_listener: no pose for {} s", args.timeout);
                    return ExitCode::from(3);
                }
                if !is_stale && silent >= stale {
                    is_stale = true;
                    eprintln!(
                        "{{\"event\": \"stale\", \"silent_s\": {}}}",
                        num(silent.as_secs_f64())
                    );
                    // A SIGKILLed publisher leaves its port behind: clear it so that its
                    // restarted successor is seen at once.
                    client.cleanup_dead_nodes();
                }
            }
            Err(e) => {
                eprintln!("pose_listener: {e}");
                return ExitCode::from(1);
            }
        }
    }
    ExitCode::SUCCESS
}
