//! Sensor models with the noise figures of `docs/simulator.md`: IMU, two GNSS receivers,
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
    /// GNSS slow wander (Gauss–Markov σ per axis, m).
    pub gnss_wander: f64,
    /// Correlation time of the GNSS wander, s.
    pub gnss_wander_tau_s: f64,
    /// Probability of a multipath jump per fix.
    pub gnss_jump_prob: f64,
    /// Size of a multipath jump, m.
    pub gnss_jump_m: f64,
    /// INS wander: the stationary σ per axis of a Gauss–Markov error, m.
    pub ins_wander: f64,
    /// Correlation time of the INS wander, s.
    pub ins_wander_tau_s: f64,
    /// Order of the INS wander: 1 (first-order Gauss–Markov: rough) or 2 (two cascaded
    /// first-order stages of the same τ: a smooth error, as a real VN-300 shows).
    pub ins_wander_order: u8,
    /// Correlated INS heading error: the stationary σ of a first-order Gauss–Markov, rad.
    pub ins_yaw_wander: f64,
    /// Correlation time of the INS heading error, s.
    pub ins_yaw_tau_s: f64,
    /// INS jumps at rest: how many per second on average.
    pub ins_rest_jump_rate: f64,
    /// Size of an INS jump at rest (σ per axis), m.
    pub ins_rest_jump_m: f64,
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
    /// Serial transport delay of the VN-300's bytes: uniform in 0 … this, s (what a capture
    /// stamps on receipt; the messages' own times stay the sensor's).
    pub transport_jitter_s: f64,
    /// The PacMOD reports its speed unsigned (|v|, as the GEM's PacMOD 2 does while reversing).
    pub speed_unsigned: bool,
    /// Speed report lag, s.
    pub speed_lag_s: f64,
    /// Where the VN-300's IMU sits (body x fwd, y left, from the rear axle), m: its INS
    /// velocity is that point's (its position `ins_point`'s).
    pub imu_point: [f64; 2],
    /// The VN-300 mounted yawed by this against the vehicle axis, rad: its yaw is the
    /// vehicle's plus this.
    pub ins_yaw_mount: f64,
    /// The PacMOD sends its shift report (SHIFT_RPT: the gear).
    pub shift_report: bool,
}

/// Which sensor error statistics the simulator draws from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorProfile {
    /// A real VN-300 on a cart in open sky ([`SensorConfig::realistic`]).
    #[default]
    Realistic,
    /// Rough sensors, harder than a real VN-300 ([`SensorConfig::harsh`]).
    Harsh,
}

impl SensorProfile {
    /// Every profile.
    pub const ALL: [SensorProfile; 2] = [SensorProfile::Realistic, SensorProfile::Harsh];

    /// The name (`realistic`, `harsh`), as flags and files spell it.
    pub fn name(self) -> &'static str {
        match self {
            SensorProfile::Realistic => "realistic",
            SensorProfile::Harsh => "harsh",
        }
    }

    /// The profile called `name`.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// Its sensor errors.
    pub fn config(self) -> SensorConfig {
        match self {
            SensorProfile::Realistic => SensorConfig::realistic(),
            SensorProfile::Harsh => SensorConfig::harsh(),
        }
    }
}

