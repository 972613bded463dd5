//! Rates and counters for the health message.

use std::collections::VecDeque;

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
mod tests {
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
