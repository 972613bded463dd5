//! `trolley replay --realtime`: the captures of a simulated drive published on the drivers'
//! topics at their recorded pace feed a live `trolley-estimator` as if the drivers were live;
//! its pose ends where the offline replay of the same captures ends.

use std::process::Command;
use std::time::{Duration, Instant};
use trolley_bus::{Bus, BusConfig, Topic};
use trolley_msgs::{Pose, PoseMode};
use trolley_tests::{Proc, workspace_bin};

#[test]
fn realtime_replay_drives_a_live_estimator() {
    let dir = std::env::temp_dir().join(format!("trolley-rt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let d = dir.to_str().unwrap();
    let seconds = 6.0;
    let st = Command::new(workspace_bin("trolley"))
        .args([
            "sim",
            "--fast",
            "--seconds",
            &seconds.to_string(),
            "--out",
            d,
        ])
        .status()
        .unwrap();
    assert!(st.success());
    let cfg = dir.join("estimator.toml");
    std::fs::write(&cfg, trolley::cmd::demo::estimator_toml_for_sim("auto")).unwrap();

    let domain = BusConfig::isolated();
    let bus = Bus::open("rt_consumer", &domain).unwrap();
    let poses = bus.subscriber::<Pose>(Topic::Pose).unwrap();
    let _est = Proc::spawn(
        &workspace_bin("trolley-estimator"),
        &["--config", cfg.to_str().unwrap()],
        &domain,
    );
    let out = dir.join("poses.csv");
    let mut replay = Command::new(workspace_bin("trolley"));
    replay.args(["--config", cfg.to_str().unwrap(), "replay", "--realtime"]);
    replay.args(["--vn300", &format!("{d}/vn300.cap")]);
    replay.args(["--can", &format!("{d}/pacmod.log")]);
    replay.args(["--out", out.to_str().unwrap()]);
    domain.apply_to(&mut replay);
    let started = Instant::now();
    let mut child = replay.spawn().unwrap();
    let (mut fused, mut last) = (0usize, None::<Pose>);
    let status = loop {
        poses
            .drain(|p| {
                if p.mode == PoseMode::Ins as u8 {
                    fused += 1;
                }
                last = Some(*p);
            })
            .unwrap();
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let took = started.elapsed();
    assert!(status.success());
    // Paced, not as fast as possible (a lower bound only: slow machines take longer).
    assert!(
        took > Duration::from_secs_f64(seconds - 1.5),
        "published in {took:?}"
    );
    let live = last.expect("the live estimator published poses");
    let csv = std::fs::read_to_string(&out).unwrap();
    let row: Vec<f64> = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .take(6)
        .map(|v| v.parse().unwrap())
        .collect();
    let d_end = (live.position_enu[0] - row[4]).hypot(live.position_enu[1] - row[5]);
    eprintln!(
        "published in {took:?}; {fused} live poses in mode ins; live end vs offline end {d_end:.3} m"
    );
    assert!(fused > 200, "{fused} fused live poses");
    assert!(d_end < 1.0, "live and offline ends {d_end:.3} m apart");
    let _ = std::fs::remove_dir_all(&dir);
}
