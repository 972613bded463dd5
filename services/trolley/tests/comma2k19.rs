//! Real data: the comma2k19 highway minute (a Toyota RAV4: CAN speed and steering, a phone
//! IMU, the u-blox fix, and comma's post-processed camera pose as the reference).
//!
//! * The steering calibration refuses (steering never beyond a few degrees; a fit there gives
//!   ≈ 27 against the car's 16.88: `docs/calibration.md#steering-ratio-offset-and-latency`).
//! * `calibrate vehicle`, with comma's camera pose as the INS: the CAN speed reads 0.8 % low,
//!   the camera sits 0.9° yawed on the windshield; the minute has too few turns for a lever arm.
//! * Mode `raw` (u-blox fix + IMU + CAN bicycle model) beats the u-blox fix alone. The fixes are
//!   stamped on receipt, about 0.1 s after the instant they describe (at 17 m/s that alone is
//!   1.5 m RMS); the receiver's latency is a configuration value (`gnss_latency_s`). It is
//!   calibrated here as the receiver's timing: the latency (0–250 ms, 50 ms steps) at which the
//!   fixes alone best match the reference. The filter is run with it and both are scored at it,
//!   so the comparison is between equally timed fixes. Both filters: planar, and the 3D
//!   strapdown filter with the phone IMU as control input (the log has no vertical GNSS
//!   velocity: `gnss_velocity_up = false`). (The filter's own mean GNSS NIS does not
//!   pick the latency out: with PosU 1.5 m it is ≈ 0.02–0.09 at every latency.)

use std::path::{Path, PathBuf};
use trolley_fusion::Dimensions;
use trolley_fusion::config::DatumSection;
use trolley_fusion::{Estimator, FusionConfig, Input, ModeSetting};
use trolley_geo::{Datum, ecef_to_lla};
use trolley_msgs::{
    GnssFix, Header, ImuSample, Signal, VehicleState, gnss_valid, imu_valid, vehicle_flags,
};

fn npy(path: &Path) -> (Vec<usize>, Vec<f64>) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&b[..6], b"\x93NUMPY");
    let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
    let header = std::str::from_utf8(&b[10..10 + hlen]).unwrap();
    assert!(header.contains("'<f8'"), "{header}");
    let fortran = header.contains("'fortran_order': True");
    let shape_txt = &header[header.find("'shape': (").unwrap() + 10..];
    let shape: Vec<usize> = shape_txt[..shape_txt.find(')').unwrap()]
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let raw: Vec<f64> = b[10 + hlen..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    if fortran && shape.len() == 2 {
        let (n, m) = (shape[0], shape[1]);
        let mut rm = vec![0.0; n * m];
        for i in 0..n {
            for j in 0..m {
                rm[i * m + j] = raw[j * n + i];
            }
        }
        return (shape, rm);
    }
    (shape, raw)
}

fn dataset() -> PathBuf {
    trolley_testdata::path("datasets/comma2k19_example1")
}

#[test]
fn steering_calibration_refuses_the_highway_minute() {
    let d = dataset();
    let d = d.join("processed_log");
    let (_, gt) = npy(&d.join("IMU/gyro/t"));
    let (_, g) = npy(&d.join("IMU/gyro/value"));
    // [forward, right, down] → FLU z = −down.
    let gyro: Vec<(f64, f64)> = gt
        .iter()
        .enumerate()
        .map(|(i, t)| (*t, -g[3 * i + 2]))
        .collect();
    let (_, st) = npy(&d.join("CAN/speed/t"));
    let (_, sv) = npy(&d.join("CAN/speed/value"));
    let (_, sa) = npy(&d.join("CAN/steering_angle/value"));
    let vehicle: Vec<(f64, f64, f64)> = (0..st.len())
        .map(|i| (st[i], sv[i], sa[i].to_radians()))
        .collect();
    let refused = trolley_calib::steering::fit(&gyro, &vehicle, 2.65)
        .unwrap_err()
        .0;
    eprintln!("refused: {refused}");
    assert!(refused.contains("few degrees"), "{refused}");
}

