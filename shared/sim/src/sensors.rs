//! Sensor models with the spec's noise figures (`estimator.md` §8): IMU, two GNSS receivers,
//! the VN-300 INS, PacMOD reports. They produce trolley messages (ENU/FLU, as the drivers
//! publish them); [`crate::wire`] turns them into the sensors' own wire formats.

use crate::rng::Rng;
use crate::world::{Truth, WorldConfig};
use std::collections::VecDeque;
use trolley_geo::{Datum, EARTH_RATE};
use trolley_msgs::{GnssFix, Header, ImuSample, InsSolution, gnss_valid, imu_valid, ins_valid};

/// Noise and rates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorConfig {
    /// Gyro white noise per sample, rad/s.
    pub gyro_sigma: f64,
    /// Turn-on gyro bias (x, y, z body FLU), rad/s: ω_meas = ω_true + bias (+ Earth rate).
    pub gyro_bias: [f64; 3],
    /// Gyro z bias random walk, rad/s/√s.
    pub gyro_bias_walk: f64,
    /// Accelerometer white noise, m/s².
    pub accel_sigma: f64,
    /// Vibration: extra accelerometer noise per m/s of speed, m/s².
    pub vibration: f64,
    /// Accelerometer scale/misalignment matrix M (body FLU): f_meas = M·f_true + accel_bias.
    pub accel_matrix: [[f64; 3]; 3],
    /// Accelerometer bias (body FLU), m/s².
    pub accel_bias: [f64; 3],
    /// Add the Earth's rotation (7.29e-5 rad/s) to the gyro, as a real gyro senses it.
    pub earth_rate: bool,
    /// INS velocity white noise, m/s.
    pub ins_velocity_sigma: f64,
    /// GNSS white position noise, m.
    pub gnss_sigma: f64,
    /// GNSS slow wander (Gauss–Markov σ, m; τ 60 s).
    pub gnss_wander: f64,
    /// Probability of a multipath jump per fix.
    pub gnss_jump_prob: f64,
    /// Size of a multipath jump, m.
    pub gnss_jump_m: f64,
    /// INS wander (Gauss–Markov σ, m; τ 30 s).
    pub ins_wander: f64,
    /// INS white position noise, m.
    pub ins_noise: f64,
    /// INS drift without GNSS, m/s (direction random per outage).
    pub ins_outage_drift: f64,
    /// INS jump per second at rest (random walk step σ, m/√s).
    pub ins_rest_walk: f64,
    /// INS yaw noise, rad.
    pub ins_yaw_sigma: f64,
    /// Steering report lag, s.
    pub steering_lag_s: f64,
    /// Steering-wheel zero offset, rad.
    pub steering_offset: f64,
    /// Wheel-speed scale error (fraction).
    pub speed_scale: f64,
    /// GNSS antenna A in the body frame (x fwd, y left) from the rear axle, m.
    pub antenna_a: [f64; 2],
    /// GNSS antenna B, m.
    pub antenna_b: [f64; 2],
    /// VN-300 position in the body frame, m.
    pub ins_point: [f64; 2],
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig {
            gyro_sigma: 0.0035f64.to_radians() * 10.0 * 5.0,
            gyro_bias: [
                -0.02f64.to_radians(),
                0.03f64.to_radians(),
                0.05f64.to_radians(),
            ],
            gyro_bias_walk: 2e-5,
            accel_sigma: 0.01,
            vibration: 0.03,
            // 1 % scale and a 1° yaw misalignment of the mount in the plane; the z axis tilted
            // by 0.3° towards x.
            accel_matrix: Self::mount(0.01, 1f64.to_radians(), 0.3f64.to_radians()),
            accel_bias: [0.04, -0.03, 0.05],
            earth_rate: true,
            ins_velocity_sigma: 0.03,
            gnss_sigma: 0.3,
            gnss_wander: 0.8,
            gnss_jump_prob: 0.004,
            gnss_jump_m: 6.0,
            ins_wander: 0.3,
            ins_noise: 0.2,
            ins_outage_drift: 0.4,
            ins_rest_walk: 0.15,
            ins_yaw_sigma: 0.3f64.to_radians(),
            steering_lag_s: 0.06,
            steering_offset: 0.01,
            speed_scale: 0.02,
            antenna_a: [1.0, 0.5],
            antenna_b: [1.0, -0.5],
            ins_point: [1.0, 0.0],
        }
    }
}

