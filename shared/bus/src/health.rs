//! Once-a-second health publishing, the same in every process.

use crate::{Bus, BusError, ProcessName, Publisher, Topic};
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
