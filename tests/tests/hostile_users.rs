//! What an adversarial user does to the commands (round 2 of docs/faults.md): each case failed
//! on the `main` before its fix — a file deleted, a panic, an output clobbered or left
//! half-written, a process that cannot be stopped or outlives its parent, a value that breaks
//! the filter, a second service on a domain — and now gets a clear error and loses nothing.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};
use trolley_tests::workspace_bin;

/// A fresh directory for one case.
fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("trolley-hostile-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// What a command did.
struct Ran {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Ran {
    fn no_panic(&self) -> &Self {
        assert!(
            self.code != Some(101) && !self.stderr.contains("panicked"),
            "panicked: {}",
            self.stderr
        );
        self
    }
}

/// Runs `trolley` with `args` and the environment `env`, in an isolated bus domain; at most
/// `timeout`, then killed (the code is then `None`).
fn trolley_env(args: &[&str], env: &[(&str, &str)], timeout: Duration) -> Ran {
    let mut cmd = Command::new(workspace_bin("trolley"));
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    trolley_bus::BusConfig::isolated().apply_to(&mut cmd);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let mut child = cmd.spawn().unwrap();
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let out = child.wait_with_output().unwrap();
    Ran {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

fn trolley(args: &[&str]) -> Ran {
    trolley_env(args, &[], Duration::from_secs(60))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Ten seconds of the simulated drive as captures (made once).
fn drive() -> &'static Path {
    static DRIVE: OnceLock<PathBuf> = OnceLock::new();
    DRIVE.get_or_init(|| {
        let d = dir("drive");
        let r = trolley(&["sim", "--fast", "--seconds", "10", "--out", s(&d)]);
        assert_eq!(r.code, Some(0), "{}", r.stderr);
        d
    })
}

/// `trolley replay --vn300 VN300 --can CAN --out OUT`.
fn replay(vn300: &Path, can: &Path, out: &Path) -> Ran {
    trolley(&[
        "replay",
        "--vn300",
        s(vn300),
        "--can",
        s(can),
        "--out",
        s(out),
    ])
}

/// `trolley export --vn300 VN300 --can CAN --mcap MCAP`.
fn export(vn300: &Path, can: &Path, mcap: &Path) -> Ran {
    trolley(&[
        "export",
        "--vn300",
        s(vn300),
        "--can",
        s(can),
        "--mcap",
        s(mcap),
    ])
}

fn cap() -> PathBuf {
    drive().join("vn300.cap")
}

fn log() -> PathBuf {
    drive().join("pacmod.log")
}

/// The names in `d`.
fn entries(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn sim_never_replaces_a_file_with_its_pty_link() {
    let d = dir("sim-link");
    let precious = d.join("precious.txt");
    std::fs::write(&precious, "keep me\n").unwrap();
    let out = d.join("out");
    for (target, why) in [
        (precious.clone(), "not a symbolic link"),
        (d.join("missing/vn300"), "No such file"),
        (d.clone(), "not a symbolic link"),
    ] {
        let can = d.join("can.sock");
        let r = trolley(&[
            "sim",
            "--seconds",
            "1",
            "--vn300",
            s(&target),
            "--can",
            s(&can),
            "--out",
            s(&out),
        ]);
        r.no_panic();
        assert_eq!(r.code, Some(2), "{}: {}", target.display(), r.stderr);
        assert!(
            r.stderr.contains("--vn300") && r.stderr.contains(why),
            "{}",
            r.stderr
        );
    }
    assert_eq!(std::fs::read_to_string(&precious).unwrap(), "keep me\n");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_live_sim_nobody_reads_stops_on_sigterm() {
    let d = dir("sim-unread");
    let mut cmd = Command::new(workspace_bin("trolley"));
    cmd.args(["sim", "--seconds", "60", "--out"])
        .arg(d.join("out"))
        .arg("--vn300")
        .arg(d.join("vn300"))
        .arg("--can")
        .arg(d.join("can.sock"))
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    trolley_bus::BusConfig::isolated().apply_to(&mut cmd);
    let mut child = cmd.spawn().unwrap();
    // Nobody opens the pty: within a second its buffer is full.
    let link = d.join("vn300");
    let t0 = Instant::now();
    while !link.exists() && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(2));
    // SAFETY: kill(2) on our child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let t = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break Some(st);
        }
        if t.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.is_some(), "still running 10 s after SIGTERM");
    assert!(!link.exists(), "the pty link is removed at exit");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_closed_stdout_ends_a_command_quietly() {
    for args in [
        &["config", "keys", "--format", "toml"][..],
        &["link", "config"][..],
        &["vn300", "decode"][..],
    ] {
        let mut args: Vec<String> = args.iter().map(|a| a.to_string()).collect();
        if args[0] == "vn300" {
            args.push(cap().display().to_string());
        }
        let mut cmd = Command::new(workspace_bin("trolley"));
        cmd.args(&args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        trolley_bus::BusConfig::isolated().apply_to(&mut cmd);
        let mut child = cmd.spawn().unwrap();
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

#[test]
fn outputs_are_whole_or_absent_and_devices_and_pipes_are_accepted() {
    let d = dir("outputs");
    // /dev/null takes a replay, an export, a record's worth (fsync would fail on it).
    let r = replay(&cap(), &log(), Path::new("/dev/null"));
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let r = export(&cap(), &log(), Path::new("/dev/null"));
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    // A replay that finds nothing valid leaves an existing --out as it was, and nothing else.
    let out = d.join("poses.csv");
    std::fs::write(&out, "old poses\n").unwrap();
    let junk = d.join("junk.cap");
    std::fs::write(&junk, "nothing of a capture\n".repeat(100)).unwrap();
    let r = trolley(&["replay", "--vn300", s(&junk), "--out", s(&out)]);
    r.no_panic();
    assert_ne!(r.code, Some(0), "{}", r.stderr);
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "old poses\n");
    // An export that fails leaves no MCAP.
    let mcap = d.join("drive.mcap");
    let r = export(&junk, &log(), &mcap);
    r.no_panic();
    assert_ne!(r.code, Some(0), "{}", r.stderr);
    assert!(!mcap.exists(), "a failed export left {}", mcap.display());
    assert_eq!(
        entries(&d),
        ["junk.cap", "poses.csv"],
        "no temporary file left"
    );
    // A full disk: one error, not one per message.
    let r = export(&cap(), &log(), Path::new("/dev/full"));
    r.no_panic();
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert!(
        r.stderr.lines().count() < 10 && r.stderr.contains("--mcap /dev/full"),
        "{}",
        r.stderr
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn plot_never_writes_over_its_input_and_ends_on_absurd_coordinates() {
    let d = dir("plot");
    let poses = d.join("poses.csv");
    let r = replay(&cap(), &log(), &poses);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let before = std::fs::read(&poses).unwrap();
    let r = trolley(&["plot", "--poses", s(&poses), "--out", s(&poses)]);
    r.no_panic();
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("would be overwritten"), "{}", r.stderr);
    assert_eq!(std::fs::read(&poses).unwrap(), before);
    // A missing input is bad usage naming its flag.
    let r = trolley(&[
        "plot",
        "--poses",
        s(&d.join("none.csv")),
        "--out",
        s(&d.join("x.svg")),
    ]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("--poses"), "{}", r.stderr);
    // Coordinates at ±1.7e308: the plot is drawn (without them) and the command ends.
    let text = String::from_utf8(before).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let head: Vec<&str> = lines[0].split(',').collect();
    let east = head.iter().position(|h| *h == "east").unwrap();
    for (k, line) in lines.iter_mut().enumerate().skip(1).step_by(50) {
        let mut f: Vec<String> = line.split(',').map(str::to_string).collect();
        f[east] = if k % 2 == 0 { "1.7e308" } else { "-1.7e308" }.into();
        *line = f.join(",");
    }
    let absurd = d.join("absurd.csv");
    std::fs::write(&absurd, lines.join("\n") + "\n").unwrap();
    let svg = d.join("absurd.svg");
    let r = trolley_env(
        &["plot", "--poses", s(&absurd), "--out", s(&svg)],
        &[],
        Duration::from_secs(60),
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(svg.exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn estimator_keys_that_would_break_the_filter_are_refused_naming_them() {
    let d = dir("keys");
    for (toml, key) in [
        (
            "[estimator.process_noise]\naccel = 5e-324\n",
            "estimator.process_noise.accel",
        ),
        (
            "[estimator.process_noise]\naccel = 1.79e308\n",
            "estimator.process_noise.accel",
        ),
        (
            "[estimator.timing]\nmax_dt_s = 1e-300\n",
            "estimator.timing.max_dt_s",
        ),
        (
            "[estimator.timing]\nhistory_s = 3600\n",
            "estimator.timing.history_s",
        ),
        (
            "[estimator.timing]\nhistory_s = 1e300\n",
            "estimator.timing.history_s",
        ),
    ] {
        let cfg = d.join("bad.toml");
        std::fs::write(&cfg, toml).unwrap();
        let r = trolley(&[
            "--config",
            s(&cfg),
            "replay",
            "--vn300",
            s(&cap()),
            "--out",
            s(&d.join("p.csv")),
        ]);
        r.no_panic();
        assert_eq!(r.code, Some(2), "{toml}: {}", r.stderr);
        assert!(r.stderr.contains(key), "{toml}: {}", r.stderr);
        assert_eq!(r.stderr.trim().lines().count(), 1, "{}", r.stderr);
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn whole_files_are_read_within_a_bound() {
    // /dev/zero as the configuration or the scenario: refused at once, not read into memory.
    let t = Instant::now();
    let r = trolley(&["--config", "/dev/zero", "config", "keys"]);
    r.no_panic();
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("larger than"), "{}", r.stderr);
    let d = dir("bounded");
    let r = trolley(&[
        "sim",
        "--fast",
        "--scenario",
        "/dev/zero",
        "--seconds",
        "1",
        "--out",
        s(&d),
    ]);
    r.no_panic();
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("--scenario"), "{}", r.stderr);
    assert!(t.elapsed() < Duration::from_secs(30));
    // A scenario with a key the simulator does not know is refused naming it.
    let scenario = d.join("s.toml");
    std::fs::write(
        &scenario,
        "name = \"x\"\n[[segments]]\nseconds = 5\nspeed = 2\nsteering = 0\nsped = 3\n",
    )
    .unwrap();
    let r = trolley(&[
        "sim",
        "--fast",
        "--scenario",
        s(&scenario),
        "--seconds",
        "1",
        "--out",
        s(&d),
    ]);
    assert_ne!(r.code, Some(0), "{}", r.stderr);
    assert!(r.stderr.contains("sped"), "{}", r.stderr);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn export_reads_fifos_once() {
    let d = dir("fifo");
    let (vn, can) = (d.join("vn300.fifo"), d.join("can.fifo"));
    for f in [&vn, &can] {
        let c = std::ffi::CString::new(s(f)).unwrap();
        // SAFETY: mkfifo(3) with a NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    }
    let feed = |fifo: PathBuf, from: PathBuf| {
        std::thread::spawn(move || {
            let bytes = std::fs::read(from).unwrap();
            let mut w = std::fs::OpenOptions::new().write(true).open(fifo).unwrap();
            let _ = w.write_all(&bytes);
        })
    };
    let (a, b) = (feed(vn.clone(), cap()), feed(can.clone(), log()));
    let mcap = d.join("drive.mcap");
    let r = export(&vn, &can, &mcap);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let _ = (a.join(), b.join());
    // As many messages as from the files themselves.
    let direct = d.join("direct.mcap");
    let f = export(&cap(), &log(), &direct);
    assert_eq!(f.code, Some(0), "{}", f.stderr);
    assert_eq!(r.stdout, f.stdout, "the message counts");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bus_names_are_checked_before_iceoryx2_sees_them() {
    let long = "p".repeat(200);
    let long_root = format!("/tmp/{}/", "r".repeat(90));
    for (var, value, says) in [
        ("TROLLEY_BUS_PREFIX", long.as_str(), "TROLLEY_BUS_PREFIX"),
        ("TROLLEY_BUS_PREFIX", "ü_", "not a bus prefix"),
        ("TROLLEY_BUS_ROOT", "relative/root", "not an absolute path"),
        ("TROLLEY_BUS_ROOT", long_root.as_str(), "unix socket"),
    ] {
        let r = trolley_env(&["topics"], &[(var, value)], Duration::from_secs(30));
        r.no_panic();
        assert_eq!(r.code, Some(2), "{var}={value}: {}", r.stderr);
        assert!(r.stderr.contains(says), "{var}={value}: {}", r.stderr);
    }
    assert!(
        std::fs::read_dir("/dev/shm").unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .starts_with("ppppp")),
        "files left in /dev/shm"
    );
}

#[test]
fn exec_without_a_service_is_bad_usage() {
    let r = trolley(&["exec"]);
    r.no_panic();
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("exec"), "{}", r.stderr);
}

#[test]
fn a_second_estimator_on_a_domain_is_refused_naming_the_first() {
    let domain = trolley_bus::BusConfig::isolated();
    let spawn = || {
        let mut cmd = Command::new(workspace_bin("trolley-estimator"));
        cmd.stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        domain.apply_to(&mut cmd);
        cmd.spawn().unwrap()
    };
    let mut first = spawn();
    // The first holds the lock once its bus is open.
    let lock = PathBuf::from(format!(
        "{}{}estimator.lock",
        domain.root_path(),
        domain.prefix
    ));
    let t0 = Instant::now();
    while !std::fs::read_to_string(&lock).is_ok_and(|t| t.trim() == first.id().to_string()) {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the first never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let second = spawn().wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("already runs") && stderr.contains(&first.id().to_string()),
        "{stderr}"
    );
    // SIGKILL frees it: the next starts without any cleanup.
    first.kill().unwrap();
    first.wait().unwrap();
    let mut third = spawn();
    let t0 = Instant::now();
    while !std::fs::read_to_string(&lock).is_ok_and(|t| t.trim() == third.id().to_string()) {
        assert!(
            third.try_wait().unwrap().is_none(),
            "the third exited: the lock was not freed"
        );
        assert!(t0.elapsed() < Duration::from_secs(20));
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = third.kill();
    let _ = third.wait();
    domain.remove_files();
}

#[test]
fn a_killed_demo_takes_its_children_with_it() {
    let d = dir("demo-kill");
    let mut cmd = Command::new(workspace_bin("trolley"));
    cmd.args(["demo", "--seconds", "60", "--quiet", "--out"])
        .arg(d.join("out"))
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let mut demo = cmd.spawn().unwrap();
    let children = |pid: u32| -> Vec<u32> {
        let path = format!("/proc/{pid}/task/{pid}/children");
        std::fs::read_to_string(path)
            .unwrap_or_default()
            .split_whitespace()
            .filter_map(|p| p.parse().ok())
            .collect()
    };
    let t0 = Instant::now();
    let kids = loop {
        let k = children(demo.id());
        if k.len() >= 4 {
            break k;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "children: {k:?}");
        std::thread::sleep(Duration::from_millis(100));
    };
    demo.kill().unwrap();
    demo.wait().unwrap();
    let alive = |p: &u32| {
        std::fs::read_to_string(format!("/proc/{p}/stat")).is_ok_and(|st| !st.contains(") Z "))
    };
    let t0 = Instant::now();
    while kids.iter().any(alive) {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "still running 10 s after the demo's SIGKILL: {:?}",
            kids.iter().filter(|p| alive(p)).collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let run = PathBuf::from(format!("/tmp/tdemo{}", demo.id()));
    // The next demo removes what the killed one left.
    let r = trolley(&[
        "demo",
        "--seconds",
        "1",
        "--quiet",
        "--out",
        s(&d.join("out2")),
    ]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(!run.exists(), "{} left behind", run.display());
    let _ = std::fs::remove_dir_all(&d);
}

/// The capture `path` with the stamps of lines `lines` (1-based, inclusive) moved by `by_s`.
fn restamp(path: &Path, lines: std::ops::RangeInclusive<usize>, by_s: i64, out: &Path) {
    let text = std::fs::read_to_string(path).unwrap();
    let moved: Vec<String> = text
        .lines()
        .enumerate()
        .map(|(k, l)| {
            if !lines.contains(&(k + 1)) {
                return l.to_string();
            }
            let (stamp, rest) = l[1..].split_once(')').unwrap();
            let (sec, frac) = stamp.split_once('.').unwrap();
            format!("({}.{frac}){rest}", sec.parse::<i64>().unwrap() + by_s)
        })
        .collect();
    std::fs::write(out, moved.join("\n") + "\n").unwrap();
}

/// The rows of a poses.csv and its last row's time, s.
fn rows(poses: &Path) -> (usize, f64) {
    let text = std::fs::read_to_string(poses).unwrap();
    let last = text.lines().last().unwrap();
    (
        text.lines().count() - 1,
        last.split(',').next().unwrap().parse().unwrap(),
    )
}

#[test]
fn a_burst_of_far_stamps_is_skipped_and_counted_never_the_rest_of_the_drive() {
    let d = dir("far");
    let clean = d.join("clean.csv");
    let r = replay(&cap(), &log(), &clean);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let (clean_rows, clean_end) = rows(&clean);
    // Two adjacent VN-300 lines an hour ahead; a block of CAN frames an hour ahead.
    let (vn, can) = (d.join("ahead.cap"), d.join("ahead.log"));
    restamp(&cap(), 300..=301, 3600, &vn);
    restamp(&log(), 1000..=1100, 3600, &can);
    for (v, c, flag) in [(&vn, &log(), "--vn300"), (&cap(), &can, "--can")] {
        let out = d.join("poses.csv");
        let r = replay(v, c, &out);
        assert_eq!(r.code, Some(0), "{}", r.stderr);
        assert!(
            r.stderr.contains(flag) && r.stderr.contains("far from its neighbours"),
            "the skipped lines are reported: {}",
            r.stderr
        );
        let (n, end) = rows(&out);
        assert!(
            n + 5 >= clean_rows && (end - clean_end).abs() < 0.5,
            "{flag}: {n} rows ending at {end} s, the clean drive {clean_rows} ending at {clean_end} s"
        );
    }
    // A recorder booted before NTP: the first 200 lines of both files stamped 1970.
    let (vn, can) = (d.join("boot.cap"), d.join("boot.log"));
    restamp(&cap(), 1..=200, -1_699_999_000, &vn);
    restamp(&log(), 1..=200, -1_699_999_000, &can);
    let out = d.join("boot.csv");
    let r = replay(&vn, &can, &out);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(
        r.stderr.contains("(1000."),
        "the 1970 lines are reported: {}",
        r.stderr
    );
    let (_, end) = rows(&out);
    assert!((end - clean_end).abs() < 0.5, "{end} vs {clean_end}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_unix_socket_path_too_long_is_refused_at_start() {
    let long = format!("unix:/tmp/{}", "s".repeat(110));
    let mut cmd = Command::new(workspace_bin("trolley-pacmod"));
    cmd.args(["--can", &long])
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    trolley_bus::BusConfig::isolated().apply_to(&mut cmd);
    let child = cmd.spawn().unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--can") || stderr.contains("can.source"),
        "{stderr}"
    );
    assert!(stderr.contains("unix socket path"), "{stderr}");
}

/// A small tmpfs, unmounted when dropped; `None` where mounting is not permitted (never under
/// CI, where this machine's image allows it).
struct TinyDisk(PathBuf);

impl TinyDisk {
    fn mount(name: &str, kib: u32) -> Option<TinyDisk> {
        Self::mount_with(name, &format!("size={kib}k"))
    }

    /// With the mount options `options` (`ro,size=64k`).
    fn mount_with(name: &str, options: &str) -> Option<TinyDisk> {
        let d = dir(name);
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", options, "tmpfs"])
            .arg(&d)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            assert!(
                std::env::var_os("CI").is_none(),
                "mounting a tmpfs failed under CI"
            );
            eprintln!("skipped: mounting a tmpfs is not permitted here");
            return None;
        }
        Some(TinyDisk(d))
    }
}

impl Drop for TinyDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn a_full_disk_is_an_error_naming_the_file_and_leaves_the_old_output() {
    let Some(disk) = TinyDisk::mount("tiny", 64) else {
        return;
    };
    // The simulator's files fill 64 KiB within seconds of driving.
    let out = disk.0.join("drive");
    let r = trolley(&["sim", "--fast", "--seconds", "60", "--out", s(&out)]);
    r.no_panic();
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert!(
        r.stderr.contains(&format!("--out {}/", out.display()))
            && r.stderr.contains("No space left"),
        "{}",
        r.stderr
    );
    // A replay onto the full disk fails and leaves the old file as it was.
    let _ = std::fs::remove_dir_all(&out);
    let old = disk.0.join("poses.csv");
    std::fs::write(&old, "old poses\n").unwrap();
    let filler = disk.0.join("filler");
    let _ = std::fs::write(&filler, vec![0u8; 60 * 1024]);
    let r = replay(&cap(), &log(), &old);
    r.no_panic();
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert!(
        r.stderr.contains("--out") && r.stderr.contains("writing failed"),
        "{}",
        r.stderr
    );
    assert_eq!(std::fs::read_to_string(&old).unwrap(), "old poses\n");
    assert_eq!(
        entries(&disk.0),
        ["filler", "poses.csv"],
        "no temporary file left"
    );
}

/// Peak resident memory of `trolley args`, KiB (wait4's rusage of that child alone).
fn peak_kib(args: &[&str]) -> (i32, i64) {
    // Reaped by wait4 below, which also gives the rusage `Child::wait` does not.
    #[allow(clippy::zombie_processes)]
    let child = Command::new(workspace_bin("trolley"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut status = 0;
    // SAFETY: rusage is plain data; all-zero is a valid value.
    let mut usage = unsafe { std::mem::zeroed::<libc::rusage>() };
    // SAFETY: wait4(2) on our own child with valid out-pointers.
    let pid = unsafe { libc::wait4(child.id() as i32, &mut status, 0, &mut usage) };
    assert_eq!(pid, child.id() as i32);
    (libc::WEXITSTATUS(status), usage.ru_maxrss)
}

#[test]
fn plot_reads_a_large_poses_file_in_bounded_memory() {
    let d = dir("plot-large");
    // 400,000 rows (an hour at 100 Hz and more): 56 MB of text.
    let poses = d.join("poses.csv");
    let mut w = std::io::BufWriter::new(std::fs::File::create(&poses).unwrap());
    writeln!(w, "t,east,north,mode,pad").unwrap();
    for k in 0..400_000u32 {
        let t = f64::from(k) * 0.01;
        writeln!(
            w,
            "{t:.2},{:.4},{:.4},ins,{}",
            (t * 0.1).cos() * 50.0,
            (t * 0.1).sin() * 50.0,
            "x".repeat(100)
        )
        .unwrap();
    }
    drop(w);
    let size_mb = std::fs::metadata(&poses).unwrap().len() >> 20;
    let (code, kib) = peak_kib(&["plot", "--poses", s(&poses), "--out", s(&d.join("p.png"))]);
    eprintln!("plot of a {size_mb} MB poses.csv: peak {} MiB", kib >> 10);
    assert_eq!(code, 0);
    // The rows' numbers (400,000 points, a few copies for the figure's series) and the
    // bitmap, never the text, which it held before (1.48 GB for an 81 MB file). Measured 56 MiB
    // for this 49 MB file; bound 1.6× that.
    assert!(kib < 90 << 10, "{kib} KiB for a {size_mb} MB file");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_far_burst_does_not_stall_a_realtime_replay() {
    // Two lines an hour ahead: `replay --realtime` published all but a few inputs and then
    // waited 11.6 days; it now ends with the drive (10 s).
    let d = dir("far-realtime");
    let vn = d.join("ahead.cap");
    restamp(&cap(), 300..=301, 3600, &vn);
    let t0 = Instant::now();
    let r = trolley_env(
        &[
            "replay",
            "--realtime",
            "--vn300",
            s(&vn),
            "--can",
            s(&log()),
            "--out",
            s(&d.join("p.csv")),
        ],
        &[],
        Duration::from_secs(60),
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(r.stderr.contains("published"), "{}", r.stderr);
    assert!(t0.elapsed() < Duration::from_secs(40), "{:?}", t0.elapsed());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_read_only_bus_root_is_refused_saying_what_to_change() {
    let Some(disk) = TinyDisk::mount_with("ro-root", "ro,size=64k") else {
        return;
    };
    let root = format!("{}/", disk.0.display());
    let r = trolley_env(
        &["topics"],
        &[("TROLLEY_BUS_ROOT", &root)],
        Duration::from_secs(30),
    );
    r.no_panic();
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    // Not iceoryx2's "NodeCreationFailure::InternalError": the root, the cause, the remedy.
    assert!(
        r.stderr.contains(&root)
            && r.stderr.contains("Read-only file system")
            && r.stderr.contains("set another root"),
        "{}",
        r.stderr
    );
}