fn stamp(t: f64) -> Header {
    let ns = (t * 1e9).round() as u64;
    Header {
        host_mono_ns: ns,
        host_real_ns: ns,
        ..Header::default()
    }
}

/// The drive as estimator inputs (time-ordered), the u-blox fixes in ENU with their receipt
/// times, the reference track in ENU, and the datum (the first reference pose).
struct Drive {
    inputs: Vec<Input>,
    fixes: Vec<(f64, [f64; 3])>,
    reference: Vec<(f64, [f64; 3])>,
    datum: (f64, f64, f64),
}

fn load_drive(d: &Path) -> Drive {
    let pl = d.join("processed_log");
    let (_, ref_t) = npy(&d.join("global_pose/frame_times"));
    let (_, ref_p) = npy(&d.join("global_pose/frame_positions"));
    let ecef = |i: usize| nalgebra::Vector3::new(ref_p[3 * i], ref_p[3 * i + 1], ref_p[3 * i + 2]);
    let datum = ecef_to_lla(&ecef(0));
    let enu = Datum::new(datum.0, datum.1, datum.2);
    let reference = (0..ref_t.len())
        .map(|i| {
            let (la, lo, h) = ecef_to_lla(&ecef(i));
            (ref_t[i], enu.to_enu(la, lo, h))
        })
        .collect();
    let mut timed: Vec<(f64, u8, Input)> = Vec::new();
    let (_, gt) = npy(&pl.join("IMU/gyro/t"));
    let (_, g) = npy(&pl.join("IMU/gyro/value"));
    let (_, a) = npy(&pl.join("IMU/accelerometer/value"));
    for (i, t) in gt.iter().enumerate() {
        // [forward, right, down] → FLU.
        let mut m = ImuSample {
            accel: [a[3 * i], -a[3 * i + 1], -a[3 * i + 2]],
            gyro: [g[3 * i], -g[3 * i + 1], -g[3 * i + 2]],
            ..ImuSample::default()
        };
        m.header = stamp(*t);
        m.header.valid = imu_valid::ACCEL | imu_valid::GYRO;
        timed.push((*t, 0, Input::Imu(m)));
    }
    let (_, st) = npy(&pl.join("CAN/speed/t"));
    let (_, sv) = npy(&pl.join("CAN/speed/value"));
    let (_, sa) = npy(&pl.join("CAN/steering_angle/value"));
    for i in 0..st.len() {
        // Steering-wheel degrees, positive left (openpilot); the RAV4's ratio 16.88.
        let sw = sa[i].to_radians();
        let mut v = VehicleState {
            steering_wheel_manual_rad: sw,
            road_wheel_angle_rad: sw / 16.88,
            speed_mps: sv[i],
            flags: vehicle_flags::SPEED_VALID,
            ..VehicleState::default()
        };
        v.header = stamp(st[i]);
        v.header.valid = Signal::set(&[Signal::Steering, Signal::Speed]);
        timed.push((st[i], 1, Input::Vehicle(v)));
    }
    let (_, ft) = npy(&pl.join("GNSS/live_gnss_ublox/t"));
    let (_, fv) = npy(&pl.join("GNSS/live_gnss_ublox/value"));
    let mut fixes = Vec::new();
    for (i, t) in ft.iter().enumerate() {
        // [lat, lon, speed, utc ms, alt, bearing °].
        let r = &fv[6 * i..6 * i + 6];
        let bearing = r[5].to_radians();
        let mut f = GnssFix {
            lat_deg: r[0],
            lon_deg: r[1],
            alt_m: r[4],
            fix_type: 3,
            num_sats: 10,
            velocity_enu: [r[2] * bearing.sin(), r[2] * bearing.cos(), 0.0],
            position_std_enu: [1.5, 1.5, 3.0],
            velocity_std: 0.3,
            ..GnssFix::default()
        };
        f.header = stamp(*t);
        f.header.source = 1;
        f.header.valid = gnss_valid::FIX
            | gnss_valid::POSITION
            | gnss_valid::VELOCITY
            | gnss_valid::POSITION_STD
            | gnss_valid::VELOCITY_STD;
        fixes.push((*t, enu.to_enu(r[0], r[1], r[4])));
        timed.push((*t, 3, Input::Gnss(f)));
    }
    timed.sort_by(|x, y| (x.0, x.1).partial_cmp(&(y.0, y.1)).unwrap());
    Drive {
        inputs: timed.into_iter().map(|x| x.2).collect(),
        fixes,
        reference,
        datum,
    }
}

