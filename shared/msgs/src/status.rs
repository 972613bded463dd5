//! `EstimatorStatus`: what the estimator did with its inputs, once a second on
//! `trolley/estimator/status`, beside its `Health` — per input stream what arrived and why an
//! input was refused, per kind of measurement update its counts and the last update's
//! innovation, innovation variance and test against the gate (PX4's per-aid-source status), and
//! the slowly varying states the filter calibrates while it runs, with their σ.

use crate::header::{Header, impl_message};
use crate::input::Source;
use crate::text::{text_from_bytes, text_to_bytes};
use iceoryx2::prelude::ZeroCopySend;
use serde::Serialize;
use serde::ser::SerializeMap;

/// Most kinds of update one status message carries.
pub const MAX_AIDS: usize = 16;
/// Most calibration states one status message carries.
pub const MAX_CALIBRATION: usize = 16;

/// What happened to an input when it arrived, before any update.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Arrival {
    /// Taken (applied at its time, rolling back when late).
    Accepted = 1,
    /// Refused: a used value was not finite or physically absurd.
    Invalid = 2,
    /// Refused: older than the roll-back window (`estimator.timing.history_s`).
    TooOld = 3,
    /// Refused: stamped more than `estimator.timing.max_lead_s` ahead of the filter.
    FromFuture = 4,
}

impl Arrival {
    /// The verdict of its code (0: none yet).
    pub fn from_code(code: u32) -> Option<Arrival> {
        [
            Arrival::Accepted,
            Arrival::Invalid,
            Arrival::TooOld,
            Arrival::FromFuture,
        ]
        .into_iter()
        .find(|a| *a as u32 == code)
    }
}

/// What an update did.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Applied to the filter.
    Fused = 1,
    /// Rejected by the χ² gate.
    Rejected = 2,
    /// Skipped: the innovation's covariance was not positive definite (or not finite).
    Singular = 3,
}

impl Verdict {
    /// The verdict of its code (0: none yet).
    pub fn from_code(code: u32) -> Option<Verdict> {
        [Verdict::Fused, Verdict::Rejected, Verdict::Singular]
            .into_iter()
            .find(|v| *v as u32 == code)
    }
}

/// Where the sign of the vehicle speed the estimator uses comes from.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SpeedSign {
    /// As the PacMOD reports it (signed, or the gear is known and not reverse).
    Reported = 1,
    /// The PacMOD reports it unsigned; its shift report says reverse.
    Gear = 2,
    /// The PacMOD reports it unsigned and no gear: from the INS (or GNSS) velocity along the
    /// heading.
    Velocity = 3,
}

impl SpeedSign {
    /// The source of its code (0: no vehicle report yet).
    pub fn from_code(code: u32) -> Option<SpeedSign> {
        [SpeedSign::Reported, SpeedSign::Gear, SpeedSign::Velocity]
            .into_iter()
            .find(|s| *s as u32 == code)
    }
}

/// One input stream's arrivals. 48 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
pub struct InputRecord {
    /// Inputs received.
    pub received: u64,
    /// Refused: a used value not finite or absurd.
    pub invalid: u64,
    /// Refused: older than the roll-back window.
    pub too_old: u64,
    /// Refused: stamped too far ahead.
    pub from_future: u64,
    /// The last input's time of validity, CLOCK_MONOTONIC ns (0: none yet).
    pub last_ns: u64,
    /// The last input's [`Arrival`] as u32 (0: none yet).
    pub last_arrival: u32,
    /// Distinct publishers the stream came from since the last status (more than 1: a second
    /// driver or a replay on this domain; 0: none reported).
    pub publishers: u32,
}

/// One kind of measurement update. 120 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
pub struct AidRecord {
    /// NUL-padded name (`gnss_pos`, `ins`, `bicycle`, …).
    pub name: [u8; 16],
    /// Updates applied.
    pub applied: u64,
    /// Updates rejected by the gate.
    pub rejected: u64,
    /// Updates skipped (S not positive definite).
    pub singular: u64,
    /// Mean normalised innovation squared of the applied ones (≈ the dimension when the noise
    /// model fits).
    pub nis_mean: f64,
    /// When the last update was made, CLOCK_MONOTONIC ns (0: none yet).
    pub last_ns: u64,
    /// The last innovation z − h(x), its first three rows, in the measurement's unit.
    pub innovation: [f64; 3],
    /// Its variance per row, the diagonal of H·P·Hᵀ + R.
    pub innovation_variance: [f64; 3],
    /// The last update's d² over its gate: above 1 rejected.
    pub test_ratio: f64,
    /// The measurement's dimension.
    pub dim: u32,
    /// The last update's [`Verdict`] as u32 (0: none yet).
    pub last_verdict: u32,
}

