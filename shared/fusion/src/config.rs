//! Estimator configuration: every parameter with its unit; defaults from `estimator.md` §8/§11.

use serde::{Deserialize, Serialize};

/// `mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeSetting {
    /// The best mode the live inputs support, switching at run time.
    Auto,
    /// VN-300 INS + vehicle model.
    Ins,
    /// Raw GNSS (+ compass heading) + IMU + vehicle model.
    Raw,
    /// Vehicle model + IMU only.
    DeadReckoning,
}

impl ModeSetting {
    /// The mode of its configuration name (`auto`, `ins`, `raw`, `dead_reckoning`); the error
    /// lists the names.
    pub fn parse(name: &str) -> Result<Self, String> {
        // Through serde, so that the names are the configuration file's (`rename_all`).
        use serde::de::value::{Error, StrDeserializer};
        ModeSetting::deserialize(StrDeserializer::<Error>::new(name))
            .map_err(|_| format!("{name:?}: auto, ins, raw or dead_reckoning"))
    }

    /// The configuration name.
    pub fn name(self) -> &'static str {
        match self {
            ModeSetting::Auto => "auto",
            ModeSetting::Ins => "ins",
            ModeSetting::Raw => "raw",
            ModeSetting::DeadReckoning => "dead_reckoning",
        }
    }
}

/// `dimensions`: which filter runs (written `2` or `3` in the configuration file).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dimensions {
    /// 2: the planar filter (position, heading, speed, yaw rate).
    Planar,
    /// 3: the strapdown filter (position, velocity, attitude, IMU biases; the IMU as control
    /// input).
    Spatial,
}

impl Dimensions {
    /// The setting of its number (2 or 3).
    pub fn from_number(n: u8) -> Option<Self> {
        match n {
            2 => Some(Dimensions::Planar),
            3 => Some(Dimensions::Spatial),
            _ => None,
        }
    }

    /// 2 or 3.
    pub fn number(self) -> u8 {
        match self {
            Dimensions::Planar => 2,
            Dimensions::Spatial => 3,
        }
    }
}

impl std::fmt::Display for Dimensions {
    /// `2` or `3`, as in the configuration file.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.number())
    }
}

impl<'de> Deserialize<'de> for Dimensions {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let n = i64::deserialize(d)?;
        u8::try_from(n)
            .ok()
            .and_then(Dimensions::from_number)
            .ok_or_else(|| {
                serde::de::Error::custom(format!("{n}: must be 2 (planar) or 3 (strapdown)"))
            })
    }
}

/// An array of exactly `N` numbers (serde's arrays take the first `N` of a longer list).
fn exactly<'de, D: serde::Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    let n = v.len();
    v.try_into()
        .map_err(|_| serde::de::Error::invalid_length(n, &format!("exactly {N} numbers").as_str()))
}

/// A 3 × 3 matrix: exactly three rows of exactly three numbers.
fn matrix3<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[[f64; 3]; 3], D::Error> {
    let rows = Vec::<Vec<f64>>::deserialize(d)?;
    let n = rows.len();
    let rows: Vec<[f64; 3]> = rows
        .into_iter()
        .map(|r| {
            let k = r.len();
            r.try_into()
                .map_err(|_| serde::de::Error::invalid_length(k, &"rows of exactly 3 numbers"))
        })
        .collect::<Result<_, _>>()?;
    rows.try_into()
        .map_err(|_| serde::de::Error::invalid_length(n, &"exactly 3 rows"))
}

/// A configuration value that is out of range or inconsistent with another: the key
/// (`estimator.…`, or the flag that set it) and a one-line message naming it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InvalidSetting {
    /// The dotted key (or flag).
    pub key: String,
    /// What is wrong, naming the key.
    pub message: String,
}

