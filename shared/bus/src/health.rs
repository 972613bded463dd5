//! Once-a-second health publishing, the same in every process.

use crate::{Bus, BusError, ProcessName, Publisher, Topic};
use std::collections::VecDeque;
use std::time::{Duration, Instant};
use trolley_msgs::{Header, Health, HealthState};

/// Publishes `Health` on `trolley/<process>/health` and remembers the last error.
pub struct HealthReporter {
    publisher: Publisher<Health>,
    process: ProcessName,
    started: Instant,
    next: Instant,
    last_error: Option<(String, Instant)>,
}

impl HealthReporter {
    /// Opens the health topic of `process`.
    pub fn new(bus: &Bus, process: ProcessName) -> Result<Self, BusError> {
        Ok(HealthReporter {
            publisher: bus.publisher::<Health>(Topic::Health(process))?,
            process,
            started: Instant::now(),
            next: Instant::now(),
            last_error: None,
        })
    }

    /// Records an error (logged by the caller); the next report carries it.
    pub fn error(&mut self, text: impl Into<String>) {
        self.last_error = Some((text.into(), Instant::now()));
    }

    /// True once a second.
    pub fn due(&self) -> bool {
        Instant::now() >= self.next
    }

    /// Publishes a report now: `fill` sets the state and the metrics.
    pub fn publish(&mut self, fill: impl FnOnce(&mut Health)) -> Result<(), BusError> {
        self.next = Instant::now() + Duration::from_secs(1);
        let mut h = Health::new(self.process.as_str());
        h.header = Header::stamped_now(0);
        h.uptime_s = self.started.elapsed().as_secs_f64();
        h.state = HealthState::Ok as u32;
        if let Some((text, at)) = &self.last_error {
            h.set_last_error(text);
            h.last_error_age_s = at.elapsed().as_secs_f64();
        }
        fill(&mut h);
        self.publisher.publish(&h).map(|_| ())
    }
}

/// Events per second over a sliding one-second window, from monotonic timestamps (ns).
#[derive(Debug, Default, Clone)]
pub struct RateMeter {
    stamps: VecDeque<u64>,
    total: u64,
    last_ns: Option<u64>,
}

const WINDOW_NS: u64 = 1_000_000_000;

impl RateMeter {
    /// Records one event at `t_ns`.
    pub fn tick(&mut self, t_ns: u64) {
        self.stamps.push_back(t_ns);
        self.total += 1;
        self.last_ns = Some(t_ns);
        self.expire(t_ns);
    }

    fn expire(&mut self, now_ns: u64) {
        while self
            .stamps
            .front()
            .is_some_and(|&s| s + WINDOW_NS <= now_ns)
        {
            self.stamps.pop_front();
        }
    }

    /// Events in the last second (= Hz) as of `now_ns`.
    pub fn rate_hz(&mut self, now_ns: u64) -> f64 {
        self.expire(now_ns);
        self.stamps.len() as f64
    }

    /// Events ever.
    pub fn total(&self) -> u64 {
        self.total
    }

    /// Seconds since the last event as of `now_ns` (None: never).
    pub fn age_s(&self, now_ns: u64) -> Option<f64> {
        self.last_ns.map(|t| now_ns.saturating_sub(t) as f64 * 1e-9)
    }
}

#[cfg(test)]
mod rate_tests {
    use super::*;

    #[test]
    fn counts_the_last_second() {
        let mut m = RateMeter::default();
        for i in 0..300u64 {
            m.tick(i * 10_000_000); // 100 Hz for 3 s
        }
        assert_eq!(m.rate_hz(2_990_000_000), 100.0);
        assert_eq!(m.rate_hz(10_000_000_000), 0.0);
        assert_eq!(m.total(), 300);
        assert!((m.age_s(3_990_000_000).unwrap() - 1.0).abs() < 1e-9);
    }
}
