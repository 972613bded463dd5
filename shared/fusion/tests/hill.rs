//! A drive over hills with banked S-curves: known truth in 3D (altitude, pitch up to ≈ 6°,
//! roll up to ≈ 3°), an IMU consistent with it (specific force and body rates from the
//! truth's derivatives), GNSS position and 3D velocity at 5 Hz, wheel speed and road-wheel
//! angle at 30 Hz. The 3D filter must track altitude and attitude better than the GNSS gives
//! them; the planar filter runs the same drive for comparison.

use nalgebra::{Matrix3, Vector3};
use trolley_fusion::Dimensions;
use trolley_fusion::config::DatumSection;
use trolley_fusion::strapdown::rotation_of;
use trolley_fusion::{Estimator, FusionConfig, Input, ModeSetting, Nanos};
use trolley_geo::{Datum, GRAVITY};
use trolley_msgs::{
    GnssFix, Header, ImuSample, Signal, VehicleState, gnss_valid, imu_valid, vehicle_flags,
};
use trolley_sim::rng::Rng;

const SPEED: f64 = 4.0;
const WHEELBASE: f64 = 2.4;
const T0_NS: u64 = 1_000_000_000;
/// The accelerometer's bias, body FLU, m/s².
const ACCEL_BIAS: [f64; 3] = [0.05, -0.03, 0.02];

/// Attitude (roll, pitch, yaw), rad, at `t` s.
fn attitude(t: f64) -> [f64; 3] {
    [
        0.05 * (0.21 * t).sin(),
        -0.1 * (0.13 * t).sin(),
        0.8 * (0.17 * t).sin() + 0.3,
    ]
}

/// Velocity along the body x axis at `SPEED`, ENU, m/s.
fn velocity(t: f64) -> Vector3<f64> {
    let [r, p, y] = attitude(t);
    rotation_of(r, p, y) * Vector3::new(SPEED, 0.0, 0.0)
}

fn derivative(g: impl Fn(f64) -> Vector3<f64>, t: f64) -> Vector3<f64> {
    (g(t + 1e-5) - g(t - 1e-5)) / 2e-5
}

/// Body rates, rad/s: ω = E⁻¹(φ, θ) · (φ̇, θ̇, ψ̇).
fn body_rate(t: f64) -> Vector3<f64> {
    let [r, p, _] = attitude(t);
    let de = derivative(|t| Vector3::from(attitude(t)), t);
    let (sr, cr) = r.sin_cos();
    let (sp, cp) = p.sin_cos();
    Matrix3::new(1.0, 0.0, -sp, 0.0, cr, sr * cp, 0.0, -sr, cr * cp) * de
}

fn header(t: f64) -> Header {
    let ns = T0_NS + (t * 1e9).round() as u64;
    Header {
        host_mono_ns: ns,
        host_real_ns: ns,
        ..Header::default()
    }
}

/// Truth at one instant: time (s), ENU position (m), attitude (roll, pitch, yaw; rad).
type Truth = (f64, Vector3<f64>, [f64; 3]);