impl InvalidSetting {
    /// `key` is wrong: `message` says how (and names it).
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        InvalidSetting {
            key: key.into(),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for InvalidSetting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for InvalidSetting {}

/// The whole configuration (`[estimator]` section of the process config).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FusionConfig {
    /// Mode.
    pub mode: ModeSetting,
    /// 2: the planar filter (position, heading, speed, yaw rate); 3: the strapdown filter
    /// (position, velocity, attitude, IMU biases; the IMU as control input).
    pub dimensions: Dimensions,
    /// Datum latitude, °; `None` = the first accepted fix.
    pub datum_lat_deg: Option<f64>,
    /// Datum longitude, °.
    pub datum_lon_deg: Option<f64>,
    /// Datum altitude, m (ellipsoid).
    pub datum_alt_m: Option<f64>,
    /// Wheelbase, m (rear axle = reference point).
    pub wheelbase_m: f64,
    /// GNSS antenna A position in the body frame (x forward, y left) from the rear axle, m.
    #[serde(deserialize_with = "exactly")]
    pub gnss_lever_arm_m: [f64; 2],
    /// VN-300 (INS solution point) position in the body frame from the rear axle, m.
    #[serde(deserialize_with = "exactly")]
    pub ins_lever_arm_m: [f64; 2],
    /// Output reference point in the body frame from the rear axle, m.
    #[serde(deserialize_with = "exactly")]
    pub output_point_m: [f64; 2],
    /// Height of GNSS antenna A above the reference point, m (3D filter).
    pub gnss_lever_arm_up_m: f64,
    /// Height of the VN-300 (INS solution point) above the reference point, m (3D filter).
    pub ins_lever_arm_up_m: f64,
    /// IMU position in the body frame (x forward, y left, z up) from the rear axle, m: the 3D
    /// filter removes the centripetal acceleration of that offset, ω × (ω × r).
    #[serde(deserialize_with = "exactly")]
    pub imu_lever_arm_m: [f64; 3],
    /// 3D filter: accelerometer white noise and unmodelled acceleration, m/s²/√Hz.
    pub imu_accel_noise: f64,
    /// 3D filter: gyro white noise, rad/s/√Hz.
    pub imu_gyro_noise: f64,
    /// 3D filter: accelerometer bias random walk, m/s²/√s.
    pub q_accel_bias: f64,
    /// 3D filter: fuse the GNSS vertical velocity (the VN-300 reports NED velocity); false for
    /// receivers that report only ground speed and course.
    pub gnss_velocity_up: bool,
    /// 3D filter: non-holonomic constraint σ (lateral and vertical body speed), m/s.
    pub nhc_sigma: f64,
    /// Longitudinal acceleration noise, m/s²/√Hz.
    pub q_accel: f64,
    /// Yaw acceleration noise, rad/s²/√Hz.
    pub q_yaw_accel: f64,
    /// Gyro bias random walk, rad/s/√s.
    pub q_gyro_bias: f64,
    /// Position random walk, m/√s.
    pub q_position: f64,
    /// Wheel-speed scale random walk, 1/√s.
    pub q_speed_scale: f64,
    /// Road-wheel angle offset random walk, rad/√s.
    pub q_steer_offset: f64,
    /// Gyro white noise per sample (1σ), rad/s (VN-300 density × √rate, ×5 for vibration).
    pub gyro_sigma: f64,
    /// Vehicle speed noise, m/s, plus `speed_sigma_scale` × |v|.
    pub speed_sigma: f64,
    /// Relative speed noise.
    pub speed_sigma_scale: f64,
    /// Bicycle-model yaw-rate noise, rad/s.
    pub bicycle_yaw_rate_sigma: f64,
    /// Road-wheel angle noise (offset, map error), rad.
    pub road_wheel_sigma: f64,
    /// Steering report latency relative to the IMU, s (subtracted from its timestamp).
    pub steering_latency_s: f64,
    /// Wheel-speed report latency behind the IMU, s (the speed part of a report is applied
    /// at receipt minus this, the steering part at receipt minus `steering_latency_s`).
    pub speed_latency_s: f64,
    /// GNSS latency, s.
    pub gnss_latency_s: f64,
    /// Floor of the GNSS position σ, m.
    pub gnss_pos_sigma_floor: f64,
    /// Floor of the GNSS velocity σ, m/s.
    pub gnss_vel_sigma_floor: f64,
    /// Minimum GNSS fix type (3 = 3D).
    pub gnss_min_fix: u8,
    /// Inflation of the INS's white position noise (`ins_white_sigma_m`) and of its yaw σ.
    pub ins_inflation: f64,
    /// Floor of the INS position σ the filter starts from, m.
    pub ins_pos_sigma_floor: f64,
    /// The INS position's white noise per axis, m: what is left once its slowly varying
    /// error (`ins_error_sigma_m`, `ins_error_tau_s`) is modelled as states of the filter.
    pub ins_white_sigma_m: f64,
    /// The INS position error's stationary σ per axis, m (a Gauss–Markov state of the filter).
    pub ins_error_sigma_m: f64,
    /// The INS position error's correlation time, s.
    pub ins_error_tau_s: f64,
    /// Fuse the INS velocity (ENU, at the VN-300) with every INS position.
    pub ins_velocity: bool,
    /// Place the VN-300's messages at their sensor instants (its TimeStartup on the host clock,
    /// through the lower envelope of receipt − sensor time) instead of at their receipt.
    pub sensor_clock: bool,
    /// Floor of the INS velocity σ, m/s.
    pub ins_vel_sigma_floor: f64,
    /// Floor of the INS / compass yaw σ, rad.
    pub yaw_sigma_floor: f64,
    /// INS updates at most at this rate, Hz.
    pub ins_rate_hz: f64,
    /// χ² gate probability (upper tail) for every update.
    pub gate_p: f64,
    /// Re-anchor to the absolute source after rejecting it for this long while moving, s.
    pub reanchor_after_s: f64,
    /// Stationary: speed below, m/s.
    pub stationary_speed: f64,
    /// Stationary: gyro norm below, rad/s.
    pub stationary_gyro: f64,
    /// Stationary: accelerometer-norm std below, m/s².
    pub stationary_accel_std: f64,
    /// Stationary: dwell time, s.
    pub stationary_dwell_s: f64,
    /// Leave stationary above this speed, m/s.
    pub moving_speed: f64,
    /// ZUPT σ, m/s.
    pub zupt_sigma: f64,
    /// ZARU σ, rad/s.
    pub zaru_sigma: f64,
    /// Inputs older than this (relative to the newest) are rejected; younger ones are merged by
    /// rolling back, s.
    pub history_s: f64,
    /// An input counts as timed out after this silence, s.
    pub input_timeout_s: f64,
    /// Longest single prediction step, s (longer gaps are clamped and counted).
    pub max_dt_s: f64,
    /// Without a compass or a GNSS course, the heading comes from the GNSS track once the fixes
    /// have moved this far in a straight line, m.
    pub track_heading_m: f64,
    /// An input more than this far ahead of the filter's time is refused as a stamp fault
    /// (counted `from_future`) unless the whole stream stays ahead for 0.5 s, s.
    pub max_lead_s: f64,
    /// Largest variance of any state.
    pub max_variance: f64,
    /// Gyro bias removed from every IMU sample (body FLU), rad/s: from `trolley calibrate imu`.
    #[serde(deserialize_with = "exactly")]
    pub imu_gyro_bias_rad_s: [f64; 3],
    /// Accelerometer bias b (body FLU), m/s²: f = A·(f_meas − b).
    #[serde(deserialize_with = "exactly")]
    pub imu_accel_bias_mps2: [f64; 3],
    /// Accelerometer scale/misalignment correction A (rows x, y, z of the corrected force).
    #[serde(deserialize_with = "matrix3")]
    pub imu_accel_matrix: [[f64; 3]; 3],
}

impl Default for FusionConfig {
    fn default() -> Self {
        FusionConfig {
            mode: ModeSetting::Auto,
            dimensions: Dimensions::Planar,
            datum_lat_deg: None,
            datum_lon_deg: None,
            datum_alt_m: None,
            wheelbase_m: 3.404,
            gnss_lever_arm_m: [1.0, 0.5],
            ins_lever_arm_m: [1.0, 0.0],
            output_point_m: [0.0, 0.0],
            gnss_lever_arm_up_m: 0.0,
            ins_lever_arm_up_m: 0.0,
            imu_lever_arm_m: [0.0; 3],
            imu_accel_noise: 0.05,
            imu_gyro_noise: 3e-4,
            q_accel_bias: 1e-4,
            nhc_sigma: 0.1,
            gnss_velocity_up: true,
            q_accel: 1.0,
            q_yaw_accel: 0.5,
            q_gyro_bias: 5e-5,
            q_position: 0.1,
            q_speed_scale: 1e-4,
            q_steer_offset: 1e-5,
            gyro_sigma: 2e-3,
            speed_sigma: 0.05,
            speed_sigma_scale: 0.02,
            bicycle_yaw_rate_sigma: 0.02,
            road_wheel_sigma: 0.01,
            steering_latency_s: 0.06,
            speed_latency_s: 0.0,
            gnss_latency_s: 0.0,
            gnss_pos_sigma_floor: 0.5,
            gnss_vel_sigma_floor: 0.05,
            gnss_min_fix: 3,
            ins_inflation: 1.0,
            ins_pos_sigma_floor: 0.3,
            ins_white_sigma_m: 0.02,
            ins_error_sigma_m: 0.25,
            ins_error_tau_s: 20.0,
            ins_velocity: true,
            sensor_clock: true,
            ins_vel_sigma_floor: 0.05,
            yaw_sigma_floor: 0.3f64.to_radians(),
            ins_rate_hz: 100.0,
            gate_p: 1e-3,
            reanchor_after_s: 5.0,
            stationary_speed: 0.05,
            stationary_gyro: 0.01,
            stationary_accel_std: 0.1,
            stationary_dwell_s: 0.5,
            moving_speed: 0.1,
            zupt_sigma: 0.01,
            zaru_sigma: 1e-3,
            history_s: 0.5,
            input_timeout_s: 0.5,
            max_dt_s: 1.0,
            max_lead_s: 2.0,
            track_heading_m: 10.0,
            max_variance: 1e8,
            imu_gyro_bias_rad_s: [0.0; 3],
            imu_accel_bias_mps2: [0.0; 3],
            imu_accel_matrix: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        }
    }
}

impl FusionConfig {
    /// The INS position error's model (`ins_error_sigma_m`, `ins_error_tau_s`).
    pub fn ins_error(&self) -> crate::ekf::GaussMarkov {
        crate::ekf::GaussMarkov {
            sigma: self.ins_error_sigma_m,
            tau_s: self.ins_error_tau_s,
        }
    }

