//! `trolley-estimator` as a process, fed by this test acting as the drivers (the simulator's
//! sensor models, published on the bus): it publishes poses, keeps publishing and flags the
//! input when a "driver" goes silent, switches mode, and is back in mode `ins` with the first
//! pose that fuses the returned input; killed and restarted (with the 3D filter), the consumer
//! sees the pose age grow, then fresh poses; its status says what it did with each input stream
//! and each kind of update (one hostile IMU sample refused as invalid). Times are the messages'
//! own stamps; wall-clock bounds are gross sanity limits only (the process tests share a loaded
//! machine).

use std::time::{Duration, Instant};
use trolley_bus::{Bus, BusConfig, Topic};
use trolley_msgs::{
    Arrival, EstimatorStatus, ImuSample, InsSolution, Pose, PoseMode, Source, VehicleState,
    Verdict, now_monotonic_ns, now_realtime_ns, pose_flags,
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
    let status = bus.subscriber::<EstimatorStatus>(Topic::Status).unwrap();
    let cfg = config(&dir);
    let est = Proc::spawn(
        &workspace_bin("trolley-estimator"),
        &["--config", cfg.to_str().unwrap()],
        &domain,
    );

    let w = WorldConfig::default();
    let mut world = World::new(w, Scenario::campus_loop());
    let mut sensors = Sensors::new(SensorConfig::harsh(), w, 5);
    let start = Instant::now();
    let mut last_pose: Option<Pose> = None;
    let (mut ins_gap_flagged, mut mode_during_gap) = (false, None);
    // The first INS sample after the silence (host stamp, ns), and the first pose that has
    // fused it: (its mode, INS timeout flag, ns from the sample to the pose).
    let mut returned_ins: Option<u64> = None;
    let mut first_fused: Option<(u8, bool, u64)> = None;
    let mut max_pose_gap_ns = 0u64;
    let mut last_pose_ns = None::<u64>;
    let mut last_ins: Option<InsSolution> = None;
    for k in 0..1400u64 {
        let t = k as f64 * TICK_S;
        // INS "driver" silent from 6 s to 8 s.
        let ins_silent = (6.0..8.0).contains(&t);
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
                    if k == 300 {
                        // One hostile sample: refused, counted, and the last verdict for a
                        // moment.
                        m.accel[0] = f64::NAN;
                        imu.publish(&m).unwrap();
                    }
                }
                Event::Ins(mut m) if !ins_silent => {
                    stamp(&mut m.header);
                    ins.publish(&m).unwrap();
                    if t >= 8.0 && returned_ins.is_none() {
                        returned_ins = Some(m.header.host_mono_ns);
                    }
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
                let stamp = p.header.host_mono_ns;
                if let Some(prev) = last_pose_ns
                    && t > 3.0
                {
                    max_pose_gap_ns = max_pose_gap_ns.max(stamp.saturating_sub(prev));
                }
                last_pose_ns = Some(stamp);
                if ins_silent && t > 6.7 && p.flags & pose_flags::INS_TIMEOUT != 0 {
                    ins_gap_flagged = true;
                    mode_during_gap = Some(p.mode);
                }
                if let Some(back) = returned_ins
                    && first_fused.is_none()
                    && p.input_host_mono_ns[trolley_msgs::pose_inputs::INS] >= back
                {
                    let timed_out = p.flags & pose_flags::INS_TIMEOUT != 0;
                    first_fused = Some((p.mode, timed_out, stamp.saturating_sub(back)));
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
    let (mode, timed_out, after_ns) = first_fused.expect("a pose fused the returned INS");
    eprintln!(
        "the first pose with the returned INS came {:.1} ms after it; longest pose gap {:.1} ms",
        after_ns as f64 * 1e-6,
        max_pose_gap_ns as f64 * 1e-6
    );
    assert_eq!(
        (mode, timed_out),
        (PoseMode::Ins as u8, false),
        "back in mode ins, unflagged, with the first pose that fused the returned INS"
    );
    // Gross sanity limits (measured: a few ms and ≈ 10–25 ms).
    assert!(
        after_ns < 1_000_000_000,
        "fused {after_ns} ns after its return"
    );
    assert!(
        max_pose_gap_ns < 1_000_000_000,
        "the pose kept flowing: gap {max_pose_gap_ns} ns"
    );

    // The status of the last second: every stream counted, the hostile IMU sample among the
    // invalid, the INS positions fused with their innovation and test ratio, the calibration
    // states with their σ.
    let mut last_status = None;
    status.drain(|s| last_status = Some(*s)).unwrap();
    let st = last_status.expect("a status once a second");
    eprintln!("{}", serde_json::to_string(&st).unwrap());
    assert_eq!(
        st.input(Source::Imu).invalid,
        1,
        "the one hostile IMU sample"
    );
    assert_eq!(
        Arrival::from_code(st.input(Source::Imu).last_arrival),
        Some(Arrival::Accepted)
    );
    assert!(st.input(Source::Ins).received > 300 && st.input(Source::Vehicle).received > 300);
    let ins_pos = st.aid("ins").expect("the INS position's record");
    assert!(ins_pos.applied > 100, "{ins_pos:?}");
    assert_eq!(ins_pos.dim, 2);
    assert!(Verdict::from_code(ins_pos.last_verdict).is_some());
    assert!(ins_pos.innovation_variance[0] > 0.0 && ins_pos.test_ratio.is_finite());
    let scale = st.calibration().find(|(n, _)| *n == "wheel_scale");
    assert!(
        scale.is_some_and(|(_, c)| (c.value - 1.0).abs() < 0.2 && c.sigma > 0.0),
        "{scale:?}"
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

/// `--record` onto a full disk (/dev/full): the record stops, the estimator does not — poses
/// keep coming, the health says the record failed and how much it lost, SIGTERM ends it cleanly.
#[test]
fn a_full_disk_under_the_record_costs_the_record_not_the_estimator() {
    use trolley_msgs::Health;
    let dir = std::env::temp_dir().join(format!("trolley-est-full-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let domain = BusConfig::isolated();
    let bus = Bus::open("test_drivers_full", &domain).unwrap();
    let mut imu = bus.publisher::<ImuSample>(Topic::Imu).unwrap();
    let mut ins = bus.publisher::<InsSolution>(Topic::Ins).unwrap();
    let mut veh = bus.publisher::<VehicleState>(Topic::Vehicle).unwrap();
    let poses = bus.subscriber::<Pose>(Topic::Pose).unwrap();
    let health = bus
        .subscriber::<Health>(Topic::Health(trolley_bus::ProcessName::Estimator))
        .unwrap();
    let cfg = config(&dir);
    let mut est = Proc::spawn(
        &workspace_bin("trolley-estimator"),
        &["--config", cfg.to_str().unwrap(), "--record", "/dev/full"],
        &domain,
    );
    let w = WorldConfig::default();
    let mut world = World::new(w, Scenario::campus_loop());
    let mut sensors = Sensors::new(SensorConfig::realistic(), w, 7);
    let (mut failed, mut poses_after) = (None::<Health>, 0u64);
    let start = Instant::now();
    for k in 0..1000u64 {
        let due = start + Duration::from_secs_f64(k as f64 * TICK_S);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        world.step(TICK_S);
        for ev in sensors.step(&world.truth()) {
            let stamp = |h: &mut trolley_msgs::Header| {
                h.host_mono_ns = now_monotonic_ns();
                h.host_real_ns = now_realtime_ns();
            };
            match ev {
                Event::Imu(mut m) => {
                    stamp(&mut m.header);
                    imu.publish(&m).unwrap();
                }
                Event::Ins(mut m) => {
                    stamp(&mut m.header);
                    ins.publish(&m).unwrap();
                }
                Event::Pacmod(p) => {
                    let mut v = p.vehicle_state(21.5);
                    stamp(&mut v.header);
                    veh.publish(&v).unwrap();
                }
                _ => {}
            }
        }
        health
            .drain(|h| {
                if h.get("record_lost_events").unwrap_or(0.0) > 0.0 {
                    failed.get_or_insert(*h);
                }
            })
            .unwrap();
        let n = poses.drain(|_| {}).unwrap().samples;
        if failed.is_some() {
            poses_after += n as u64;
        }
        if poses_after > 200 {
            break;
        }
    }
    let h = failed.expect("the health never said the record failed");
    assert!(
        h.last_error_text().contains("--record /dev/full"),
        "{}",
        h.last_error_text()
    );
    assert!(poses_after > 200, "poses after the failure: {poses_after}");
    est.signal(libc::SIGTERM);
    assert!(est.wait_exit(PATIENCE).expect("exits on SIGTERM").success());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Two publishers on the IMU topic (a second driver, or a replay onto a live domain): the
/// status counts them per input stream and the health names it.
#[test]
fn a_second_publisher_on_an_input_is_reported() {
    use trolley_msgs::Health;
    let dir = std::env::temp_dir().join(format!("trolley-est-dup-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let domain = BusConfig::isolated();
    let (bus_a, bus_b) = (
        Bus::open("test_driver_a", &domain).unwrap(),
        Bus::open("test_driver_b", &domain).unwrap(),
    );
    let mut a = bus_a.publisher::<ImuSample>(Topic::Imu).unwrap();
    let mut b = bus_b.publisher::<ImuSample>(Topic::Imu).unwrap();
    let status = bus_a.subscriber::<EstimatorStatus>(Topic::Status).unwrap();
    let health = bus_a
        .subscriber::<Health>(Topic::Health(trolley_bus::ProcessName::Estimator))
        .unwrap();
    let cfg = config(&dir);
    let mut est = Proc::spawn(
        &workspace_bin("trolley-estimator"),
        &["--config", cfg.to_str().unwrap()],
        &domain,
    );
    let (mut counted, mut named) = (None, false);
    let end = Instant::now() + PATIENCE;
    while (counted.is_none() || !named) && Instant::now() < end {
        for p in [&mut a, &mut b] {
            p.publish_with(|m| {
                m.header.host_mono_ns = now_monotonic_ns();
                m.header.valid = trolley_msgs::imu_valid::GYRO | trolley_msgs::imu_valid::ACCEL;
                m.accel = [0.0, 0.0, 9.81];
            })
            .unwrap();
        }
        status
            .drain(|s| {
                let n = s.input(Source::Imu).publishers;
                if n > 0 {
                    counted = Some(n);
                }
            })
            .unwrap();
        health
            .drain(|h| {
                named |= h
                    .last_error_text()
                    .contains("2 publishers on the Imu input")
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(counted, Some(2), "the status's IMU publishers");
    assert!(named, "the health's error text names it");
    est.signal(libc::SIGTERM);
    assert!(est.wait_exit(PATIENCE).expect("exits on SIGTERM").success());
    let _ = std::fs::remove_dir_all(&dir);
}
