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

/// One INS solution: time s, ENU velocity m/s, yaw/pitch/roll rad (ENU/FLU), position.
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
    /// Position east, north of the drive's first INS position, m (NaN without a position).
    pub en: [f64; 2],
    /// The INS is tracking with a GNSS fix (not coasting through an outage).
    pub aided: bool,
}

/// One GNSS fix of receiver A (3D fix or better) with its velocity: the velocity of antenna A.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssRow {
    /// Time, s.
    pub t: f64,
    /// Velocity east, north, m/s.
    pub v: [f64; 2],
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
    /// GNSS fixes of receiver A.
    pub gnss: Vec<GnssRow>,
    /// Messages left out because a value they carry is NaN or infinite.
    pub non_finite: usize,
}

/// Every value finite.
fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Series {
    /// From time-ordered estimator inputs.
    pub fn from_inputs(inputs: &[Input]) -> Self {
        use trolley_msgs::{GnssFixType, InsMode, gnss_valid, imu_valid, ins_flags, ins_valid};
        let t0 = inputs
            .iter()
            .map(|i| i.header().host_mono_ns)
            .min()
            .unwrap_or(0);
        let t = |ns: u64| (ns - t0) as f64 * 1e-9;
        let mut s = Series::default();
        // The drive's local plane: tangent at its first INS position.
        let datum = inputs.iter().find_map(|i| match i {
            Input::Ins(m) if m.header.has(ins_valid::POSITION) => {
                Some(trolley_geo::Datum::new(m.lat_deg, m.lon_deg, m.alt_m))
            }
            _ => None,
        });
        for i in inputs {
            let ok = match i {
                Input::Imu(m) => finite(&m.accel) && finite(&m.gyro),
                Input::Ins(m) => {
                    finite(&m.velocity_enu)
                        && finite(&m.ypr)
                        && finite(&[m.lat_deg, m.lon_deg, m.alt_m])
                }
                Input::Gnss(m) => finite(&m.velocity_enu),
                Input::Vehicle(m) => finite(&[m.speed_mps, m.steering_wheel_manual_rad]),
            };
            if !ok {
                s.non_finite += 1;
                continue;
            }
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
                        en: match datum {
                            Some(d) if m.header.has(ins_valid::POSITION) => {
                                let p = d.to_enu(m.lat_deg, m.lon_deg, m.alt_m);
                                [p[0], p[1]]
                            }
                            _ => [f64::NAN; 2],
                        },
                        aided: InsMode::from_status(m.status_raw) == InsMode::Tracking
                            && m.status_flags & ins_flags::GNSS_FIX != 0,
                    })
                }
                Input::Gnss(m)
                    if m.header.source == 1
                        && m.header.has(gnss_valid::VELOCITY)
                        && m.header.has(gnss_valid::FIX)
                        && m.fix_type >= GnssFixType::Fix3D as u8 =>
                {
                    s.gnss.push(GnssRow {
                        t: t(m.header.host_mono_ns),
                        v: [m.velocity_enu[0], m.velocity_enu[1]],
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
            en: std::array::from_fn(|k| lerp(a.en[k], b.en[k])),
            aided: a.aided && b.aided,
        })
    }

    /// The gyro z rate at `t` (linear between samples; none across a gap above 50 ms), rad/s.
    pub fn yaw_rate_at(&self, t: f64) -> Option<f64> {
        let i = self.imu.partition_point(|r| r.t < t);
        let (a, b) = (self.imu.get(i.checked_sub(1)?)?, self.imu.get(i)?);
        if b.t - a.t > 0.05 {
            return None;
        }
        let f = (t - a.t) / (b.t - a.t);
        Some(a.gyro[2] + f * (b.gyro[2] - a.gyro[2]))
    }

    /// The drive as a VN-300 at the reference point and aligned with the vehicle would have
    /// seen it, for one at `point` (body x, y, m) yawed by `yaw_mount` (rad): each INS yaw less
    /// the mount, each velocity less that of the lever arm (ω × `point`, with the gyro's z
    /// rate less `gyro_bias` rad/s). INS rows without an IMU sample near them are dropped.
    pub fn seen_from_reference(&self, point: [f64; 2], yaw_mount: f64, gyro_bias: f64) -> Series {
        let ins = self
            .ins
            .iter()
            .filter_map(|r| {
                let omega = self.yaw_rate_at(r.t)? - gyro_bias;
                let yaw = trolley_geo::wrap(r.ypr[0] - yaw_mount);
                let arm = trolley_fusion::planar::point_velocity(0.0, omega, point);
                let (sn, cs) = yaw.sin_cos();
                let mut moved = *r;
                moved.ypr[0] = yaw;
                moved.v[0] -= cs * arm[0] - sn * arm[1];
                moved.v[1] -= sn * arm[0] + cs * arm[1];
                Some(moved)
            })
            .collect();
        Series {
            imu: self.imu.clone(),
            ins,
            vehicle: self.vehicle.clone(),
            gnss: self.gnss.clone(),
            non_finite: self.non_finite,
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use trolley_msgs::{ImuSample, imu_valid};

    #[test]
    fn messages_with_nan_or_infinite_values_are_left_out_and_counted() {
        let imu = |k: u64, a: f64| {
            let mut m = ImuSample::default();
            m.header.host_mono_ns = k * 10_000_000;
            m.header.valid = imu_valid::ACCEL | imu_valid::GYRO;
            m.accel = [a, 0.0, 9.81];
            Input::Imu(m)
        };
        let inputs = [
            imu(0, 0.1),
            imu(1, f64::NAN),
            imu(2, f64::INFINITY),
            imu(3, 0.2),
        ];
        let s = Series::from_inputs(&inputs);
        assert_eq!((s.imu.len(), s.non_finite), (2, 2));
        assert!(s.imu.iter().all(|r| r.accel.iter().all(|a| a.is_finite())));
    }
}
