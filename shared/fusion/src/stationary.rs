//! Standstill detection from wheel speed and IMU together, with dwell time and hysteresis
//! (`estimator.md` §5 rule 1).

/// Thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StationaryConfig {
    /// Speed below, m/s.
    pub speed: f64,
    /// Gyro norm below, rad/s.
    pub gyro: f64,
    /// Accelerometer-norm std below, m/s².
    pub accel_std: f64,
    /// Dwell, ns.
    pub dwell_ns: u64,
    /// Leave above this speed, m/s.
    pub moving_speed: f64,
}

/// The detector. Feed it speeds and IMU samples in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct Stationary {
    cfg: StationaryConfig,
    /// Accelerometer norms of the last 0.5 s (a fixed ring: snapshots for roll-back are plain
    /// copies, no allocation).
    accel_norms: Ring,
    speed: Option<(u64, f64)>,
    gyro_norm: f64,
    quiet_since: Option<u64>,
    stationary: bool,
}

const WINDOW_NS: u64 = 500_000_000;
/// Room for 0.5 s of IMU samples at up to 128 Hz; at higher rates the window is the newest 64.
const RING: usize = 64;

#[derive(Debug, Clone, PartialEq)]
struct Ring {
    t: [u64; RING],
    v: [f64; RING],
    head: usize,
    len: usize,
}

impl Ring {
    fn new() -> Self {
        Ring {
            t: [0; RING],
            v: [0.0; RING],
            head: 0,
            len: 0,
        }
    }

    fn push(&mut self, t: u64, v: f64) {
        let i = (self.head + self.len) % RING;
        self.t[i] = t;
        self.v[i] = v;
        if self.len == RING {
            self.head = (self.head + 1) % RING;
        } else {
            self.len += 1;
        }
    }

    fn expire_before(&mut self, t: u64) {
        while self.len > 0 && self.t[self.head] < t {
            self.head = (self.head + 1) % RING;
            self.len -= 1;
        }
    }

    fn values(&self) -> impl Iterator<Item = f64> + '_ {
        (0..self.len).map(|k| self.v[(self.head + k) % RING])
    }
}

impl Stationary {
    /// A detector with `cfg`, initially moving.
    pub fn new(cfg: StationaryConfig) -> Self {
        Stationary {
            cfg,
            accel_norms: Ring::new(),
            speed: None,
            gyro_norm: 0.0,
            quiet_since: None,
            stationary: false,
        }
    }

    /// True while stationary.
    pub fn is_stationary(&self) -> bool {
        self.stationary
    }

    /// A vehicle speed at `t`.
    pub fn speed(&mut self, t: u64, v: f64) {
        self.speed = Some((t, v));
        self.evaluate(t);
    }

    /// An IMU sample at `t` (specific force m/s², angular rate rad/s).
    pub fn imu(&mut self, t: u64, accel: [f64; 3], gyro: [f64; 3]) {
        let n = (accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2]).sqrt();
        self.accel_norms.push(t, n);
        self.accel_norms.expire_before(t.saturating_sub(WINDOW_NS));
        self.gyro_norm = (gyro[0] * gyro[0] + gyro[1] * gyro[1] + gyro[2] * gyro[2]).sqrt();
        self.evaluate(t);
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

    fn evaluate(&mut self, t: u64) {
        let c = self.cfg;
        let speed = self
            .speed
            .filter(|(ts, _)| t.saturating_sub(*ts) < 1_000_000_000)
            .map(|(_, v)| v.abs());
        let std = self.accel_std();
        let imu_quiet = self.gyro_norm < c.gyro && std.is_none_or(|s| s < c.accel_std);
        let imu_loud = self.gyro_norm > 2.0 * c.gyro || std.is_some_and(|s| s > 2.0 * c.accel_std);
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
            if t.saturating_sub(since) >= c.dwell_ns {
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
            dwell_ns: 500_000_000,
            moving_speed: 0.1,
        }
    }

    #[test]
    fn dwell_then_hysteresis() {
        let mut s = Stationary::new(cfg());
        for i in 0..40u64 {
            let t = i * 10_000_000;
            s.imu(t, [0.0, 0.0, 9.81], [0.0, 0.0, 0.001]);
            s.speed(t, 0.0);
        }
        assert!(!s.is_stationary(), "0.39 s < dwell");
        for i in 40..80u64 {
            let t = i * 10_000_000;
            s.imu(t, [0.0, 0.0, 9.81], [0.0, 0.0, 0.001]);
            s.speed(t, 0.0);
        }
        assert!(s.is_stationary());
        s.speed(800_000_000, 0.08);
        assert!(s.is_stationary(), "between the thresholds: stays");
        s.speed(810_000_000, 0.2);
        assert!(!s.is_stationary());
    }

    #[test]
    fn a_turning_cart_with_zero_speed_reading_is_not_stationary() {
        let mut s = Stationary::new(cfg());
        for i in 0..200u64 {
            let t = i * 10_000_000;
            s.imu(t, [0.0, 0.0, 9.81], [0.0, 0.0, 0.2]);
            s.speed(t, 0.0);
        }
        assert!(!s.is_stationary());
    }
}
