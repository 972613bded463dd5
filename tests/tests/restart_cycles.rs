//! A driver SIGKILLed and restarted again and again: the subscriber keeps receiving from every
//! new incarnation, and when everything has exited the iceoryx2 resources of the domain
//! (files in /dev/shm and the root path) are back to where they started — no manual cleanup.
//! Cycles: `TROLLEY_RESTART_CYCLES` (default 100).

use std::path::Path;
use std::time::Duration;
use trolley_bus::{Bus, BusConfig, Topic};
use trolley_msgs::Pose;
use trolley_tests::{PATIENCE, Proc};

#[test]
fn sigkill_restart_cycles_leak_nothing() {
    let cycles: usize = std::env::var("TROLLEY_RESTART_CYCLES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100);
    let domain = BusConfig::isolated();
    let baseline = domain.resource_files().len();
    {
        let bus = Bus::open("restart_observer", &domain).unwrap();
        let sub = bus.subscriber::<Pose>(Topic::Pose).unwrap();
        let publisher = Path::new(env!("CARGO_BIN_EXE_trolley-test-publisher"));
        for cycle in 0..cycles {
            let p = Proc::spawn(publisher, &["--rate", "500"], &domain);
            assert_eq!(p.line(PATIENCE).as_deref(), Some("ready"), "cycle {cycle}");
            // Samples of this incarnation arrive (its sequence restarts at 0).
            let end = std::time::Instant::now() + PATIENCE;
            let mut got = 0;
            while got < 5 {
                assert!(
                    std::time::Instant::now() < end,
                    "cycle {cycle}: no samples from the new publisher"
                );
                got += sub.drain(|_| {}).unwrap().samples;
                std::thread::sleep(Duration::from_millis(5));
            }
            if cycle == 0 {
                assert!(
                    domain.resource_files().len() > baseline,
                    "the leak check must see the domain's files"
                );
            }
            p.signal(libc::SIGKILL);
            drop(p); // reaped
        }
        bus.cleanup_dead_nodes();
    }
    // Everything has exited; the last dead node was cleaned by the observer.
    let left: Vec<_> = domain
        .resource_files()
        .into_iter()
        .filter(|p| !p.to_string_lossy().contains("global_mgmt"))
        .collect();
    assert!(
        left.len() <= baseline,
        "after {cycles} SIGKILL cycles: {left:?}"
    );
}

/// A restart does not pay for its dead predecessor: neither creating a node nor opening the
/// predecessor's services removes the dead node (iceoryx2 does both by default, blocking in
/// 25 ms waits); the explicit pass that the estimator's janitor runs in the background does.
#[test]
fn a_restart_leaves_the_dead_predecessor_to_the_janitor() {
    let domain = BusConfig::isolated();
    let publisher = Path::new(env!("CARGO_BIN_EXE_trolley-test-publisher"));
    let p = Proc::spawn(publisher, &["--rate", "500"], &domain);
    assert_eq!(p.line(PATIENCE).as_deref(), Some("ready"));
    p.signal(libc::SIGKILL);
    drop(p); // reaped: its node is dead, its ports still registered
    {
        // The restart: a node of its own, the dead one's service opened, a port on it.
        let bus = Bus::open("restarted", &domain).unwrap();
        let _sub = bus.subscriber::<Pose>(Topic::Pose).unwrap();
        let census = bus.cleanup_dead_nodes();
        assert_eq!(
            census.dead, 1,
            "the dead node is still there for the janitor"
        );
        assert_eq!(census.cleaned, 1, "the janitor's pass removes it");
        assert_eq!(bus.cleanup_dead_nodes().dead, 0);
    }
    domain.remove_files();
}
