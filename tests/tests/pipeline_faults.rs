//! Fault injection on the whole live pipeline (simulator on a pty and a unix CAN socket,
//! `trolley-vn300`, `trolley-pacmod`, `trolley-estimator`, this test as the consumer):
//!
//! * each driver SIGKILLed at a random moment and restarted, `TROLLEY_FAULT_CYCLES` times
//!   each (default 50): the estimator never stops publishing, flags the missing input while the
//!   driver is dead, and resumes fusing soon after the driver publishes again;
//! * a driver SIGSTOPped: treated as gone; SIGCONT: back;
//! * the estimator SIGKILLed: the pose ages, fresh poses after the restart;
//! * the iceoryx2 resources of the domain are back to their count before the faults.
//!
//! Times are reported, not asserted against wall-clock targets, except for generous bounds
//! that only a real defect exceeds (machines are shared and noisy) and the pose-gap bound of
//! two output periods (20 ms), which is the estimator's own contract (#17).
//!
//! `TROLLEY_FAULT_CYCLES=N` kills per driver; `TROLLEY_FAULT_SCHED=fifo` runs the estimator at
//! SCHED_FIFO 40 (and this consumer at 30) and `TROLLEY_FAULT_LOAD=N` adds N busy threads
//! during the faults, to report the same figures under those conditions (`docs/faults.md`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use trolley_bus::realtime::{Policy, Realtime};
use trolley_bus::{Bus, BusConfig, Topic};
use trolley_msgs::{ImuSample, Pose, VehicleState, now_monotonic_ns, pose_flags};
use trolley_tests::{PATIENCE, Proc, Rng, fifo_permitted, workspace_bin};

/// What the consumer saw: each pose's arrival, publication stamp and flags.
#[derive(Default)]
struct Seen {
    poses: Vec<(Instant, u64, u32)>,
    seqs: Vec<u64>,
    /// First IMU sample and first vehicle state after each mark (driver back on the bus).
    first_imu_after: Vec<Option<Instant>>,
    first_vehicle_after: Vec<Option<Instant>>,
}

struct Pipeline {
    dir: PathBuf,
    domain: BusConfig,
    link: PathBuf,
    sock: PathBuf,
    cfg: PathBuf,
}

impl Pipeline {
    fn vn300(&self) -> Proc {
        Proc::spawn(
            &workspace_bin("trolley-vn300"),
            &["--port", self.link.to_str().unwrap(), "--configure"],
            &self.domain,
        )
    }
    fn pacmod(&self) -> Proc {
        let can = format!("unix:{}", self.sock.display());
        Proc::spawn(
            &workspace_bin("trolley-pacmod"),
            &["--can", &can],
            &self.domain,
        )
    }
    fn estimator(&self) -> Proc {
        Proc::spawn(
            &workspace_bin("trolley-estimator"),
            &["--config", self.cfg.to_str().unwrap()],
            &self.domain,
        )
    }
}

