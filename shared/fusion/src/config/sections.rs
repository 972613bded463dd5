//! The sections of the estimator's and the vehicle's configuration, each key once: name, type,
//! default, unit, range, the flat `[estimator]` name it had before the sub-tables, and its doc.

use super::keys::{KeyValue, Range, ReadValue, Value};
use crate::kalman::GaussMarkov;
use crate::section;
use serde::Deserialize;

/// ±10 m: how far a mount may sit from the reference point.
const MOUNT: Range = Range::Within(-10.0, 10.0);

section! {
    /// The ENU origin; unset: the first accepted fix.
    pub struct DatumSection = "estimator.datum" {
        /// Latitude of the ENU origin.
        lat_deg: Option<f64> = None, "°", Range::Within(-90.0, 90.0), legacy "datum_lat_deg";
        /// Longitude of the ENU origin.
        lon_deg: Option<f64> = None, "°", Range::Within(-180.0, 180.0), legacy "datum_lon_deg";
        /// Altitude of the ENU origin above the ellipsoid.
        alt_m: Option<f64> = None, "m", Range::Within(-500.0, 9000.0), legacy "datum_alt_m";
    }
}

impl DatumSection {
    /// The datum at `[lat°, lon°, alt m]`.
    pub fn at(lla: [f64; 3]) -> Self {
        DatumSection {
            lat_deg: Some(lla[0]),
            lon_deg: Some(lla[1]),
            alt_m: Some(lla[2]),
        }
    }
}

section! {
    /// When inputs count: sensor clock, roll-back window, time-outs, prediction steps.
    pub struct TimingSection = "estimator.timing" {
        /// Place the VN-300's messages at their sensor instants (TimeStartup mapped to the host clock) instead of their receipt.
        sensor_clock: bool = true, "", Range::Any, legacy "sensor_clock";
        /// Late inputs within this window of the newest are merged by rolling back; older ones are refused.
        history_s: f64 = 0.5, "s", Range::Above(0.0, 10.0), legacy "history_s";
        /// An input counts as timed out after this silence.
        input_timeout_s: f64 = 0.5, "s", Range::Above(0.0, 60.0), legacy "input_timeout_s";
        /// Longest single prediction step (longer gaps are clamped and counted).
        max_dt_s: f64 = 1.0, "s", Range::Within(1e-3, 10.0), legacy "max_dt_s";
        /// Inputs further ahead of the filter are refused as stamp faults, unless the whole stream stays ahead for 0.5 s.
        max_lead_s: f64 = 2.0, "s", Range::Above(0.0, 3600.0), legacy "max_lead_s";
    }
}

section! {
    /// How late each report arrives behind the IMU (subtracted from its receipt).
    pub struct LatencySection = "estimator.latency" {
        /// The steering report's lag behind the IMU.
        steering_s: f64 = 0.06, "s", Range::Within(0.0, 10.0), legacy "steering_latency_s";
        /// The wheel-speed report's lag behind the IMU.
        speed_s: f64 = 0.0, "s", Range::Within(0.0, 10.0), legacy "speed_latency_s";
        /// The GNSS fix's lag behind the IMU.
        gnss_s: f64 = 0.0, "s", Range::Within(0.0, 10.0), legacy "gnss_latency_s";
    }
}

section! {
    /// Which updates pass: the χ² gate and re-anchoring after a run of rejections.
    pub struct GatingSection = "estimator.gating" {
        /// χ² gate tail probability of every update.
        gate_p: f64 = 1e-3, "1", Range::Between(0.0, 0.5), legacy "gate_p";
        /// Re-anchor to the absolute source after rejecting it this long while moving.
        reanchor_after_s: f64 = 5.0, "s", Range::Above(0.0, 3600.0), legacy "reanchor_after_s";
    }
}

