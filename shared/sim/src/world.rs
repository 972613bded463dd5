//! The vehicle world: a kinematic bicycle (rear-axle reference) following a scenario with
//! acceleration and steering-rate limits.

use crate::scenario::Scenario;

/// Golf-cart geometry and limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldConfig {
    /// Wheelbase, m.
    pub wheelbase_m: f64,
    /// True steering ratio (hand-wheel / road-wheel).
    pub steering_ratio: f64,
    /// Hand-wheel lock, rad (±630°).
    pub steering_lock_rad: f64,
    /// Steering-wheel rate limit, rad/s.
    pub steering_rate: f64,
    /// Acceleration limit, m/s².
    pub accel: f64,
    /// Top speed, m/s.
    pub top_speed: f64,
    /// Datum: latitude °, longitude °, altitude m (a real campus).
    pub datum: [f64; 3],
    /// Initial heading, rad (ENU).
    pub heading0: f64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            wheelbase_m: 3.404,
            steering_ratio: 21.2,
            steering_lock_rad: 10.9956,
            steering_rate: 3.3,
            accel: 1.5,
            top_speed: 11.176,
            // Texas A&M, College Station.
            datum: [30.6187, -96.3365, 100.0],
            heading0: 0.3,
        }
    }
}

/// The true state at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// Time, s since the start.
    pub t: f64,
    /// East, m (rear axle).
    pub east: f64,
    /// North, m.
    pub north: f64,
    /// Heading, rad (ENU).
    pub yaw: f64,
    /// Speed, m/s (signed).
    pub speed: f64,
    /// Longitudinal acceleration, m/s².
    pub accel: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Steering-wheel angle, rad.
    pub steering_wheel: f64,
    /// Road-wheel angle, rad.
    pub road_wheel: f64,
    /// GNSS outage now.
    pub gnss_outage: bool,
}

/// The world.
#[derive(Debug, Clone)]
pub struct World {
    /// Geometry.
    pub cfg: WorldConfig,
    scenario: Scenario,
    truth: Truth,
}

impl World {
    /// A world at the origin, heading `heading0`.
    pub fn new(cfg: WorldConfig, scenario: Scenario) -> Self {
        World {
            cfg,
            scenario,
            truth: Truth {
                yaw: cfg.heading0,
                ..Truth::default()
            },
        }
    }

    /// The current truth.
    pub fn truth(&self) -> Truth {
        self.truth
    }

    /// Advances by `dt` s.
    pub fn step(&mut self, dt: f64) {
        let seg = *self.scenario.at(self.truth.t);
        let c = self.cfg;
        let t = &mut self.truth;
        let target_v = seg.speed.clamp(-c.top_speed, c.top_speed);
        let dv = (target_v - t.speed).clamp(-c.accel * dt, c.accel * dt);
        let target_sw = seg
            .steering
            .clamp(-c.steering_lock_rad, c.steering_lock_rad);
        t.steering_wheel +=
            (target_sw - t.steering_wheel).clamp(-c.steering_rate * dt, c.steering_rate * dt);
        t.road_wheel = t.steering_wheel / c.steering_ratio;
        let v0 = t.speed;
        t.speed += dv;
        t.accel = dv / dt;
        let v = 0.5 * (v0 + t.speed);
        t.yaw_rate = v / c.wheelbase_m * t.road_wheel.tan();
        let th_mid = t.yaw + 0.5 * t.yaw_rate * dt;
        t.east += v * th_mid.cos() * dt;
        t.north += v * th_mid.sin() * dt;
        t.yaw = trolley_geo::wrap(t.yaw + t.yaw_rate * dt);
        t.t += dt;
        t.gnss_outage = seg.gnss_outage;
    }
}