fn interp(track: &[(f64, [f64; 3])], t: f64) -> Option<[f64; 2]> {
    let i = track.partition_point(|r| r.0 < t);
    (i > 0 && i < track.len()).then(|| {
        let (a, b) = (&track[i - 1], &track[i]);
        let f = (t - a.0) / (b.0 - a.0);
        [
            a.1[0] + f * (b.1[0] - a.1[0]),
            a.1[1] + f * (b.1[1] - a.1[1]),
        ]
    })
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

/// Mode `raw` on this car with fix latency `latency` and the planar (2) or strapdown (3)
/// filter.
fn config(drive: &Drive, latency: f64, dimensions: u8) -> FusionConfig {
    let mut c = FusionConfig {
        mode: ModeSetting::Raw,
        dimensions: Dimensions::from_number(dimensions).unwrap(),
        datum: DatumSection::at([drive.datum.0, drive.datum.1, drive.datum.2]),
        ..FusionConfig::default()
    };
    c.vehicle.wheelbase_m = 2.65;
    c.vehicle.mounts.gnss_m = [0.0; 3];
    c.latency.steering_s = 0.0;
    c.latency.gnss_s = latency;
    c.gnss.pos_sigma_floor = 1.0;
    // The u-blox log has ground speed and course only.
    c.gnss.velocity_up = false;
    c
}

/// Replays the inputs `keep` lets through (given the input and its receipt time, s) and
/// scores the pose at every reference instant: (time s, horizontal error m), and the
/// estimator.
fn run(
    drive: &Drive,
    cfg: FusionConfig,
    keep: impl Fn(&Input, f64) -> bool,
) -> (Vec<(f64, f64)>, Estimator) {
    let mut est = Estimator::new(cfg);
    let order = est.replay_order(&drive.inputs);
    let (mut ri, mut err) = (0, Vec::new());
    for input in &order {
        let t = est.validity_time(input).secs();
        while ri < drive.reference.len() && drive.reference[ri].0 <= t {
            let (rt, r) = drive.reference[ri];
            if let Some(p) = est.pose_at(trolley_fusion::Nanos((rt * 1e9).round() as u64)) {
                err.push((
                    rt,
                    (p.position_enu[0] - r[0]).hypot(p.position_enu[1] - r[1]),
                ));
            }
            ri += 1;
        }
        if keep(input, input.header().host_mono_ns as f64 * 1e-9) {
            est.push(input);
        }
    }
    (err, est)
}

/// Mode `raw` with fix latency `latency` and the planar (2) or strapdown (3) filter:
/// (horizontal RMS against the reference from 5 s on, poses scored, mean GNSS position NIS).
fn fused(drive: &Drive, latency: f64, dimensions: u8) -> (f64, usize, f64) {
    let start = drive.reference[0].0 + 5.0;
    let (err, est) = run(drive, config(drive, latency, dimensions), |_, _| true);
    let err: Vec<f64> = err.iter().filter(|e| e.0 > start).map(|e| e.1).collect();
    let g = est.stats().aids[trolley_fusion::Aid::GnssPosition];
    (rms(&err), err.len(), g.nis_sum / g.applied.max(1) as f64)
}

/// Distance the reference travels from `a` to `b` s, m.
fn driven(drive: &Drive, a: f64, b: f64) -> f64 {
    let pts: Vec<[f64; 3]> = drive
        .reference
        .iter()
        .filter(|r| (a..=b).contains(&r.0))
        .map(|r| r.1)
        .collect();
    pts.windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum()
}

/// The u-blox fixes alone, each scored at its receipt time minus `latency`.
fn gnss_alone(drive: &Drive, latency: f64) -> f64 {
    let start = drive.reference[0].0 + 5.0;
    let err: Vec<f64> = drive
        .fixes
        .iter()
        .filter(|(t, _)| t - latency > start)
        .filter_map(|(t, p)| {
            interp(&drive.reference, t - latency).map(|r| (p[0] - r[0]).hypot(p[1] - r[1]))
        })
        .collect();
    rms(&err)
}

#[test]
fn raw_mode_beats_the_ublox_fix_on_a_real_car() {
    let d = dataset();
    let drive = load_drive(&d);
    let scan: Vec<(f64, f64, (f64, usize, f64))> = (0..=5)
        .map(|k| {
            let l = k as f64 * 0.05;
            (l, gnss_alone(&drive, l), fused(&drive, l, 2))
        })
        .collect();
    for (l, g, (f, n, nis)) in &scan {
        eprintln!(
            "gnss_latency_s {l:.2}: u-blox fix alone {g:.3} m RMS; raw mode {f:.3} m over {n} poses (mean GNSS NIS {nis:.2})"
        );
    }
    // The receiver's timing: the latency at which the fixes alone fit the reference best.
    let (latency, g, (f, n, _)) = scan
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .copied()
        .unwrap();
    eprintln!(
        "u-blox latency {latency:.2} s: raw mode {f:.3} m RMS vs the fix alone {g:.3} m (fixes at their receipt time: {:.3} m)",
        scan[0].1
    );
    let (f3, n3, nis3) = fused(&drive, latency, 3);
    eprintln!(
        "u-blox latency {latency:.2} s: raw mode, 3D filter {f3:.3} m RMS over {n3} poses (mean GNSS NIS {nis3:.2})"
    );
    assert!((0.05..=0.15).contains(&latency), "latency {latency}");
    assert!(n > 900 && n3 > 900, "{n}, {n3} poses scored");
    assert!(f < g, "raw mode {f:.3} m vs GNSS alone {g:.3} m");
    assert!(
        f3 < g,
        "raw mode, 3D filter {f3:.3} m vs GNSS alone {g:.3} m"
    );
}

/// GNSS cut from `from` for `secs` s (the IMU kept, the CAN reports kept when `vehicle`): at
/// the end of the cut, the error against the reference and how far the pose is from the same
/// run's with GNSS kept (the drift the cut caused), and the distance driven in the cut, m.
fn outage(drive: &Drive, cfg: &FusionConfig, from: f64, secs: f64, vehicle: bool) -> Outage {
    let to = from + secs;
    let cut = |t: f64| (from..to).contains(&t);
    let pose_at_end = |keep: &dyn Fn(&Input, f64) -> bool| {
        let mut est = Estimator::new(cfg.clone());
        for input in est.replay_order(&drive.inputs) {
            if est.validity_time(&input).secs() > to {
                break;
            }
            if keep(&input, input.header().host_mono_ns as f64 * 1e-9) {
                est.push(&input);
            }
        }
        let p = est
            .pose_at(trolley_fusion::Nanos((to * 1e9).round() as u64))
            .expect("a pose");
        [p.position_enu[0], p.position_enu[1]]
    };
    let with_gnss = pose_at_end(&|_, _| true);
    let cut_pose = pose_at_end(&|i, t| match i {
        Input::Gnss(_) => !cut(t),
        Input::Vehicle(_) => vehicle || !cut(t),
        _ => true,
    });
    let r = interp(&drive.reference, to).expect("the reference covers the cut");
    Outage {
        error: (cut_pose[0] - r[0]).hypot(cut_pose[1] - r[1]),
        drift: (cut_pose[0] - with_gnss[0]).hypot(cut_pose[1] - with_gnss[1]),
        driven: driven(drive, from, to),
    }
}

/// What a GNSS outage did (see [`outage`]), m.
#[derive(Debug, Clone, Copy)]
struct Outage {
    error: f64,
    drift: f64,
    driven: f64,
}

/// GNSS lost for 5 s and 10 s (an overpass, trees) at six places of the highway minute, the IMU
/// and the CAN reports kept: the pose's drift per 100 m driven, with the vehicle model and
/// without it (the gyro alone: the planar filter coasts on its last speed).
#[test]
fn gnss_outages_on_a_real_car_drift_little_per_100_m() {
    let drive = load_drive(&dataset());
    let t0 = drive.reference[0].0;
    for dims in [2, 3] {
        for secs in [5.0, 10.0] {
            let cuts: Vec<(Outage, Outage)> = (0..6)
                .map(|k| {
                    let from = t0 + 10.0 + 7.0 * k as f64;
                    let cfg = config(&drive, 0.1, dims);
                    (
                        outage(&drive, &cfg, from, secs, true),
                        outage(&drive, &cfg, from, secs, false),
                    )
                })
                .collect();
            let per_100 = |o: &Outage| 100.0 * o.drift / o.driven;
            let mean = |f: &dyn Fn(&(Outage, Outage)) -> f64| {
                cuts.iter().map(f).sum::<f64>() / cuts.len() as f64
            };
            let worst =
                |f: &dyn Fn(&(Outage, Outage)) -> f64| cuts.iter().map(f).fold(f64::MIN, f64::max);
            let (with, without) = (mean(&|c| per_100(&c.0)), mean(&|c| per_100(&c.1)));
            eprintln!(
                "{dims}D, {secs:.0} s without GNSS ({:.0} m driven): drift {with:.2} m per 100 m (worst {:.2}), error at the end {:.2} m (worst {:.2}); without the CAN reports {without:.2} m per 100 m (worst {:.2})",
                mean(&|c| c.0.driven),
                worst(&|c| per_100(&c.0)),
                mean(&|c| c.0.error),
                worst(&|c| c.0.error),
                worst(&|c| per_100(&c.1)),
            );
            assert!(with.is_finite() && with < 1.0, "{dims}D {secs} s: {cuts:?}");
        }
    }
}

/// comma's reference pose of the camera as INS solutions: velocity and heading of the camera
/// (its forward axis), position, tracking with a fix.
fn reference_ins(d: &Path) -> Vec<Input> {
    use trolley_msgs::{InsSolution, ins_flags, ins_valid};
    let (_, t) = npy(&d.join("global_pose/frame_times"));
    let (_, p) = npy(&d.join("global_pose/frame_positions"));
    let (_, v) = npy(&d.join("global_pose/frame_velocities"));
    let (_, q) = npy(&d.join("global_pose/frame_orientations"));
    (0..t.len())
        .map(|i| {
            let ecef = nalgebra::Vector3::new(p[3 * i], p[3 * i + 1], p[3 * i + 2]);
            let (lat, lon, alt) = ecef_to_lla(&ecef);
            let (sp, cp) = lat.to_radians().sin_cos();
            let (sl, cl) = lon.to_radians().sin_cos();
            let enu = |x: [f64; 3]| {
                [
                    -sl * x[0] + cl * x[1],
                    -sp * cl * x[0] - sp * sl * x[1] + cp * x[2],
                    cp * cl * x[0] + cp * sl * x[1] + sp * x[2],
                ]
            };
            // Scalar first; the camera's forward axis in ECEF.
            let rot = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q[4 * i],
                q[4 * i + 1],
                q[4 * i + 2],
                q[4 * i + 3],
            ));
            let f = rot * nalgebra::Vector3::x();
            let f = enu([f.x, f.y, f.z]);
            let yaw = f[1].atan2(f[0]);
            let mut m = InsSolution {
                status_raw: 2 | (1 << 2),
                mode: 2,
                status_flags: ins_flags::GNSS_FIX,
                ypr: [yaw, 0.0, 0.0],
                lat_deg: lat,
                lon_deg: lon,
                alt_m: alt,
                velocity_enu: enu([v[3 * i], v[3 * i + 1], v[3 * i + 2]]),
                ..InsSolution::default()
            };
            m.header = stamp(t[i]);
            m.header.valid =
                ins_valid::STATUS | ins_valid::ATTITUDE | ins_valid::VELOCITY | ins_valid::POSITION;
            Input::Ins(m)
        })
        .collect()
}