section! {
    /// The motion models' process noise and the covariance's bound.
    pub struct ProcessNoiseSection = "estimator.process_noise" {
        /// Longitudinal acceleration noise (planar filter).
        accel: f64 = 1.0, "m/s²/√Hz", Range::Within(1e-4, 1e3), legacy "q_accel";
        /// Yaw acceleration noise (planar filter).
        yaw_accel: f64 = 0.5, "rad/s²/√Hz", Range::Within(1e-5, 1e3), legacy "q_yaw_accel";
        /// Gyro bias random walk.
        gyro_bias: f64 = 5e-5, "rad/s/√s", Range::Within(1e-9, 0.1), legacy "q_gyro_bias";
        /// Position random walk (unmodelled motion).
        position: f64 = 0.1, "m/√s", Range::Within(1e-6, 1e3), legacy "q_position";
        /// Wheel-speed scale random walk.
        speed_scale: f64 = 1e-4, "1/√s", Range::Within(1e-9, 0.1), legacy "q_speed_scale";
        /// Road-wheel angle offset random walk.
        steer_offset: f64 = 1e-5, "rad/√s", Range::Within(1e-9, 0.1), legacy "q_steer_offset";
        /// Accelerometer bias random walk (3D filter).
        accel_bias: f64 = 1e-4, "m/s²/√s", Range::Within(1e-9, 1.0), legacy "q_accel_bias";
        /// Accelerometer white noise and unmodelled acceleration (3D filter).
        imu_accel: f64 = 0.05, "m/s²/√Hz", Range::Within(1e-5, 1e2), legacy "imu_accel_noise";
        /// Gyro white noise (3D filter).
        imu_gyro: f64 = 3e-4, "rad/s/√Hz", Range::Within(1e-7, 1.0), legacy "imu_gyro_noise";
        /// Largest variance of any state (in the state's unit squared).
        max_variance: f64 = 1e8, "", Range::Within(1.0, 1e12), legacy "max_variance";
    }
}

section! {
    /// The IMU: its noise per sample and its calibration (`trolley calibrate imu`): f = A·(f_meas − b), ω = ω_meas − b_g.
    pub struct ImuSection = "estimator.imu" {
        /// Gyro white noise per sample (VN-300 density × √rate, ×5 for vibration).
        gyro_sigma: f64 = 2e-3, "rad/s", Range::Within(1e-6, 1.0), legacy "gyro_sigma";
        /// Gyro bias b_g removed from every sample, body FLU (Earth's rotation excluded).
        gyro_bias_rad_s: [f64; 3] = [0.0; 3], "rad/s", Range::Within(-0.1, 0.1), legacy "imu_gyro_bias_rad_s";
        /// Accelerometer bias b, body FLU.
        accel_bias_mps2: [f64; 3] = [0.0; 3], "m/s²", Range::Within(-2.0, 2.0), legacy "imu_accel_bias_mps2";
        /// Accelerometer scale and misalignment A, rows x, y, z of the corrected force.
        accel_matrix: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "1", Range::NearIdentity((0.5, 1.5), (-0.5, 0.5)), legacy "imu_accel_matrix";
    }
}

section! {
    /// The vehicle model: wheel speed, the kinematic bicycle model, the non-holonomic constraint.
    pub struct VehicleModelSection = "estimator.vehicle_model" {
        /// Wheel-speed noise, plus `speed_sigma_scale` × |v|.
        speed_sigma: f64 = 0.05, "m/s", Range::Within(1e-4, 10.0), legacy "speed_sigma";
        /// Wheel-speed noise relative to the speed.
        speed_sigma_scale: f64 = 0.02, "1", Range::Within(0.0, 10.0), legacy "speed_sigma_scale";
        /// Bicycle-model yaw-rate noise.
        bicycle_yaw_rate_sigma: f64 = 0.02, "rad/s", Range::Within(1e-5, 10.0), legacy "bicycle_yaw_rate_sigma";
        /// Road-wheel angle noise (offset, map error).
        road_wheel_sigma: f64 = 0.01, "rad", Range::Within(1e-5, 1.0), legacy "road_wheel_sigma";
        /// The bicycle model constrains the yaw rate above this forward speed.
        bicycle_min_speed_mps: f64 = 0.3, "m/s", Range::Above(0.0, 10.0);
        /// Non-holonomic constraint σ: lateral and vertical body speed (3D filter).
        nhc_sigma: f64 = 0.1, "m/s", Range::Within(1e-4, 10.0), legacy "nhc_sigma";
    }
}

