//! The bus across real processes: restart after SIGKILL, late subscribers, stalled subscribers,
//! isolation between domains, clean shutdown on signals.

use std::path::Path;
use std::time::{Duration, Instant};
use trolley_bus::{Bus, BusConfig, Topic};
use trolley_msgs::Pose;
use trolley_tests::{PATIENCE, Proc, json, workspace_bin};

fn publisher(domain: &BusConfig, args: &[&str]) -> Proc {
    let p = Proc::spawn(
        Path::new(env!("CARGO_BIN_EXE_trolley-test-publisher")),
        args,
        domain,
    );
    assert_eq!(p.line(PATIENCE).as_deref(), Some("ready"));
    p
}

fn echo(domain: &BusConfig, extra: &[&str]) -> Proc {
    let mut args = vec!["echo", "trolley/estimator/pose"];
    args.extend_from_slice(extra);
    Proc::spawn(&workspace_bin("trolley"), &args, domain)
}

fn east(line: &str) -> f64 {
    json(line)["position_enu"][0]
        .as_f64()
        .expect("position_enu[0]")
}

#[test]
fn subscriber_survives_publisher_sigkill_and_restart() {
    let domain = BusConfig::isolated();
    let first = publisher(&domain, &["--rate", "200"]);
    let sub = echo(&domain, &[]);
    sub.line_where(PATIENCE, |l| east(l) > 20.0)
        .expect("samples from the first publisher");

    first.signal(libc::SIGKILL);
    drop(first); // reaped
    // Drain what was in flight, then restart: the subscriber must pick up the new publisher by
    // itself (its samples restart at 0).
    std::thread::sleep(Duration::from_millis(200));
    while sub.line(Duration::from_millis(50)).is_some() {}
    let _second = publisher(&domain, &["--rate", "200"]);
    let l = sub
        .line_where(PATIENCE, |l| east(l) < 20.0)
        .expect("samples from the restarted publisher");
    assert_eq!(json(&l)["header"]["seq"].as_u64().unwrap(), east(&l) as u64);
    // And it keeps flowing.
    sub.line_where(PATIENCE, |l| east(l) > 50.0)
        .expect("steady flow after restart");
}

#[test]
fn late_subscriber_gets_last_pose_at_once() {
    let domain = BusConfig::isolated();
    let _p = publisher(&domain, &["--rate", "50", "--count", "5"]);
    std::thread::sleep(Duration::from_millis(300)); // all 5 sent; the publisher now only idles
    let mut sub = echo(&domain, &["-n", "1"]);
    let l = sub.line(PATIENCE).expect("the history sample");
    assert_eq!(east(&l), 4.0, "the last pose, not an older one");
    assert!(sub.wait_exit(PATIENCE).expect("exits after -n 1").success());
}

#[test]
fn stalled_subscriber_never_blocks_the_publisher() {
    let domain = BusConfig::isolated();
    let bus = Bus::open("test_stall", &domain).unwrap();
    let mut pub_ = bus.publisher::<Pose>(Topic::Pose).unwrap();
    let sub = echo(&domain, &[]);
    // History reaches a new subscriber at the publisher's next send: keep sending until echo
    // prints.
    let connected = Instant::now() + PATIENCE;
    loop {
        pub_.publish(&Pose::default()).unwrap();
        if sub.line(Duration::from_millis(50)).is_some() {
            break;
        }
        assert!(Instant::now() < connected, "echo never connected");
    }
    sub.signal(libc::SIGSTOP); // alive, holding its port, reading nothing
    let n = 50 * Topic::Pose.settings().buffer;
    let before = pub_.published();
    let t0 = Instant::now();
    for _ in 0..n {
        pub_.publish(&Pose::default()).unwrap(); // would hang here without safe overflow
    }
    assert_eq!(pub_.published(), before + n as u64, "every send went out");
    assert!(
        t0.elapsed() < PATIENCE,
        "the sends did not wait for the stalled subscriber"
    );
    sub.signal(libc::SIGCONT);
    sub.line(PATIENCE).expect("the stalled subscriber resumes");
}

#[test]
fn parallel_domains_do_not_collide() {
    let (a, b) = (BusConfig::isolated(), BusConfig::isolated());
    let _pa = publisher(&a, &["--rate", "100"]);
    let bus_b = Bus::open("test_b", &b).unwrap();
    let mut pb = bus_b.publisher::<Pose>(Topic::Pose).unwrap();
    let sub_b = bus_b.subscriber::<Pose>(Topic::Pose).unwrap();
    pb.publish_with(|p| p.position_enu = [-1.0, 0.0, 0.0])
        .unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let mut seen = Vec::new();
    sub_b.drain(|p| seen.push(p.position_enu[0])).unwrap();
    assert_eq!(seen, vec![-1.0], "domain b sees only its own publisher");
}

#[test]
fn sigterm_and_sigint_end_a_waiting_process_cleanly() {
    for sig in [libc::SIGTERM, libc::SIGINT] {
        let domain = BusConfig::isolated();
        let mut sub = echo(&domain, &[]);
        std::thread::sleep(Duration::from_millis(300));
        let t0 = Instant::now();
        sub.signal(sig);
        let status = sub.wait_exit(PATIENCE).expect("process ends");
        assert!(status.success(), "signal {sig}: {status:?}");
        eprintln!("signal {sig}: exited after {:?}", t0.elapsed());
        // Its resources are released (nothing of the domain stays in /dev/shm but the
        // persistent global management segment).
        let left: Vec<_> = domain
            .resource_files()
            .into_iter()
            .filter(|p| !p.to_string_lossy().contains("global_mgmt"))
            .collect();
        assert!(left.is_empty(), "left behind: {left:?}");
        // The last one out of a private domain removes the management segment too.
        domain.remove_files();
        assert!(domain.resource_files().is_empty());
        assert!(
            !Path::new(&domain.root_path()).exists(),
            "the isolated domain's root directory is removed with its files"
        );
    }
}
