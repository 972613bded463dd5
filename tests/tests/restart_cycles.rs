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