impl std::fmt::Display for SensorProfile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl SensorConfig {
    /// Rough sensors, harder than a real VN-300 in every respect: an INS that wanders 0.3 m
    /// (first-order, τ 30 s) with 0.2 m of white noise and 0.3° of heading noise, walks
    /// 0.15 m/√s at rest; GNSS with 0.3 m white noise, 0.8 m of wander (τ 60 s) and 6 m
    /// multipath jumps. The filter must still beat both.
    pub fn harsh() -> Self {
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
            gnss_wander_tau_s: 60.0,
            gnss_jump_prob: 0.004,
            gnss_jump_m: 6.0,
            ins_wander: 0.3,
            ins_wander_tau_s: 30.0,
            ins_wander_order: 1,
            ins_yaw_wander: 0.0,
            ins_yaw_tau_s: 30.0,
            ins_rest_jump_rate: 0.0,
            ins_rest_jump_m: 0.0,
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
            transport_jitter_s: 0.0,
            speed_unsigned: false,
            speed_lag_s: 0.0,
            imu_point: [0.0, 0.0],
            ins_yaw_mount: 0.0,
            shift_report: true,
        }
    }

    /// A real VN-300 on a cart in open sky, as a recorded 18 s drive against RTK showed it
    /// (issue 14): an INS error that is smooth and slowly varying — 0.25 m RMS horizontally
    /// (second-order Gauss–Markov, τ 20 s), no visible white noise at 50 Hz (3 mm), a
    /// correlated heading error (0.1°, τ 30 s) — still at rest to a few cm, with an occasional
    /// 2 cm jump; GNSS fixes whose error is correlated from fix to fix (0.7 m, τ 30 s; 5 cm
    /// white) with rare 3 m multipath jumps; the serial port delivering within 3 ms. The IMU,
    /// vehicle and mount errors are the harsh profile's.
    pub fn realistic() -> Self {
        SensorConfig {
            ins_velocity_sigma: 0.03,
            gnss_sigma: 0.05,
            gnss_wander: 0.7,
            gnss_wander_tau_s: 30.0,
            gnss_jump_prob: 0.0005,
            gnss_jump_m: 3.0,
            ins_wander: 0.25 / std::f64::consts::SQRT_2,
            ins_wander_tau_s: 20.0,
            ins_wander_order: 2,
            ins_yaw_wander: 0.1f64.to_radians(),
            ins_yaw_tau_s: 30.0,
            ins_rest_jump_rate: 0.3,
            ins_rest_jump_m: 0.02,
            ins_noise: 0.003,
            ins_rest_walk: 0.003,
            ins_yaw_sigma: 0.02f64.to_radians(),
            transport_jitter_s: 0.003,
            ..Self::harsh()
        }
    }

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
    /// (`docs/calibration.md#imu-bias-and-misalignment`: f_true = A·f_meas + c): M = A⁻¹, bias = −A⁻¹·c.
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
    /// The shift report (the gear) is sent.
    pub shift_report: bool,
}

impl PacmodSample {
    /// The `VehicleState` the PacMOD driver would publish for these reports with a constant
    /// steering ratio `ratio` (header times left for the caller to stamp).
    pub fn vehicle_state(&self, ratio: f64) -> trolley_msgs::VehicleState {
        use trolley_msgs::{Signal, vehicle_flags};
        let mut v = trolley_msgs::VehicleState {
            steering_wheel_manual_rad: self.steering_wheel,
            road_wheel_angle_rad: self.steering_wheel / ratio,
            speed_mps: self.speed,
            flags: vehicle_flags::SPEED_VALID,
            gear: trolley_msgs::Gear::Unknown as u8,
            protocol: 3,
            ..trolley_msgs::VehicleState::default()
        };
        v.header.valid = Signal::set(&[Signal::Steering, Signal::Speed]);
        if self.shift_report {
            // As the driver does: the gear signs an unsigned speed.
            let gear = trolley_msgs::Gear::from_code(self.gear);
            let (speed, from_gear) = gear.sign_speed(self.speed);
            v.gear = gear as u8;
            v.speed_mps = speed;
            if from_gear {
                v.flags |= vehicle_flags::SPEED_SIGN_FROM_GEAR;
            }
            v.header.valid |= Signal::Shift.bit();
        }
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
    /// The second stage of a second-order INS wander (its output), m.
    ins_wander_smooth: [f64; 2],
    ins_yaw_wander: f64,
    ins_rest_offset: [f64; 2],
    ins_outage_offset: [f64; 2],
    outage_dir: Option<f64>,
    jump: Option<(u64, [f64; 2])>,
    /// Ticks since the last GNSS outage ended (the receiver re-acquires with a degraded fix).
    since_outage: u64,
    steering_history: VecDeque<(f64, f64)>,
    /// (t, speed) for the speed report's lag.
    speed_history: VecDeque<(f64, f64)>,
    /// The yaw rate of the tick before, rad/s (for the IMU lever arm's tangential term).
    last_yaw_rate: f64,
}

/// Sensor tick: 100 Hz.
pub const TICK_S: f64 = 0.01;

impl Sensors {
    /// Sensors with `cfg` on a cart of geometry `world`, seeded.
    pub fn new(cfg: SensorConfig, world: WorldConfig, seed: u64) -> Self {
        let mut s = Sensors {
            cfg,
            world,
            datum: Datum::new(world.datum[0], world.datum[1], world.datum[2]),
            rng: Rng::new(seed),
            tick: 0,
            bias: cfg.gyro_bias,
            gnss_wander: [[0.0; 2]; 2],
            ins_wander: [0.0; 2],
            ins_wander_smooth: [0.0; 2],
            ins_yaw_wander: 0.0,
            ins_rest_offset: [0.0; 2],
            ins_outage_offset: [0.0; 2],
            outage_dir: None,
            jump: None,
            since_outage: u64::MAX / 2,
            steering_history: VecDeque::new(),
            speed_history: VecDeque::new(),
            last_yaw_rate: 0.0,
        };
        if cfg.ins_wander_order == 2 {
            // A smooth wander starts from its stationary distribution (a first-order one, as
            // the harsh profile always did, starts from zero).
            let input = s.ins_wander_input_sigma();
            let a = s.ins_wander_pole();
            for k in 0..2 {
                s.ins_wander[k] = input * s.rng.normal();
                s.ins_wander_smooth[k] =
                    s.ins_wander[k] / (1.0 + a) + input * a / (1.0 + a) * s.rng.normal();
            }
        }
        s
    }

