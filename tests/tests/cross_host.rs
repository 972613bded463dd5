//! The bus across hosts over iceoryx2's Zenoh link: two (or three) network namespaces joined
//! by veth pairs, each host its own iceoryx2 domain and its own `trolley link run`.
//!
//! Network namespaces keep one monotonic clock, so a pose's `header.host_mono_ns` (stamped by
//! the estimator on host A) gives the one-way latency on host B.

use serde_json::Value;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};
use trolley_bus::{Bus, BusConfig};
use trolley_msgs::{Pose, now_monotonic_ns};
use trolley_tests::link::{peer_config, start_link};
use trolley_tests::live::LiveDrive;
use trolley_tests::netns::{Host, Port, namespaces_permitted};
use trolley_tests::{PATIENCE, Proc, json, workspace_bin};

/// One test at a time: each runs a pipeline and two or three links on a 2-core machine, and
/// their latencies are reported.
static SERIAL: Mutex<()> = Mutex::new(());

/// How long the link may take to carry poses again after a fault (Zenoh reconnects with
/// back-off; TCP retransmits after a link outage).
const RECOVERY: Duration = Duration::from_secs(20);

fn hosts_or_skip(test: &str) -> bool {
    match namespaces_permitted() {
        Ok(()) => {
            // Installed (once, minutes on a clean clone) before any pipeline starts: a drive
            // that ran out while the link was being built would leave nothing to carry.
            trolley_tests::link::link_bin();
            true
        }
        Err(why) => {
            eprintln!("SKIP {test}: network namespaces are not permitted here ({why})");
            false
        }
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("trolley-xh-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A consumer on a host (`trolley-link-probe`), with every line it printed so far.
struct Probe {
    proc: Proc,
    lines: Vec<(Instant, Value)>,
}

impl Probe {
    fn start(host: Option<&Host>, domain: &BusConfig) -> Probe {
        let bin = workspace_bin("trolley-link-probe");
        let proc = match host {
            Some(h) => h.spawn(&bin, &[], domain),
            None => Proc::spawn(&bin, &[], domain),
        };
        assert_eq!(proc.line(PATIENCE).as_deref(), Some("ready"));
        Probe {
            proc,
            lines: Vec::new(),
        }
    }

    /// Reads lines until one satisfies `pred` (true) or `timeout` passes (false).
    fn until(&mut self, timeout: Duration, mut pred: impl FnMut(&Value) -> bool) -> bool {
        let end = Instant::now() + timeout;
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            let Some(line) = self.proc.line(left) else {
                return false;
            };
            let v = json(&line);
            let hit = pred(&v);
            self.lines.push((Instant::now(), v));
            if hit {
                return true;
            }
        }
        false
    }

    /// Reads everything that arrives for `d`.
    fn read_for(&mut self, d: Duration) {
        self.until(d, |_| false);
    }

    /// SIGTERM, then the rest of its output.
    fn stop(&mut self) {
        self.proc.signal(libc::SIGTERM);
        while let Some(line) = self.proc.line(Duration::from_secs(5)) {
            self.lines.push((Instant::now(), json(&line)));
        }
        let status = self
            .proc
            .wait_exit(PATIENCE)
            .expect("probe ends on SIGTERM");
        assert!(status.success(), "probe: {status}");
    }

    /// The poses received (as their JSON text) with their latencies, from line `from` on.
    fn poses(&self, from: usize) -> Vec<(String, f64, u64)> {
        self.lines[from.min(self.lines.len())..]
            .iter()
            .filter_map(|(_, v)| {
                let pose = v.get("pose")?;
                let seq = pose["header"]["seq"].as_u64()?;
                Some((pose.to_string(), v["lat_us"].as_f64()?, seq))
            })
            .collect()
    }
}

fn pose_text(p: &Pose) -> String {
    serde_json::to_value(p).unwrap().to_string()
}

/// Sequence gaps: a seq that does not follow the one before (a restarted publisher starts
/// again from 0, which is not a gap).
fn gaps(seqs: impl Iterator<Item = u64>) -> u64 {
    let mut prev: Option<u64> = None;
    let mut gaps = 0;
    for s in seqs {
        if let Some(p) = prev
            && s != p + 1
            && s > p
        {
            gaps += 1;
        }
        prev = Some(s);
    }
    gaps
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 - 1.0) * q).round() as usize]
}