fn wait_until(what: &str, mut f: impl FnMut() -> bool) {
    let end = Instant::now() + PATIENCE;
    while !f() {
        assert!(Instant::now() < end, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(((v.len().max(1) - 1) as f64 * q).round() as usize)
        .copied()
        .unwrap_or(f64::NAN)
}

#[test]
fn drivers_killed_hung_and_restarted_the_pose_keeps_flowing() {
    let cycles: usize = std::env::var("TROLLEY_FAULT_CYCLES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(50);
    let dir = std::env::temp_dir().join(format!("trolley-faults-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("estimator.toml");
    let mut toml = trolley::cmd::demo::estimator_toml_for_sim("auto")
        + "\n[estimator.timing]\ninput_timeout_s = 0.2\n";
    // Default scheduling unless TROLLEY_FAULT_SCHED=fifo (the estimator at SCHED_FIFO 40, as
    // on a busy vehicle computer: docs/deploy.md#real-time, and this test's consumer thread at
    // SCHED_FIFO 30); TROLLEY_FAULT_LOAD=N adds N busy threads during the faults. Both only to
    // report the same figures under those conditions.
    let fifo = std::env::var("TROLLEY_FAULT_SCHED").is_ok_and(|v| v == "fifo");
    if fifo {
        assert!(
            fifo_permitted(),
            "TROLLEY_FAULT_SCHED=fifo: SCHED_FIFO is not permitted here"
        );
        toml += "[process.estimator]\nscheduling = \"fifo\"\npriority = 40\n";
    }
    let load: usize = std::env::var("TROLLEY_FAULT_LOAD")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let scheduling = format!("{}, load {load}", if fifo { "fifo 40" } else { "other" });
    std::fs::write(&cfg, toml).unwrap();
    let p = Pipeline {
        domain: BusConfig::isolated(),
        link: dir.join("vn300"),
        sock: dir.join("can.sock"),
        cfg,
        dir,
    };
    let mut est = p.estimator();
    let mut pacmod = p.pacmod();
    wait_until("the PacMOD socket", || p.sock.exists());
    let sim = Proc::spawn(
        &workspace_bin("trolley"),
        &[
            "sim",
            "--vn300",
            p.link.to_str().unwrap(),
            "--can",
            p.sock.to_str().unwrap(),
            "--seconds",
            "3600",
            "--out",
            p.dir.to_str().unwrap(),
        ],
        &p.domain,
    );
    wait_until("the simulator's pty", || p.link.exists());
    let mut vn300 = p.vn300();

    // The consumer: every pose, and the drivers' first samples after each restart mark.
    let seen = Arc::new(Mutex::new(Seen::default()));
    let stop = Arc::new(AtomicBool::new(false));
    let consumer = {
        let (seen, stop, domain) = (seen.clone(), stop.clone(), p.domain.clone());
        std::thread::spawn(move || {
            if fifo {
                // The consumer as a controller would run beside a FIFO estimator: under load a
                // time-shared reader falls behind its 16-pose queue and its losses would read
                // as publication gaps.
                let consumer = Realtime {
                    scheduling: Policy::Fifo,
                    priority: 30,
                    ..Realtime::default()
                };
                consumer
                    .apply("fault_consumer")
                    .expect("the consumer at SCHED_FIFO 30");
            }
            let bus = Bus::open("fault_consumer", &domain).unwrap();
            let poses = bus.subscriber::<Pose>(Topic::Pose).unwrap();
            let imu = bus.subscriber::<ImuSample>(Topic::Imu).unwrap();
            let veh = bus.subscriber::<VehicleState>(Topic::Vehicle).unwrap();
            while !stop.load(Ordering::Relaxed) {
                let now = Instant::now();
                let mut s = seen.lock().unwrap();
                let _ = poses.drain(|x| {
                    s.poses.push((now, x.header.host_mono_ns, x.flags));
                    s.seqs.push(x.header.seq);
                });
                let got_imu = imu.drain(|_| {}).map(|d| d.samples).unwrap_or(0) > 0;
                let got_veh = veh.drain(|_| {}).map(|d| d.samples).unwrap_or(0) > 0;
                if got_imu && let Some(slot @ None) = s.first_imu_after.last_mut() {
                    *slot = Some(now);
                }
                if got_veh && let Some(slot @ None) = s.first_vehicle_after.last_mut() {
                    *slot = Some(now);
                }
                drop(s);
                std::thread::sleep(Duration::from_millis(1));
            }
        })
    };
    let poses_since = |t: Instant| -> Vec<(Instant, u64, u32)> {
        let s = seen.lock().unwrap();
        s.poses.iter().filter(|x| x.0 >= t).copied().collect()
    };
    let fused_clean =
        |x: &(Instant, u64, u32), mask: u32| x.2 & (mask | pose_flags::INITIALIZING) == 0;
    let vn_mask = pose_flags::IMU_TIMEOUT | pose_flags::INS_TIMEOUT;
    let veh_mask = pose_flags::VEHICLE_TIMEOUT;
    let started = Instant::now();
    wait_until("fused poses from the whole pipeline", || {
        poses_since(started)
            .iter()
            .any(|x| fused_clean(x, vn_mask | veh_mask))
    });
    std::thread::sleep(Duration::from_millis(500));
    let resources_before = p.domain.resource_files().len();

    let hog_stop = Arc::new(AtomicBool::new(false));
    let hogs = trolley::cmd::bench::cpu_hogs(load, &hog_stop);
    let mut rng = Rng(std::process::id() as u64 ^ 0x5eed);
    let (mut flagged, mut resume_ms, mut restart_ms) = (0usize, Vec::new(), Vec::new());
    let faults_from = Instant::now();
    // What happened when, to place each publication gap.
    let mut events: Vec<(Instant, &str)> = Vec::new();
    for cycle in 0..2 * cycles {
        let is_vn = cycle % 2 == 0;
        std::thread::sleep(Duration::from_secs_f64(rng.uniform(0.15, 0.5)));
        let killed_at = Instant::now();
        events.push((
            killed_at,
            if is_vn {
                "vn300 killed"
            } else {
                "pacmod killed"
            },
        ));
        if is_vn {
            vn300.signal(libc::SIGKILL);
            let _ = vn300.wait_exit(PATIENCE);
        } else {
            pacmod.signal(libc::SIGKILL);
            let _ = pacmod.wait_exit(PATIENCE);
        }
        std::thread::sleep(Duration::from_secs_f64(rng.uniform(0.3, 0.5)));
        {
            let mut s = seen.lock().unwrap();
            s.first_imu_after.push(None);
            s.first_vehicle_after.push(None);
        }
        // The flag rises `input_timeout_s` (0.5 s) after the driver's last input and reaches
        // this process a pose later: on a loaded machine that can be after the random dead
        // time, so the driver stays dead until the flag is seen (at most 2 s).
        let mask = if is_vn { vn_mask } else { veh_mask };
        let flag_deadline = killed_at + Duration::from_secs(2);
        while Instant::now() < flag_deadline {
            if poses_since(killed_at).iter().any(|x| x.2 & mask != 0) {
                flagged += 1;
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let spawned = Instant::now();
        events.push((
            spawned,
            if is_vn {
                "vn300 spawned"
            } else {
                "pacmod spawned"
            },
        ));
        if is_vn {
            vn300 = p.vn300();
        } else {
            pacmod = p.pacmod();
        }
        // Back on the bus, then fused again.
        let back = {
            let end = Instant::now() + PATIENCE;
            loop {
                let s = seen.lock().unwrap();
                let first = if is_vn {
                    s.first_imu_after.last().copied().flatten()
                } else {
                    s.first_vehicle_after.last().copied().flatten()
                };
                drop(s);
                if let Some(t) = first {
                    break t;
                }
                assert!(
                    Instant::now() < end,
                    "cycle {cycle}: the driver never published"
                );
                std::thread::sleep(Duration::from_millis(2));
            }
        };
        let fused_at = {
            let end = Instant::now() + PATIENCE;
            loop {
                if let Some(x) = poses_since(back).iter().find(|x| x.2 & mask == 0) {
                    break x.0;
                }
                assert!(Instant::now() < end, "cycle {cycle}: fusion never resumed");
                std::thread::sleep(Duration::from_millis(2));
            }
        };
        events.push((back, "driver back"));
        resume_ms.push((fused_at - back).as_secs_f64() * 1e3);
        restart_ms.push((back - spawned).as_secs_f64() * 1e3);
    }
    let faults_took = faults_from.elapsed();
    hog_stop.store(true, Ordering::Relaxed);
    for h in hogs {
        h.join().unwrap();
    }

    // Publication gaps over the whole fault phase (the estimator's own stamps).
    let stamps: Vec<u64> = poses_since(faults_from).iter().map(|x| x.1).collect();
    let mut gaps: Vec<f64> = stamps
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]) as f64 * 1e-6)
        .collect();
    let poses_in_faults = stamps.len();
    let max_gap = gaps.iter().copied().fold(0.0, f64::max);
    let p999_gap = percentile(&mut gaps, 0.999);
    let over_two_periods = gaps.iter().filter(|g| **g > 20.0).count();
    // Each long gap, placed after the last fault event before the pose that ended it.
    let fault_poses = poses_since(faults_from);
    // Poses the estimator sent that this consumer missed (its seqs jump): none, or the gaps
    // above would be the consumer's, not the estimator's.
    let missed: u64 = {
        let s = seen.lock().unwrap();
        s.seqs
            .windows(2)
            .map(|w| w[1].saturating_sub(w[0] + 1))
            .sum()
    };
    for w in fault_poses.windows(2) {
        let gap_ms = w[1].1.saturating_sub(w[0].1) as f64 * 1e-6;
        if gap_ms > 20.0 {
            let last = events.iter().rev().find(|e| e.0 <= w[1].0);
            let place = last.map_or("before any fault".to_string(), |(t, what)| {
                format!("{:.0} ms after {what}", (w[1].0 - *t).as_secs_f64() * 1e3)
            });
            eprintln!("publication gap {gap_ms:.1} ms, ending {place}");
        }
    }

    // SIGSTOP the VN-300 driver: gone; SIGCONT: back.
    let stopped_at = Instant::now();
    vn300.signal(libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(600));
    let hung_flagged = poses_since(stopped_at).iter().any(|x| x.2 & vn_mask != 0);
    let cont_at = Instant::now();
    vn300.signal(libc::SIGCONT);
    wait_until("fusion after SIGCONT", || {
        poses_since(cont_at + Duration::from_millis(50))
            .iter()
            .any(|x| fused_clean(x, vn_mask))
    });
    let hang_resume = cont_at.elapsed();

    // SIGKILL the estimator: no fresh poses (the pose ages); restart: fresh poses.
    est.signal(libc::SIGKILL);
    let _ = est.wait_exit(PATIENCE);
    let killed = Instant::now();
    std::thread::sleep(Duration::from_millis(400));
    let during = poses_since(killed + Duration::from_millis(50)).len();
    let age_ms = (now_monotonic_ns() - seen.lock().unwrap().poses.last().map(|x| x.1).unwrap_or(0))
        as f64
        * 1e-6;
    let _est2 = p.estimator();
    let restarted = Instant::now();
    wait_until("a pose from the restarted estimator", || {
        !poses_since(restarted).is_empty()
    });
    let est_first = restarted.elapsed();
    wait_until("fused poses from the restarted estimator", || {
        poses_since(restarted)
            .iter()
            .any(|x| fused_clean(x, vn_mask | veh_mask))
    });
    let est_back = restarted.elapsed();
    // Dead nodes are removed by the restarted estimator's janitor, once a second.
    let end = Instant::now() + Duration::from_secs(3);
    let resources_after = loop {
        let n = p.domain.resource_files().len();
        if n <= resources_before || Instant::now() > end {
            break n;
        }
        std::thread::sleep(Duration::from_millis(100));
    };

    stop.store(true, Ordering::Relaxed);
    consumer.join().unwrap();
    drop((vn300, pacmod, sim));
    let r50 = percentile(&mut resume_ms.clone(), 0.5);
    let rmax = resume_ms.iter().copied().fold(0.0, f64::max);
    let s50 = percentile(&mut restart_ms.clone(), 0.5);
    eprintln!(
        "{} SIGKILL/restart cycles ({cycles} per driver) in {:.1} s, estimator at {scheduling}: missing input flagged in {flagged}; \
         driver back on the bus p50 {s50:.0} ms after spawn; fusion resumed after the driver's \
         first sample p50 {r50:.1} ms, max {rmax:.1} ms; {poses_in_faults} poses, publication gap \
         p99.9 {p999_gap:.1} ms, max {max_gap:.1} ms, {over_two_periods} gaps > 20 ms, {missed} missed; \
         SIGSTOP flagged {hung_flagged}, fused again {hang_resume:?} after SIGCONT; estimator \
         killed: {during} poses, pose age {age_ms:.0} ms, first pose {est_first:?} and fused poses {est_back:?} after the restart; \
         iceoryx2 files {resources_before} → {resources_after}",
        2 * cycles,
        faults_took.as_secs_f64()
    );
    assert_eq!(flagged, 2 * cycles, "every dead driver is flagged");
    assert!(rmax < 200.0, "fusion resumed after {rmax:.1} ms");
    // The poses keep coming while a driver is dead or restarting: never two output periods
    // without one (#17). The long gaps once seen here were this consumer's: it removed dead
    // nodes on its reading thread, which takes up to a few hundred ms, while its 16-sample
    // queue overflowed. Dead nodes are the estimator's janitor's job, on its own thread.
    assert_eq!(missed, 0, "the consumer missed poses the estimator sent");
    // Two periods (20 ms) is the bound (#17). The gaps above it once seen here (CI: 29 ms, 25 ms
    // after a driver was spawned) came with CPU bursts of dead-node cleanup while the loop's
    // tick was due: iceoryx2 cleaned a SIGKILLed predecessor inline when the restarted driver
    // created its node and opened its services (0.1–0.2 s of CPU in a debug build), and the
    // estimator's janitor competed with its loop. Both are gone (the bus config turns inline
    // cleanup off; the janitor runs in the background).
    assert!(
        max_gap <= 20.0,
        "publication gap of {max_gap:.1} ms ({over_two_periods} above 20 ms), estimator at {scheduling}"
    );
    // A restarted estimator publishes within 100 ms of its start (#17): process start, six
    // services opened, the first inputs; its dead predecessor is no longer cleaned on the way.
    assert!(
        est_first <= Duration::from_millis(100),
        "the restarted estimator's first pose came {est_first:?} after its start"
    );
    assert!(hung_flagged, "a SIGSTOPped driver counts as gone");
    assert_eq!(during, 0, "no poses while the estimator is dead");
    assert!(age_ms >= 350.0, "the consumer sees the pose age grow");
    assert!(
        resources_after <= resources_before,
        "iceoryx2 resources {resources_before} → {resources_after}"
    );
    let _ = std::fs::remove_dir_all(Path::new(&p.dir));
}
