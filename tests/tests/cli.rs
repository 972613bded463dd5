//! `trolley echo`, `hz` and `topics` against a test publisher.

use std::path::Path;
use std::time::Duration;
use trolley_bus::BusConfig;
use trolley_tests::{PATIENCE, Proc, json, workspace_bin};

fn publisher(domain: &BusConfig, rate: &str) -> Proc {
    let p = Proc::spawn(
        Path::new(env!("CARGO_BIN_EXE_trolley-test-publisher")),
        &["--rate", rate],
        domain,
    );
    assert_eq!(p.line(PATIENCE).as_deref(), Some("ready"));
    p
}

#[test]
fn echo_prints_every_field_as_json() {
    let domain = BusConfig::isolated();
    let _p = publisher(&domain, "100");
    let mut echo = Proc::spawn(
        &workspace_bin("trolley"),
        &["echo", "estimator/pose", "-n", "3"],
        &domain,
    );
    for _ in 0..3 {
        let v = json(&echo.line(PATIENCE).expect("a sample"));
        for key in [
            "header",
            "position_enu",
            "orientation",
            "ypr",
            "velocity_enu",
            "pose_covariance",
            "velocity_covariance",
            "lat_deg",
            "mode",
            "flags",
            "input_host_mono_ns",
        ] {
            assert!(v.get(key).is_some(), "missing {key}: {v}");
        }
        assert_eq!(v["pose_covariance"].as_array().unwrap().len(), 6);
        assert_eq!(v["mode"], 1);
    }
    assert!(echo.wait_exit(PATIENCE).unwrap().success());
}

#[test]
fn hz_measures_the_rate() {
    let domain = BusConfig::isolated();
    let _p = publisher(&domain, "100");
    let mut hz = Proc::spawn(
        &workspace_bin("trolley"),
        &["hz", "trolley/estimator/pose", "--json", "-n", "3"],
        &domain,
    );
    let mut rates = Vec::new();
    while let Some(l) = hz.line(PATIENCE) {
        let v = json(&l);
        assert_eq!(v["topic"], "trolley/estimator/pose");
        // The newest pose's age: the publisher sends every few ms, so well under a second
        // (a stamp mix-up — seconds since boot or since 1970 — would be far off).
        let age = v["age_s"].as_f64().unwrap();
        assert!((0.0..5.0).contains(&age), "age_s {age}");
        if let Some(r) = v["stats"]["rate_hz"].as_f64() {
            rates.push(r);
        }
    }
    assert!(hz.wait_exit(PATIENCE).unwrap().success());
    // A loose band: the machine is shared; this checks the arithmetic, not the scheduler.
    let last = *rates.last().expect("a rate was reported");
    assert!((50.0..150.0).contains(&last), "rate {last}");
}

#[test]
fn topics_lists_services_with_counts() {
    let domain = BusConfig::isolated();
    let _p = publisher(&domain, "10");
    let _echo = Proc::spawn(
        &workspace_bin("trolley"),
        &["echo", "trolley/estimator/pose"],
        &domain,
    );
    std::thread::sleep(Duration::from_millis(500));
    let out = std::process::Command::new(workspace_bin("trolley"))
        .args(["topics", "--json"])
        .env("TROLLEY_BUS_PREFIX", &domain.prefix)
        .env("TROLLEY_BUS_ROOT", domain.root.as_deref().unwrap())
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let pose = text
        .lines()
        .map(json)
        .find(|v| v["topic"] == "trolley/estimator/pose")
        .unwrap_or_else(|| panic!("pose not listed: {text}"));
    assert_eq!(pose["publishers"], 1);
    assert_eq!(pose["subscribers"], 1);
    assert_eq!(pose["type"], "trolley::Pose/v1");
}

#[test]
fn bad_usage_and_bad_config_exit_2_naming_the_problem() {
    let out = std::process::Command::new(workspace_bin("trolley"))
        .args(["echo", "trolley/no/such"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("trolley/no/such"));

    let dir = std::env::temp_dir().join(format!("trolley-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("bad.toml");
    std::fs::write(&cfg, "[bus]\nprefixx = \"x\"\n").unwrap();
    let out = std::process::Command::new(workspace_bin("trolley"))
        .args(["--config", cfg.to_str().unwrap(), "topics"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("prefixx") && err.lines().count() == 1, "{err}");
}