/// Truth every 1 ms and the inputs in time order.
fn drive(seconds: f64, datum: Datum) -> (Vec<Truth>, Vec<Input>) {
    let mut rng = Rng::new(0x9e37_79b9_7f4a_7c15);
    let gyro_bias = Vector3::new(0.002, -0.001, 0.003);
    let accel_bias = Vector3::from(ACCEL_BIAS);
    let mut p = Vector3::zeros();
    let (mut truth, mut inputs) = (Vec::new(), Vec::new());
    let step = 0.001;
    let n = (seconds / step) as usize;
    for k in 0..=n {
        let t = k as f64 * step;
        if k > 0 {
            // Trapezoid on the analytic velocity.
            p += (velocity(t - step) + velocity(t)) * 0.5 * step;
        }
        let att = attitude(t);
        truth.push((t, p, att));
        let r = rotation_of(att[0], att[1], att[2]);
        if k % 10 == 0 {
            let a = derivative(velocity, t);
            let f = r.transpose() * (a + Vector3::new(0.0, 0.0, GRAVITY));
            let w = body_rate(t) + gyro_bias;
            let mut m = ImuSample {
                accel: std::array::from_fn(|i| f[i] + accel_bias[i] + 0.02 * rng.normal()),
                gyro: std::array::from_fn(|i| w[i] + 3e-3 * rng.normal()),
                ..ImuSample::default()
            };
            m.header = header(t);
            m.header.valid = imu_valid::ACCEL | imu_valid::GYRO;
            inputs.push(Input::Imu(m));
        }
        if k % 33 == 0 {
            // The bicycle model's road-wheel angle for the body yaw rate.
            let wz = body_rate(t)[2];
            let delta = (WHEELBASE * wz / SPEED).atan();
            let mut v = VehicleState {
                road_wheel_angle_rad: delta + 0.002 * rng.normal(),
                speed_mps: SPEED + 0.02 * rng.normal(),
                flags: vehicle_flags::SPEED_VALID,
                ..VehicleState::default()
            };
            v.header = header(t);
            v.header.valid = Signal::set(&[Signal::Steering, Signal::Speed]);
            inputs.push(Input::Vehicle(v));
        }
        if k % 200 == 0 {
            let e = [
                p[0] + 0.3 * rng.normal(),
                p[1] + 0.3 * rng.normal(),
                p[2] + 0.5 * rng.normal(),
            ];
            let (lat, lon, alt) = datum.to_lla(e);
            let v = velocity(t);
            let mut g = GnssFix {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: alt,
                fix_type: 3,
                num_sats: 12,
                velocity_enu: std::array::from_fn(|i| v[i] + 0.05 * rng.normal()),
                position_std_enu: [0.3, 0.3, 0.5],
                velocity_std: 0.05,
                ..GnssFix::default()
            };
            g.header = header(t);
            g.header.source = 1;
            g.header.valid = gnss_valid::FIX
                | gnss_valid::POSITION
                | gnss_valid::VELOCITY
                | gnss_valid::POSITION_STD
                | gnss_valid::VELOCITY_STD;
            inputs.push(Input::Gnss(g));
        }
    }
    (truth, inputs)
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

/// Errors of one filter from 20 s on, at 10 Hz: (horizontal, up, roll, pitch, yaw).
struct Errors {
    horizontal: f64,
    up: f64,
    roll: f64,
    pitch: f64,
    yaw: f64,
    /// The 3D filter's final gyro bias estimate, rad/s.
    gyro_bias: Option<[f64; 3]>,
    /// The 3D filter's final accelerometer bias estimate, m/s².
    accel_bias: Option<[f64; 3]>,
}

fn run(dimensions: u8) -> Errors {
    let datum = Datum::new(30.6187, -96.3365, 100.0);
    let (truth, inputs) = drive(180.0, datum);
    let mut cfg = FusionConfig {
        mode: ModeSetting::Raw,
        dimensions: Dimensions::from_number(dimensions).unwrap(),
        datum: DatumSection::at([datum.lat_deg, datum.lon_deg, datum.alt_m]),
        ..FusionConfig::default()
    };
    cfg.vehicle.wheelbase_m = WHEELBASE;
    cfg.vehicle.mounts.gnss_m = [0.0; 3];
    cfg.latency.steering_s = 0.0;
    let mut est = Estimator::new(cfg);
    let (mut h, mut u, mut r, mut p, mut y) = (vec![], vec![], vec![], vec![], vec![]);
    let mut next = 0;
    for input in &inputs {
        est.push(input);
        let t = (input.header().host_mono_ns - T0_NS) as f64 * 1e-9;
        while next < truth.len() && truth[next].0 <= t {
            let (tt, pos, att) = truth[next];
            next += 100;
            if tt < 20.0 {
                continue;
            }
            let Some(pose) = est.pose_at(Nanos(T0_NS + (tt * 1e9).round() as u64)) else {
                continue;
            };
            let e = pose.position_enu;
            h.push((e[0] - pos[0]).hypot(e[1] - pos[1]));
            u.push(e[2] - pos[2]);
            r.push(pose.ypr[2] - att[0]);
            p.push(pose.ypr[1] - att[1]);
            y.push(trolley_geo::wrap(pose.ypr[0] - att[2]));
        }
    }
    assert!(h.len() > 1500, "{} poses scored", h.len());
    Errors {
        horizontal: rms(&h),
        up: rms(&u),
        roll: rms(&r).to_degrees(),
        pitch: rms(&p).to_degrees(),
        yaw: rms(&y).to_degrees(),
        gyro_bias: est.strapdown().map(|kf| {
            let b = trolley_fusion::strapdown::state::GYRO_BIAS;
            std::array::from_fn(|k| kf.x[b.at(k)])
        }),
        accel_bias: est.strapdown().map(|kf| {
            let b = trolley_fusion::strapdown::state::ACCEL_BIAS;
            std::array::from_fn(|k| kf.x[b.at(k)])
        }),
    }
}

#[test]
fn the_3d_filter_tracks_altitude_and_attitude_over_hills() {
    let e2 = run(2);
    let e3 = run(3);
    for (d, e) in [(2, &e2), (3, &e3)] {
        eprintln!(
            "{d}D: horizontal {:.3} m, up {:.3} m, roll {:.2}°, pitch {:.2}°, yaw {:.2}° RMS \
             (GNSS σ 0.3 m horizontal, 0.5 m up)",
            e.horizontal, e.up, e.roll, e.pitch, e.yaw
        );
    }
    let b = e3.gyro_bias.unwrap();
    eprintln!("3D gyro bias {b:.4?} rad/s (truth [0.002, -0.001, 0.003])");
    for (k, truth) in [0.002, -0.001, 0.003].iter().enumerate() {
        assert!(
            (b[k] - truth).abs() < 5e-4,
            "gyro bias {k}: {} vs {truth}",
            b[k]
        );
    }
    let a = e3.accel_bias.unwrap();
    eprintln!("3D accelerometer bias {a:.4?} m/s² (truth {ACCEL_BIAS:?})");
    for (k, truth) in ACCEL_BIAS.iter().enumerate() {
        assert!(
            (a[k] - truth).abs() < 0.01,
            "accel bias {k}: {} vs {truth}",
            a[k]
        );
    }
    // Bounds: the figures measured when this test was written (3D horizontal 0.091 m, up
    // 0.101 m, roll/pitch 0.05°, yaw 0.12°; 2D horizontal 0.091 m, yaw 0.16°) with a margin of
    // about 1.5× (2× for the tilts, whose RMS is a few hundredths of a degree).
    assert!(e3.horizontal < 0.14, "3D horizontal {:.3} m", e3.horizontal);
    assert!(e3.up < 0.15, "3D up {:.3} m", e3.up);
    assert!(
        e3.roll < 0.1 && e3.pitch < 0.1,
        "3D tilt {:.2}° / {:.2}°",
        e3.roll,
        e3.pitch
    );
    assert!(e3.yaw < 0.2, "3D yaw {:.2}°", e3.yaw);
    assert!(e2.horizontal < 0.14, "2D horizontal {:.3} m", e2.horizontal);
    assert!(e2.yaw < 0.25, "2D yaw {:.2}°", e2.yaw);
    // What only the 3D filter has: altitude and tilt. The planar pose reports up 0 and level,
    // so the hills' ≈ 4 m of altitude and ≈ 4° of pitch are its error — 3D is 10× better.
    assert!(
        e3.up * 10.0 < e2.up,
        "up 3D {:.3} vs 2D {:.3} m",
        e3.up,
        e2.up
    );
    assert!(
        e3.pitch * 10.0 < e2.pitch,
        "pitch 3D {:.2} vs 2D {:.2}°",
        e3.pitch,
        e2.pitch
    );
}
