//! `Health`: what each process says about itself once a second.

use crate::header::{Header, impl_message};
use crate::text::{serialize_text, text_from_bytes, text_to_bytes};
use iceoryx2::prelude::ZeroCopySend;
use serde::Serialize;
use serde::ser::SerializeMap;

/// Most metrics one health message carries.
pub const MAX_METRICS: usize = 32;

/// Overall state of a process.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HealthState {
    /// Starting, no data yet.
    Starting = 0,
    /// Working normally.
    Ok = 1,
    /// Working, with a missing input or errors.
    Degraded = 2,
    /// Not working (device absent, no input at all).
    Failed = 3,
}

impl HealthState {
    /// Name for logs and JSON.
    pub fn name(v: u32) -> &'static str {
        match v {
            0 => "starting",
            1 => "ok",
            2 => "degraded",
            3 => "failed",
            _ => "unknown",
        }
    }
}

/// A named number: a rate (Hz), a counter, an age (s).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize)]
pub struct Metric {
    /// NUL-padded name, e.g. `imu_hz`, `crc_errors`.
    #[serde(serialize_with = "serialize_text")]
    pub name: [u8; 24],
    /// Value; rates in Hz, ages in s, counters as whole numbers.
    pub value: f64,
}

/// Health of one process, published on `trolley/<process>/health`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("trolley::Health/v1")]
pub struct Health {
    /// Common header.
    pub header: Header,
    /// Process name (`vn300`, `pacmod`, `estimator`, …).
    pub process: [u8; 32],
    /// OS process id.
    pub pid: u32,
    /// [`HealthState`] as u32.
    pub state: u32,
    /// Seconds since the process started.
    pub uptime_s: f64,
    /// Seconds since `last_error` happened (negative: never).
    pub last_error_age_s: f64,
    /// Number of valid entries in `metrics`.
    pub metric_count: u32,
    /// Padding (zero).
    pub _reserved: u32,
    /// Rates, counters and ages.
    pub metrics: [Metric; MAX_METRICS],
    /// The most recent error, NUL-padded UTF-8.
    pub last_error: [u8; 128],
}
impl_message!(Health, "trolley::Health/v1");

impl Default for Health {
    fn default() -> Self {
        Health {
            header: Header::default(),
            process: [0; 32],
            pid: 0,
            state: HealthState::Starting as u32,
            uptime_s: 0.0,
            last_error_age_s: -1.0,
            metric_count: 0,
            _reserved: 0,
            metrics: [Metric::default(); MAX_METRICS],
            last_error: [0; 128],
        }
    }
}

impl Health {
    /// A health message for `process`.
    pub fn new(process: &str) -> Self {
        let mut h = Health::default();
        text_to_bytes(&mut h.process, process);
        h.pid = std::process::id();
        h
    }

    /// Sets a metric, replacing one of the same name; returns false when the table is full.
    pub fn set(&mut self, name: &str, value: f64) -> bool {
        let n = self.metric_count as usize;
        if let Some(m) = self.metrics[..n]
            .iter_mut()
            .find(|m| text_from_bytes(&m.name) == name)
        {
            m.value = value;
            return true;
        }
        if n == MAX_METRICS {
            return false;
        }
        text_to_bytes(&mut self.metrics[n].name, name);
        self.metrics[n].value = value;
        self.metric_count += 1;
        true
    }

    /// Looks a metric up by name.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.metrics().find(|(n, _)| *n == name).map(|(_, v)| v)
    }

    /// The valid metrics as (name, value).
    pub fn metrics(&self) -> impl Iterator<Item = (&str, f64)> {
        let n = (self.metric_count as usize).min(MAX_METRICS);
        self.metrics[..n]
            .iter()
            .map(|m| (text_from_bytes(&m.name), m.value))
    }

    /// The process name.
    pub fn process_name(&self) -> &str {
        text_from_bytes(&self.process)
    }

    /// Sets the last error text.
    pub fn set_last_error(&mut self, text: &str) {
        text_to_bytes(&mut self.last_error, text);
    }

    /// The last error text ("" when none).
    pub fn last_error_text(&self) -> &str {
        text_from_bytes(&self.last_error)
    }
}

impl Serialize for Health {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(None)?;
        m.serialize_entry("header", &self.header)?;
        m.serialize_entry("process", self.process_name())?;
        m.serialize_entry("pid", &self.pid)?;
        m.serialize_entry("state", HealthState::name(self.state))?;
        m.serialize_entry("uptime_s", &self.uptime_s)?;
        m.serialize_entry("last_error", self.last_error_text())?;
        m.serialize_entry("last_error_age_s", &self.last_error_age_s)?;
        m.serialize_entry("metrics", &MetricsInOrder(self))?;
        m.end()
    }
}

/// Serialises the metrics as one JSON object, in the order they were set.
struct MetricsInOrder<'a>(&'a Health);

impl Serialize for MetricsInOrder<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.metric_count as usize))?;
        for (name, value) in self.0.metrics() {
            m.serialize_entry(name, &value)?;
        }
        m.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_replace_by_name_and_fill_up() {
        let mut h = Health::new("vn300");
        assert!(h.set("imu_hz", 100.0));
        assert!(h.set("imu_hz", 99.0));
        assert_eq!(h.metric_count, 1);
        assert_eq!(h.get("imu_hz"), Some(99.0));
        for i in 1..MAX_METRICS {
            assert!(h.set(&format!("m{i}"), i as f64));
        }
        assert!(!h.set("one_too_many", 1.0));
        assert_eq!(h.process_name(), "vn300");
    }
}
