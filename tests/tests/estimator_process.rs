//! `trolley-estimator` as a process, fed by this test acting as the drivers (the simulator's
//! sensor models, published on the bus): it publishes poses, keeps publishing and flags the
//! input when a "driver" goes silent, switches mode, and resumes fusing within 200 ms of the
//! input's return; killed and restarted (with the 3D filter), the consumer sees the pose age
//! grow, then fresh poses.

use std::time::{Duration, Instant};
use trolley_bus::{Bus, BusConfig, Topic};
use trolley_msgs::{
    ImuSample, InsSolution, Pose, PoseMode, VehicleState, now_monotonic_ns, now_realtime_ns,
    pose_flags,
};
use trolley_sim::sensors::{Event, SensorConfig, Sensors, TICK_S};
use trolley_sim::{Scenario, World, WorldConfig};
use trolley_tests::{PATIENCE, Proc, workspace_bin};

fn config(dir: &std::path::Path) -> std::path::PathBuf {
    let p = dir.join("estimator.toml");
    std::fs::write(&p, trolley::cmd::demo::estimator_toml_for_sim("auto")).unwrap();
    p
}

#[test]
fn silent_input_is_flagged_and_fusion_resumes_quickly() {
    let dir = std::env::temp_dir().join(format!("trolley-est-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let domain = BusConfig::isolated();
    let bus = Bus::open("test_drivers", &domain).unwrap();
    let mut imu = bus.publisher::<ImuSample>(Topic::Imu).unwrap();
    let mut ins = bus.publisher::<InsSolution>(Topic::Ins).unwrap();
    let mut veh = bus.publisher::<VehicleState>(Topic::Vehicle).unwrap();
    let poses = bus.subscriber::<Pose>(Topic::Pose).unwrap();
    let cfg = config(&dir);
    let est = Proc::spawn(
        &workspace_bin("trolley-estimator"),
        &["--config", cfg.to_str().unwrap()],
        &domain,
    );

    let w = WorldConfig::default();
    let mut world = World::new(w, Scenario::campus_loop());
    let mut sensors = Sensors::new(SensorConfig::default(), w, 5);
    let start = Instant::now();
    let mut last_pose: Option<Pose> = None;
    let (mut ins_gap_flagged, mut mode_during_gap, mut resumed_after) = (false, None, None);
    let mut gap_end = None;
    let mut max_pose_gap = Duration::ZERO;
    let mut last_pose_at = None::<Instant>;
    let mut last_ins: Option<InsSolution> = None;
    for k in 0..1400u64 {
        let t = k as f64 * TICK_S;
        // INS "driver" silent from 6 s to 8 s.
        let ins_silent = (6.0..8.0).contains(&t);
        if t >= 8.0 && gap_end.is_none() {
            gap_end = Some(Instant::now());
        }
        let due = start + Duration::from_secs_f64(t);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        world.step(TICK_S);
        let truth = world.truth();
        let stamp = |h: &mut trolley_msgs::Header| {
            h.host_mono_ns = now_monotonic_ns();
            h.host_real_ns = now_realtime_ns();
        };
        for ev in sensors.step(&truth) {
            match ev {
                Event::Imu(mut m) => {
                    stamp(&mut m.header);
                    imu.publish(&m).unwrap();
                }
                Event::Ins(mut m) if !ins_silent => {
                    stamp(&mut m.header);
                    ins.publish(&m).unwrap();
                    last_ins = Some(m);
                }
                Event::Pacmod(p) => {
                    let mut v = p.vehicle_state(21.5);
                    stamp(&mut v.header);
                    veh.publish(&v).unwrap();
                }
                _ => {}
            }
        }
        poses
            .drain(|p| {
                let now = Instant::now();
                if let Some(prev) = last_pose_at
                    && t > 3.0
                {
                    max_pose_gap = max_pose_gap.max(now - prev);
                }
                last_pose_at = Some(now);
                if ins_silent && t > 6.7 && p.flags & pose_flags::INS_TIMEOUT != 0 {
                    ins_gap_flagged = true;
                    mode_during_gap = Some(p.mode);
                }
                if let Some(end) = gap_end
                    && resumed_after.is_none()
                    && p.mode == PoseMode::Ins as u8
                    && p.flags & pose_flags::INS_TIMEOUT == 0
                {
                    resumed_after = Some(now - end);
                }
                last_pose = Some(*p);
            })
            .unwrap();
    }
    let p = last_pose.expect("poses");
    assert!(p.position_enu.iter().all(|x| x.is_finite()));
    assert!(ins_gap_flagged, "the silent INS is flagged");
    assert_eq!(
        mode_during_gap,
        Some(PoseMode::DeadReckoning as u8),
        "no GNSS in this test: dead reckoning while the INS is away"
    );
    let resumed = resumed_after.expect("back to ins mode");
    eprintln!(
        "fusion resumed {resumed:?} after the INS returned; longest pose gap {max_pose_gap:?}"
    );
    assert!(
        resumed < Duration::from_millis(200),
        "resumed after {resumed:?}"
    );
    assert!(
        max_pose_gap < Duration::from_millis(200),
        "the pose kept flowing: gap {max_pose_gap:?}"
    );

    // SIGKILL the estimator: no fresh poses; restart: fresh poses again without anything else.
    est.signal(libc::SIGKILL);
    drop(est);
    std::thread::sleep(Duration::from_millis(300));
    let _ = poses.drain(|_| {});
    assert!(
        poses.latest().unwrap().is_none(),
        "nothing while the estimator is dead"
    );
    // The restart runs the 3D filter (`--dimensions 3`): the live process with it.
    let _est2 = Proc::spawn(
        &workspace_bin("trolley-estimator"),
        &["--config", cfg.to_str().unwrap(), "--dimensions", "3"],
        &domain,
    );
    let end = Instant::now() + PATIENCE;
    let mut got = None;
    while got.is_none() && Instant::now() < end {
        // The drivers keep publishing: the last INS solution again, freshly stamped.
        let mut m = last_ins.expect("an INS solution was published");
        m.header.host_mono_ns = now_monotonic_ns();
        m.header.host_real_ns = now_realtime_ns();
        ins.publish(&m).unwrap();
        std::thread::sleep(Duration::from_millis(10));
        got = poses.latest().unwrap();
    }
    let got = got.expect("the restarted estimator publishes to the same subscriber");
    assert!(
        got.flags & pose_flags::THREE_D != 0,
        "3D filter after the restart"
    );
    assert!(
        got.position_enu
            .iter()
            .chain(&got.ypr)
            .all(|x| x.is_finite())
    );
    let _ = std::fs::remove_dir_all(&dir);
}
