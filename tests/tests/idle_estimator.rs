//! An estimator with nothing to fuse (no driver running, still initialising) sleeps: its tick
//! and deadlines wake it about a hundred times a second, not in a loop. A regression test for a
//! busy loop found on 2026-12-18 (event timing re-armed its tick to an instant already past
//! while no pose could be published, so the timer fired at once, forever: 85 % of a core).

use std::time::Duration;
use trolley_bus::BusConfig;
use trolley_tests::{PATIENCE, Proc, workspace_bin};

/// User + system CPU seconds of `pid` so far (`/proc/<pid>/stat`).
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    // Fields after the command's closing parenthesis: utime and stime are the 12th and 13th.
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    // SAFETY: sysconf has no memory preconditions.
    ticks / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64
}

#[test]
fn an_estimator_without_inputs_does_not_spin() {
    let domain = BusConfig::isolated();
    let mut est = Proc::spawn(&workspace_bin("trolley-estimator"), &[], &domain);
    std::thread::sleep(Duration::from_millis(500));
    let before = cpu_seconds(est.child.id());
    std::thread::sleep(Duration::from_secs(3));
    let used = cpu_seconds(est.child.id()) - before;
    eprintln!("idle estimator: {used:.2} s of CPU in 3 s");
    // A busy loop takes the whole 3 s; sleeping between ticks takes a few hundredths.
    assert!(used < 0.6, "{used:.2} s of CPU in 3 s: the loop spins");
    est.signal(libc::SIGTERM);
    assert!(est.wait_exit(PATIENCE).unwrap().success());
    domain.remove_files();
}
