//! The estimator's record format (`trolley-estimator --record FILE`, `trolley record`): every
//! input in the order the filter took it and every pose publication instant, one JSON object
//! per line (`{"imu": {…}}`, `{"vehicle": {…}}`, `{"publish": {"mono_ns": …, "real_ns": …}}`).
//! Floats are written so that they read back bit for bit, so `trolley replay --record FILE`
//! repeats the live run exactly: the same inputs in the same order through the same library,
//! poses at the same instants — byte-identical `poses.csv`.

use serde::{Deserialize, Serialize};
use trolley_msgs::{GnssFix, ImuSample, Input, InsSolution, VehicleState};

/// First line of a record file.
pub const RECORD_MAGIC: &str = "# trolley estimator record v1";

/// One event of the live run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Event {
    /// IMU sample pushed into the filter.
    Imu(ImuSample),
    /// GNSS fix pushed into the filter.
    Gnss(GnssFix),
    /// INS solution pushed into the filter.
    Ins(InsSolution),
    /// Vehicle state pushed into the filter.
    Vehicle(VehicleState),
    /// A pose published at host CLOCK_MONOTONIC `mono_ns` / CLOCK_REALTIME `real_ns`.
    Publish {
        /// CLOCK_MONOTONIC, ns.
        mono_ns: u64,
        /// CLOCK_REALTIME, ns.
        real_ns: u64,
    },
}

impl Event {
    /// The event of an input.
    pub fn input(i: &Input) -> Event {
        match *i {
            Input::Imu(m) => Event::Imu(m),
            Input::Gnss(m) => Event::Gnss(m),
            Input::Ins(m) => Event::Ins(m),
            Input::Vehicle(m) => Event::Vehicle(m),
        }
    }

    /// One line (no newline).
    pub fn to_line(&self) -> String {
        serde_json::to_string(self).expect("messages serialise")
    }

    /// The input of an input event.
    pub fn as_input(&self) -> Option<Input> {
        match *self {
            Event::Imu(m) => Some(Input::Imu(m)),
            Event::Gnss(m) => Some(Input::Gnss(m)),
            Event::Ins(m) => Some(Input::Ins(m)),
            Event::Vehicle(m) => Some(Input::Vehicle(m)),
            Event::Publish { .. } => None,
        }
    }

    /// Parses one line; `None` for blank and `#` lines.
    pub fn parse(line: &str) -> Option<Result<Event, serde_json::Error>> {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            return None;
        }
        Some(Event::from_line(l))
    }

    /// Parses a line known to be an event (not blank, not a comment).
    pub fn from_line(line: &str) -> Result<Event, serde_json::Error> {
        serde_json::from_str(line.trim())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_round_trip_bit_for_bit() {
        let mut imu = ImuSample {
            accel: [0.1 + 0.2, -1e-300, 9.806_650_000_000_001],
            gyro: [f64::MIN_POSITIVE, 1.0 / 3.0, -0.0],
            ..ImuSample::default()
        };
        imu.header.seq = u64::MAX;
        imu.header.host_mono_ns = 1_700_000_000_123_456_789;
        for ev in [
            Event::Imu(imu),
            Event::Gnss(GnssFix {
                lat_deg: 30.618_700_000_000_01,
                ..GnssFix::default()
            }),
            Event::Publish {
                mono_ns: 42,
                real_ns: 43,
            },
        ] {
            let back = Event::parse(&ev.to_line()).unwrap().unwrap();
            assert_eq!(back, ev);
            if let (Event::Imu(a), Event::Imu(b)) = (&back, &ev) {
                assert!(
                    a.accel
                        .iter()
                        .chain(&a.gyro)
                        .zip(b.accel.iter().chain(&b.gyro))
                        .all(|(x, y)| x.to_bits() == y.to_bits())
                );
            }
        }
        assert!(Event::parse("# comment").is_none());
        assert!(Event::parse("{\"imu\": 3}").unwrap().is_err());
    }
}
