//! `trolley demo` headless for 30 s of simulated driving: the fused pose beats the INS and raw
//! GNSS, stays put at rest while the INS wanders, no input is lost between the processes; a
//! replay of the demo's captures is deterministic and reproduces the demo's offline raw-mode
//! result byte for byte; the estimator's record of the live run replays to the live
//! `poses.csv` byte for byte, and so does its `demo.mcap` the raw-mode result; the figures
//! have titles, axes and legends.

use trolley_tests::workspace_bin;

#[test]
fn demo_summary_and_replay() {
    let out = std::env::temp_dir().join(format!("trolley-demo-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut demo = std::process::Command::new(workspace_bin("trolley"))
        .args([
            "demo",
            // 60 s: the loop's underpass is at 36–42 s. In the first 30 s of open sky the
            // realistic INS is off by only 7 cm (its wander starts at zero) and the fused pose
            // is level with it (8 cm), not better.
            "--seconds",
            "60",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The demo says how to attach to its private bus; `trolley echo` then sees its poses.
    let stderr = std::io::BufReader::new(demo.stderr.take().unwrap());
    let (tx, rx) = std::sync::mpsc::channel();
    let relay = std::thread::spawn(move || {
        use std::io::BufRead;
        for line in stderr.lines().map_while(Result::ok) {
            if line.trim_start().starts_with("export ") {
                let _ = tx.send(line.clone());
            }
            eprintln!("{line}");
        }
    });
    let exports = rx
        .recv_timeout(std::time::Duration::from_secs(30))
        .expect("the demo prints the command to attach");
    let mut echo = std::process::Command::new(workspace_bin("trolley"));
    echo.args(["echo", "estimator/pose", "-n", "3", "--seconds", "30"]);
    for kv in exports
        .trim_start()
        .trim_start_matches("export ")
        .split_whitespace()
    {
        let (k, v) = kv.split_once('=').unwrap();
        echo.env(k, v);
    }
    let echoed = echo.output().unwrap();
    let poses: Vec<serde_json::Value> = String::from_utf8_lossy(&echoed.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    assert_eq!(poses.len(), 3, "trolley echo on the demo's bus: {echoed:?}");
    assert_eq!(
        std::fs::read_to_string(out.join("bus.env")).unwrap().trim(),
        exports.trim()
    );
    let status = demo.wait().unwrap();
    relay.join().unwrap();
    assert!(status.success());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    eprintln!("{summary:#}");
    let f = |a: &str, b: &str| {
        summary[a][b]
            .as_f64()
            .unwrap_or_else(|| panic!("{a}.{b} missing: {summary}"))
    };
    assert!(
        f("horizontal_rms_m", "fused") < f("horizontal_rms_m", "ins"),
        "fused vs INS"
    );
    assert!(
        f("horizontal_rms_m", "fused") < f("horizontal_rms_m", "gnss"),
        "fused vs GNSS"
    );
    assert!(
        f("horizontal_rms_m", "fused_raw") < f("horizontal_rms_m", "gnss"),
        "raw mode vs GNSS"
    );
    assert!(
        f("horizontal_rms_m", "fused_raw_3d") < f("horizontal_rms_m", "gnss"),
        "raw mode, 3D filter vs GNSS"
    );
    assert!(f("motion_at_rest_m", "fused") < 0.01, "fused moves at rest");
    assert!(
        f("motion_at_rest_m", "fused_raw_3d") < 0.01,
        "3D filter moves at rest"
    );
    assert!(
        f("motion_at_rest_m", "ins") > 0.05,
        "the INS must wander for the check to mean anything"
    );
    assert_eq!(f("messages", "lost_inputs"), 0.0);
    assert_eq!(f("messages", "published"), f("messages", "received"));
    assert!(f("latency_us", "samples") > 1000.0);
    for file in [
        "poses.csv",
        "truth.csv",
        "vn300.cap",
        "pacmod.log",
        "trajectory.png",
    ] {
        assert!(
            std::fs::metadata(out.join(file)).unwrap().len() > 100,
            "{file}"
        );
    }
    let truth = std::fs::read_to_string(out.join("truth.csv")).unwrap();
    assert!(truth.starts_with("t,lat,lon,alt,east,north,up,yaw,speed\n"));
    assert!(truth.lines().count() > 280, "truth at 10 Hz");

    // Replay: twice byte-identical, and equal to the demo's own raw-mode pass.
    let replay = |name: &str, dimensions: &str| {
        let dest = out.join(name);
        let st = std::process::Command::new(workspace_bin("trolley"))
            .args([
                "--config",
                out.join("estimator.toml").to_str().unwrap(),
                "replay",
                "--mode",
                "raw",
                "--dimensions",
                dimensions,
            ])
            .args([
                "--vn300",
                out.join("vn300.cap").to_str().unwrap(),
                "--can",
                out.join("pacmod.log").to_str().unwrap(),
                "--out",
                dest.to_str().unwrap(),
            ])
            .status()
            .unwrap();
        assert!(st.success());
        std::fs::read(dest).unwrap()
    };
    let (a, b) = (replay("r1.csv", "2"), replay("r2.csv", "2"));
    assert!(a.len() > 10_000);
    assert_eq!(a, b, "two replays differ");
    assert_eq!(
        a,
        std::fs::read(out.join("poses_raw.csv")).unwrap(),
        "replay differs from the demo's raw pass"
    );
    // The 3D filter: the same replay with `--dimensions 3` equals the demo's 3D pass, and
    // every row carries the 3D flag (512).
    let a3 = replay("r3.csv", "3");
    assert_eq!(
        a3,
        std::fs::read(out.join("poses_raw_3d.csv")).unwrap(),
        "3D replay differs from the demo's 3D pass"
    );
    let rows3 = String::from_utf8(a3).unwrap();
    assert!(rows3.lines().count() > 2000);
    assert!(
        rows3
            .lines()
            .skip(1)
            .all(|r| r.rsplit(',').next().unwrap().parse::<u32>().unwrap() & 512 != 0),
        "3D flag on every row"
    );
    // The live run itself: the estimator's record replays to the consumer's poses.csv, byte
    // for byte (same inputs in the same order, poses at the same instants).
    // `trolley --config estimator.toml replay ARGS --out DEST`: DEST's bytes.
    let replay_with = |args: &[&str], dest: &str| {
        let dest = out.join(dest);
        let st = std::process::Command::new(workspace_bin("trolley"))
            .args([
                "--config",
                out.join("estimator.toml").to_str().unwrap(),
                "replay",
            ])
            .args(args)
            .args(["--out", dest.to_str().unwrap()])
            .status()
            .unwrap();
        assert!(st.success(), "replay {args:?}");
        std::fs::read(dest).unwrap()
    };
    let record = out.join("estimator.rec");
    let replayed = replay_with(&["--record", record.to_str().unwrap()], "replayed_live.csv");
    let (replayed, consumed) = (
        String::from_utf8(replayed).unwrap(),
        std::fs::read_to_string(out.join("poses.csv")).unwrap(),
    );
    assert!(consumed.lines().count() > 2000, "live poses");
    if replayed != consumed {
        let first = replayed
            .lines()
            .zip(consumed.lines())
            .position(|(a, b)| a != b);
        panic!(
            "the record does not reproduce the live poses: {} vs {} rows, first difference at row {first:?}",
            replayed.lines().count(),
            consumed.lines().count()
        );
    }
    // demo.mcap carries the run's captures: replayed in raw mode it is the demo's raw pass.
    let mcap = out.join("demo.mcap");
    let via_mcap = replay_with(
        &["--mode", "raw", "--mcap", mcap.to_str().unwrap()],
        "via_mcap.csv",
    );
    assert!(
        via_mcap == a,
        "replay of demo.mcap differs from the demo's raw pass"
    );
    // The figures people read: titles, axes with units, legends.
    for (file, texts) in [
        (
            "trajectory.svg",
            &[
                "Trajectory",
                "east [m]",
                "north [m]",
                "truth",
                "GNSS fixes",
                "VN-300 INS",
            ][..],
        ),
        (
            "error.svg",
            &[
                "Horizontal error",
                "time since start [s]",
                "horizontal error [m]",
                "fused (live)",
            ][..],
        ),
        (
            "latency.svg",
            &[
                "End-to-end latency",
                "latency [µs]",
                "fraction of poses",
                "IMU",
                "vehicle",
            ][..],
        ),
    ] {
        let svg = std::fs::read_to_string(out.join(file)).unwrap();
        for t in texts {
            assert!(svg.contains(t), "{file}: no {t:?}");
        }
    }
    let head = String::from_utf8_lossy(&a[..200]).to_string();
    assert!(head.starts_with("t,lat,lon,alt,east,north,up,yaw,pitch,roll,v_east,v_north,v_up,yaw_rate,std_east,std_north,std_yaw,mode,flags\n"));

    // Steering calibration on the live run's captures recovers the simulator's parameters
    // (ratio 21.2 with the INS's speed, offset 0.01 rad, report lag 60 ms plus up to one tick,
    // wheel-speed scale 1.02).
    let cal = std::process::Command::new(workspace_bin("trolley"))
        .args([
            "calibrate",
            "steering",
            "--json",
            "--vn300",
            out.join("vn300.cap").to_str().unwrap(),
            "--can",
            out.join("pacmod.log").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(
        cal.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&cal.stderr)
    );
    let c: serde_json::Value = serde_json::from_slice(&cal.stdout).unwrap();
    eprintln!("calibration: {c}");
    let g = |k: &str| c[k].as_f64().unwrap_or_else(|| panic!("{k} missing: {c}"));
    assert!((g("steering_ratio") - 21.2).abs() < 0.5, "{c}");
    assert!(g("steering_ratio_std") > 0.0 && g("residual_rad_s") > 0.0 && g("samples") > 1000.0);
    // A 30 s live run: measured 0.008–0.015 rad over runs; tolerance 0.006 rad (the value is 0.01).
    assert!((g("steering_offset_rad") - 0.01).abs() < 0.006, "{c}");
    assert!((g("latency_s") - 0.06).abs() < 0.03, "{c}");
    assert!((g("wheel_speed_scale") - 1.02).abs() < 0.005, "{c}");
    // The baseline's criterion (the running heading error of the integrated model) agrees.
    assert!((g("steering_ratio_heading") - 21.2).abs() < 0.5, "{c}");
    // (The 10 s heading runs are reported, not compared: 30 s is three noisy windows.)
    let h = &c["heading_rms_rad"];
    assert!(
        h[0].as_f64().unwrap() > 0.0 && h[1].as_f64().unwrap() > 0.0,
        "{c}"
    );
    let _ = std::fs::remove_dir_all(&out);
}
