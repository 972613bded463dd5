//! The calibration tools on simulated captures with known parameters (`trolley sim --fast`):
//! they recover the steering ratio, offset and latency, the gyro bias and the baseline
//! design's accelerometer errors; and the calibrated configuration lowers the estimator's
//! error on the same run.

use std::path::{Path, PathBuf};
use trolley::cmd::calibrate::load_series;
use trolley::cmd::sim::write_offline;
use trolley_calib::{Series, imu, steering};
use trolley_fusion::config::DatumSection;
use trolley_fusion::{FusionConfig, ModeSetting};
use trolley_pacmod_proto::vehicle::{SteeringMap, VehicleConfig};
use trolley_sim::{Scenario, SensorConfig, Sensors, World, WorldConfig};

fn simulate(name: &str, seconds: f64, sensors: SensorConfig, seed: u64) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("trolley-calib-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let w = WorldConfig::default();
    write_offline(
        &dir,
        seconds,
        World::new(w, Scenario::campus_loop()),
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
    // The correction's first two columns are the design table's (estimator.md §2.1).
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