section! {
    /// Raw GNSS (mode `raw`, and `auto` without the INS).
    pub struct GnssSection = "estimator.gnss" {
        /// Floor of the GNSS position σ.
        pos_sigma_floor: f64 = 0.5, "m", Range::Within(1e-3, 100.0), legacy "gnss_pos_sigma_floor";
        /// Floor of the GNSS velocity σ.
        vel_sigma_floor: f64 = 0.05, "m/s", Range::Within(1e-4, 10.0), legacy "gnss_vel_sigma_floor";
        /// Minimum GNSS fix type (3 = 3D).
        min_fix: u8 = 3, "", Range::Within(0.0, 255.0), legacy "gnss_min_fix";
        /// 3D filter: fuse the GNSS vertical velocity (false for receivers that report only ground speed and course).
        velocity_up: bool = true, "", Range::Any, legacy "gnss_velocity_up";
        /// The GNSS course starts the heading above this ground speed.
        course_min_speed_mps: f64 = 1.5, "m/s", Range::Above(0.0, 50.0);
        /// No compass, no course: the heading from this much straight GNSS track.
        track_heading_m: f64 = 10.0, "m", Range::Above(0.0, 1000.0), legacy "track_heading_m";
        /// The GNSS track counts only above this wheel speed.
        track_min_speed_mps: f64 = 0.2, "m/s", Range::Above(0.0, 50.0);
    }
}

section! {
    /// The VN-300's mounting as slowly varying states while driving: its IMU's x and y, its yaw, its position point's offset (docs/estimator.md, "Online geometry").
    pub struct GeometrySection = "estimator.geometry" {
        /// Estimate the VN-300's lever arms and mounting yaw while driving, starting from `vehicle.mounts`.
        online: bool = false, "", Range::Any;
        /// σ of the configured lever arms (`vehicle.mounts.imu_m`, `ins_m`) when the estimator starts.
        arm_sigma_m: f64 = 0.5, "m", Range::Within(1e-4, 10.0);
        /// σ of the configured mounting yaw (`vehicle.mounts.ins_yaw_rad`) when the estimator starts.
        yaw_sigma_rad: f64 = 0.02, "rad", Range::Within(1e-5, 0.5);
        /// Random walk of the lever arms.
        arm_walk: f64 = 1e-4, "m/√s", Range::Within(0.0, 0.1);
        /// Random walk of the mounting yaw.
        yaw_walk: f64 = 1e-6, "rad/√s", Range::Within(0.0, 0.01);
    }
}

section! {
    /// The VN-300's INS solution (mode `ins`), with its slowly varying error as filter states.
    pub struct InsSection = "estimator.ins" {
        /// The INS position's white noise per axis, once its slowly varying error is modelled as states.
        white_sigma_m: f64 = 0.02, "m", Range::Within(1e-4, 100.0), legacy "ins_white_sigma_m";
        /// The INS position error's stationary σ per axis (a Gauss–Markov state of the filter).
        error_sigma_m: f64 = 0.25, "m", Range::Within(1e-3, 100.0), legacy "ins_error_sigma_m";
        /// The INS position error's correlation time.
        error_tau_s: f64 = 20.0, "s", Range::Within(0.1, 1e5), legacy "ins_error_tau_s";
        /// Inflation of the INS white position noise and of its yaw σ.
        inflation: f64 = 1.0, "1", Range::Within(0.01, 100.0), legacy "ins_inflation";
        /// Floor of the INS position σ the filter starts from.
        pos_sigma_floor: f64 = 0.3, "m", Range::Within(1e-3, 100.0), legacy "ins_pos_sigma_floor";
        /// Fuse the INS velocity with every INS position.
        velocity: bool = true, "", Range::Any, legacy "ins_velocity";
        /// Floor of the INS velocity σ.
        vel_sigma_floor: f64 = 0.05, "m/s", Range::Within(1e-4, 10.0), legacy "ins_vel_sigma_floor";
        /// Floor of the INS and compass yaw σ (0.3°).
        yaw_sigma_floor: f64 = 0.005235987755982988, "rad", Range::Within(1e-5, 1.0), legacy "yaw_sigma_floor";
        /// INS updates at most at this rate.
        rate_hz: f64 = 100.0, "Hz", Range::Within(0.1, 1000.0), legacy "ins_rate_hz";
    }
}