/// Ends a link with SIGTERM (the upstream binary stops its WaitSet on it and releases its
/// node); it must go within the patience.
fn stop_link(mut link: Proc) {
    link.signal(libc::SIGTERM);
    let status = link.wait_exit(PATIENCE).expect("link ends on SIGTERM");
    assert!(status.code().is_some(), "link killed by a signal: {status}");
}

/// The domain's files except iceoryx2's node-name segment (`…global_mgmt`, which outlives
/// clean exits by design).
fn leftovers(domain: &BusConfig) -> Vec<PathBuf> {
    domain
        .resource_files()
        .into_iter()
        .filter(|p| !p.to_string_lossy().ends_with("global_mgmt"))
        .collect()
}

/// Two hosts joined by a veth pair, with peer Zenoh files that name each other.
struct Pair {
    a: Host,
    b: Host,
    /// Host A's end of the cable (taken down in the outage test).
    port_a: Port,
    zenoh_a: PathBuf,
    zenoh_b: PathBuf,
}

impl Pair {
    fn new(dir: &Path) -> Pair {
        let (a, b) = (Host::create().unwrap(), Host::create().unwrap());
        let (port_a, port_b) = Host::connect(&a, &b).unwrap();
        let zenoh_a = peer_config(&dir.join("a.json5"), &[&port_a.address], &[&port_b.address]);
        let zenoh_b = peer_config(&dir.join("b.json5"), &[&port_b.address], &[&port_a.address]);
        Pair {
            a,
            b,
            port_a,
            zenoh_a,
            zenoh_b,
        }
    }
}

fn run_cli(domain: &BusConfig, host: &Host, args: &[&str]) -> std::process::Output {
    let mut cmd = std::process::Command::new("ip");
    cmd.args(["netns", "exec", &host.name])
        .arg(workspace_bin("trolley"))
        .args(args);
    domain.apply_to(&mut cmd);
    cmd.output().unwrap()
}