    /// Checks values; the error names the key (prefixed with `estimator.`).
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let pos = [
            ("wheelbase_m", self.wheelbase_m),
            ("q_accel", self.q_accel),
            ("q_yaw_accel", self.q_yaw_accel),
            ("q_gyro_bias", self.q_gyro_bias),
            ("q_position", self.q_position),
            ("q_speed_scale", self.q_speed_scale),
            ("q_steer_offset", self.q_steer_offset),
            ("gyro_sigma", self.gyro_sigma),
            ("speed_sigma", self.speed_sigma),
            ("bicycle_yaw_rate_sigma", self.bicycle_yaw_rate_sigma),
            ("road_wheel_sigma", self.road_wheel_sigma),
            ("gnss_pos_sigma_floor", self.gnss_pos_sigma_floor),
            ("gnss_vel_sigma_floor", self.gnss_vel_sigma_floor),
            ("ins_inflation", self.ins_inflation),
            ("ins_pos_sigma_floor", self.ins_pos_sigma_floor),
            ("ins_white_sigma_m", self.ins_white_sigma_m),
            ("ins_error_sigma_m", self.ins_error_sigma_m),
            ("ins_error_tau_s", self.ins_error_tau_s),
            ("ins_vel_sigma_floor", self.ins_vel_sigma_floor),
            ("yaw_sigma_floor", self.yaw_sigma_floor),
            ("ins_rate_hz", self.ins_rate_hz),
            ("reanchor_after_s", self.reanchor_after_s),
            ("stationary_speed", self.stationary_speed),
            ("stationary_gyro", self.stationary_gyro),
            ("stationary_accel_std", self.stationary_accel_std),
            ("moving_speed", self.moving_speed),
            ("zupt_sigma", self.zupt_sigma),
            ("zaru_sigma", self.zaru_sigma),
            ("history_s", self.history_s),
            ("input_timeout_s", self.input_timeout_s),
            ("max_dt_s", self.max_dt_s),
            ("max_lead_s", self.max_lead_s),
            ("track_heading_m", self.track_heading_m),
            ("max_variance", self.max_variance),
            ("imu_accel_noise", self.imu_accel_noise),
            ("imu_gyro_noise", self.imu_gyro_noise),
            ("q_accel_bias", self.q_accel_bias),
            ("nhc_sigma", self.nhc_sigma),
        ];
        for (k, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(InvalidSetting::new(
                    format!("estimator.{k}"),
                    format!("estimator.{k} = {v}: must be a positive number"),
                ));
            }
        }
        for (k, v) in [
            ("speed_sigma_scale", self.speed_sigma_scale),
            ("steering_latency_s", self.steering_latency_s),
            ("speed_latency_s", self.speed_latency_s),
            ("gnss_latency_s", self.gnss_latency_s),
            ("stationary_dwell_s", self.stationary_dwell_s),
        ] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return Err(InvalidSetting::new(
                    format!("estimator.{k}"),
                    format!("estimator.{k} = {v}: must be within 0 … 10"),
                ));
            }
        }
        for (k, v) in self.imu_gyro_bias_rad_s.iter().enumerate() {
            if !(v.is_finite() && v.abs() <= 0.1) {
                return Err(InvalidSetting::new(
                    "estimator.imu_gyro_bias_rad_s",
                    format!(
                        "estimator.imu_gyro_bias_rad_s[{k}] = {v}: must be within −0.1 … 0.1 rad/s"
                    ),
                ));
            }
        }
        for (k, v) in self.imu_accel_bias_mps2.iter().enumerate() {
            if !(v.is_finite() && v.abs() <= 2.0) {
                return Err(InvalidSetting::new(
                    "estimator.imu_accel_bias_mps2",
                    format!("estimator.imu_accel_bias_mps2[{k}] = {v}: must be within −2 … 2 m/s²"),
                ));
            }
        }
        for (r, row) in self.imu_accel_matrix.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                let ok = if r == c {
                    (0.5..=1.5).contains(v)
                } else {
                    v.abs() <= 0.5
                };
                if !(v.is_finite() && ok) {
                    let range = if r == c {
                        "0.5 … 1.5"
                    } else {
                        "−0.5 … 0.5"
                    };
                    return Err(InvalidSetting::new(
                        "estimator.imu_accel_matrix",
                        format!(
                            "estimator.imu_accel_matrix[{r}][{c}] = {v}: must be within {range}"
                        ),
                    ));
                }
            }
        }
        for (k, v) in [
            ("gnss_lever_arm_m[0]", self.gnss_lever_arm_m[0]),
            ("gnss_lever_arm_m[1]", self.gnss_lever_arm_m[1]),
            ("ins_lever_arm_m[0]", self.ins_lever_arm_m[0]),
            ("ins_lever_arm_m[1]", self.ins_lever_arm_m[1]),
            ("output_point_m[0]", self.output_point_m[0]),
            ("output_point_m[1]", self.output_point_m[1]),
            ("gnss_lever_arm_up_m", self.gnss_lever_arm_up_m),
            ("ins_lever_arm_up_m", self.ins_lever_arm_up_m),
            ("imu_lever_arm_m[0]", self.imu_lever_arm_m[0]),
            ("imu_lever_arm_m[1]", self.imu_lever_arm_m[1]),
            ("imu_lever_arm_m[2]", self.imu_lever_arm_m[2]),
        ] {
            if !(v.is_finite() && v.abs() <= 10.0) {
                return Err(InvalidSetting::new(
                    format!("estimator.{k}"),
                    format!("estimator.{k} = {v}: must be within −10 … 10 m"),
                ));
            }
        }
        if !(self.gate_p > 0.0 && self.gate_p < 0.5) {
            return Err(InvalidSetting::new(
                "estimator.gate_p",
                format!(
                    "estimator.gate_p = {}: must be within (0, 0.5)",
                    self.gate_p
                ),
            ));
        }
        if self.moving_speed < self.stationary_speed {
            return Err(InvalidSetting::new(
                "estimator.moving_speed",
                "estimator.moving_speed must be ≥ estimator.stationary_speed (hysteresis)",
            ));
        }
        if let Some(h) = self.datum_alt_m
            && !(h.is_finite() && (-500.0..=9000.0).contains(&h))
        {
            return Err(InvalidSetting::new(
                "estimator.datum_alt_m",
                format!("estimator.datum_alt_m = {h}: must be within −500 … 9000 m (ellipsoid)"),
            ));
        }
        match (self.datum_lat_deg, self.datum_lon_deg) {
            (Some(la), Some(lo)) if !(la.abs() <= 90.0 && lo.abs() <= 180.0) => {
                // (NaN fails both comparisons and lands here too.)
                Err(InvalidSetting::new(
                    "estimator.datum_lat_deg",
                    format!("estimator.datum_lat_deg/datum_lon_deg = {la}, {lo}: out of range"),
                ))
            }
            (Some(_), None) | (None, Some(_)) => Err(InvalidSetting::new(
                "estimator.datum_lat_deg",
                "estimator.datum_lat_deg and estimator.datum_lon_deg go together",
            )),
            _ => Ok(()),
        }
    }
}

