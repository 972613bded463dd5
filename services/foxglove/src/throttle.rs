//! At most `hz` events a second on average, on a grid: an event is let through when it reaches
//! the next grid instant; after a gap the grid restarts at the event, so no burst follows.

/// The rate limiter (times in ns, any monotonic clock).
#[derive(Debug, Clone)]
pub struct Throttle {
    period_ns: u64,
    next_ns: Option<u64>,
    /// Events held back so far.
    pub skipped: u64,
}

impl Throttle {
    /// At most `hz` a second; 0 (or less) lets everything through.
    pub fn new(hz: f64) -> Self {
        let period_ns = if hz > 0.0 { (1e9 / hz) as u64 } else { 0 };
        Throttle {
            period_ns,
            next_ns: None,
            skipped: 0,
        }
    }

    /// Whether the event at `t_ns` goes through.
    pub fn admit(&mut self, t_ns: u64) -> bool {
        let p = self.period_ns;
        match self.next_ns {
            Some(next) if t_ns < next => {
                self.skipped += 1;
                false
            }
            Some(next) if t_ns < next.saturating_add(p) => {
                self.next_ns = Some(next + p);
                true
            }
            _ => {
                self.next_ns = Some(t_ns.saturating_add(p));
                true
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn admitted(hz: f64, every_ns: u64, n: u64) -> u64 {
        let mut t = Throttle::new(hz);
        (0..n).filter(|k| t.admit(k * every_ns)).count() as u64
    }

    #[test]
    fn a_hundred_hertz_becomes_thirty_on_average() {
        // 10 s of poses every 10 ms: 30 Hz ± one.
        let n = admitted(30.0, 10_000_000, 1000);
        assert!((299..=301).contains(&n), "{n}");
    }

    #[test]
    fn slower_events_all_pass_and_zero_means_no_limit() {
        assert_eq!(admitted(30.0, 50_000_000, 100), 100);
        assert_eq!(admitted(0.0, 1_000, 1000), 1000);
    }

    #[test]
    fn a_gap_restarts_the_grid_without_a_burst() {
        let mut t = Throttle::new(10.0);
        assert!(t.admit(0));
        assert!(t.admit(5_000_000_000));
        assert!(!t.admit(5_010_000_000), "no catch-up burst after the gap");
        assert!(t.admit(5_100_000_000));
    }
}
