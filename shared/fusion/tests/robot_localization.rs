//! Real data: robot_localization's `test1.bag` (a Clearpath Husky: Microstrain IMU mounted
//! rotated, wheel odometry, an SBAS GPS; 395 s with a 10 s stop). Mode `raw` with the odometry
//! speed, the IMU's gyro (rotated into base_link) and the GPS fixes: the pose must not move
//! more than 1 cm during the stop; the end pose is reported next to robot_localization's
//! expected value (its own regression output, not truth — `testdata/datasets/robot_localization`).
//! The Husky has no steering angle and the fixes no velocity, so the heading comes from the GPS
//! track (`track_heading_m`).

use nalgebra::{Rotation3, Vector3};
use std::path::PathBuf;
use trolley_fusion::Dimensions;
use trolley_fusion::{Estimator, FusionConfig, Input, ModeSetting, Nanos};
use trolley_msgs::{
    GnssFix, Header, ImuSample, Signal, VehicleState, gnss_valid, imu_valid, vehicle_flags,
};

/// Little-endian reader of ROS 1 serialised messages.
struct Ros<'a>(&'a [u8]);

impl Ros<'_> {
    fn take(&mut self, n: usize) -> &[u8] {
        let (a, b) = self.0.split_at(n.min(self.0.len()));
        self.0 = b;
        a
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take(4).try_into().unwrap_or([0; 4]))
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take(8).try_into().unwrap_or([0; 8]))
    }
    fn f64s<const N: usize>(&mut self) -> [f64; N] {
        std::array::from_fn(|_| self.f64())
    }
    /// std_msgs/Header: seq, stamp; returns the stamp, s.
    fn header(&mut self) -> f64 {
        let _seq = self.u32();
        let (sec, nsec) = (self.u32(), self.u32());
        let n = self.u32() as usize;
        self.take(n); // frame_id
        sec as f64 + nsec as f64 * 1e-9
    }
    fn string(&mut self) {
        let n = self.u32() as usize;
        self.take(n);
    }
}

fn bag() -> PathBuf {
    trolley_testdata::path("datasets/robot_localization/test1.bag")
}

fn stamp(t: f64) -> Header {
    let ns = (t * 1e9).round() as u64;
    Header {
        host_mono_ns: ns,
        host_real_ns: ns,
        ..Header::default()
    }
}

/// The bag's inputs in time order, (time s, source priority, input), and the odometry's
/// forward speed, (time s, m/s).
struct Bag {
    inputs: Vec<(f64, u8, Input)>,
    odom: Vec<(f64, f64)>,
}

