//! `trolley tune` on simulated captures of both sensor profiles (`trolley sim --fast`): it
//! recovers the simulator's INS white noise within a factor 3 and its steering lag within 25 ms
//! from a configuration that has none, the tuned filter is no worse than the defaults against the
//! truth, and a drive without enough motion is refused (exit 3).

use std::path::{Path, PathBuf};
use trolley::cmd::replay::{load_inputs, replay};
use trolley::cmd::sim::write_offline;
use trolley_fusion::tune::{Plan, tune, tune_with};
use trolley_fusion::{FusionConfig, Input, ModeSetting};
use trolley_pacmod_proto::vehicle::VehicleConfig;
use trolley_sim::sensors::SensorProfile;
use trolley_sim::{Scenario, Sensors, World, WorldConfig};

fn simulate(name: &str, seconds: f64, profile: SensorProfile) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("trolley-tune-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let w = WorldConfig::default();
    write_offline(
        &dir,
        seconds,
        World::new(w, Scenario::campus_loop()),
        Sensors::new(profile.config(), w, 21),
    )
    .unwrap();
    dir
}

/// The inputs of the simulated drive in `dir`.
fn drive(dir: &Path) -> Vec<Input> {
    load_inputs(
        Some(&dir.join("vn300.cap")),
        Some(&dir.join("pacmod.log")),
        &Default::default(),
        VehicleConfig::default(),
    )
    .unwrap()
}

/// Mode `ins` on the simulator's datum, so that the poses and `truth.csv` share the ENU origin.
fn on_the_simulators_datum() -> FusionConfig {
    let datum = WorldConfig::default().datum;
    FusionConfig {
        mode: ModeSetting::Ins,
        datum: trolley_fusion::config::DatumSection::at(datum),
        ..FusionConfig::default()
    }
}

/// Horizontal RMS against the truth of a replay of `dir` with `cfg`, m.
fn error(dir: &Path, cfg: &FusionConfig) -> f64 {
    let inputs = drive(dir);
    let poses = dir.join("poses.csv");
    std::fs::write(&poses, replay(&inputs, cfg.clone())).unwrap();
    trolley::report::horizontal_error(&poses, &dir.join("truth.csv"))
        .unwrap()
        .0
}