#[test]
fn vehicle_calibration_on_a_real_car_tells_the_speed_report_and_refuses_the_lever_arms() {
    // The RAV4's CAN speed against comma's reference velocity, the camera's heading against
    // its velocity: the highway minute tells the speed report's scale and the camera's yaw on
    // the windshield; it has too few turns for any lever arm and steering within a few degrees.
    let d = dataset();
    let drive = load_drive(&d);
    let mut inputs = drive.inputs.clone();
    inputs.extend(reference_ins(&d));
    inputs.sort_by_key(|i| i.header().host_mono_ns);
    let fit = trolley_calib::vehicle::fit(&trolley_calib::Series::from_inputs(&inputs)).unwrap();
    eprintln!("{fit:#?}");
    let scale = fit.speed_scale.clone().unwrap();
    let yaw = fit.ins_yaw.clone().unwrap();
    assert!(
        (0.95..=1.05).contains(&scale.value) && scale.sigma < 0.002,
        "{scale:?}"
    );
    // "The camera's forward axis stays within 5° of the velocity direction" (testdata README).
    assert!(
        yaw.value.abs() < 5f64.to_radians() && yaw.sigma < 0.002,
        "{yaw:?}"
    );
    for arm in fit
        .imu_point
        .iter()
        .chain(&fit.gnss_point)
        .chain(&fit.ins_point)
    {
        let why = &arm.as_ref().unwrap_err().0;
        assert!(why.contains("turns"), "{why}");
    }

    // What it changes: the speed report's scale and latency in mode `raw` (fix latency 0.1 s,
    // the receiver's timing found above), and through 10 s without GNSS at six places.
    let start = drive.reference[0].0 + 5.0;
    let score = |cfg: &FusionConfig| {
        let (err, _) = run(&drive, cfg.clone(), |_, _| true);
        let err: Vec<f64> = err.iter().filter(|e| e.0 > start).map(|e| e.1).collect();
        let drift: f64 = (0..6)
            .map(|k| {
                let o = outage(&drive, cfg, start + 5.0 + 7.0 * k as f64, 10.0, true);
                100.0 * o.drift / o.driven
            })
            .sum::<f64>()
            / 6.0;
        (rms(&err), drift)
    };
    let guessed = config(&drive, 0.1, 2);
    let mut calibrated = guessed.clone();
    calibrated.vehicle.speed_scale = scale.value;
    if let Ok(l) = &fit.speed_latency {
        calibrated.latency.speed_s = l.value;
    }
    let ((rms_before, drift_before), (rms_after, drift_after)) =
        (score(&guessed), score(&calibrated));
    eprintln!(
        "speed scale {:.4} ± {:.4}, camera yaw {:.2}° ± {:.2}°, speed latency {:?}: raw mode {rms_before:.3} → {rms_after:.3} m RMS; 10 s without GNSS: drift {drift_before:.2} → {drift_after:.2} m per 100 m",
        scale.value,
        scale.sigma,
        yaw.value.to_degrees(),
        yaw.sigma.to_degrees(),
        fit.speed_latency
    );
    // The filter's wheel-scale state learns the 0.8 % from the fixes within seconds: starting it
    // at the measured scale must not cost anything.
    assert!(
        rms_after <= rms_before * 1.02 + 0.005 && drift_after <= drift_before * 1.02 + 0.005,
        "{rms_before} → {rms_after} m, {drift_before} → {drift_after} m per 100 m"
    );
}

