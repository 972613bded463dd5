//! Standstill detection from wheel speed and IMU together, with dwell time and hysteresis
//! ([`crate::config::StationarySection`]).

use crate::config::StationarySection;
use trolley_msgs::Nanos;

/// Thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StationaryConfig {
    /// Speed below, m/s.
    pub speed: f64,
    /// Norm of the mean gyro vector over the last 0.5 s below, rad/s (the mean, so that a
    /// noisy gyro at rest still counts as quiet).
    pub gyro: f64,
    /// Accelerometer-norm std below, m/s².
    pub accel_std: f64,
    /// Dwell.
    pub dwell: Nanos,
    /// Leave above this speed, m/s.
    pub moving_speed: f64,
}

impl From<&StationarySection> for StationaryConfig {
    fn from(s: &StationarySection) -> Self {
        StationaryConfig {
            speed: s.speed,
            gyro: s.gyro,
            accel_std: s.accel_std,
            dwell: Nanos::from_secs(s.dwell_s),
            moving_speed: s.moving_speed,
        }
    }
}

/// The detector. Feed it speeds and IMU samples in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct Stationary {
    cfg: StationaryConfig,
    /// Accelerometer norms of the last 0.5 s (a fixed ring: snapshots for roll-back are plain
    /// copies, no allocation).
    accel_norms: Ring<f64>,
    /// Gyro vectors of the last 0.5 s.
    gyros: Ring<[f64; 3]>,
    speed: Option<(Nanos, f64)>,
    quiet_since: Option<Nanos>,
    stationary: bool,
}

/// The IMU statistics' window.
const WINDOW: Nanos = Nanos::from_millis(500);
/// A wheel speed older than this no longer counts.
const SPEED_FRESH: Nanos = Nanos::SECOND;
/// Room for 0.5 s of IMU samples at up to 128 Hz; at higher rates the window is the newest 64.
const RING: usize = 64;

#[derive(Debug, Clone, PartialEq)]
struct Ring<V> {
    t: [Nanos; RING],
    v: [V; RING],
    head: usize,
    len: usize,
}

impl<V: Copy + Default> Ring<V> {
    fn new() -> Self {
        Ring {
            t: [Nanos::ZERO; RING],
            v: [V::default(); RING],
            head: 0,
            len: 0,
        }
    }

    fn push(&mut self, t: Nanos, v: V) {
        let i = (self.head + self.len) % RING;
        self.t[i] = t;
        self.v[i] = v;
        if self.len == RING {
            self.head = (self.head + 1) % RING;
        } else {
            self.len += 1;
        }
    }

    fn expire_before(&mut self, t: Nanos) {
        while self.len > 0 && self.t[self.head] < t {
            self.head = (self.head + 1) % RING;
            self.len -= 1;
        }
    }

    fn values(&self) -> impl Iterator<Item = V> + '_ {
        (0..self.len).map(|k| self.v[(self.head + k) % RING])
    }
}

impl Stationary {
    /// A detector with `cfg`, initially moving.
    pub fn new(cfg: StationaryConfig) -> Self {
        Stationary {
            cfg,
            accel_norms: Ring::new(),
            gyros: Ring::new(),
            speed: None,
            quiet_since: None,
            stationary: false,
        }
    }

    /// True while stationary.
    pub fn is_stationary(&self) -> bool {
        self.stationary
    }

    /// A vehicle speed (m/s) at `t`.
    pub fn speed(&mut self, t: Nanos, v: f64) {
        self.speed = Some((t, v));
        self.evaluate(t);
    }

