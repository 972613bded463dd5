//! The calibration tools on simulated captures with known parameters (`trolley sim --fast`):
//! they recover the steering ratio, offset and latency, the gyro bias and the baseline
//! design's accelerometer errors; and the calibrated configuration lowers the estimator's
//! error on the same run.

use std::path::{Path, PathBuf};
use trolley::cmd::calibrate::load_series;
use trolley::cmd::sim::write_offline;
use trolley_calib::{Series, imu, steering};
use trolley_config::TrolleyConfig;
use trolley_fusion::config::DatumSection;
use trolley_fusion::{Dimensions, FusionConfig, ModeSetting};
use trolley_pacmod_proto::vehicle::{SteeringMap, VehicleConfig};
use trolley_sim::{Scenario, Segment, SensorConfig, Sensors, World, WorldConfig};

fn simulate(name: &str, seconds: f64, sensors: SensorConfig, seed: u64) -> PathBuf {
    simulate_drive(name, Scenario::campus_loop(), seconds, sensors, seed)
}

/// `seconds` of `drive` with `sensors` written as captures to a fresh directory.
fn simulate_drive(
    name: &str,
    drive: Scenario,
    seconds: f64,
    sensors: SensorConfig,
    seed: u64,
) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("trolley-calib-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let w = WorldConfig::default();
    write_offline(
        &dir,
        seconds,
        World::new(w, drive),
        Sensors::new(sensors, w, seed),
    )
    .unwrap();
    dir
}

fn load(dir: &Path) -> Series {
    load_series(
        &dir.join("vn300.cap"),
        Some(&dir.join("pacmod.log")),
        &Default::default(),
        VehicleConfig::default(),
    )
    .unwrap()
}