fn load() -> Bag {
    let path = bag();
    let bag = rosbag::RosBag::new(&path).unwrap();
    // base_link → imu_link: yaw −π/2, pitch 0, roll +π/2 (the upstream test's static TF).
    let imu_to_base = Rotation3::from_euler_angles(
        std::f64::consts::FRAC_PI_2,
        0.0,
        -std::f64::consts::FRAC_PI_2,
    );
    let mut topics = std::collections::HashMap::new();
    let mut inputs: Vec<(f64, u8, Input)> = Vec::new();
    let mut odom: Vec<(f64, f64)> = Vec::new();
    for rec in bag.chunk_records() {
        let rosbag::ChunkRecord::Chunk(chunk) = rec.unwrap() else {
            continue;
        };
        for m in chunk.messages() {
            match m.unwrap() {
                rosbag::MessageRecord::Connection(c) => {
                    topics.insert(c.id, c.topic.to_string());
                }
                rosbag::MessageRecord::MessageData(d) => {
                    let t = d.time as f64 * 1e-9;
                    let mut r = Ros(d.data);
                    match topics.get(&d.conn_id).map(String::as_str) {
                        Some("/imu/data") => {
                            r.header();
                            let _q: [f64; 4] = r.f64s();
                            let _qc: [f64; 9] = r.f64s();
                            let w = Vector3::from(r.f64s::<3>());
                            let _wc: [f64; 9] = r.f64s();
                            let a = Vector3::from(r.f64s::<3>());
                            let mut s = ImuSample {
                                gyro: (imu_to_base * w).into(),
                                accel: (imu_to_base * a).into(),
                                ..ImuSample::default()
                            };
                            s.header = stamp(t);
                            s.header.valid = imu_valid::ACCEL | imu_valid::GYRO;
                            inputs.push((t, 0, Input::Imu(s)));
                        }
                        Some("/husky_velocity_controller/odom") => {
                            r.header();
                            r.string(); // child_frame_id
                            let _pose: [f64; 7] = r.f64s();
                            let _pc: [f64; 36] = r.f64s();
                            let twist: [f64; 6] = r.f64s();
                            odom.push((t, twist[0]));
                            let mut v = VehicleState {
                                speed_mps: twist[0],
                                flags: vehicle_flags::SPEED_VALID,
                                ..VehicleState::default()
                            };
                            v.header = stamp(t);
                            v.header.valid = Signal::Speed.bit();
                            inputs.push((t, 1, Input::Vehicle(v)));
                        }
                        Some("/fix") => {
                            r.header();
                            let status = r.take(3)[0] as i8; // int8 status, uint16 service
                            let (lat, lon, alt) = (r.f64(), r.f64(), r.f64());
                            let cov: [f64; 9] = r.f64s();
                            if status < 0 {
                                continue;
                            }
                            let mut f = GnssFix {
                                lat_deg: lat,
                                lon_deg: lon,
                                alt_m: alt,
                                fix_type: 3,
                                num_sats: 8,
                                position_std_enu: [cov[0].sqrt(), cov[4].sqrt(), cov[8].sqrt()],
                                ..GnssFix::default()
                            };
                            f.header = stamp(t);
                            f.header.source = 1;
                            f.header.valid =
                                gnss_valid::FIX | gnss_valid::POSITION | gnss_valid::POSITION_STD;
                            inputs.push((t, 3, Input::Gnss(f)));
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    inputs.sort_by(|a, b| (a.0, a.1).partial_cmp(&(b.0, b.1)).unwrap());
    Bag { inputs, odom }
}

/// Mode `raw` on the Husky with the planar (2) or strapdown (3) filter.
fn config(dims: u8) -> FusionConfig {
    let mut c = FusionConfig {
        mode: ModeSetting::Raw,
        dimensions: Dimensions::from_number(dims).unwrap(),
        ..FusionConfig::default()
    };
    let m = &mut c.vehicle.mounts;
    m.gnss_m = [0.0, 0.0, m.gnss_m[2]];
    m.ins_m = [0.0, 0.0, m.ins_m[2]];
    c
}

#[test]
fn husky_bag_stands_still_during_its_stop() {
    let Bag { inputs, odom } = load();
    let t0 = inputs[0].0;
    assert!(inputs.len() > 16_000, "{} messages", inputs.len());
    // The stop: odometry |vx| < 0.01 m/s from ≈ 236.5 s to ≈ 247.0 s after the start.
    let still: Vec<f64> = odom
        .iter()
        .filter(|(t, v)| v.abs() < 0.01 && (230.0..255.0).contains(&(t - t0)))
        .map(|(t, _)| t - t0)
        .collect();
    let (stop_from, stop_to) = (still[0], *still.last().unwrap());
    eprintln!("stop from {stop_from:.1} s to {stop_to:.1} s");
    assert!((stop_to - stop_from) > 8.0);

    {
        let during: Vec<&ImuSample> = inputs
            .iter()
            .filter(|(t, _, _)| (stop_from + 1.0..stop_to).contains(&(t - t0)))
            .filter_map(|(_, _, i)| match i {
                Input::Imu(m) => Some(m),
                _ => None,
            })
            .collect();
        let n = during.len() as f64;
        let gn = during
            .iter()
            .map(|m| Vector3::from(m.gyro).norm())
            .sum::<f64>()
            / n;
        let an: Vec<f64> = during
            .iter()
            .map(|m| Vector3::from(m.accel).norm())
            .collect();
        let am = an.iter().sum::<f64>() / n;
        let asd = (an.iter().map(|a| (a - am).powi(2)).sum::<f64>() / n).sqrt();
        let gm: Vector3<f64> = during
            .iter()
            .map(|m| Vector3::from(m.gyro))
            .sum::<Vector3<f64>>()
            / n;
        eprintln!(
            "IMU at rest: gyro norm mean {gn:.4} rad/s (mean vector {gm:?}), accel norm {am:.3} ± {asd:.4}"
        );
    }
    // Both filters: planar (2) and strapdown (3).
    for dims in [2u8, 3] {
        let mut est = Estimator::new(config(dims));
        let (mut first, mut at_rest, mut last) = (None, Vec::new(), None);
        let mut next_pose = t0;
        for (t, _, i) in &inputs {
            while next_pose <= *t {
                if let Some(p) = est.pose_at(Nanos((next_pose * 1e9).round() as u64)) {
                    let rel = next_pose - t0;
                    let xy = [p.position_enu[0], p.position_enu[1]];
                    first.get_or_insert((rel, xy));
                    // From 1.5 s into the stop (the dwell) to its end.
                    if rel > stop_from + 1.5 && rel < stop_to {
                        at_rest.push(xy);
                    }
                    assert!(p.position_enu.iter().all(|x| x.is_finite()));
                    last = Some((rel, xy));
                }
                next_pose += 0.1;
            }
            est.push(i);
        }
        let (init_t, _) = first.expect("initialised from the GPS track");
        let (_, end) = last.unwrap();
        let moved = at_rest
            .iter()
            .map(|p| (p[0] - at_rest[0][0]).hypot(p[1] - at_rest[0][1]))
            .fold(0.0, f64::max);
        // The ENU origin is the first fix: the end's distance from it is the loop's closure.
        let closure = end[0].hypot(end[1]);
        let upstream = [-40.0454f64, -76.9988];
        eprintln!(
            "{dims}D: initialised at {init_t:.1} s from the GPS track; motion during the stop {:.2} mm over {} poses \
             ({} fixes held at rest); the loop ends {closure:.1} m from its start (the GPS: 13.4 m); \
             robot_localization's expected end (its odom frame, its own regression value, not truth): \
             ({:.2}, {:.2}), {:.1} m from its start",
            moved * 1e3,
            at_rest.len(),
            est.stats().held_at_rest,
            upstream[0],
            upstream[1],
            upstream[0].hypot(upstream[1]),
        );
        assert!(
            init_t < 60.0,
            "heading from the GPS track only at {init_t:.1} s"
        );
        assert!(at_rest.len() > 50, "poses during the stop");
        assert!(
            moved < 0.01,
            "the pose moved {:.1} mm during the stop",
            moved * 1e3
        );
        assert!(
            (closure - 13.4).abs() < 5.0,
            "the loop closes {closure:.1} m from its start, the GPS says 13.4 m"
        );
    }
}

/// The pose at `to` (s of the bag's time) after the inputs `keep` lets through.
fn pose_at(bag: &Bag, dims: u8, to: f64, keep: impl Fn(&Input, f64) -> bool) -> [f64; 2] {
    let mut est = Estimator::new(config(dims));
    for (t, _, i) in bag.inputs.iter().take_while(|x| x.0 <= to) {
        if keep(i, *t) {
            est.push(i);
        }
    }
    let p = est
        .pose_at(Nanos((to * 1e9).round() as u64))
        .expect("a pose");
    [p.position_enu[0], p.position_enu[1]]
}

/// GNSS lost for 5 s and 10 s at six places of the drive (none in the stop), the IMU and
/// the odometry kept: how far the pose ends from the same run's with GNSS, per 100 m driven
/// (the odometry's distance) — the bag has no truth, so the run with every fix is the
/// reference — and the same without the odometry (the gyro alone, coasting on the last speed).
#[test]
fn husky_gnss_outages_drift_per_100_m() {
    let bag = load();
    let t0 = bag.inputs[0].0;
    let driven = |a: f64, b: f64| -> f64 {
        bag.odom
            .windows(2)
            .filter(|w| (a..b).contains(&w[0].0))
            .map(|w| w[0].1.abs() * (w[1].0 - w[0].0))
            .sum()
    };
    for dims in [2u8, 3] {
        for secs in [5.0, 10.0] {
            let (mut with, mut without, mut metres) = (Vec::new(), Vec::new(), 0.0);
            for start in [60.0, 100.0, 140.0, 180.0, 280.0, 320.0] {
                let (from, to) = (t0 + start, t0 + start + secs);
                let cut = |t: f64| (from..to).contains(&t);
                let reference = pose_at(&bag, dims, to, |_, _| true);
                let drift = |p: [f64; 2]| (p[0] - reference[0]).hypot(p[1] - reference[1]);
                let d = driven(from, to);
                let kept = pose_at(&bag, dims, to, |i, t| {
                    !(matches!(i, Input::Gnss(_)) && cut(t))
                });
                let coasting = pose_at(&bag, dims, to, |i, t| {
                    !(matches!(i, Input::Gnss(_) | Input::Vehicle(_)) && cut(t))
                });
                with.push(100.0 * drift(kept) / d);
                without.push(100.0 * drift(coasting) / d);
                metres += d;
            }
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            let worst = |v: &[f64]| v.iter().copied().fold(f64::MIN, f64::max);
            eprintln!(
                "{dims}D, {secs:.0} s without GNSS ({:.1} m driven on average): drift {:.2} m per 100 m (worst {:.2}); without the odometry {:.2} m per 100 m (worst {:.2})",
                metres / 6.0,
                mean(&with),
                worst(&with),
                mean(&without),
                worst(&without)
            );
            assert!(mean(&with).is_finite());
            assert!(
                mean(&with) < mean(&without),
                "{dims}D {secs} s: the odometry must help: {with:?} vs {without:?}"
            );
        }
    }
}