#[test]
fn a_second_host_gets_every_pose_bit_identical_and_survives_link_estimator_and_cable_faults() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    if !hosts_or_skip("cross-host") {
        return;
    }
    let dir = scratch("pair");
    let Pair {
        a,
        b,
        port_a,
        zenoh_a,
        zenoh_b,
    } = Pair::new(&dir);

    let mut live = LiveDrive::start_in("xhost", 90.0, "", BusConfig::isolated(), 1);
    let domain_a = live.domain.clone();
    let domain_b = BusConfig::isolated();
    let mut link_a = start_link(&a, &domain_a, &zenoh_a, &dir, &[]);
    let mut link_b = start_link(&b, &domain_b, &zenoh_b, &dir, &[]);
    let mut local = Probe::start(None, &domain_a);
    let mut remote = Probe::start(Some(&b), &domain_b);
    assert!(
        remote.until(RECOVERY, |v| v.get("pose").is_some()),
        "host B got no pose over the link"
    );

    // Clean phase: every pose, in order, and the estimator's health.
    let clean_from = remote.lines.len();
    let local_from = local.lines.len();
    remote.read_for(Duration::from_secs(10));
    local.read_for(Duration::from_millis(100));
    let clean = remote.poses(clean_from);
    assert!(clean.len() > 800, "{} poses in 10 s", clean.len());
    // A pose lost here: say on which side of the link (the local probe reads host A's bus).
    let missing: Vec<u64> = clean
        .windows(2)
        .filter(|w| w[1].2 > w[0].2 + 1)
        .flat_map(|w| w[0].2 + 1..w[1].2)
        .collect();
    let on_a: Vec<u64> = {
        let record = live.record.lock().unwrap();
        missing
            .iter()
            .copied()
            .filter(|s| record.iter().any(|p| p.header.seq == *s))
            .collect()
    };
    // Latencies (ms) of the poses around each gap: a burst after a stall upstream, or not.
    let around: Vec<String> = clean
        .windows(2)
        .enumerate()
        .filter(|(_, w)| w[1].2 > w[0].2 + 1)
        .map(|(i, _)| {
            let lo = i.saturating_sub(3);
            let hi = (i + 5).min(clean.len());
            let lat: Vec<String> = clean[lo..hi]
                .iter()
                .map(|p| format!("{}:{:.0}", p.2, p.1 / 1e3))
                .collect();
            lat.join(" ")
        })
        .collect();
    assert_eq!(
        gaps(clean.iter().map(|p| p.2)),
        0,
        "no pose lost in the clean phase: seqs {missing:?} missing on host B, {on_a:?} of them \
         received on host A; seq:latency ms around: {around:?}"
    );
    let health = remote
        .lines
        .iter()
        .filter(|(_, v)| v.get("health").is_some())
        .count();
    assert!(health >= 5, "host B got {health} health messages in 10 s");

    // The CLI tools on host B see the cart's topics like local ones.
    let topics = run_cli(&domain_b, &b, &["topics", "--json"]);
    let topics = String::from_utf8_lossy(&topics.stdout);
    assert!(
        topics.lines().any(|l| {
            let v = json(l);
            v["topic"] == "trolley/estimator/pose" && v["publishers"].as_u64() >= Some(1)
        }),
        "{topics}"
    );
    let echo = run_cli(
        &domain_b,
        &b,
        &["echo", "estimator/pose", "-n", "3", "--seconds", "5"],
    );
    assert_eq!(String::from_utf8_lossy(&echo.stdout).lines().count(), 3);
    let hz = run_cli(
        &domain_b,
        &b,
        &["hz", "estimator/pose", "-n", "1", "--json"],
    );
    let hz = json(String::from_utf8_lossy(&hz.stdout).lines().last().unwrap());
    let rate = hz["stats"]["rate_hz"].as_f64().unwrap_or(0.0);
    let stamp = |p: &(String, f64, u64)| json(&p.0)["header"]["host_mono_ns"].as_f64().unwrap();
    let published =
        (clean.len() - 1) as f64 / ((stamp(&clean[clean.len() - 1]) - stamp(&clean[0])) / 1e9);
    assert!(
        (rate - published).abs() < 0.3 * published,
        "trolley hz on host B: {hz}, {published:.0} poses/s published"
    );

    // Faults; after each, host B must see the pose stale and then resume by itself.
    let mut survived = 0;
    // Each fault is timed on the monotonic clock: a stale flag raised after it, then poses
    // again (a hiccup before the fault must not count as its recovery).
    let mut recover = |probe: &mut Probe, fault_ns: u64, what: &str| {
        let after = |v: &Value, key: &str, t: u64| {
            v.get(key).is_some() && v["at_ns"].as_u64().is_some_and(|a| a >= t)
        };
        let stale_at = |lines: &[(Instant, Value)]| {
            lines
                .iter()
                .find(|(_, v)| after(v, "stale_ms", fault_ns))
                .map(|(_, v)| v["at_ns"].as_u64().unwrap())
        };
        if stale_at(&probe.lines).is_none() {
            assert!(
                probe.until(RECOVERY, |v| after(v, "stale_ms", fault_ns)),
                "{what}: host B never flagged the pose stale"
            );
        }
        let stale = stale_at(&probe.lines).unwrap();
        let resumed = probe
            .lines
            .iter()
            .find(|(_, v)| after(v, "resumed_after_ms", stale))
            .map(|(_, v)| v.clone());
        let resumed = match resumed {
            Some(v) => v,
            None => {
                assert!(
                    probe.until(RECOVERY, |v| after(v, "resumed_after_ms", stale)),
                    "{what}: host B's poses did not resume"
                );
                probe.lines.last().unwrap().1.clone()
            }
        };
        println!(
            "{what}: poses again after {} ms",
            resumed["resumed_after_ms"]
        );
        probe.read_for(Duration::from_secs(1));
        survived += 1;
    };
    let mark = now_monotonic_ns();
    link_a.signal(libc::SIGKILL);
    let _ = link_a.wait_exit(PATIENCE);
    remote.read_for(Duration::from_millis(500));
    link_a = start_link(&a, &domain_a, &zenoh_a, &dir, &[]);
    recover(&mut remote, mark, "link on host A killed");

    let mark = now_monotonic_ns();
    link_b.signal(libc::SIGKILL);
    let _ = link_b.wait_exit(PATIENCE);
    remote.read_for(Duration::from_millis(500));
    link_b = start_link(&b, &domain_b, &zenoh_b, &dir, &[]);
    recover(&mut remote, mark, "link on host B killed");

    let mark = now_monotonic_ns();
    live.kill_estimator();
    remote.read_for(Duration::from_millis(500));
    live.start_estimator();
    recover(&mut remote, mark, "estimator restarted");

    let mark = now_monotonic_ns();
    a.set_link(&port_a, false);
    remote.read_for(Duration::from_secs(5));
    a.set_link(&port_a, true);
    recover(&mut remote, mark, "cable out for 5 s");

    remote.read_for(Duration::from_secs(2));
    local.stop();
    remote.stop();
    stop_link(link_a);
    stop_link(link_b);
    let reference: HashSet<String> = live.finish_record().iter().map(pose_text).collect();

    // Every pose host B got is one the estimator published, bit for bit (f64s print exactly).
    let all = remote.poses(0);
    let foreign: Vec<&String> = all
        .iter()
        .map(|p| &p.0)
        .filter(|p| !reference.contains(*p))
        .collect();
    assert!(foreign.is_empty(), "poses not bit-identical: {foreign:?}");

    // Nothing left behind: no dead node on host A (the killed link's was cleaned by its
    // restart), no file at all in host B's domain once its processes ended.
    let census = Bus::open("xh_check", &domain_a)
        .unwrap()
        .cleanup_dead_nodes();
    assert_eq!(census.dead as u64, census.cleaned, "{census:?}");
    assert_eq!(leftovers(&domain_b), Vec::<PathBuf>::new());
    domain_b.remove_files();

    if let Some(path) = std::env::var_os("XH_DUMP") {
        let text: Vec<String> = all.iter().map(|p| format!("{} {}", p.2, p.1)).collect();
        std::fs::write(path, text.join("\n")).unwrap();
    }
    let mut lat: Vec<f64> = clean.iter().map(|p| p.1).collect();
    let mut same: Vec<f64> = local.poses(local_from).iter().map(|p| p.1).collect();
    println!(
        "same-host: {} poses, p50 {:.0} us, p99 {:.0} us",
        same.len(),
        percentile(&mut same, 0.5),
        percentile(&mut same, 0.99)
    );
    println!(
        "cross-host: {} poses, {} gaps, p50 {:.0} us, p99 {:.0} us, faults survived {survived}",
        all.len(),
        gaps(all.iter().map(|p| p.2)),
        percentile(&mut lat, 0.5),
        percentile(&mut lat, 0.99),
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_host_with_another_pose_layout_is_refused_not_misread() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    if !hosts_or_skip("cross-host layout") {
        return;
    }
    let dir = scratch("layout");
    let Pair {
        a,
        b,
        port_a: _,
        zenoh_a,
        zenoh_b,
    } = Pair::new(&dir);
    let (domain_a, domain_b) = (BusConfig::isolated(), BusConfig::isolated());
    // Host A runs a trolley whose Pose is `trolley::Pose/v2`.
    let foreign = Proc::spawn(
        &workspace_bin("trolley-test-publisher"),
        &["--foreign-layout", "--rate", "50"],
        &domain_a,
    );
    assert_eq!(foreign.line(PATIENCE).as_deref(), Some("ready"));
    let link_a = start_link(&a, &domain_a, &zenoh_a, &dir, &[]);
    let link_b = start_link(&b, &domain_b, &zenoh_b, &dir, &[]);
    // The link mirrors the service with A's type on host B …
    let bus_b = Bus::open("xh_layout", &domain_b).unwrap();
    let end = Instant::now() + RECOVERY;
    while !bus_b
        .list_services()
        .unwrap()
        .iter()
        .any(|(n, p)| n == "trolley/estimator/pose" && p == "PublishSubscribe")
    {
        assert!(Instant::now() < end, "the service never reached host B");
        std::thread::sleep(Duration::from_millis(100));
    }
    // … where a subscriber of this version's Pose is refused, naming the type clash.
    let echo = run_cli(
        &domain_b,
        &b,
        &["echo", "estimator/pose", "-n", "1", "--seconds", "3"],
    );
    let stderr = String::from_utf8_lossy(&echo.stderr);
    assert!(!echo.status.success(), "echo read a foreign layout");
    assert!(
        echo.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&echo.stdout)
    );
    assert!(stderr.contains("IncompatibleTypes"), "{stderr}");
    drop(bus_b);
    drop(foreign);
    stop_link(link_a);
    stop_link(link_b);
    domain_a.remove_files();
    domain_b.remove_files();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn two_carts_share_their_poses_with_a_third_host_without_collision() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    if !hosts_or_skip("cross-host fleet") {
        return;
    }
    let dir = scratch("fleet");
    let (a, b, c) = (
        Host::create().unwrap(),
        Host::create().unwrap(),
        Host::create().unwrap(),
    );
    let (a_end, ca_end) = Host::connect(&a, &c).unwrap();
    let (b_end, cb_end) = Host::connect(&b, &c).unwrap();
    let cart = |ns: &str| BusConfig {
        namespace: Some(ns.into()),
        ..BusConfig::isolated()
    };
    // Two carts, each its own drive (another seed) and estimator, under its namespace.
    let mut cart1 = LiveDrive::start_in("fleet1", 40.0, "", cart("cart1"), 1);
    let mut cart2 = LiveDrive::start_in("fleet2", 40.0, "", cart("cart2"), 2);
    let station = BusConfig::isolated();
    let zenoh_a = peer_config(&dir.join("a.json5"), &[&a_end.address], &[&ca_end.address]);
    let zenoh_b = peer_config(&dir.join("b.json5"), &[&b_end.address], &[&cb_end.address]);
    let zenoh_c = peer_config(
        &dir.join("c.json5"),
        &[&ca_end.address, &cb_end.address],
        &[],
    );
    // The carts' links wake on every pose published and poll only once a second: poses that
    // reach the station promptly can only have left on the wake-up, which verifies that the
    // link listens on the event service our publishers notify.
    let wake = ["--wake-on-publish", "--poll-ms", "1000"];
    let links = [
        start_link(&a, &cart1.domain, &zenoh_a, &dir, &wake),
        start_link(&b, &cart2.domain, &zenoh_b, &dir, &wake),
        start_link(&c, &station, &zenoh_c, &dir, &[]),
    ];
    // The station reads each cart's pose under that cart's namespace.
    let mut probes: Vec<Probe> = ["cart1", "cart2"]
        .iter()
        .map(|ns| {
            let domain = BusConfig {
                namespace: Some(ns.to_string()),
                ..station.clone()
            };
            Probe::start(Some(&c), &domain)
        })
        .collect();
    for p in &mut probes {
        assert!(p.until(RECOVERY, |v| v.get("pose").is_some()), "no pose");
    }
    for p in &mut probes {
        p.read_for(Duration::from_secs(3));
        p.stop();
    }
    for link in links {
        stop_link(link);
    }
    let records: Vec<HashSet<String>> = [&mut cart1, &mut cart2]
        .into_iter()
        .map(|c| c.finish_record().iter().map(pose_text).collect())
        .collect();
    for (i, p) in probes.iter().enumerate() {
        let poses = p.poses(0);
        assert!(poses.len() > 200, "cart{}: {} poses", i + 1, poses.len());
        for (text, _, _) in &poses {
            assert!(records[i].contains(text), "cart{}: not its pose", i + 1);
            assert!(
                !records[1 - i].contains(text),
                "cart{}: the other cart's pose",
                i + 1
            );
        }
        let mut lat: Vec<f64> = poses.iter().map(|p| p.1).collect();
        let median_ms = percentile(&mut lat, 0.5) / 1e3;
        assert!(
            median_ms < 250.0,
            "cart{}: median {median_ms:.0} ms: poses waited for the 1 s poll, not the wake-up",
            i + 1
        );
        // One publisher per name: its seqs only grow (two carts on one service would
        // interleave). Three links and two pipelines share 2 cores here, so a starved link may
        // drop a sample (counted, not asserted; the two-host test asserts none in its clean
        // phase).
        let seqs: Vec<u64> = poses.iter().map(|p| p.2).collect();
        assert!(
            seqs.windows(2).all(|w| w[1] > w[0]),
            "cart{}: interleaved or repeated poses",
            i + 1
        );
        println!(
            "fleet: cart{} {} poses, {} gaps, p50 {median_ms:.1} ms",
            i + 1,
            poses.len(),
            gaps(seqs.iter().copied())
        );
    }
    station.remove_files();
    let _ = std::fs::remove_dir_all(&dir);
}