impl FusionConfig {
    /// The sensors' mounts as frames for a viewer: `(frame, [x, y, z])`, m FLU from the
    /// reference point — `gnss_a` (primary antenna), `ins` (the INS output point), `imu`.
    pub fn mounts(&self) -> [(&'static str, [f64; 3]); 3] {
        let (g, i) = (self.gnss_lever_arm_m, self.ins_lever_arm_m);
        [
            ("gnss_a", [g[0], g[1], self.gnss_lever_arm_up_m]),
            ("ins", [i[0], i[1], self.ins_lever_arm_up_m]),
            ("imu", self.imu_lever_arm_m),
        ]
    }

    /// Applies the `--mode` and `--dimensions` flags of `trolley-estimator` and `trolley
    /// replay`, then validates; errors name the flag that set a bad value.
    pub fn apply_flags(
        &mut self,
        mode: Option<&str>,
        dimensions: Option<u8>,
    ) -> Result<(), InvalidSetting> {
        if let Some(m) = mode {
            self.mode = ModeSetting::parse(m)
                .map_err(|e| InvalidSetting::new("--mode", format!("--mode {e}")))?;
        }
        if let Some(d) = dimensions {
            self.dimensions = Dimensions::from_number(d).ok_or_else(|| {
                InvalidSetting::new(
                    "--dimensions",
                    format!("--dimensions = {d}: must be 2 (planar) or 3 (strapdown)"),
                )
            })?;
        }
        self.validate()
    }

    /// The input's time of validity, ns: host receive time minus the configured latency of its
    /// sensor (the speed and steering parts of a vehicle report each their own).
    pub fn validity_time(&self, input: &trolley_msgs::Input) -> u64 {
        use trolley_msgs::{Input, vehicle_signal};
        let latency = match input {
            Input::Vehicle(m) if m.header.valid & (1 << vehicle_signal::SPEED) != 0 => {
                self.speed_latency_s
            }
            Input::Vehicle(_) => self.steering_latency_s,
            Input::Gnss(_) => self.gnss_latency_s,
            _ => 0.0,
        };
        input
            .header()
            .host_mono_ns
            .saturating_sub((latency * 1e9) as u64)
    }

    /// A vehicle report whose speed and steering have different latencies, as two inputs:
    /// the speed part (steering bit cleared) and the steering part (speed bit cleared), each
    /// applied at its own time of validity. Other inputs come back whole.
    pub fn split(
        &self,
        input: &trolley_msgs::Input,
    ) -> (trolley_msgs::Input, Option<trolley_msgs::Input>) {
        use trolley_msgs::{Input, vehicle_signal};
        let (speed, steering) = (1 << vehicle_signal::SPEED, 1 << vehicle_signal::STEERING);
        match input {
            Input::Vehicle(m)
                if m.header.valid & speed != 0
                    && m.header.valid & steering != 0
                    && self.speed_latency_s != self.steering_latency_s =>
            {
                let (mut a, mut b) = (*m, *m);
                a.header.valid &= !steering;
                b.header.valid &= !speed;
                (Input::Vehicle(a), Some(Input::Vehicle(b)))
            }
            _ => (*input, None),
        }
    }

    /// An IMU sample corrected with the configured calibration: (A·(f − b), ω − b_g), body FLU.
    pub fn correct_imu(&self, accel: [f64; 3], gyro: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let a = &self.imu_accel_matrix;
        let d: [f64; 3] = std::array::from_fn(|k| accel[k] - self.imu_accel_bias_mps2[k]);
        (
            std::array::from_fn(|r| a[r][0] * d[0] + a[r][1] * d[1] + a[r][2] * d[2]),
            std::array::from_fn(|k| gyro[k] - self.imu_gyro_bias_rad_s[k]),
        )
    }
}

/// Upper χ² quantile for `dof` degrees of freedom at tail probability `p`: the spec's table at
/// its probabilities, exact closed forms for 1 and 2 dof otherwise, Wilson–Hilferty above.
pub fn chi2_quantile(dof: usize, p: f64) -> f64 {
    let table: [(f64, [f64; 3]); 4] = [
        (1e-2, [6.63, 9.21, 11.34]),
        (1e-3, [10.83, 13.82, 16.27]),
        (1e-6, [23.93, 27.63, 30.66]),
        (1e-10, [41.82, 46.05, 49.54]),
    ];
    if (1..=3).contains(&dof)
        && let Some((_, q)) = table.iter().find(|(tp, _)| (tp - p).abs() < p * 1e-9)
    {
        return q[dof - 1];
    }
    // Exact survival functions for 1–3 dof, inverted by bisection; Wilson–Hilferty above.
    let survival = |x: f64| -> f64 {
        let r = (x / 2.0).sqrt();
        match dof {
            1 => erfc(r),
            2 => (-x / 2.0).exp(),
            _ => erfc(r) + (2.0 * x / std::f64::consts::PI).sqrt() * (-x / 2.0).exp(),
        }
    };
    if dof <= 3 {
        let (mut lo, mut hi) = (0.0f64, 500.0f64);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if survival(mid) > p {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        return 0.5 * (lo + hi);
    }
    let z = normal_upper_quantile(p);
    let k = dof as f64;
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

fn normal_upper_quantile(p: f64) -> f64 {
    // Solve Q(z) = p with Q(z) = ½ erfc(z/√2), by bisection (deterministic, 60 steps).
    let (mut lo, mut hi) = (0.0f64, 40.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if 0.5 * erfc(mid / std::f64::consts::SQRT_2) > p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Complementary error function (Numerical Recipes erfcc, |error| < 1.2e-7 relative).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.26551223
            + t * (1.00002368
                + t * (0.37409196
                    + t * (0.09678418
                        + t * (-0.18628806
                            + t * (0.27886807
                                + t * (-1.13520398
                                    + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277)))))))))
            .exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi2_table_and_approximation_agree() {
        assert_eq!(chi2_quantile(2, 1e-3), 13.82);
        for (dof, p, want) in [(1, 1e-3, 10.83), (2, 1e-2, 9.21), (3, 1e-6, 30.66)] {
            let approx = chi2_quantile(dof, p * 1.000001);
            assert!(
                (approx - want).abs() / want < 0.01,
                "{dof} {p}: {approx} vs {want}"
            );
        }
    }

    #[test]
    fn defaults_valid_bad_values_named() {
        FusionConfig::default().validate().unwrap();
        let c = FusionConfig {
            wheelbase_m: -1.0,
            ..Default::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .message
                .contains("estimator.wheelbase_m")
        );
        let c = FusionConfig {
            datum_lat_deg: Some(40.0),
            ..Default::default()
        };
        assert!(c.validate().is_err());
        let mut c = FusionConfig::default();
        c.imu_accel_matrix[1][1] = f64::NAN;
        let e = c.validate().unwrap_err();
        assert!(
            e.message.contains("estimator.imu_accel_matrix[1][1]"),
            "{e}"
        );
        assert_eq!(e.key, "estimator.imu_accel_matrix");
    }

    #[test]
    fn mode_names_parse_as_in_the_configuration() {
        assert_eq!(
            ModeSetting::parse("dead_reckoning"),
            Ok(ModeSetting::DeadReckoning)
        );
        assert_eq!(ModeSetting::parse("ins"), Ok(ModeSetting::Ins));
        let e = ModeSetting::parse("Raw").unwrap_err();
        assert!(e.contains("\"Raw\"") && e.contains("dead_reckoning"), "{e}");
    }

    #[test]
    fn imu_correction_is_a_times_f_minus_b() {
        let c = FusionConfig {
            imu_gyro_bias_rad_s: [0.1, 0.0, -0.01],
            imu_accel_bias_mps2: [0.5, 0.0, 0.0],
            imu_accel_matrix: [[1.0, 0.1, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]],
            ..Default::default()
        };
        let (f, w) = c.correct_imu([1.5, 1.0, 9.8], [0.1, 0.2, 0.0]);
        assert_eq!(f, [1.1, 2.0, 9.8]);
        assert_eq!(w, [0.0, 0.2, 0.01]);
        assert_eq!(
            FusionConfig::default().correct_imu([1.0, 2.0, 3.0], [4.0, 5.0, 6.0]),
            ([1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
        );
    }
}