impl SensorConfig {
    /// A mount: scale error `scale` (fraction) on x and y, yaw misalignment `yaw` rad, z axis
    /// tilted by `tilt` rad towards x (small angles).
    pub fn mount(scale: f64, yaw: f64, tilt: f64) -> [[f64; 3]; 3] {
        let k = 1.0 + scale;
        let (s, c) = yaw.sin_cos();
        [
            [k * c, -k * s, tilt],
            [k * s, k * c, 0.0],
            [-tilt, 0.0, 1.0],
        ]
    }

    /// The sensor errors that the baseline design's correction table removes
    /// (`estimator.md` §2.1: f_true = A·f_meas + c): M = A⁻¹, bias = −A⁻¹·c.
    pub fn design_imu_errors() -> ([[f64; 3]; 3], [f64; 3]) {
        let a = nalgebra::Matrix3::new(
            0.9107, 0.084, -0.0053, -0.0356, 0.900, -0.0016, 0.0265, -0.0435, 0.9818,
        );
        let c = nalgebra::Vector3::new(0.056, 0.1009, -0.200);
        let m = a.try_inverse().expect("the design matrix is regular");
        let b = -(m * c);
        let rows = |r: usize| [m[(r, 0)], m[(r, 1)], m[(r, 2)]];
        ([rows(0), rows(1), rows(2)], [b[0], b[1], b[2]])
    }
}

/// What the PacMOD reports say at one instant (before encoding).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PacmodSample {
    /// Steering-wheel angle (MANUAL_INPUT), rad.
    pub steering_wheel: f64,
    /// Vehicle speed, m/s (signed).
    pub speed: f64,
    /// Gear (0 park, 1 reverse, 2 neutral, 3 forward).
    pub gear: u8,
}

impl PacmodSample {
    /// The `VehicleState` the PacMOD driver would publish for these reports with a constant
    /// steering ratio `ratio` (header times left for the caller to stamp).
    pub fn vehicle_state(&self, ratio: f64) -> trolley_msgs::VehicleState {
        use trolley_msgs::{vehicle_flags, vehicle_signal};
        let mut v = trolley_msgs::VehicleState {
            steering_wheel_manual_rad: self.steering_wheel,
            road_wheel_angle_rad: self.steering_wheel / ratio,
            speed_mps: self.speed,
            flags: vehicle_flags::SPEED_VALID,
            gear: self.gear,
            protocol: 3,
            ..trolley_msgs::VehicleState::default()
        };
        v.header.valid = (1 << vehicle_signal::STEERING) | (1 << vehicle_signal::SPEED);
        v
    }
}

/// One sensor output at time `t` (s since the start).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// IMU sample (FLU).
    Imu(ImuSample),
    /// INS solution (ENU).
    Ins(InsSolution),
    /// GNSS fix of receiver 1 or 2.
    Gnss(GnssFix),
    /// PacMOD reports.
    Pacmod(PacmodSample),
}

/// The sensor suite.
#[derive(Debug, Clone)]
pub struct Sensors {
    /// Noise configuration.
    pub cfg: SensorConfig,
    world: WorldConfig,
    datum: Datum,
    rng: Rng,
    tick: u64,
    bias: [f64; 3],
    gnss_wander: [[f64; 2]; 2],
    ins_wander: [f64; 2],
    ins_rest_offset: [f64; 2],
    ins_outage_offset: [f64; 2],
    outage_dir: Option<f64>,
    jump: Option<(u64, [f64; 2])>,
    /// Ticks since the last GNSS outage ended (the receiver re-acquires with a degraded fix).
    since_outage: u64,
    steering_history: VecDeque<(f64, f64)>,
}

