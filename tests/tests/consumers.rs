//! The consumer examples of `examples/` — pose listeners in Rust, C, C++ and Python, the C++
//! path follower, the Python logger — built by `examples/build.sh` against the installed SDK,
//! attached to a live estimator fed by `trolley replay --realtime`:
//! * every listener prints the poses a Rust subscriber receives: same `seq`, bit-identical values;
//! * SIGKILL the estimator: each says "stale" within three output periods (plus scheduling), and
//!   resumes by itself when the estimator restarts;
//! * the follower commands while the pose is good and refuses while it is stale;
//! * exit codes of the contract (3 on silence, 2 on bad usage), and a consumer running as another
//!   user gets a clear permission error at once.

use serde_json::Value;
use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};
use trolley_bus::{Bus, BusConfig, Topic};
use trolley_msgs::{Pose, PoseMode};
use trolley_tests::live::LiveDrive;

const LANGUAGES: [&str; 4] = ["rs", "c", "cpp", "py"];

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `target/examples`, built once per test binary by `examples/build.sh` (incremental).
fn examples() -> &'static Path {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    BUILT.get_or_init(|| {
        let st = Command::new("bash")
            .arg(repo().join("examples/build.sh"))
            .status()
            .expect("run examples/build.sh");
        assert!(st.success(), "examples/build.sh failed");
        repo().join("target/examples")
    })
}

/// A child whose stdout and stderr lines are collected with their arrival time.
struct Collected {
    child: Child,
    stdout: Arc<Mutex<Vec<String>>>,
    stderr: Arc<Mutex<Vec<String>>>,
}

impl Collected {
    fn spawn(mut cmd: Command) -> Collected {
        let mut child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .stdin(Stdio::null())
            .spawn()
            .expect("spawn");
        let collect = |r: Box<dyn std::io::Read + Send>| {
            let lines = Arc::new(Mutex::new(Vec::new()));
            let l = lines.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(r).lines().map_while(Result::ok) {
                    l.lock().unwrap().push(line);
                }
            });
            lines
        };
        let stdout = collect(Box::new(child.stdout.take().unwrap()));
        let stderr = collect(Box::new(child.stderr.take().unwrap()));
        Collected {
            child,
            stdout,
            stderr,
        }
    }

    fn lines(&self) -> Vec<String> {
        self.stdout.lock().unwrap().clone()
    }

    fn events(&self) -> Vec<Value> {
        self.stderr
            .lock()
            .unwrap()
            .iter()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .collect()
    }

    fn finish(mut self) -> (Vec<String>, Vec<String>) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        std::thread::sleep(Duration::from_millis(100));
        let out = self.stdout.lock().unwrap().clone();
        let err = self.stderr.lock().unwrap().clone();
        (out, err)
    }
}

fn example(name: &str, args: &[&str], domain: &BusConfig) -> Command {
    let mut cmd = Command::new(examples().join(name));
    cmd.args(args);
    domain.apply_to(&mut cmd);
    cmd
}

/// Splits a stream of poses into the runs of one publisher (its `seq` restarts at 0).
fn epochs(seqs: impl Iterator<Item = u64>) -> Vec<(usize, u64)> {
    let mut epoch = 0;
    let mut last = None;
    seqs.map(|s| {
        if last.is_some_and(|l| s < l) {
            epoch += 1;
        }
        last = Some(s);
        (epoch, s)
    })
    .collect()
}

/// The listener line of a pose as the Rust subscriber saw it: (key, bits) of every float.
fn expected(p: &Pose) -> Vec<(&'static str, u64)> {
    let (ve, vn) = (p.velocity_enu[0], p.velocity_enu[1]);
    vec![
        ("t", (p.header.host_real_ns as f64 / 1e9).to_bits()),
        ("lat", p.lat_deg.to_bits()),
        ("lon", p.lon_deg.to_bits()),
        ("east", p.position_enu[0].to_bits()),
        ("north", p.position_enu[1].to_bits()),
        ("yaw", p.ypr[0].to_bits()),
        ("speed", (ve * ve + vn * vn).sqrt().to_bits()),
    ]
}