#[test]
fn tune_recovers_the_ins_noise_and_is_no_worse_than_the_defaults() {
    // (profile, the simulator's INS white noise per axis, its slow error's σ per axis, the
    // tuned pose's horizontal RMS as docs/estimator.md gives it, m). The drives are seeded: the
    // figure is exact on one platform, the 5 % margin is for another's floating point.
    let cases = [
        (
            SensorProfile::Realistic,
            0.003,
            0.25 / std::f64::consts::SQRT_2,
            0.311,
        ),
        (SensorProfile::Harsh, 0.2, 0.3, 0.308),
    ];
    for (profile, white, slow, documented) in cases {
        let dir = simulate(profile.name(), 180.0, profile);
        let inputs = drive(&dir);
        // No steering latency configured: the simulator's is 60 ms.
        let mut base = on_the_simulators_datum();
        base.latency.steering_s = 0.0;
        let t = tune(&inputs, &base).unwrap();
        eprintln!("{profile}:\n{}", t.toml());
        let key = |name: &str| t.keys.iter().find(|k| k.name == name).map(|k| k.value);
        // The white noise within a factor 3: on the realistic profile it is 3 mm, below what
        // the 0–3 ms transport jitter makes of the motion (up to 1.5 cm at 5 m/s), and the
        // innovation-driven scale (never below the configured σ) covers part of it.
        let w = key("ins_white_sigma_m").expect("the white noise is identified");
        assert!(
            (white / 3.0..white * 3.0).contains(&w),
            "{profile}: white {w} vs {white}"
        );
        // The slow error is fitted as σ at the configured τ: the innovations see its density
        // σ·√(2/τ), not σ and τ apart, and the simulator's is a smooth second-order process.
        let s = key("ins_error_sigma_m").unwrap_or(base.ins.error_sigma_m);
        eprintln!(
            "{profile}: slow error σ {s:.3} m at τ {} s (the simulator's {slow:.3} m)",
            base.ins.error_tau_s
        );
        // Within 25 ms: on the realistic profile it comes out 20 ms short (`trolley calibrate
        // vehicle`, fitting the gyro directly, finds the 60 ms).
        let lag = key("steering_latency_s").expect("the steering lag is identified");
        let lag_truth = profile.config().steering_lag_s;
        assert!(
            (lag - lag_truth).abs() <= 0.025,
            "{profile}: steering latency {lag} s vs {lag_truth} s"
        );
        // The wheel speed has no lag in the simulator.
        if let Some(speed_lag) = key("speed_latency_s") {
            assert!(speed_lag <= 0.02, "{profile}: speed latency {speed_lag} s");
        }
        assert!(t.after.log_likelihood > t.before.log_likelihood);
        let (before, after) = (error(&dir, &base), error(&dir, &t.config));
        eprintln!("{profile}: horizontal RMS {before:.3} m with the defaults, {after:.3} m tuned");
        assert!(
            after <= before * 1.02,
            "{profile}: {before:.3} → {after:.3} m"
        );
        assert!(
            after <= documented * 1.05,
            "{profile}: {after:.3} m tuned, documented {documented} m"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn the_fit_follows_the_drive_and_a_sampled_search_ends_where_the_whole_one_does() {
    let dir = simulate("sampled", 300.0, SensorProfile::Realistic);
    let inputs = drive(&dir);
    let base = on_the_simulators_datum();
    let whole = tune(&inputs, &base).unwrap();
    // The coarse stages on four 30 s windows of the 300 s, as an hour-long drive runs them on
    // four 150 s windows.
    let plan = Plan {
        sample_above_s: 100.0,
        windows: 4,
        window_s: 30.0,
    };
    let mut lines = Vec::new();
    let sampled = tune_with(&inputs, &base, &plan, |l| lines.push(l.to_string())).unwrap();
    eprintln!("whole:\n{}sampled:\n{}", whole.toml(), sampled.toml());
    assert!(
        lines.iter().any(|l| l.contains("(on a sample)")),
        "{lines:?}"
    );
    assert!(
        lines.last().unwrap().starts_with("identification"),
        "{lines:?}"
    );
    for k in &whole.keys {
        let s = sampled.keys.iter().find(|s| s.name == k.name);
        let s = s.unwrap_or_else(|| panic!("{} fitted on the whole drive only", k.name));
        // Within what identifies a key (20 ms, a factor 2): along a flat valley of the
        // likelihood the two searches may stop apart.
        if k.name.ends_with("latency_s") {
            assert!(
                (s.value - k.value).abs() < 0.02,
                "{}: {s:?} vs {k:?}",
                k.name
            );
        } else {
            let ratio = (s.value / k.value).max(k.value / s.value);
            assert!(ratio < 2.0, "{}: {s:?} vs {k:?}", k.name);
            // Between the grid's points, not on them: the result follows the drive.
            let steps = (k.value / base.number(k.path).unwrap()).log2() * 4.0;
            assert!(
                (steps - steps.round()).abs() > 1e-6,
                "{} on the grid: {k:?}",
                k.name
            );
        }
    }
    let gained = sampled.after.log_likelihood - whole.after.log_likelihood;
    assert!(
        gained.abs() < 1e-3 * whole.after.log_likelihood.abs(),
        "{gained} nats"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_short_drive_is_tuned_only_as_far_as_it_can_tell() {
    // As long as the team's real drive: 4 s standing, 14 s of driving. It tunes (the
    // identification decides what it can tell), and the pose ends where docs/estimator.md says.
    let dir = simulate("18s", 18.0, SensorProfile::Realistic);
    let inputs = drive(&dir);
    let base = on_the_simulators_datum();
    let t = tune(&inputs, &base).unwrap_or_else(|r| panic!("18 s refused: {r}"));
    eprintln!("18 s:\n{}", t.toml());
    assert!(!t.keys.is_empty());
    let (before, after) = (error(&dir, &base), error(&dir, &t.config));
    eprintln!("18 s: horizontal RMS {before:.3} m with the defaults, {after:.3} m tuned");
    assert!(after <= before * 1.05, "18 s: {before:.3} → {after:.3} m");
    assert!(
        after <= 0.119 * 1.05,
        "18 s: {after:.3} m tuned, documented 0.119 m"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_drive_with_too_little_motion_is_refused_with_exit_3() {
    // The campus loop's first 12 s: 4 s standing, 8 s of driving.
    let dir = simulate("short", 12.0, SensorProfile::Realistic);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_trolley"))
        .args(["tune", "--json", "--vn300"])
        .arg(dir.join("vn300.cap"))
        .arg("--can")
        .arg(dir.join("pacmod.log"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(3), "{stdout}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let reason = v["refused"].as_str().unwrap();
    assert!(reason.contains("too little motion"), "{reason}");
    let _ = std::fs::remove_dir_all(&dir);
}