/// One calibration state: its name, estimate and σ. 40 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
pub struct CalibrationRecord {
    /// NUL-padded name with its axis (`gyro_bias_z`, `wheel_scale`, …).
    pub name: [u8; 24],
    /// The estimate, in the state's unit (rad/s, m/s², 1, rad).
    pub value: f64,
    /// Its σ.
    pub sigma: f64,
}

/// The estimator's status, published once a second on `trolley/estimator/status`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("trolley::EstimatorStatus/v1")]
pub struct EstimatorStatus {
    /// Common header (`host_mono_ns`: when it was made).
    pub header: Header,
    /// Per input stream, in [`Source::ALL`] order (the pose's per-input order).
    pub inputs: [InputRecord; 4],
    /// Number of valid entries in `aids`.
    pub aid_count: u32,
    /// Number of valid entries in `calibration`.
    pub calibration_count: u32,
    /// [`SpeedSign`] of the newest vehicle report as u32 (0: none yet).
    pub speed_sign: u32,
    /// 1 while the estimator takes the cart to be reversing, else 0.
    pub reversing: u32,
    /// Per kind of update.
    pub aids: [AidRecord; MAX_AIDS],
    /// The calibration states of the running filter (none before it starts).
    pub calibration: [CalibrationRecord; MAX_CALIBRATION],
}
impl_message!(EstimatorStatus, "trolley::EstimatorStatus/v1");

impl Default for EstimatorStatus {
    fn default() -> Self {
        EstimatorStatus {
            header: Header::default(),
            inputs: [InputRecord::default(); 4],
            aid_count: 0,
            calibration_count: 0,
            speed_sign: 0,
            reversing: 0,
            aids: [AidRecord::default(); MAX_AIDS],
            calibration: [CalibrationRecord::default(); MAX_CALIBRATION],
        }
    }
}

impl EstimatorStatus {
    /// Adds a kind of update; false when the table is full.
    pub fn push_aid(&mut self, name: &str, record: AidRecord) -> bool {
        let n = self.aid_count as usize;
        if n == MAX_AIDS {
            return false;
        }
        self.aids[n] = record;
        text_to_bytes(&mut self.aids[n].name, name);
        self.aid_count += 1;
        true
    }

    /// Adds a calibration state, named `name` or, for an axis of a vector, `name_x`, `name_y`,
    /// `name_z`; false when the table is full. Allocates nothing.
    pub fn push_calibration(
        &mut self,
        name: &str,
        axis: Option<usize>,
        value: f64,
        sigma: f64,
    ) -> bool {
        let n = self.calibration_count as usize;
        if n == MAX_CALIBRATION {
            return false;
        }
        let c = &mut self.calibration[n];
        text_to_bytes(&mut c.name, name);
        if let Some(a) = axis {
            let end = name.len().min(c.name.len() - 3);
            c.name[end] = b'_';
            c.name[end + 1] = [b'x', b'y', b'z'][a.min(2)];
        }
        (c.value, c.sigma) = (value, sigma);
        self.calibration_count += 1;
        true
    }

    /// The valid kinds of update, with their names.
    pub fn aids(&self) -> impl Iterator<Item = (&str, &AidRecord)> {
        let n = (self.aid_count as usize).min(MAX_AIDS);
        self.aids[..n].iter().map(|a| (text_from_bytes(&a.name), a))
    }

    /// The kind of update named `name`.
    pub fn aid(&self, name: &str) -> Option<&AidRecord> {
        self.aids().find(|(n, _)| *n == name).map(|(_, a)| a)
    }

    /// The valid calibration states, with their names.
    pub fn calibration(&self) -> impl Iterator<Item = (&str, &CalibrationRecord)> {
        let n = (self.calibration_count as usize).min(MAX_CALIBRATION);
        self.calibration[..n]
            .iter()
            .map(|c| (text_from_bytes(&c.name), c))
    }

    /// The record of input stream `s`.
    pub fn input(&self, s: Source) -> &InputRecord {
        &self.inputs[s.index()]
    }
}