#[test]
fn imu_calibration_recovers_the_design_misalignment_and_biases() {
    let (m, b) = SensorConfig::design_imu_errors();
    let cfg = SensorConfig {
        accel_matrix: m,
        accel_bias: b,
        ..SensorConfig::harsh()
    };
    let dir = simulate("imu", 240.0, cfg, 11);
    let fit = imu::fit(&load(&dir), 1.0).unwrap();
    eprintln!("{fit:#?}");
    // The correction's first two columns are the design table's
    // (`docs/calibration.md#imu-bias-and-misalignment`, "Measured").
    let design = [[0.9107, 0.084], [-0.0356, 0.900], [0.0265, -0.0435]];
    for (r, row) in design.iter().enumerate() {
        for (c, want) in row.iter().enumerate() {
            let got = fit.misalignment[r][c];
            assert!(
                (got - want).abs() < 0.02,
                "A[{r}][{c}] = {got:.4}, design {want}"
            );
        }
    }
    // On the ground the cart drives on, the correction gives back the true specific force.
    for ax in [-2.0, 0.0, 1.5] {
        for ay in [-3.0, 0.0, 3.0] {
            let f = [ax, ay, 9.80665];
            let meas: [f64; 3] =
                std::array::from_fn(|i| m[i][0] * f[0] + m[i][1] * f[1] + m[i][2] * f[2] + b[i]);
            let got = fit.correct_accel(meas);
            for k in 0..3 {
                assert!(
                    (got[k] - f[k]).abs() < 0.04,
                    "f = {f:?}: corrected {got:?} (axis {k})"
                );
            }
        }
    }
    // Gyro bias: x, y exact but for noise; z also drifts (random walk) during the run.
    let truth = SensorConfig::harsh().gyro_bias;
    for (k, tol_deg) in [(0, 0.01), (1, 0.01), (2, 0.03)] {
        let e = (fit.gyro_bias[k] - truth[k]).to_degrees();
        assert!(e.abs() < tol_deg, "gyro bias {k}: error {e:.4} °/s");
    }
    assert!(fit.residual_mps < 0.5 * fit.residual_before_mps, "{fit:?}");
    assert!(fit.time_offset_s.abs() <= 0.05, "{fit:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn imu_calibration_refuses_a_capture_without_standstill_or_ins() {
    let s = load(&simulate("imu-refuse", 40.0, SensorConfig::harsh(), 3));
    let moving_only = Series {
        imu: s.imu.iter().filter(|r| !s.still_at(r.t)).copied().collect(),
        vehicle: Vec::new(),
        ins: s.ins.clone(),
        ..Series::default()
    };
    let no_still = Series {
        ins: moving_only
            .ins
            .iter()
            .filter(|r| r.v[0].hypot(r.v[1]) > 0.05)
            .copied()
            .collect(),
        ..moving_only
    };
    let e = imu::fit(&no_still, 1.0).unwrap_err();
    assert!(e.0.contains("standstill"), "{e}");
    let no_ins = Series {
        ins: Vec::new(),
        ..s.clone()
    };
    assert!(imu::fit(&no_ins, 1.0).unwrap_err().0.contains("INS"));
    let short = Series {
        imu: s.imu.iter().filter(|r| r.t < 20.0).copied().collect(),
        ..s
    };
    // 20 s of it: refused for what the data cannot tell, not for its duration.
    let e = imu::fit(&short, 1.0).unwrap_err().0;
    eprintln!("20 s: {e}");
    assert!(e.contains("cannot tell") || e.contains("windows"), "{e}");
}

/// Steering fit on a series: gyro z and PacMOD reports with the INS forward speed.
fn steering_fit(s: &Series) -> trolley_calib::SteeringFit {
    let gyro = steering::gyro_z(s);
    let (vehicle, scale) = steering::with_reference_speed(s);
    assert!(
        (scale.unwrap() - 1.02).abs() < 0.002,
        "wheel-speed scale {scale:?}"
    );
    steering::fit(&gyro, &vehicle, 3.404).unwrap()
}

#[test]
fn steering_calibration_recovers_ratio_offset_and_lag_and_improves_the_estimator() {
    let dir = simulate("steering", 180.0, SensorConfig::harsh(), 5);
    let s = load(&dir);
    let f = steering_fit(&s);
    eprintln!("{f:?}");
    assert!((f.steering_ratio - 21.2).abs() < 0.15, "{f:?}");
    // Measured 0.0086 (seed 5); seeds spread by ±0.004 rad (the gyro bias drifts between
    // standstills), so that is the tolerance.
    assert!((f.steering_offset_rad - 0.01).abs() < 0.004, "{f:?}");
    assert!((f.latency_s - 0.06).abs() <= 0.02, "{f:?}");
    // The quadratic map of a constant-ratio cart: a1 = the ratio, a2 ≈ 0.
    let gyro = steering::gyro_z(&s);
    let (vehicle, _) = steering::with_reference_speed(&s);
    let m = steering::fit_map(&gyro, &vehicle, 3.404, &f).expect("turns beyond 5°");
    eprintln!("{m:?}");
    assert!((m.a1 - 21.2).abs() < 0.3 && m.a2.abs() < 0.02, "{m:?}");
    let g = imu::fit(&s, 1.0).unwrap();

    // The uncalibrated cart: the baseline design's ratio, no latency, no gyro bias known.
    let datum = WorldConfig::default().datum;
    let mut base = FusionConfig {
        datum: DatumSection::at(datum),
        ..FusionConfig::default()
    };
    base.latency.steering_s = 0.0;
    let mut calibrated = base.clone();
    calibrated.latency.steering_s = f.latency_s;
    calibrated.imu.gyro_bias_rad_s = g.gyro_bias;
    let vehicle = |ratio: f64, offset_rad: f64| VehicleConfig {
        steering: SteeringMap::Ratio { ratio, offset_rad },
        ..VehicleConfig::default()
    };
    let error = |cfg: &FusionConfig, v: VehicleConfig, mode: ModeSetting| {
        let inputs = trolley::cmd::replay::load_inputs(
            Some(&dir.join("vn300.cap")),
            Some(&dir.join("pacmod.log")),
            &Default::default(),
            v,
        )
        .unwrap();
        let poses = dir.join(format!("poses-{mode:?}.csv"));
        let cfg = FusionConfig {
            mode,
            ..cfg.clone()
        };
        std::fs::write(&poses, trolley::cmd::replay::replay(&inputs, cfg)).unwrap();
        trolley::report::horizontal_error(&poses, &dir.join("truth.csv"))
            .unwrap()
            .0
    };
    // Where the vehicle model carries the pose (GNSS alone, dead reckoning) the calibration
    // must help; in mode `auto` (→ `ins`) the INS carries it and the model changes little.
    for mode in [
        ModeSetting::Raw,
        ModeSetting::DeadReckoning,
        ModeSetting::Auto,
    ] {
        let before = error(&base, vehicle(22.17, 0.0), mode);
        let after = error(
            &calibrated,
            vehicle(f.steering_ratio, f.steering_offset_rad),
            mode,
        );
        eprintln!("{mode:?}: horizontal RMS {before:.3} m uncalibrated → {after:.3} m calibrated");
        if mode == ModeSetting::Auto {
            assert!(
                after < before * 1.05,
                "{mode:?}: {before:.3} → {after:.3} m"
            );
        } else {
            assert!(after < before, "{mode:?}: {before:.3} → {after:.3} m");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A cart whose configured description is wrong in every key `trolley calibrate vehicle`
/// measures: the VN-300 far forward and off the centreline (reporting its position 0.2 m ahead
/// of its IMU), yawed 1° against the axis,
/// antenna A elsewhere, the speed report 2 % high and 20 ms late (the steering's 60 ms lag,
/// 0.01 rad offset and a ratio of 21.2 against the configured 21.5 are the profile's).
fn miscalibrated(profile: SensorConfig) -> SensorConfig {
    SensorConfig {
        ins_point: TRUE_INS,
        imu_point: TRUE_IMU,
        ins_yaw_mount: TRUE_INS_YAW,
        antenna_a: TRUE_ANTENNA,
        speed_lag_s: TRUE_SPEED_LAG,
        ..profile
    }
}

/// The VN-300's IMU, and where it reports its position (configured 0.2 m ahead).
const TRUE_IMU: [f64; 2] = [2.3, 0.4];
const TRUE_INS: [f64; 2] = [2.5, 0.4];
const TRUE_INS_YAW: f64 = 0.017_453_292_519_943_295;
const TRUE_ANTENNA: [f64; 2] = [2.2, -0.2];
const TRUE_SPEED_LAG: f64 = 0.02;

/// The true description of [`miscalibrated`]'s cart, as configuration.
const TRUE_DESCRIPTION: &str = "
[vehicle]
steering_ratio = 21.2
steering_offset_rad = 0.01
speed_scale = 1.02
[vehicle.mounts]
ins_m = [2.5, 0.4, 0.0]
imu_m = [2.3, 0.4, 0.0]
gnss_m = [2.2, -0.2, 0.0]
ins_yaw_rad = 0.017453292519943295
[estimator.latency]
steering_s = 0.06
speed_s = 0.02
";

/// Runs `trolley` with `args`: (exit code, stdout).
fn trolley(args: &[&std::ffi::OsStr]) -> (i32, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_trolley"))
        .args(args)
        .output()
        .unwrap();
    eprint!("{}", String::from_utf8_lossy(&out.stderr));
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8(out.stdout).unwrap(),
    )
}

/// `trolley [--config FILE] calibrate vehicle --json [--out FILE]` on the simulated drive in
/// `dir`.
fn calibrate_vehicle(
    dir: &Path,
    config: Option<&Path>,
    out: Option<&Path>,
) -> (i32, serde_json::Value) {
    let (cap, log) = (dir.join("vn300.cap"), dir.join("pacmod.log"));
    let mut args: Vec<&std::ffi::OsStr> = Vec::new();
    if let Some(config) = config {
        args.extend(["--config".as_ref(), config.as_os_str()]);
    }
    args.extend(["calibrate", "vehicle", "--json", "--vn300"].map(std::ffi::OsStr::new));
    args.extend([cap.as_os_str(), "--can".as_ref(), log.as_os_str()]);
    if let Some(out) = out {
        args.extend(["--out".as_ref(), out.as_os_str()]);
    }
    let (code, stdout) = trolley(&args);
    (code, serde_json::from_str(&stdout).unwrap())
}

/// The simulated drive in `dir` as inputs, and `cfg`'s estimator in `dimensions` and `mode`
/// on the simulator's datum.
fn drive_with(
    dir: &Path,
    cfg: &TrolleyConfig,
    dimensions: Dimensions,
    mode: ModeSetting,
) -> (Vec<trolley_fusion::Input>, FusionConfig) {
    let inputs = trolley::cmd::replay::load_inputs(
        Some(&dir.join("vn300.cap")),
        Some(&dir.join("pacmod.log")),
        &Default::default(),
        cfg.vehicle_config(),
    )
    .unwrap();
    let fusion = FusionConfig {
        datum: DatumSection::at(WorldConfig::default().datum),
        dimensions,
        mode,
        ..cfg.estimator.clone()
    };
    (inputs, fusion)
}

/// The horizontal RMS error of a replay of the drive in `dir` with the configuration `cfg`
/// in `dimensions` and `mode`, m.
fn replay_error(dir: &Path, cfg: &TrolleyConfig, dimensions: Dimensions, mode: ModeSetting) -> f64 {
    let (inputs, fusion) = drive_with(dir, cfg, dimensions, mode);
    let poses = dir.join(format!("poses-{dimensions}-{mode:?}.csv"));
    std::fs::write(&poses, trolley::cmd::replay::replay(&inputs, fusion)).unwrap();
    trolley::report::horizontal_error(&poses, &dir.join("truth.csv"))
        .unwrap()
        .0
}

#[test]
fn vehicle_calibration_recovers_the_cart_and_the_calibrated_configuration_is_as_good_as_the_truth()
{
    for (name, profile) in [
        ("harsh", SensorConfig::harsh()),
        ("realistic", SensorConfig::realistic()),
    ] {
        let dir = simulate(
            &format!("vehicle-{name}"),
            300.0,
            miscalibrated(profile),
            21,
        );
        let written = dir.join("calibrated.toml");
        let (code, got) = calibrate_vehicle(&dir, None, Some(&written));
        eprintln!("{name}: {got:#}");
        assert_eq!(code, 0, "{got}");
        // Every key within 3σ of the truth (and the simulator's 10 ms tick for the steering's
        // lag, whose history rounds to either tick), the σ small enough to matter. The harsh
        // INS position (0.2 m white noise per solution, 0.3 m of wander with τ 30 s) tells its
        // point only to the tool's limit in five minutes (over seeds 21–24: x 2.66, 2.54,
        // 2.46 and refused, σ 0.07–0.09 m).
        let ins_sigma = if name == "harsh" { 0.1 } else { 0.05 };
        let truths: &[(&str, usize, f64, f64)] = &[
            ("vehicle.mounts.ins_m", 0, TRUE_INS[0], ins_sigma),
            ("vehicle.mounts.ins_m", 1, TRUE_INS[1], ins_sigma),
            ("vehicle.mounts.imu_m", 0, TRUE_IMU[0], 0.05),
            ("vehicle.mounts.imu_m", 1, TRUE_IMU[1], 0.05),
            ("vehicle.mounts.ins_yaw_rad", 0, TRUE_INS_YAW, 0.002),
            ("vehicle.mounts.gnss_m", 0, TRUE_ANTENNA[0], 0.1),
            ("vehicle.mounts.gnss_m", 1, TRUE_ANTENNA[1], 0.1),
            ("vehicle.speed_scale", 0, 1.02, 0.001),
            ("estimator.latency.speed_s", 0, TRUE_SPEED_LAG, 0.005),
            ("vehicle.steering_ratio", 0, 21.2, 0.2),
            ("vehicle.steering_offset_rad", 0, 0.01, 0.003),
            ("estimator.latency.steering_s", 0, 0.065, 0.02),
        ];
        for &(key, k, truth, max_sigma) in truths {
            let at = |v: &serde_json::Value| {
                v.as_f64()
                    .or_else(|| v.get(k).and_then(|x| x.as_f64()))
                    .unwrap_or_else(|| panic!("{name}: {key} missing: {got}"))
            };
            let (value, sigma) = (at(&got["keys"][key]), at(&got["sigma"][key]));
            let tick = if key.ends_with("steering_s") {
                0.005
            } else {
                0.0
            };
            assert!(
                sigma <= max_sigma && (value - truth).abs() <= 3.0 * sigma + tick,
                "{name}: {key}[{k}] = {value} ± {sigma}, truth {truth} (σ at most {max_sigma})"
            );
        }
        for refused in ["vehicle.mounts.ins_m[2]", "vehicle.mounts.gnss_m[2]"] {
            assert!(got["refused"][refused].is_string(), "{name}: {got}");
        }

        // The written configuration loads and is as good as the true description, and better
        // than the guessed one, wherever the description matters.
        let calibrated: TrolleyConfig =
            trolley_config::parse(&std::fs::read_to_string(&written).unwrap()).unwrap();
        let truth: TrolleyConfig = trolley_config::parse(TRUE_DESCRIPTION).unwrap();
        let guessed = TrolleyConfig::default();
        for dimensions in [Dimensions::Planar, Dimensions::Spatial] {
            for mode in [ModeSetting::Raw, ModeSetting::Auto] {
                let [c, t, g] = [&calibrated, &truth, &guessed]
                    .map(|cfg| replay_error(&dir, cfg, dimensions, mode));
                eprintln!(
                    "{name} {dimensions}D {mode:?}: horizontal RMS {g:.3} m guessed, {c:.3} m calibrated, {t:.3} m true"
                );
                // The harsh INS position tells its own point only to ±0.1 m (the largest σ the
                // tool accepts): there the calibrated pose is within that of the true one (mode
                // auto, which fuses that position: 0.507 against 0.426 m at seed 21).
                let bound = if name == "harsh" {
                    t + 0.1
                } else {
                    t * 1.05 + 0.005
                };
                assert!(
                    c <= bound && c < g,
                    "{name} {dimensions}D {mode:?}: {g:.3} guessed, {c:.3} calibrated, {t:.3} true"
                );
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// A drive of `segments` (seconds, speed m/s, steering-wheel angle rad).
fn drive(name: &str, segments: &[(f64, f64, f64)]) -> Scenario {
    Scenario {
        name: name.into(),
        segments: segments
            .iter()
            .map(|&(seconds, speed, steering)| Segment {
                seconds,
                speed,
                steering,
                gnss_outage: false,
            })
            .collect(),
    }
}

#[test]
fn vehicle_calibration_refuses_what_a_drive_cannot_tell() {
    // Straight at three speeds: the speed report and the mounting yaw are told (the
    // VN-300's velocity crabs against its heading on any drive), no lever arm is (a lever arm
    // shows only in turns), nor the steering.
    let straight = drive(
        "straight",
        &[
            (3.0, 0.0, 0.0),
            (25.0, 5.0, 0.0),
            (5.0, 2.0, 0.0),
            (25.0, 4.0, 0.0),
            (5.0, 0.0, 0.0),
        ],
    );
    let dir = simulate_drive(
        "vehicle-straight",
        straight,
        60.0,
        miscalibrated(SensorConfig::harsh()),
        4,
    );
    // A configuration of before the sub-tables, with comments: they stay, the flat key that a
    // calibrated one replaces goes.
    let config = dir.join("cart.toml");
    std::fs::write(
        &config,
        "# The cart's description, guessed.\n[estimator]\nspeed_latency_s = 0.05 # a guess\n\n[vehicle]\nsteering_ratio = 21.5 # from the GEM manual\n",
    )
    .unwrap();
    let written = dir.join("calibrated.toml");
    let (code, got) = calibrate_vehicle(&dir, Some(&config), Some(&written));
    eprintln!("{got:#}");
    assert_eq!(code, 0, "{got}");
    assert!(
        (got["keys"]["vehicle.speed_scale"].as_f64().unwrap() - 1.02).abs() < 0.002,
        "{got}"
    );
    for key in [
        "vehicle.mounts.ins_m",
        "vehicle.mounts.imu_m",
        "vehicle.mounts.gnss_m",
    ] {
        let why = got["refused"][key].as_str().unwrap_or_default();
        assert!(why.contains("turns"), "{key}: {got}");
        assert!(got["keys"].get(key).is_none(), "{key}: {got}");
    }
    assert!(
        got["refused"]["vehicle.steering_ratio"].is_string(),
        "{got}"
    );
    // What is refused keeps its configured value in the written configuration.
    let text = std::fs::read_to_string(&written).unwrap();
    eprintln!("{text}");
    for kept in [
        "# The cart's description, guessed.",
        "# from the GEM manual",
    ] {
        assert!(text.contains(kept), "{text}");
    }
    assert!(!text.contains("speed_latency_s"), "{text}");
    let written: TrolleyConfig = trolley_config::parse(&text).unwrap();
    assert!(written.renamed().is_empty(), "{:?}", written.renamed());
    let latency = got["keys"]["estimator.latency.speed_s"].as_f64().unwrap();
    assert_eq!(written.estimator.latency.speed_s, latency);
    let defaults = TrolleyConfig::default();
    let yaw = written.vehicle().mounts.ins_yaw_rad;
    assert!((yaw - TRUE_INS_YAW).abs() < 0.001, "{got}");
    let untold = trolley_fusion::config::Mounts {
        ins_yaw_rad: 0.0,
        ..written.vehicle().mounts
    };
    assert_eq!(untold, defaults.vehicle().mounts);
    assert_eq!(
        written.vehicle().steering_ratio,
        defaults.vehicle().steering_ratio
    );
    assert!((written.vehicle().speed_scale - 1.02).abs() < 0.002);
    let _ = std::fs::remove_dir_all(&dir);

    // Standing still the whole time: nothing is told; exit 3, `{"refused": …}`, no file.
    let parked = drive("parked", &[(40.0, 0.0, 0.0)]);
    let dir = simulate_drive("vehicle-parked", parked, 40.0, SensorConfig::harsh(), 4);
    let written = dir.join("calibrated.toml");
    let (code, got) = calibrate_vehicle(&dir, None, Some(&written));
    assert_eq!(code, 3, "{got}");
    assert!(
        got["refused"].as_str().unwrap().contains("driving"),
        "{got}"
    );
    assert!(!written.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The mounting the estimator ends the drive in `dir` with, under `cfg` (`dimensions`, mode
/// auto).
fn final_mounting(
    dir: &Path,
    cfg: &TrolleyConfig,
    dimensions: Dimensions,
) -> trolley_fusion::Mounting {
    let (inputs, fusion) = drive_with(dir, cfg, dimensions, ModeSetting::Auto);
    let mut est = trolley_fusion::Estimator::new(fusion);
    for i in est.replay_order(&inputs) {
        est.push(&i);
    }
    for c in est.calibration() {
        eprintln!(
            "  {} {} = {:.4} ± {:.4} {}",
            c.name, c.axis, c.value, c.sigma, c.unit
        );
    }
    est.mounting()
}

/// `cfg` with the online geometry on.
fn with_online_geometry(mut cfg: TrolleyConfig) -> TrolleyConfig {
    cfg.estimator.geometry.online = true;
    cfg
}

#[test]
fn online_geometry_moves_a_wrong_description_to_the_cart_and_leaves_a_right_one() {
    for (name, profile) in [
        ("harsh", SensorConfig::harsh()),
        ("realistic", SensorConfig::realistic()),
    ] {
        let dir = simulate(&format!("online-{name}"), 300.0, miscalibrated(profile), 21);
        let truth: TrolleyConfig = trolley_config::parse(TRUE_DESCRIPTION).unwrap();
        let guessed = TrolleyConfig::default();
        let online = with_online_geometry(guessed.clone());
        let truth_online = with_online_geometry(truth.clone());
        for dimensions in [Dimensions::Planar, Dimensions::Spatial] {
            let [g, o, t, to] = [&guessed, &online, &truth, &truth_online]
                .map(|cfg| replay_error(&dir, cfg, dimensions, ModeSetting::Auto));
            eprintln!(
                "{name} {dimensions}D auto: horizontal RMS guessed {g:.3} m, online {o:.3} m; true {t:.3} m, true + online {to:.3} m"
            );
            // From the guessed description, the drive halves the error (the RMS counts the
            // minutes it takes).
            assert!(o < 0.6 * g, "{name} {dimensions}D: {g:.3} → {o:.3} m");
            // From the true one, it stays where it was.
            assert!(
                to < t * 1.05 + 0.005,
                "{name} {dimensions}D: {t:.3} → {to:.3} m"
            );
            let m = final_mounting(&dir, &online, dimensions);
            eprintln!("{name} {dimensions}D: the drive ends with {m:?}");
            let close = |got: f64, truth: f64, tol: f64| (got - truth).abs() <= tol;
            assert!(
                close(m.imu_m[0], TRUE_IMU[0], 0.05) && close(m.imu_m[1], TRUE_IMU[1], 0.05),
                "{name} {dimensions}D: {m:?}"
            );
            assert!(
                close(m.ins_yaw_rad, TRUE_INS_YAW, 0.001),
                "{name} {dimensions}D: {m:?}"
            );
            // The harsh INS position (0.2 m white noise per solution) does not tell its own
            // point in five minutes (σ 0.2 m): it stays as configured, 1 m ahead of the IMU.
            let offset = [m.ins_m[0] - m.imu_m[0], m.ins_m[1] - m.imu_m[1]];
            if name == "harsh" {
                assert_eq!(offset, [1.0, 0.0], "{name} {dimensions}D: {m:?}");
            } else {
                assert!(
                    close(m.ins_m[0], TRUE_INS[0], 0.05) && close(m.ins_m[1], TRUE_INS[1], 0.05),
                    "{name} {dimensions}D: {m:?}"
                );
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