impl InsSection {
    /// The INS position error's model (`error_sigma_m`, `error_tau_s`).
    pub fn error(&self) -> GaussMarkov {
        GaussMarkov {
            sigma: self.error_sigma_m,
            tau_s: self.error_tau_s,
        }
    }
}

section! {
    /// Standstill: detection (wheel speed and IMU together, dwell, hysteresis) and the zero-motion updates.
    pub struct StationarySection = "estimator.stationary" {
        /// Stationary below this wheel speed.
        speed: f64 = 0.05, "m/s", Range::Above(0.0, 10.0), legacy "stationary_speed";
        /// … and this norm of the mean gyro vector over 0.5 s.
        gyro: f64 = 0.01, "rad/s", Range::Above(0.0, 1.0), legacy "stationary_gyro";
        /// … and this std of the accelerometer norm.
        accel_std: f64 = 0.1, "m/s²", Range::Above(0.0, 10.0), legacy "stationary_accel_std";
        /// … for this long.
        dwell_s: f64 = 0.5, "s", Range::Within(0.0, 10.0), legacy "stationary_dwell_s";
        /// Leave standstill above this wheel speed.
        moving_speed: f64 = 0.1, "m/s", Range::Above(0.0, 10.0), legacy "moving_speed";
        /// Zero-velocity update σ.
        zupt_sigma: f64 = 0.01, "m/s", Range::Within(1e-5, 10.0), legacy "zupt_sigma";
        /// Zero-angular-rate update σ.
        zaru_sigma: f64 = 1e-3, "rad/s", Range::Within(1e-6, 1.0), legacy "zaru_sigma";
    }
}

/// `vehicle.steering_map`: how the hand-wheel angle maps to the road-wheel angle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SteeringMapKind {
    /// A constant ratio: δ = (sw − offset) / steering_ratio.
    #[default]
    Ratio,
    /// The GEM form: sw° − offset = a1·δ° + a2·δ°·|δ°|.
    Quadratic,
}

impl SteeringMapKind {
    /// The name as the file spells it.
    pub fn name(self) -> &'static str {
        match self {
            SteeringMapKind::Ratio => "ratio",
            SteeringMapKind::Quadratic => "quadratic",
        }
    }
}

impl KeyValue for SteeringMapKind {
    fn value(&self) -> Value<'_> {
        Value::Name(self.name())
    }
}

impl ReadValue for SteeringMapKind {
    fn read<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        SteeringMapKind::deserialize(d)
    }
}

section! {
    /// Where the sensors sit on the vehicle: body FLU (x forward, y left, z up) from the reference point, the middle of the rear axle.
    pub struct Mounts = "vehicle.mounts" {
        /// GNSS antenna A (the primary; the 3D filter uses its height).
        gnss_m: [f64; 3] = [1.0, 0.5, 0.0], "m", MOUNT;
        /// The VN-300's INS solution point (the 3D filter uses its height).
        ins_m: [f64; 3] = [1.0, 0.0, 0.0], "m", MOUNT;
        /// The IMU: the 3D filter removes the centripetal acceleration of this offset.
        imu_m: [f64; 3] = [0.0, 0.0, 0.0], "m", MOUNT, legacy "imu_lever_arm_m";
        /// The point whose pose is published (x, y).
        output_m: [f64; 2] = [0.0, 0.0], "m", MOUNT, legacy "output_point_m";
        /// The VN-300 yawed against the vehicle axis by a small angle (its yaw is the vehicle's plus this; its IMU's x and y turn with it; a unit mounted turned by more is set in the VN-300's reference-frame rotation); measure it with `trolley calibrate vehicle`.
        ins_yaw_rad: f64 = 0.0, "rad", Range::Within(-0.5, 0.5);
    }
}