#[test]
fn listeners_in_four_languages_see_the_same_poses_and_outlive_an_estimator_restart() {
    examples(); // built before the drive starts
    // Fixed timing: one pose every 10 ms, so that "three periods" is 30 ms.
    let mut live = LiveDrive::start(
        "consumers",
        30.0,
        "[output]\nrate_hz = 100.0\ntiming = \"fixed\"",
    );
    let (domain, dir) = (live.domain.clone(), live.dir.clone());
    let args = ["--count", "1000000", "--timeout", "20", "--stale", "0.03"];
    let listeners: Vec<(&str, Collected)> = LANGUAGES
        .iter()
        .map(|l| {
            let name = format!("pose_listener_{l}");
            (*l, Collected::spawn(example(&name, &args, &domain)))
        })
        .collect();
    let follower = Collected::spawn(example(
        "path_follower_cpp",
        &[
            "--waypoints",
            dir.join("truth.csv").to_str().unwrap(),
            "--log-every",
            "10",
        ],
        &domain,
    ));
    let logger_out = dir.join("poses.npz");
    let logger = Collected::spawn(example(
        "pose_logger_py",
        &["--seconds", "3", "--out", logger_out.to_str().unwrap()],
        &domain,
    ));
    // Every listener under way (Python takes longest to start).
    let t1 = Instant::now();
    while listeners.iter().any(|(_, c)| c.lines().len() < 100) {
        assert!(
            t1.elapsed() < Duration::from_secs(20),
            "listeners silent: {:?}",
            listeners
                .iter()
                .map(|(l, c)| (l, c.lines().len(), c.stderr.lock().unwrap().clone()))
                .collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(50));
    }

    // SIGKILL the estimator; each listener notices, then resumes when it is back.
    live.kill_estimator();
    std::thread::sleep(Duration::from_millis(700));
    let stale_follower = follower.lines().len();
    live.start_estimator();
    let t2 = Instant::now();
    loop {
        let resumed = listeners.iter().all(|(_, c)| {
            c.events().iter().any(|e| e["event"] == "resumed")
                && epochs(c.lines().iter().map(|l| {
                    serde_json::from_str::<Value>(l).unwrap()["seq"]
                        .as_u64()
                        .unwrap()
                }))
                .iter()
                .filter(|(e, _)| *e == 1)
                .count()
                    >= 100
        });
        if resumed {
            break;
        }
        assert!(
            t2.elapsed() < Duration::from_secs(20),
            "a listener did not resume: {:?}",
            listeners
                .iter()
                .map(|(l, c)| (l, c.events()))
                .collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let follower_lines = follower.finish().0;
    let outputs: Vec<(&str, Vec<String>, Vec<String>)> = listeners
        .into_iter()
        .map(|(l, c)| {
            let (o, e) = c.finish();
            (l, o, e)
        })
        .collect();
    let record = live.finish_record();

    // Same poses, bit for bit.
    // Fixed timing: one pose per 10 ms period on the grid, none in between (event timing adds
    // one per input batch: ≈ 130 Hz). A late tick (a busy machine) is followed by the next one
    // on the grid, so the count over the run, not the shortest period, tells.
    let first_run: Vec<&Pose> = record
        .iter()
        .zip(epochs(record.iter().map(|p| p.header.seq)))
        .filter(|(_, (e, _))| *e == 0)
        .map(|(p, _)| p)
        .collect();
    let span_s = (first_run[first_run.len() - 1].header.host_mono_ns
        - first_run[0].header.host_mono_ns) as f64
        * 1e-9;
    let rate = (first_run.len() - 1) as f64 / span_s;
    let mut periods_ms: Vec<f64> = first_run
        .windows(2)
        .map(|w| (w[1].header.host_mono_ns - w[0].header.host_mono_ns) as f64 * 1e-6)
        .collect();
    periods_ms.sort_by(f64::total_cmp);
    let median = periods_ms[periods_ms.len() / 2];
    eprintln!(
        "fixed timing: {rate:.2} Hz over {span_s:.1} s, period median {median:.3} ms (min {:.3}, max {:.3})",
        periods_ms[0],
        periods_ms[periods_ms.len() - 1]
    );
    assert!((97.0..=101.0).contains(&rate), "fixed timing at {rate} Hz");
    assert!((9.9..10.1).contains(&median), "median period {median} ms");
    let keys = epochs(record.iter().map(|p| p.header.seq));
    let by_key: HashMap<(usize, u64), &Pose> = keys.iter().copied().zip(record.iter()).collect();
    for (lang, lines, stderr) in &outputs {
        let parsed: Vec<Value> = lines
            .iter()
            .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{lang}: {l}: {e}")))
            .collect();
        let their_keys = epochs(parsed.iter().map(|v| v["seq"].as_u64().unwrap()));
        let mut per_epoch = [0usize; 2];
        for (key, v) in their_keys.iter().zip(&parsed) {
            let p = by_key
                .get(key)
                .unwrap_or_else(|| panic!("{lang}: pose {key:?} not seen by the Rust subscriber"));
            for (k, bits) in expected(p) {
                let got = v[k]
                    .as_f64()
                    .unwrap_or_else(|| panic!("{lang}: {k} in {v}"));
                assert_eq!(got.to_bits(), bits, "{lang}: {k} of pose {key:?}: {v}");
            }
            assert_eq!(v["mode"], PoseMode::from_u8(p.mode).name(), "{lang}");
            assert_eq!(v["flags"].as_u64().unwrap(), p.flags as u64, "{lang}");
            let age = v["age_s"].as_f64().unwrap();
            assert!((0.0..5.0).contains(&age), "{lang}: age {age}");
            per_epoch[key.0.min(1)] += 1;
        }
        assert!(
            per_epoch[0] >= 100 && per_epoch[1] >= 100,
            "{lang}: {per_epoch:?} poses before/after the restart"
        );
        // Stale within three periods of the last pose (30 ms), plus scheduling on a busy CI
        // machine; then resumed.
        let events: Vec<Value> = stderr
            .iter()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect();
        let stale: Vec<f64> = events
            .iter()
            .filter(|e| e["event"] == "stale")
            .map(|e| e["silent_s"].as_f64().unwrap())
            .collect();
        eprintln!("{lang}: {per_epoch:?} poses matched; stale after {stale:?} s");
        assert!(!stale.is_empty(), "{lang}: no stale event: {stderr:?}");
        assert!(
            stale.iter().all(|s| (0.03..0.25).contains(s)),
            "{lang}: stale after {stale:?} s"
        );
        assert!(events.iter().any(|e| e["event"] == "resumed"), "{lang}");
    }

    // The follower commanded on good poses and refused on the stale one.
    let cmds: Vec<Value> = follower_lines
        .iter()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let engaged = cmds.iter().filter(|c| c["engaged"] == true).count();
    let refused: Vec<&Value> = cmds
        .iter()
        .skip(stale_follower.saturating_sub(60))
        .filter(|c| c["engaged"] == false && c["reason"] == "pose stale")
        .collect();
    assert!(engaged > 20, "follower engaged {engaged} times: {cmds:?}");
    assert!(!refused.is_empty(), "follower never refused a stale pose");
    assert!(refused.iter().all(|c| c["speed_mps"] == 0.0));
    assert!(
        cmds.iter()
            .filter(|c| c["engaged"] == true)
            .all(|c| c["steering_wheel_rad"].as_f64().unwrap().abs() < 13.0),
        "steering-wheel commands within the cart's range"
    );

    // The logger wrote what it received.
    let (log_out, log_err) = logger.finish();
    let summary = log_out.join(" ");
    assert!(
        summary.contains(" poses in ") && logger_out.exists(),
        "pose_logger: {log_out:?} {log_err:?}"
    );
    let n: usize = summary.split_whitespace().next().unwrap().parse().unwrap();
    assert!(n > 100, "pose_logger logged {n} poses in 3 s");
}

#[test]
fn python_mirrors_match_the_library() {
    let examples = examples();
    let o = Command::new(examples.join("venv/bin/python"))
        .args(["-m", "unittest", "discover", "-v", "-s"])
        .arg(repo().join("python/tests"))
        .env(
            "TROLLEY_LIBRARY",
            repo().join("target/sdk/usr/local/lib/libtrolley.so"),
        )
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("Ran 5 tests") && !err.contains("skipped"),
        "{err}"
    );
}

#[test]
fn listeners_keep_the_exit_codes_of_the_contract() {
    let domain = BusConfig::isolated();
    for l in LANGUAGES {
        let name = format!("pose_listener_{l}");
        let silent = example(&name, &["--timeout", "0.3"], &domain)
            .output()
            .unwrap();
        assert_eq!(
            silent.status.code(),
            Some(3),
            "{name} on a silent bus: {silent:?}"
        );
        for bad in [&["--count", "x"][..], &["--bogus"][..], &["--timeout"][..]] {
            let o = example(&name, bad, &domain).output().unwrap();
            assert_eq!(o.status.code(), Some(2), "{name} {bad:?}: {o:?}");
        }
    }
}

#[test]
fn a_consumer_running_as_another_user_gets_a_clear_error_not_a_hang() {
    if !trolley_tests::root_or_skip("a consumer run as another user") {
        return;
    }
    // The services' domain, created by this (root) process.
    let domain = BusConfig::isolated();
    let bus = Bus::open("services", &domain).unwrap();
    let _pub = bus.publisher::<Pose>(Topic::Pose).unwrap();
    // C and Rust (the Python listener is the C library's message through ctypes; its venv's
    // interpreter may live under a home directory that user cannot read).
    for l in ["c", "rs"] {
        let name = format!("pose_listener_{l}");
        let mut cmd = Command::new("setpriv");
        cmd.args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(examples().join(&name))
            .args(["--timeout", "10"]);
        domain.apply_to(&mut cmd);
        let started = Instant::now();
        let o = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{name} as nobody: {err}");
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "{name}: an error at once, not after the timeout"
        );
        assert!(
            err.contains("owned by uid 0") && err.contains("another user"),
            "{name}: the cause is named: {err}"
        );
    }
    let c = Command::new("setpriv")
        .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
        .arg(examples().join("pose_listener_c"))
        .envs([
            (trolley_bus::ENV_PREFIX, domain.prefix.as_str()),
            (trolley_bus::ENV_ROOT, domain.root.as_deref().unwrap()),
        ])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&c.stderr).contains("TROLLEY_E_PERMISSION"));
}
