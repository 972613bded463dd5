//! Scheduling as configuration (`[process.<name>]`): a permitted policy is visible in
//! `/proc/<pid>/sched` on every thread of the service (the janitor, housekeeping, below it:
//! `SCHED_FIFO` 1), with its CPU affinity and locked memory; an unpermitted one is refused at
//! start with exit 2, naming the key and what to change.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use trolley_bus::BusConfig;
use trolley_tests::workspace_bin;

fn is_root() -> bool {
    // SAFETY: geteuid(2) cannot fail.
    unsafe { libc::geteuid() == 0 }
}

fn config(name: &str, toml: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("trolley-rt-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("estimator.toml");
    std::fs::write(&p, toml).unwrap();
    p
}

/// `key : value` of `/proc/<pid>/task/<tid>/sched`.
fn sched_field(path: &std::path::Path, key: &str) -> Option<i64> {
    let text = std::fs::read_to_string(path).ok()?;
    text.lines()
        .find(|l| l.split(':').next().is_some_and(|k| k.trim() == key))
        .and_then(|l| l.split(':').nth(1))
        .and_then(|v| v.trim().parse().ok())
}

#[test]
fn a_permitted_policy_is_applied_to_every_thread_but_housekeeping() {
    if !trolley_tests::root_or_skip("a SCHED_FIFO policy") {
        return;
    }
    let cfg = config(
        "fifo",
        "[process.estimator]\nscheduling = \"fifo\"\npriority = 10\ncpus = [0]\nlock_memory = true\n",
    );
    let domain = BusConfig::isolated();
    let mut cmd = Command::new(workspace_bin("trolley-estimator"));
    cmd.arg("--config").arg(&cfg).stdout(Stdio::null());
    domain.apply_to(&mut cmd);
    let mut est = cmd.spawn().unwrap();
    let pid = est.id();
    // The janitor thread starts after the bus is open: wait for it too.
    let t0 = Instant::now();
    let tasks = loop {
        let tasks: Vec<PathBuf> = std::fs::read_dir(format!("/proc/{pid}/task"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        if tasks.len() >= 2 || t0.elapsed() > Duration::from_secs(5) {
            break tasks;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut janitor_seen = false;
    for task in &tasks {
        let sched = task.join("sched");
        let comm = std::fs::read_to_string(task.join("comm")).unwrap_or_default();
        // The kernel's prio of a real-time task is 99 − its priority: 89 for the configured 10;
        // housekeeping drops to SCHED_FIFO 1 (98) once its node exists: below the loop, above
        // time-shared load.
        let janitor = comm.trim() == "janitor";
        let prio = if janitor { 98 } else { 89 };
        let t0 = Instant::now();
        while janitor
            && sched_field(&sched, "prio") != Some(prio)
            && t0.elapsed() < Duration::from_secs(5)
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        janitor_seen |= janitor;
        assert_eq!(
            sched_field(&sched, "policy"),
            Some(1),
            "{}: SCHED_FIFO",
            sched.display()
        );
        assert_eq!(
            sched_field(&sched, "prio"),
            Some(prio),
            "{}",
            sched.display()
        );
    }
    assert!(janitor_seen, "the janitor thread was checked");
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let field = |k: &str| {
        status
            .lines()
            .find(|l| l.starts_with(k))
            .map(|l| l[k.len()..].trim().to_string())
            .unwrap_or_default()
    };
    assert_eq!(field("Cpus_allowed_list:"), "0");
    let locked: u64 = field("VmLck:")
        .trim_end_matches("kB")
        .trim()
        .parse()
        .unwrap();
    assert!(locked > 1000, "VmLck {locked} kB");
    let _ = est.kill();
    let _ = est.wait();
    let _ = std::fs::remove_dir_all(cfg.parent().unwrap());
}

#[test]
fn an_unpermitted_policy_is_refused_naming_the_key() {
    let cfg = config(
        "refused",
        "[process.estimator]\nscheduling = \"fifo\"\npriority = 10\n",
    );
    let mut cmd = if is_root() {
        // Without root and without RLIMIT_RTPRIO, as a service user would be.
        let mut c = Command::new("setpriv");
        c.args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(workspace_bin("trolley-estimator"));
        c
    } else {
        Command::new(workspace_bin("trolley-estimator"))
    };
    cmd.arg("--config").arg(&cfg);
    BusConfig::isolated().apply_to(&mut cmd);
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("process.estimator.scheduling"), "{err}");
    assert!(
        err.contains("CAP_SYS_NICE") && err.contains("LimitRTPRIO"),
        "{err}"
    );

    // Values that cannot mean anything are refused before any system call.
    let cfg = config(
        "bad",
        "[process.estimator]\nscheduling = \"other\"\npriority = 10\n",
    );
    let mut cmd = Command::new(workspace_bin("trolley-estimator"));
    cmd.arg("--config").arg(&cfg);
    BusConfig::isolated().apply_to(&mut cmd);
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("process.estimator.priority"), "{err}");
    let _ = std::fs::remove_dir_all(cfg.parent().unwrap());
}