/// `trolley tune` on the highway minute, mode `raw` from the configuration the other tests use
/// (fix latency 0.10 s, the reference's best): the likelihood rises, the noise keys do not
/// worsen the pose, and the fix latency the innovations choose is shorter than the reference's
/// (the innovations tell the fixes' timing against the IMU and wheel dead reckoning, not
/// against the world).
#[test]
fn tune_on_a_real_car_fits_the_noise_and_a_relative_fix_latency() {
    let drive = load_drive(&dataset());
    let base = config(&drive, 0.10, 2);
    let start = drive.reference[0].0 + 5.0;
    let rms_from_start = |cfg: &FusionConfig| {
        let (err, _) = run(&drive, cfg.clone(), |_, _| true);
        let err: Vec<f64> = err.iter().filter(|e| e.0 > start).map(|e| e.1).collect();
        rms(&err)
    };
    let t = trolley_fusion::tune::tune(&drive.inputs, &base).expect("a minute of highway tunes");
    eprintln!("{}", t.toml());
    for (name, after) in &t.after.nis {
        let before = t.before.nis.iter().find(|(n, _)| n == name).map(|x| x.1);
        eprintln!("NIS {name}: {before:?} → {after:.3}");
    }
    assert_eq!(t.mode, ModeSetting::Raw);
    assert!(t.after.log_likelihood > t.before.log_likelihood);
    let mut noise_only = base.clone();
    for k in t.keys.iter().filter(|k| !k.name.ends_with("latency_s")) {
        *noise_only.number_mut(k.path).unwrap() = k.value;
    }
    let (before, noise, tuned) = (
        rms_from_start(&base),
        rms_from_start(&noise_only),
        rms_from_start(&t.config),
    );
    let fix_latency = t.config.latency.gnss_s;
    eprintln!(
        "raw mode: horizontal RMS {before:.3} m configured, {noise:.3} m with the tuned noise keys, {tuned:.3} m with the fix latency too ({fix_latency:.3} s)"
    );
    assert!(noise <= before * 1.02, "{before:.3} → {noise:.3} m");
    assert!(
        (0.04..0.09).contains(&fix_latency),
        "the fix latency from the innovations: {fix_latency} s"
    );
    // The gyro's NIS reaches its expectation; the GNSS's stays far below it (its σ floor,
    // 1 m, is not identified on a minute).
    let after = |name: &str| t.after.nis.iter().find(|(n, _)| *n == name).unwrap().1;
    assert!((0.8..1.25).contains(&after("gyro")), "{}", after("gyro"));
}