/// Sensor tick: 100 Hz.
pub const TICK_S: f64 = 0.01;

impl Sensors {
    /// Sensors with `cfg` on a cart of geometry `world`, seeded.
    pub fn new(cfg: SensorConfig, world: WorldConfig, seed: u64) -> Self {
        Sensors {
            cfg,
            world,
            datum: Datum::new(world.datum[0], world.datum[1], world.datum[2]),
            rng: Rng::new(seed),
            tick: 0,
            bias: cfg.gyro_bias,
            gnss_wander: [[0.0; 2]; 2],
            ins_wander: [0.0; 2],
            ins_rest_offset: [0.0; 2],
            ins_outage_offset: [0.0; 2],
            outage_dir: None,
            jump: None,
            since_outage: u64::MAX / 2,
            steering_history: VecDeque::new(),
        }
    }

    /// The datum of the world frame.
    pub fn datum(&self) -> Datum {
        self.datum
    }

    /// The Earth's rotation in body FLU on level ground with heading `yaw` (ENU):
    /// Ω·[0, cos φ, sin φ] in ENU, rotated into the body.
    fn earth_rate_body(&self, yaw: f64) -> [f64; 3] {
        let lat = self.world.datum[0].to_radians();
        let (n, u) = (EARTH_RATE * lat.cos(), EARTH_RATE * lat.sin());
        let (s, c) = yaw.sin_cos();
        // Body x = (cos ψ, sin ψ) in ENU, body y = (−sin ψ, cos ψ).
        [n * s, n * c, u]
    }

    fn point(t: &Truth, arm: [f64; 2]) -> [f64; 2] {
        let (s, c) = t.yaw.sin_cos();
        [
            t.east + c * arm[0] - s * arm[1],
            t.north + s * arm[0] + c * arm[1],
        ]
    }

    fn header(t: &Truth) -> Header {
        Header {
            sensor_time_ns: (t.t * 1e9) as u64 + 1_000_000_000,
            ..Header::default()
        }
    }