    /// An IMU sample at `t` (specific force m/s², angular rate rad/s).
    pub fn imu(&mut self, t: Nanos, accel: [f64; 3], gyro: [f64; 3]) {
        let n = (accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2]).sqrt();
        self.accel_norms.push(t, n);
        self.accel_norms.expire_before(t.saturating_sub(WINDOW));
        self.gyros.push(t, gyro);
        self.gyros.expire_before(t.saturating_sub(WINDOW));
        self.evaluate(t);
    }

    /// Norm of the mean gyro vector over the window, rad/s.
    fn gyro_norm(&self) -> f64 {
        let n = self.gyros.len.max(1) as f64;
        let m = self.gyros.values().fold([0.0; 3], |a, g| {
            [a[0] + g[0] / n, a[1] + g[1] / n, a[2] + g[2] / n]
        });
        (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt()
    }

    fn accel_std(&self) -> Option<f64> {
        if self.accel_norms.len < 5 {
            return None;
        }
        let n = self.accel_norms.len as f64;
        let mean = self.accel_norms.values().sum::<f64>() / n;
        Some(
            (self
                .accel_norms
                .values()
                .map(|a| (a - mean).powi(2))
                .sum::<f64>()
                / n)
                .sqrt(),
        )
    }

    fn evaluate(&mut self, t: Nanos) {
        let c = self.cfg;
        let speed = self
            .speed
            .filter(|(ts, _)| t.since(*ts) < SPEED_FRESH)
            .map(|(_, v)| v.abs());
        // The IMU statistics cost two passes over the window: only when they can matter (not
        // while driving).
        if !self.stationary && speed.is_some_and(|v| v >= c.speed) {
            self.quiet_since = None;
            return;
        }
        let std = self.accel_std();
        let gyro = self.gyro_norm();
        let imu_quiet = gyro < c.gyro && std.is_none_or(|s| s < c.accel_std);
        let imu_loud = gyro > 2.0 * c.gyro || std.is_some_and(|s| s > 2.0 * c.accel_std);
        let quiet = match speed {
            Some(v) => v < c.speed && imu_quiet,
            None => imu_quiet && std.is_some(),
        };
        if self.stationary {
            if speed.is_some_and(|v| v > c.moving_speed) || imu_loud {
                self.stationary = false;
                self.quiet_since = None;
            }
        } else if quiet {
            let since = *self.quiet_since.get_or_insert(t);
            if t.since(since) >= c.dwell {
                self.stationary = true;
            }
        } else {
            self.quiet_since = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> StationaryConfig {
        StationaryConfig {
            speed: 0.05,
            gyro: 0.01,
            accel_std: 0.1,
            dwell: Nanos::from_millis(500),
            moving_speed: 0.1,
        }
    }

    #[test]
    fn dwell_then_hysteresis() {
        let mut s = Stationary::new(cfg());
        for i in 0..40u64 {
            let t = Nanos::from_millis(i * 10);
            s.imu(t, [0.0, 0.0, 9.81], [0.0, 0.0, 0.001]);
            s.speed(t, 0.0);
        }
        assert!(!s.is_stationary(), "0.39 s < dwell");
        for i in 40..80u64 {
            let t = Nanos::from_millis(i * 10);
            s.imu(t, [0.0, 0.0, 9.81], [0.0, 0.0, 0.001]);
            s.speed(t, 0.0);
        }
        assert!(s.is_stationary());
        s.speed(Nanos::from_millis(800), 0.08);
        assert!(s.is_stationary(), "between the thresholds: stays");
        s.speed(Nanos::from_millis(810), 0.2);
        assert!(!s.is_stationary());
    }

    #[test]
    fn a_noisy_gyro_at_rest_is_quiet() {
        // ±0.02 rad/s of white noise per axis (a consumer-grade IMU): each sample's norm is
        // above the threshold, the 0.5 s mean is not.
        let mut s = Stationary::new(cfg());
        for i in 0..200u64 {
            let t = Nanos::from_millis(i * 10);
            let n = if i % 2 == 0 { 0.02 } else { -0.02 };
            s.imu(t, [0.0, 0.0, 9.81], [n, -n, n]);
            s.speed(t, 0.0);
        }
        assert!(s.is_stationary());
    }

    #[test]
    fn a_turning_cart_with_zero_speed_reading_is_not_stationary() {
        let mut s = Stationary::new(cfg());
        for i in 0..200u64 {
            let t = Nanos::from_millis(i * 10);
            s.imu(t, [0.0, 0.0, 9.81], [0.0, 0.0, 0.2]);
            s.speed(t, 0.0);
        }
        assert!(!s.is_stationary());
    }
}