#[test]
fn online_geometry_on_a_real_car_finds_the_camera_yaw_and_leaves_the_lever_arms() {
    // Mode `ins` with comma's camera pose as the INS and `estimator.geometry.online`: the
    // highway minute tells the camera's yaw on the windshield as the offline fit does, and too
    // few turns for any lever arm, which stay as configured.
    let d = dataset();
    let drive = load_drive(&d);
    let mut inputs = drive.inputs.clone();
    inputs.extend(reference_ins(&d));
    inputs.sort_by_key(|i| i.header().host_mono_ns);
    let offline = trolley_calib::vehicle::fit(&trolley_calib::Series::from_inputs(&inputs))
        .unwrap()
        .ins_yaw
        .unwrap();
    let mut cfg = FusionConfig {
        mode: ModeSetting::Ins,
        ..config(&drive, 0.1, 2)
    };
    cfg.geometry.online = true;
    let configured = cfg.vehicle.mounts.clone();
    let mut est = Estimator::new(cfg);
    for i in est.replay_order(&inputs) {
        est.push(&i);
    }
    let states: Vec<_> = est
        .calibration()
        .filter(|c| c.name.starts_with("mount_"))
        .collect();
    for c in &states {
        eprintln!(
            "{} {} = {:.4} ± {:.4} {}",
            c.name, c.axis, c.value, c.sigma, c.unit
        );
    }
    let yaw = states.iter().find(|c| c.name == "mount_yaw").unwrap();
    let m = est.mounting();
    eprintln!(
        "online mounting yaw {:.2}° ± {:.2}° (offline {:.2}° ± {:.2}°); {m:?}",
        yaw.value.to_degrees(),
        yaw.sigma.to_degrees(),
        offline.value.to_degrees(),
        offline.sigma.to_degrees()
    );
    // Measured: 0.90° ± 0.03° online, 0.90° ± 0.02° offline.
    let both = 3.0 * yaw.sigma.hypot(offline.sigma);
    assert!(
        yaw.sigma < 0.001
            && (yaw.value - offline.value).abs() <= both
            && m.ins_yaw_rad == yaw.value,
        "online {yaw:?}, offline {offline:?}"
    );
    let arm = states
        .iter()
        .find(|c| c.name == "mount_imu" && c.axis == 0)
        .unwrap();
    assert!(arm.sigma > 0.1, "no turns, yet {arm:?}");
    assert_eq!((m.imu_m, m.ins_m), (configured.imu_m, configured.ins_m));
}