    /// The per-tick pole of the INS wander, exp(−Δt/τ).
    fn ins_wander_pole(&self) -> f64 {
        (-TICK_S / self.cfg.ins_wander_tau_s).exp()
    }

    /// The σ of the first stage of the INS wander, m: the output of a second-order wander has
    /// the variance σ₁²·(1 + a²)/(1 + a)², so σ₁ is scaled to make it
    /// [`SensorConfig::ins_wander`].
    fn ins_wander_input_sigma(&self) -> f64 {
        let a = self.ins_wander_pole();
        match self.cfg.ins_wander_order {
            2 => self.cfg.ins_wander * (1.0 + a) / (1.0 + a * a).sqrt(),
            _ => self.cfg.ins_wander,
        }
    }

    /// The INS's position error now (wander, rest offset, outage drift; no white noise), m.
    fn ins_error(&self) -> [f64; 2] {
        let wander = if self.cfg.ins_wander_order == 2 {
            self.ins_wander_smooth
        } else {
            self.ins_wander
        };
        std::array::from_fn(|k| wander[k] + self.ins_rest_offset[k] + self.ins_outage_offset[k])
    }

    /// The serial transport's delay for one tick's VN-300 bytes, s (uniform in 0 …
    /// [`SensorConfig::transport_jitter_s`]; no draw when that is 0).
    pub fn transport_delay_s(&mut self) -> f64 {
        if self.cfg.transport_jitter_s > 0.0 {
            self.cfg.transport_jitter_s * self.rng.uniform()
        } else {
            0.0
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

    /// Velocity of the point at `arm`: the reference point's plus ω × arm, ENU, m/s.
    fn point_velocity(t: &Truth, arm: [f64; 2]) -> [f64; 2] {
        let (s, c) = t.yaw.sin_cos();
        [
            t.speed * c - t.yaw_rate * (s * arm[0] + c * arm[1]),
            t.speed * s + t.yaw_rate * (c * arm[0] - s * arm[1]),
        ]
    }

    /// How fast the INS's error moves, m/s: a smooth (second-order) wander moves, and the
    /// INS's velocity carries that motion; a first-order one is taken as jitter of the position
    /// only.
    fn ins_error_rate(&self) -> [f64; 2] {
        if self.cfg.ins_wander_order != 2 {
            return [0.0; 2];
        }
        let a = self.ins_wander_pole();
        std::array::from_fn(|k| {
            (1.0 - a) * (self.ins_wander[k] - self.ins_wander_smooth[k]) / TICK_S
        })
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
        let mut f = [t.accel, t.speed * t.yaw_rate, 9.80665];
        let yaw_accel = (t.yaw_rate - self.last_yaw_rate) / TICK_S;
        self.last_yaw_rate = t.yaw_rate;
        if c.imu_point != [0.0, 0.0] {
            // At the IMU's point: the tangential ω̇ × r and centripetal ω × (ω × r) terms.
            let [x, y] = c.imu_point;
            let w2 = t.yaw_rate * t.yaw_rate;
            f[0] += -yaw_accel * y - w2 * x;
            f[1] += yaw_accel * x - w2 * y;
        }
        let rate = [0.0, 0.0, t.yaw_rate];
        let (f, rate) = if c.ins_yaw_mount == 0.0 {
            (f, rate)
        } else {
            // In the VN-300's axes, yawed by the mount against the vehicle's.
            let (s, co) = c.ins_yaw_mount.sin_cos();
            let turn = |v: [f64; 3]| [co * v[0] + s * v[1], -s * v[0] + co * v[1], v[2]];
            (turn(f), turn(rate))
        };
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
            self.earth_rate_body(t.yaw + c.ins_yaw_mount)
        } else {
            [0.0; 3]
        };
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
        if c.speed_lag_s > 0.0 {
            self.speed_history.push_back((t.t, t.speed));
            while self.speed_history.len() > 2
                && self.speed_history[1].0 <= t.t - c.speed_lag_s + 1e-9
            {
                self.speed_history.pop_front();
            }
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
            let true_speed = if c.speed_lag_s > 0.0 {
                self.speed_history.front().map_or(t.speed, |(_, v)| *v)
            } else {
                t.speed
            };
            let speed = true_speed * (1.0 + c.speed_scale);
            out.push(Event::Pacmod(PacmodSample {
                steering_wheel: lagged + c.steering_offset,
                speed: if c.speed_unsigned { speed.abs() } else { speed },
                gear,
                shift_report: c.shift_report,
            }));
        }
        // INS, 50 Hz.
        let moving = t.speed.abs() > 0.05;
        let a = self.ins_wander_pole();
        let input = self.ins_wander_input_sigma();
        for k in 0..2 {
            let w = &mut self.ins_wander[k];
            *w = a * *w + input * (1.0 - a * a).sqrt() * self.rng.normal();
            if c.ins_wander_order == 2 {
                self.ins_wander_smooth[k] = a * self.ins_wander_smooth[k] + (1.0 - a) * *w;
            }
        }
        if c.ins_yaw_wander > 0.0 {
            let a = (-TICK_S / c.ins_yaw_tau_s).exp();
            self.ins_yaw_wander = a * self.ins_yaw_wander
                + c.ins_yaw_wander * (1.0 - a * a).sqrt() * self.rng.normal();
        }
        if !moving {
            // The VN-300 INS wanders and jumps when the cart stands still.
            for o in &mut self.ins_rest_offset {
                *o += c.ins_rest_walk * TICK_S.sqrt() * self.rng.normal();
            }
            if c.ins_rest_jump_rate > 0.0 && self.rng.uniform() < c.ins_rest_jump_rate * TICK_S {
                for o in &mut self.ins_rest_offset {
                    *o += c.ins_rest_jump_m * self.rng.normal();
                }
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
            let err = self.ins_error();
            let e = p[0] + err[0] + c.ins_noise * self.rng.normal();
            let nn = p[1] + err[1] + c.ins_noise * self.rng.normal();
            let (lat, lon, alt) = self.datum.to_lla([e, nn, 0.0]);
            let yaw = trolley_geo::wrap(
                t.yaw + self.ins_yaw_wander + c.ins_yaw_sigma * self.rng.normal() + c.ins_yaw_mount,
            );
            // A VN-300 computes its velocity where its IMU is (`imu_point`), its position at
            // `ins_point`.
            let v = Self::point_velocity(t, c.imu_point);
            let drift = self.ins_error_rate();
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
                attitude_std_rpy: [0.002, 0.002, c.ins_yaw_sigma.hypot(c.ins_yaw_wander)],
                lat_deg: lat,
                lon_deg: lon,
                alt_m: alt,
                velocity_enu: [
                    v[0] + drift[0] + c.ins_velocity_sigma * self.rng.normal(),
                    v[1] + drift[1] + c.ins_velocity_sigma * self.rng.normal(),
                    c.ins_velocity_sigma * self.rng.normal(),
                ],
                velocity_body: [t.speed, 0.0, 0.0],
                // The INS knows what it drifted without GNSS: PosU grows with it.
                position_std: 0.5f64
                    .hypot(self.ins_outage_offset[0].hypot(self.ins_outage_offset[1])),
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
            let a = (-0.2 / c.gnss_wander_tau_s).exp();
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
                let v = Self::point_velocity(t, arm);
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
                        v[0] + 0.05 * self.rng.normal(),
                        v[1] + 0.05 * self.rng.normal(),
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
