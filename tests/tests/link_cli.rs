//! `trolley link config` and `trolley link run` without a network: the file the link reads,
//! the command line it gets, and the startup errors (exit 2, naming the flag or key).

use iceoryx2::prelude::SemanticString;
use std::process::{Command, Output};
use trolley_bus::BusConfig;
use trolley_tests::workspace_bin;

fn trolley(domain: &BusConfig, args: &[&str]) -> Output {
    let mut cmd = Command::new(workspace_bin("trolley"));
    cmd.args(args);
    domain.apply_to(&mut cmd);
    cmd.output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn zenoh_file() -> String {
    let p = std::env::temp_dir().join(format!("trolley-link-cli-{}.json5", std::process::id()));
    std::fs::write(&p, "{ mode: \"peer\" }").unwrap();
    p.display().to_string()
}

#[test]
fn the_link_config_is_this_domains_and_reads_back_in_iceoryx2() {
    let domain = BusConfig {
        prefix: "linkcli_".into(),
        root: Some("/tmp/trolley-linkcli/".into()),
        namespace: None,
    };
    let out = trolley(&domain, &["link", "config"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    let file = std::env::temp_dir().join(format!("trolley-link-cli-{}.toml", std::process::id()));
    std::fs::write(&file, &text).unwrap();
    let path = iceoryx2::prelude::FilePath::new(file.to_str().unwrap().as_bytes()).unwrap();
    let read = iceoryx2::config::Config::from_file(&path).unwrap();
    assert_eq!(read.global.prefix.as_bytes(), b"linkcli_");
    assert_eq!(read.global.root_path().as_bytes(), b"/tmp/trolley-linkcli/");
    assert!(read.defaults.publish_subscribe.enable_safe_overflow);
    let _ = std::fs::remove_file(file);
}

#[test]
fn the_link_carries_pose_and_health_and_wakes_on_publish_only_when_asked() {
    let cart = BusConfig {
        namespace: Some("cart7".into()),
        ..BusConfig::isolated()
    };
    let zenoh = zenoh_file();
    let bin = workspace_bin("trolley"); // any file: --dry-run does not start it
    let base = ["link", "run", "--dry-run", "--zenoh-config", &zenoh];
    let run = |extra: &[&str]| {
        let mut args = base.to_vec();
        args.extend_from_slice(&["--bin", bin.to_str().unwrap()]);
        args.extend_from_slice(extra);
        let out = trolley(&cart, &args);
        assert!(out.status.success(), "{}", stderr(&out));
        String::from_utf8(out.stdout).unwrap()
    };
    let plain = run(&[]);
    for want in [
        "\"--allow\" \"trolley/estimator/pose\"",
        "\"--allow\" \"*/trolley/*/health\"",
        "\"--reactive\"",
        "\"--poll\" \"10\"",
    ] {
        assert!(plain.contains(want), "{want} missing: {plain}");
    }
    assert!(!plain.contains("--listener"), "{plain}");
    assert!(
        !plain.contains("vn300/imu"),
        "raw inputs are opt-in: {plain}"
    );
    let woken = run(&["--wake-on-publish", "--raw", "--poll-ms", "50"]);
    assert!(
        woken.contains("\"--listener\" \"cart7/trolley/estimator/pose\""),
        "{woken}"
    );
    assert!(
        woken.contains("\"--listener\" \"cart7/trolley/vn300/imu\""),
        "{woken}"
    );
    assert!(woken.contains("\"--allow\" \"trolley/*\""), "{woken}");
    assert!(woken.contains("\"--poll\" \"50\""), "{woken}");
}

#[test]
fn startup_errors_exit_2_naming_the_flag_or_key() {
    let domain = BusConfig::isolated();
    let zenoh = zenoh_file();
    let cases: [(&[&str], &str); 4] = [
        (&["link", "run"], "--zenoh-config"),
        (
            &["link", "run", "--zenoh-config", "/nonexistent.json5"],
            "--zenoh-config /nonexistent.json5",
        ),
        (
            &[
                "link",
                "run",
                "--zenoh-config",
                &zenoh,
                "--bin",
                "/nonexistent",
            ],
            "--bin /nonexistent",
        ),
        (
            &["link", "run", "--zenoh-config", &zenoh, "--poll-ms", "0"],
            "link.poll_ms",
        ),
    ];
    for (args, named) in cases {
        let out = trolley(&domain, args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(stderr(&out).contains(named), "{args:?}: {}", stderr(&out));
    }
    // A bad vehicle namespace in the configuration file names its key.
    let cfg = std::env::temp_dir().join(format!("trolley-link-ns-{}.toml", std::process::id()));
    std::fs::write(&cfg, "[bus]\nnamespace = \"a/b\"\n").unwrap();
    let out = trolley(
        &domain,
        &["--config", cfg.to_str().unwrap(), "link", "config"],
    );
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("bus.namespace"), "{}", stderr(&out));
}

/// `trolley link run` is the link's health probe under systemd: READY=1 once the link's node is
/// on the bus, WATCHDOG=1 and STATUS= while it stays, STOPPING=1 and both gone on SIGTERM; a
/// SIGKILLed probe takes the link with it (no orphan bridging without supervision).
#[test]
fn the_probe_speaks_sd_notify_and_the_link_lives_and_dies_with_it() {
    use std::os::unix::net::UnixDatagram;
    use std::time::{Duration, Instant};
    let dir = std::env::temp_dir().join(format!("trolley-link-sd-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let sock = dir.join("notify");
    let rx = UnixDatagram::bind(&sock).unwrap();
    rx.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    // Loopback only, a port of its own, nobody to connect to.
    let port = 20_000 + std::process::id() % 20_000;
    let zenoh = dir.join("zenoh.json5");
    std::fs::write(
        &zenoh,
        format!(
            "{{ mode: \"peer\", listen: {{ endpoints: [\"tcp/127.0.0.1:{port}\"] }}, \
             scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }} }}"
        ),
    )
    .unwrap();
    let domain = BusConfig::isolated();
    let start = |sock: &std::path::Path| {
        let mut cmd = Command::new(workspace_bin("trolley"));
        cmd.args(["link", "run", "--zenoh-config", zenoh.to_str().unwrap()])
            .args(["--bin", trolley_tests::link::link_bin().to_str().unwrap()])
            .args(["--workdir", dir.join("work").to_str().unwrap()])
            .env("NOTIFY_SOCKET", sock)
            .env("WATCHDOG_USEC", "2000000")
            .stdout(std::process::Stdio::null());
        domain.apply_to(&mut cmd);
        cmd.spawn().unwrap()
    };
    let links = || {
        let out = Command::new("pgrep")
            .args(["-f", "iox2-link-tunnel-zenoh"])
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter(|pid| {
                std::fs::read_link(format!("/proc/{pid}/cwd"))
                    .is_ok_and(|cwd| cwd == dir.join("work"))
            })
            .count()
    };
    let mut probe = start(&sock);
    let mut got = Vec::new();
    let mut buf = [0u8; 512];
    let end = Instant::now() + Duration::from_secs(20);
    while Instant::now() < end && !got.iter().any(|m: &String| m == "WATCHDOG=1") {
        if let Ok(n) = rx.recv(&mut buf) {
            got.push(String::from_utf8_lossy(&buf[..n]).to_string());
        }
    }
    assert!(got.iter().any(|m| m == "READY=1"), "{got:?}");
    assert!(
        got.iter().any(|m| m.contains("on the bus")),
        "a STATUS= saying the link is on the bus: {got:?}"
    );
    assert_eq!(links(), 1, "the link runs as the probe's child");
    // SIGTERM: both end, STOPPING=1 said.
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(probe.id() as i32, libc::SIGTERM) };
    assert!(probe.wait().unwrap().success());
    while let Ok(n) = rx.recv(&mut buf) {
        got.push(String::from_utf8_lossy(&buf[..n]).to_string());
    }
    assert_eq!(
        got.last().map(String::as_str),
        Some("STOPPING=1"),
        "{got:?}"
    );
    assert_eq!(links(), 0, "the link stopped with the probe");
    // SIGKILL of the probe: the link dies with it.
    let mut probe = start(std::path::Path::new("/nonexistent"));
    let end = Instant::now() + Duration::from_secs(20);
    while links() == 0 && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(links(), 1);
    probe.kill().unwrap();
    probe.wait().unwrap();
    let end = Instant::now() + Duration::from_secs(5);
    while links() > 0 && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(links(), 0, "an orphaned link would bridge unsupervised");
    domain.remove_files();
    let _ = std::fs::remove_dir_all(&dir);
}
