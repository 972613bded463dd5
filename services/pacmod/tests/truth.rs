//! The driver core over each synthetic log (`CandumpSource` → `Core`), published states against
//! the generator's truth (`_truth.csv`): steering-wheel angle within one LSB, speed within one
//! LSB, gear; the 200 ms steering dropout is reported stale; bad frames counted.

use std::path::PathBuf;
use std::time::Duration;
use trolley_ingest::pacmod::Core;
use trolley_msgs::VehicleState;
use trolley_pacmod::source::{CandumpSource, Event, FrameSource};
use trolley_pacmod_proto::vehicle::VehicleConfig;

fn logs() -> PathBuf {
    trolley_testdata::path("pacmod/logs")
}

fn run(stem: &str) -> (Vec<VehicleState>, Core) {
    let dir = logs();
    let mut src = CandumpSource::open(
        dir.join(format!("{stem}.log")),
        false,
        Duration::from_millis(10),
    )
    .unwrap();
    let mut core = Core::new(None, VehicleConfig::default(), 5_000);
    let mut out = Vec::new();
    loop {
        match src.next().unwrap() {
            Event::Frame(rx) => {
                core.on_frame(rx, &mut out);
            }
            Event::Idle => {}
            Event::End => break,
        }
    }
    core.flush(&mut out);
    (out, core)
}

struct Truth {
    t: f64,
    gear: f64,
    speed: f64,
    sw_man: f64,
}

fn truth(stem: &str) -> Vec<Truth> {
    let text = std::fs::read_to_string(logs().join(format!("{stem}_truth.csv"))).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (t, g, s, sw) = (col("t"), col("gear"), col("speed"), col("sw_man"));
    lines
        .map(|l| {
            let c: Vec<f64> = l
                .split(',')
                .map(|x| x.parse().unwrap_or(f64::NAN))
                .collect();
            Truth {
                t: c[t],
                gear: c[g],
                speed: c[s],
                sw_man: c[sw],
            }
        })
        .collect()
}

fn check(stem: &str, protocol: u8) {
    let (states, core) = run(stem);
    let truth = truth(stem);
    // One update per 33 ms burst: about one per truth row.
    assert!(
        (states.len() as f64 - truth.len() as f64).abs() <= 3.0,
        "{stem}: {} updates for {} cycles",
        states.len(),
        truth.len()
    );
    let mut compared = 0;
    for s in &states {
        // Truth rows are stamped in absolute seconds, like the log.
        let t = s.header.sensor_time_ns as f64 * 1e-9;
        // The burst that starts at the truth row's cycle.
        let Some(row) = truth.iter().rev().find(|r| r.t <= t + 1e-6) else {
            continue;
        };
        if t - row.t > 0.030 {
            continue;
        }
        assert_eq!(s.protocol, protocol);
        assert!(
            (s.steering_wheel_manual_rad - row.sw_man).abs() <= 0.0005 + 1e-9,
            "{stem} t={t:.3}: sw {} vs {}",
            s.steering_wheel_manual_rad,
            row.sw_man
        );
        assert!(
            (s.speed_mps - row.speed).abs() <= 0.005 + 1e-9,
            "{stem} t={t:.3}: speed {} vs {}",
            s.speed_mps,
            row.speed
        );
        let gear = match s.gear {
            0 => 0.0,
            1 => 1.0,
            2 => 2.0,
            3 => 3.0,
            _ => -1.0,
        };
        assert_eq!(gear, row.gear, "{stem} t={t:.3}: gear");
        compared += 1;
    }
    assert!(compared > 500, "{stem}: only {compared} states compared");
    let c = core.counters();
    assert_eq!((c.malformed, c.bus_errors), (1, 1), "{stem}: {c:?}");
}

#[test]
fn pacmod3_3_4_1_matches_truth() {
    check("synthetic_gem_pacmod3_dbc3.4.1", 3);
}

#[test]
fn pacmod3_12_3_0_matches_truth_and_reports_the_dropout() {
    check("synthetic_gem_pacmod3_dbc12.3.0", 3);
    let (states, _) = run("synthetic_gem_pacmod3_dbc12.3.0");
    let t0 = 1_700_000_000.0;
    let stale_during_dropout = states.iter().any(|s| {
        let t = s.header.sensor_time_ns as f64 * 1e-9 - t0;
        (12.55..12.75).contains(&t) && s.stale & 1 != 0
    });
    assert!(
        stale_during_dropout,
        "steering must be reported stale during its 200 ms dropout"
    );
    let stale_elsewhere = states.iter().any(|s| {
        let t = s.header.sensor_time_ns as f64 * 1e-9 - t0;
        !(12.5..12.8).contains(&t) && t > 1.0 && s.stale & 1 != 0
    });
    assert!(!stale_elsewhere, "no false staleness");
}

#[test]
fn pacmod3_14_1_0_matches_truth() {
    check("synthetic_gem_pacmod3_dbc14.1.0", 3);
}

#[test]
fn pacmod2_matches_truth() {
    check("synthetic_gem_pacmod2_dbc2.0.1", 2);
    let (_, core) = run("synthetic_gem_pacmod2_dbc2.0.1");
    assert_eq!(core.counters().unknown, 1, "the unknown id 0x5A5");
}
