//! The drive as the calibration fits see it: IMU samples, INS solutions and PacMOD reports on
//! one time base (seconds from the first input).

use trolley_msgs::Input;

/// One IMU sample: time s (from the first input), specific force m/s² and rate rad/s (FLU).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuRow {
    /// Time, s.
    pub t: f64,
    /// Specific force, m/s², body FLU.
    pub accel: [f64; 3],
    /// Angular rate, rad/s, body FLU.
    pub gyro: [f64; 3],
}

/// One INS solution: time s, ENU velocity m/s, yaw/pitch/roll rad (ENU/FLU), latitude °.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InsRow {
    /// Time, s.
    pub t: f64,
    /// Velocity, m/s, ENU.
    pub v: [f64; 3],
    /// Yaw (0 = east, CCW), pitch (nose down positive), roll, rad.
    pub ypr: [f64; 3],
    /// Latitude, degrees.
    pub lat_deg: f64,
}

impl InsRow {
    /// Speed along the body x axis (signed), m/s: the same at every point of the centreline.
    pub fn forward_speed(&self) -> f64 {
        let (s, c) = self.ypr[0].sin_cos();
        self.v[0] * c + self.v[1] * s
    }
}

/// What the calibration tools read from the captures, on one time base (s from the first
/// input; host receive times of the captures).
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// IMU samples.
    pub imu: Vec<ImuRow>,
    /// INS solutions with attitude and velocity.
    pub ins: Vec<InsRow>,
    /// PacMOD reports: (time s, speed m/s, steering-wheel angle rad).
    pub vehicle: Vec<(f64, f64, f64)>,
}

impl Series {
    /// From time-ordered estimator inputs.
    pub fn from_inputs(inputs: &[Input]) -> Self {
        use trolley_msgs::{imu_valid, ins_valid};
        let t0 = inputs
            .iter()
            .map(|i| i.header().host_mono_ns)
            .min()
            .unwrap_or(0);
        let t = |ns: u64| (ns - t0) as f64 * 1e-9;
        let mut s = Series::default();
        for i in inputs {
            match i {
                Input::Imu(m)
                    if m.header.valid & (imu_valid::ACCEL | imu_valid::GYRO)
                        == imu_valid::ACCEL | imu_valid::GYRO =>
                {
                    s.imu.push(ImuRow {
                        t: t(m.header.host_mono_ns),
                        accel: m.accel,
                        gyro: m.gyro,
                    })
                }
                Input::Ins(m)
                    if m.header.valid & (ins_valid::ATTITUDE | ins_valid::VELOCITY)
                        == ins_valid::ATTITUDE | ins_valid::VELOCITY =>
                {
                    s.ins.push(InsRow {
                        t: t(m.header.host_mono_ns),
                        v: m.velocity_enu,
                        ypr: m.ypr,
                        lat_deg: m.lat_deg,
                    })
                }
                Input::Vehicle(m) => s.vehicle.push((
                    t(m.header.host_mono_ns),
                    m.speed_mps,
                    m.steering_wheel_manual_rad,
                )),
                _ => {}
            }
        }
        s
    }

    /// The INS solution interpolated at `t` (None outside the data or across a gap > 0.2 s).
    pub fn ins_at(&self, t: f64) -> Option<InsRow> {
        let i = self.ins.partition_point(|r| r.t < t);
        if i == 0 || i >= self.ins.len() {
            return None;
        }
        let (a, b) = (&self.ins[i - 1], &self.ins[i]);
        if b.t - a.t > 0.2 {
            return None;
        }
        let f = (t - a.t) / (b.t - a.t);
        let lerp = |x: f64, y: f64| x + f * (y - x);
        let alerp = |x: f64, y: f64| x + f * trolley_geo::wrap(y - x);
        Some(InsRow {
            t,
            v: std::array::from_fn(|k| lerp(a.v[k], b.v[k])),
            ypr: std::array::from_fn(|k| alerp(a.ypr[k], b.ypr[k])),
            lat_deg: a.lat_deg,
        })
    }

    /// Standing still at `t`: the INS speed below 5 cm/s and (with CAN) the wheel speed zero,
    /// for ±0.3 s around `t` (reports lag).
    pub fn still_at(&self, t: f64) -> bool {
        [t - 0.3, t, t + 0.3].iter().all(|&s| {
            let ins_still = self.ins_at(s).is_some_and(|r| r.v[0].hypot(r.v[1]) < 0.05);
            let wheels_still = self.vehicle.is_empty()
                || crate::steering::interp(&self.vehicle, s).is_some_and(|(v, _)| v.abs() < 0.01);
            ins_still && wheels_still
        })
    }
}