impl Mounts {
    /// Reads the flat `[estimator]` lever-arm keys of before `[vehicle.mounts]`, which split a
    /// mount into (x, y) and its height: the key that replaces the one read, `None` when `name`
    /// is none of them.
    pub(crate) fn read_flat<'de, A: serde::de::MapAccess<'de>>(
        &mut self,
        name: &str,
        map: &mut A,
    ) -> Result<Option<String>, A::Error> {
        use super::keys::Exact;
        let (mount, which) = match name {
            "gnss_lever_arm_m" => (&mut self.gnss_m, "gnss_m"),
            "ins_lever_arm_m" => (&mut self.ins_m, "ins_m"),
            "gnss_lever_arm_up_m" | "ins_lever_arm_up_m" => {
                let up: f64 = map.next_value_seed(Exact::default())?;
                let (m, which) = if name.starts_with("gnss") {
                    (&mut self.gnss_m, "gnss_m")
                } else {
                    (&mut self.ins_m, "ins_m")
                };
                m[2] = up;
                return Ok(Some(format!("vehicle.mounts.{which}[2]")));
            }
            _ => {
                return Ok(self
                    .read_legacy(name, map)?
                    .then(|| Mounts::new_key_of(name)));
            }
        };
        let [x, y]: [f64; 2] = map.next_value_seed(Exact::default())?;
        mount[0] = x;
        mount[1] = y;
        Ok(Some(format!("vehicle.mounts.{which}[0..2]")))
    }
}

section! {
    /// The vehicle: its steering map and wheels (trolley-pacmod turns the reports into a road-wheel angle and a speed with them) and its wheelbase.
    pub struct VehicleSection = "vehicle" {
        /// `ratio` (a constant steering ratio) or `quadratic` (sw° − offset = a1·δ° + a2·δ°·|δ°|).
        steering_map: SteeringMapKind = SteeringMapKind::Ratio, "", Range::Any;
        /// Hand-wheel / road-wheel angle, for `ratio`.
        steering_ratio: f64 = 21.5, "1", Range::Within(1.0, 100.0);
        /// Hand-wheel angle that drives straight.
        steering_offset_rad: f64 = 0.0, "rad", Range::Within(-1.0, 1.0);
        /// `quadratic`: the linear coefficient.
        steering_a1: f64 = 21.775, "1", Range::Within(1.0, 100.0);
        /// `quadratic`: the quadratic coefficient.
        steering_a2: f64 = -0.1084, "1/°", Range::Within(-1.0, 1.0);
        /// Largest road-wheel angle.
        max_road_wheel_deg: f64 = 35.0, "°", Range::Within(1.0, 90.0);
        /// Wheel radius, for wheel speeds in m/s.
        wheel_radius_m: f64 = 0.2794, "m", Range::Within(0.05, 2.0);
        /// Wheelbase: the rear axle (the reference point) to the front axle.
        wheelbase_m: f64 = 3.404, "m", Range::Within(0.1, 20.0), legacy "wheelbase_m";
        /// The speed the PacMOD reports over the true speed (the estimator's wheel-scale state starts here; `trolley calibrate vehicle` measures it).
        speed_scale: f64 = 1.0, "1", Range::Within(0.5, 2.0);
    }
    tables {
        /// `[vehicle.mounts]`.
        mounts: Mounts,
    }
}

impl VehicleSection {
    /// Takes from `flat` the key that a flat `[estimator]` key of before `[vehicle]` set
    /// (`renamed_to`, as [`super::Renamed::new`] names it): a file's `[vehicle]` table is read
    /// apart from its `[estimator]` table, and the flat key wins.
    pub fn take_flat(&mut self, flat: &VehicleSection, renamed_to: &str) {
        let (m, f) = (&mut self.mounts, &flat.mounts);
        match renamed_to {
            "vehicle.wheelbase_m" => self.wheelbase_m = flat.wheelbase_m,
            "vehicle.mounts.gnss_m[0..2]" => m.gnss_m[..2].copy_from_slice(&f.gnss_m[..2]),
            "vehicle.mounts.gnss_m[2]" => m.gnss_m[2] = f.gnss_m[2],
            "vehicle.mounts.ins_m[0..2]" => m.ins_m[..2].copy_from_slice(&f.ins_m[..2]),
            "vehicle.mounts.ins_m[2]" => m.ins_m[2] = f.ins_m[2],
            "vehicle.mounts.imu_m" => m.imu_m = f.imu_m,
            "vehicle.mounts.output_m" => m.output_m = f.output_m,
            _ => {}
        }
    }
}