impl Serialize for InputRecord {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(None)?;
        m.serialize_entry("received", &self.received)?;
        m.serialize_entry("invalid", &self.invalid)?;
        m.serialize_entry("too_old", &self.too_old)?;
        m.serialize_entry("from_future", &self.from_future)?;
        m.serialize_entry("last_ns", &self.last_ns)?;
        m.serialize_entry("last", &Arrival::from_code(self.last_arrival))?;
        m.end()
    }
}

impl Serialize for AidRecord {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(None)?;
        m.serialize_entry("applied", &self.applied)?;
        m.serialize_entry("rejected", &self.rejected)?;
        m.serialize_entry("singular", &self.singular)?;
        m.serialize_entry("nis_mean", &self.nis_mean)?;
        m.serialize_entry("dim", &self.dim)?;
        m.serialize_entry("last", &Verdict::from_code(self.last_verdict))?;
        m.serialize_entry("last_ns", &self.last_ns)?;
        let rows = (self.dim as usize).min(3);
        m.serialize_entry("innovation", &self.innovation[..rows])?;
        m.serialize_entry("innovation_variance", &self.innovation_variance[..rows])?;
        m.serialize_entry("test_ratio", &self.test_ratio)?;
        m.end()
    }
}

impl Serialize for CalibrationRecord {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(2))?;
        m.serialize_entry("value", &self.value)?;
        m.serialize_entry("sigma", &self.sigma)?;
        m.end()
    }
}

impl Serialize for EstimatorStatus {
    /// `{"header", "inputs": {"imu": {…}, …}, "aids": {"gnss_pos": {…}, …}, "calibration":
    /// {"gyro_bias_z": {"value", "sigma"}, …}}`.
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        struct Inputs<'a>(&'a EstimatorStatus);
        impl Serialize for Inputs<'_> {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut m = s.serialize_map(Some(4))?;
                for src in Source::ALL {
                    m.serialize_entry(src.name(), self.0.input(src))?;
                }
                m.end()
            }
        }
        struct Aids<'a>(&'a EstimatorStatus);
        impl Serialize for Aids<'_> {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut m = s.serialize_map(None)?;
                for (name, a) in self.0.aids() {
                    m.serialize_entry(name, a)?;
                }
                m.end()
            }
        }
        struct Calibration<'a>(&'a EstimatorStatus);
        impl Serialize for Calibration<'_> {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut m = s.serialize_map(None)?;
                for (name, c) in self.0.calibration() {
                    m.serialize_entry(name, c)?;
                }
                m.end()
            }
        }
        let mut m = s.serialize_map(Some(6))?;
        m.serialize_entry("header", &self.header)?;
        m.serialize_entry("inputs", &Inputs(self))?;
        m.serialize_entry("speed_sign", &SpeedSign::from_code(self.speed_sign))?;
        m.serialize_entry("reversing", &(self.reversing != 0))?;
        m.serialize_entry("aids", &Aids(self))?;
        m.serialize_entry("calibration", &Calibration(self))?;
        m.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_fill_up_and_read_back_by_name() {
        let mut s = EstimatorStatus::default();
        let rec = AidRecord {
            applied: 3,
            dim: 2,
            innovation: [0.1, -0.2, 9.0],
            last_verdict: Verdict::Rejected as u32,
            ..AidRecord::default()
        };
        assert!(s.push_aid("gnss_pos", rec));
        assert_eq!(s.aid("gnss_pos").unwrap().applied, 3);
        for k in 1..MAX_AIDS {
            assert!(s.push_aid(&format!("a{k}"), AidRecord::default()));
        }
        assert!(!s.push_aid("one_too_many", AidRecord::default()));
        assert!(s.push_calibration("gyro_bias", Some(2), 0.001, 1e-4));
        assert!(s.push_calibration("wheel_scale", None, 1.01, 1e-3));
        assert_eq!(s.calibration().nth(1).unwrap().0, "wheel_scale");
        s.inputs[Source::Ins.index()].last_arrival = Arrival::TooOld as u32;
        let json = serde_json::to_value(s).unwrap();
        assert_eq!(json["aids"]["gnss_pos"]["last"], "rejected");
        assert_eq!(
            json["aids"]["gnss_pos"]["innovation"],
            serde_json::json!([0.1, -0.2])
        );
        assert_eq!(json["inputs"]["ins"]["last"], "too_old");
        assert_eq!(json["inputs"]["imu"]["last"], serde_json::Value::Null);
        assert_eq!(json["calibration"]["gyro_bias_z"]["sigma"], 1e-4);
        assert_eq!(Verdict::from_code(0), None);
        assert_eq!(Arrival::from_code(4), Some(Arrival::FromFuture));
    }
}
