//! Every binary: an unknown key, a wrong type, or a value out of range in `--config`, and a bad
//! flag, give exit code 2 and one line on stderr that names it (besides the log's warnings, such
//! as one per flat key of before the sub-tables, which name the key that replaces it).

use trolley_tests::workspace_bin;

fn check(bin: &str, toml: &str, needle: &str) {
    let dir = std::env::temp_dir().join(format!("trolley-badcfg-{}-{}", std::process::id(), bin));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("c.toml");
    std::fs::write(&cfg, toml).unwrap();
    let out = std::process::Command::new(workspace_bin(bin))
        .args(["--config", cfg.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{bin} with {toml:?}: {err}");
    assert!(
        err.contains(needle),
        "{bin} with {toml:?}: {err:?} does not name {needle:?}"
    );
    let (warnings, reason): (Vec<&str>, Vec<&str>) =
        err.trim().lines().partition(|l| l.contains("WARN"));
    assert_eq!(reason.len(), 1, "{bin}: one line, got {err:?}");
    assert!(
        warnings.iter().all(|w| w.contains(" is now ")),
        "{bin}: only the renamed keys warn: {err:?}"
    );
}

#[test]
fn vn300_config_errors() {
    for (toml, needle) in [
        ("[serial]\nbuad = 1\n", "buad"),
        ("[serial]\nbaud = \"fast\"\n", "baud"),
        ("[serial]\nbaud = 12345\n", "serial.baud"),
        ("[sensor]\nsensor_port = 3\n", "sensor.sensor_port"),
        ("[sensor]\nimu_output_hz = 10\n", "sensor.imu_output_hz"),
        (
            "[health]\nsilence_timeout_s = -1\n",
            "health.silence_timeout_s",
        ),
        ("[nope]\n", "nope"),
    ] {
        check("trolley-vn300", toml, needle);
    }
}

#[test]
fn pacmod_config_errors() {
    for (toml, needle) in [
        ("[can]\nsorce = \"can0\"\n", "sorce"),
        ("[pacmod]\nprotocol = \"pacmod4\"\n", "pacmod.protocol"),
        ("[pacmod]\ndbc = \"99.0\"\n", "pacmod.dbc"),
        ("[vehicle]\nsteering_ratio = 0\n", "vehicle.steering_ratio"),
        (
            "[vehicle]\nsteering_map = \"spline\"\n",
            "vehicle.steering_map",
        ),
        ("[can]\nburst_gap_s = 1.0\n", "can.burst_gap_s"),
        ("[can]\nsource = \"a/b\"\n", "can.source"),
    ] {
        check("trolley-pacmod", toml, needle);
    }
}

#[test]
fn estimator_config_errors() {
    for (toml, needle) in [
        ("[estimator]\nwheelbase = 3\n", "wheelbase"),
        ("[estimator]\nmode = \"fast\"\n", "fast"),
        // A flat key of before the sub-tables: the error names the key and how it was written.
        (
            "[estimator]\nwheelbase_m = -3\n",
            "vehicle.wheelbase_m = -3: must be within 0.1 … 20 m (written as estimator.wheelbase_m)",
        ),
        ("[vehicle]\nwheelbase_m = -3\n", "vehicle.wheelbase_m"),
        (
            "[estimator.gating]\ngate_p = 2\n",
            "estimator.gating.gate_p",
        ),
        ("[estimator]\ngate_p = 2\n", "written as estimator.gate_p"),
        (
            "[estimator.datum]\nlat_deg = 40.0\n",
            "estimator.datum.lat_deg",
        ),
        (
            "[estimator.stationary]\nmoving_speed = 0.01\n",
            "estimator.stationary.moving_speed",
        ),
        ("[estimator.ins]\nwhite = 0.1\n", "white"),
        ("[output]\nrate_hz = 0\n", "output.rate_hz"),
    ] {
        check("trolley-estimator", toml, needle);
    }
}

#[test]
fn bad_flags_exit_2() {
    for (bin, args) in [
        ("trolley-vn300", vec!["--baud", "7"]),
        ("trolley-pacmod", vec!["--protocol", "x"]),
        ("trolley-estimator", vec!["--mode", "x"]),
        ("trolley-estimator", vec!["--dimensions", "4"]),
        (
            "trolley",
            vec![
                "replay",
                "--mode",
                "x",
                "--out",
                "/tmp/x.csv",
                "--can",
                "/dev/null",
            ],
        ),
        (
            "trolley",
            vec![
                "replay",
                "--dimensions",
                "1",
                "--out",
                "/tmp/x.csv",
                "--can",
                "/dev/null",
            ],
        ),
    ] {
        let out = std::process::Command::new(workspace_bin(bin))
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(2),
            "{bin} {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("--") && err.trim().lines().count() == 1,
            "{bin}: {err}"
        );
    }
}