    /// Outputs for the truth at one 100 Hz tick (call once per [`TICK_S`]).
    pub fn step(&mut self, t: &Truth) -> Vec<Event> {
        let c = self.cfg;
        let mut out = Vec::with_capacity(4);
        let n = self.tick;
        self.tick += 1;
        self.bias[2] += c.gyro_bias_walk * TICK_S.sqrt() * self.rng.normal();
        // IMU, 100 Hz. Specific force in FLU: forward accel, centripetal, gravity.
        let vib = c.accel_sigma + c.vibration * t.speed.abs();
        let f = [t.accel, t.speed * t.yaw_rate, 9.80665];
        let m = &c.accel_matrix;
        let mut accel = [0.0; 3];
        for (i, a) in accel.iter_mut().enumerate() {
            *a = m[i][0] * f[0]
                + m[i][1] * f[1]
                + m[i][2] * f[2]
                + c.accel_bias[i]
                + vib * self.rng.normal();
        }
        let earth = if c.earth_rate {
            self.earth_rate_body(t.yaw)
        } else {
            [0.0; 3]
        };
        let rate = [0.0, 0.0, t.yaw_rate];
        let mut gyro = [0.0; 3];
        for (i, g) in gyro.iter_mut().enumerate() {
            *g = rate[i] + earth[i] + self.bias[i] + c.gyro_sigma * self.rng.normal();
        }
        let mut imu = ImuSample {
            accel,
            gyro,
            temperature_c: 32.0,
            ..ImuSample::default()
        };
        imu.header = Self::header(t);
        imu.header.valid = imu_valid::ACCEL | imu_valid::GYRO | imu_valid::TEMPERATURE;
        out.push(Event::Imu(imu));

        // Steering history for the report lag.
        self.steering_history.push_back((t.t, t.steering_wheel));
        while self.steering_history.len() > 2
            && self.steering_history[1].0 <= t.t - c.steering_lag_s
        {
            self.steering_history.pop_front();
        }
        // PacMOD, every 3 ticks (33.3 Hz ≈ the 30 Hz reports).
        if n.is_multiple_of(3) {
            let lagged = self
                .steering_history
                .front()
                .map_or(t.steering_wheel, |(_, sw)| *sw);
            let gear = if t.speed < -0.05 {
                1
            } else if t.speed.abs() < 0.01 && t.t < 1.0 {
                0
            } else {
                3
            };
            out.push(Event::Pacmod(PacmodSample {
                steering_wheel: lagged + c.steering_offset,
                speed: t.speed * (1.0 + c.speed_scale),
                gear,
            }));
        }
        // INS, 50 Hz.
        let moving = t.speed.abs() > 0.05;
        let a = (-TICK_S / 30.0f64).exp();
        for w in &mut self.ins_wander {
            *w = a * *w + c.ins_wander * (1.0 - a * a).sqrt() * self.rng.normal();
        }
        if !moving {
            // The VN-300 INS jumps when the cart stands still.
            for o in &mut self.ins_rest_offset {
                *o += c.ins_rest_walk * TICK_S.sqrt() * self.rng.normal();
            }
        } else {
            for o in &mut self.ins_rest_offset {
                *o *= 0.995;
            }
        }
        // Without GNSS the INS drifts; afterwards it pulls back to the fixes (τ 5 s).
        if t.gnss_outage {
            let dir = *self
                .outage_dir
                .get_or_insert_with(|| self.rng.uniform() * std::f64::consts::TAU);
            self.ins_outage_offset[0] += c.ins_outage_drift * TICK_S * dir.cos();
            self.ins_outage_offset[1] += c.ins_outage_drift * TICK_S * dir.sin();
        } else {
            self.outage_dir = None;
            for o in &mut self.ins_outage_offset {
                *o *= (-TICK_S / 5.0f64).exp();
            }
        }
        if n.is_multiple_of(2) {
            let p = Self::point(t, c.ins_point);
            let e = p[0]
                + self.ins_wander[0]
                + self.ins_rest_offset[0]
                + self.ins_outage_offset[0]
                + c.ins_noise * self.rng.normal();
            let nn = p[1]
                + self.ins_wander[1]
                + self.ins_rest_offset[1]
                + self.ins_outage_offset[1]
                + c.ins_noise * self.rng.normal();
            let (lat, lon, alt) = self.datum.to_lla([e, nn, 0.0]);
            let yaw = trolley_geo::wrap(t.yaw + c.ins_yaw_sigma * self.rng.normal());
            let (s, cc) = t.yaw.sin_cos();
            let mode: u16 = if t.gnss_outage { 1 } else { 2 };
            let status = mode | (1 << 2) | (1 << 8) | (1 << 9);
            let mut ins = InsSolution {
                status_raw: status,
                mode: mode as u8,
                status_flags: trolley_msgs::ins_flags::GNSS_FIX
                    | trolley_msgs::ins_flags::GNSS_HEADING_INS
                    | trolley_msgs::ins_flags::GNSS_COMPASS,
                ypr: [yaw, 0.0, 0.0],
                orientation: [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()],
                attitude_std_rpy: [0.002, 0.002, c.ins_yaw_sigma],
                lat_deg: lat,
                lon_deg: lon,
                alt_m: alt,
                velocity_enu: [
                    t.speed * cc + c.ins_velocity_sigma * self.rng.normal(),
                    t.speed * s + c.ins_velocity_sigma * self.rng.normal(),
                    c.ins_velocity_sigma * self.rng.normal(),
                ],
                velocity_body: [t.speed, 0.0, 0.0],
                position_std: 0.5,
                velocity_std: 0.05,
                ..InsSolution::default()
            };
            ins.header = Self::header(t);
            ins.header.valid = ins_valid::STATUS
                | ins_valid::ATTITUDE
                | ins_valid::POSITION
                | ins_valid::VELOCITY
                | ins_valid::VELOCITY_BODY
                | ins_valid::POSITION_STD
                | ins_valid::VELOCITY_STD
                | ins_valid::ATTITUDE_STD;
            out.push(Event::Ins(ins));
        }
        // GNSS, 5 Hz, both receivers; for 3 s after an outage only a degraded 2D fix with
        // few satellites and a large σ (re-acquisition).
        self.since_outage = if t.gnss_outage {
            0
        } else {
            self.since_outage.saturating_add(1)
        };
        let degraded = self.since_outage < 300;
        if n.is_multiple_of(20) && !t.gnss_outage {
            let a = (-0.2f64 / 60.0).exp();
            if self.jump.is_some_and(|(until, _)| n >= until) {
                self.jump = None;
            }
            if self.jump.is_none() && self.rng.uniform() < c.gnss_jump_prob {
                let ang = self.rng.uniform() * std::f64::consts::TAU;
                self.jump = Some((
                    n + 20 * (1 + (self.rng.uniform() * 5.0) as u64),
                    [c.gnss_jump_m * ang.cos(), c.gnss_jump_m * ang.sin()],
                ));
            }
            for (i, arm) in [c.antenna_a, c.antenna_b].into_iter().enumerate() {
                for w in &mut self.gnss_wander[i] {
                    *w = a * *w + c.gnss_wander * (1.0 - a * a).sqrt() * self.rng.normal();
                }
                let p = Self::point(t, arm);
                let j = if i == 0 {
                    self.jump.map_or([0.0; 2], |(_, j)| j)
                } else {
                    [0.0; 2]
                };
                let sigma = if degraded {
                    3.0 * c.gnss_sigma
                } else {
                    c.gnss_sigma
                };
                let e = p[0] + self.gnss_wander[i][0] + j[0] + sigma * self.rng.normal();
                let nn = p[1] + self.gnss_wander[i][1] + j[1] + sigma * self.rng.normal();
                let (lat, lon, alt) = self.datum.to_lla([e, nn, 0.0]);
                let (s, cc) = t.yaw.sin_cos();
                let mut fix = GnssFix {
                    tow_ns: (t.t * 1e9) as u64,
                    week: 2345,
                    fix_type: if degraded { 2 } else { 3 },
                    num_sats: if degraded { 5 } else { 12 },
                    time_status: 7,
                    leap_seconds: 18,
                    lat_deg: lat,
                    lon_deg: lon,
                    alt_m: alt,
                    velocity_enu: [
                        t.speed * cc + 0.05 * self.rng.normal(),
                        t.speed * s + 0.05 * self.rng.normal(),
                        0.0,
                    ],
                    position_std_enu: if degraded {
                        [4.0, 4.0, 9.0]
                    } else {
                        [1.2, 1.2, 2.5]
                    },
                    velocity_std: 0.1,
                    dop: [1.8, 1.5, 0.9, 1.2, 0.9, 0.7, 0.6],
                    ..GnssFix::default()
                };
                fix.header = Self::header(t);
                fix.header.source = i as u32 + 1;
                fix.header.valid = gnss_valid::FIX
                    | gnss_valid::POSITION
                    | gnss_valid::VELOCITY
                    | gnss_valid::POSITION_STD
                    | gnss_valid::VELOCITY_STD
                    | gnss_valid::DOP
                    | gnss_valid::TIME;
                out.push(Event::Gnss(fix));
            }
        }
        out
    }
}
