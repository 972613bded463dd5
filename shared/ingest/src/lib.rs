//! Sensor values → trolley messages, I/O-free and clock-free: the layer between the protocol
//! crates (bytes ↔ typed wire values) and everything that consumes messages.
//!
//! * [`vn300`]: decoded VN-300 packets (NED/FRD, degrees) → [`trolley_msgs::ImuSample`],
//!   [`trolley_msgs::InsSolution`], [`trolley_msgs::GnssFix`] (ENU/FLU, SI);
//! * [`pacmod`]: the PacMOD driver core — CAN frames with their receive times →
//!   [`trolley_msgs::VehicleState`] (protocol detection, burst coalescing, staleness);
//! * [`captures`]: a recorded drive (serial capture, raw binary, `candump -L`) → time-ordered
//!   [`trolley_msgs::Input`]s;
//! * [`record`]: the estimator's record format (inputs in the filter's order, publication
//!   instants).
//!
//! The live drivers, `trolley replay`, `trolley calibrate`, the simulator's checks and the tests
//! all call this code, so a capture replays exactly as the live drive ran.
//!
//! A PacMOD log to vehicle states, with a line stamped far from its neighbours refused:
//!
//! ```
//! use trolley_capture::{Micros, candump};
//! use trolley_ingest::captures::CanInputs;
//! use trolley_msgs::Input;
//! use trolley_pacmod_proto::{Profile, encode, vehicle::VehicleConfig};
//!
//! // PacMOD 3 vehicle speed reports, 2.0 m/s and valid, at 30 Hz; the third stamped 0.
//! let def = Profile::Pacmod3V12_3_0.message_named("VEHICLE_SPEED_RPT").unwrap();
//! let data = encode(def, &[("VEHICLE_SPEED", 2.0), ("VEHICLE_SPEED_VALID", 1.0)]);
//! let frame = candump::CanFrame::new(def.id.into(), &data);
//! let mut log = String::new();
//! for k in 0..6 {
//!     let t = if k == 2 { 0 } else { 1_700_000_000_000_000 + k * 33_333 };
//!     log += &candump::format_line(Micros(t), "can0", &frame);
//!     log += "\n";
//! }
//! let mut states = CanInputs::new(log.as_bytes(), VehicleConfig::default(), false);
//! let speeds: Vec<f64> = states
//!     .by_ref()
//!     .filter_map(|i| match i {
//!         Input::Vehicle(v) => Some(v.speed_mps),
//!         _ => None,
//!     })
//!     .collect();
//! assert_eq!(speeds, [2.0; 5]);
//! assert_eq!(states.stats.skipped.summary(), "1 time outlier");
//! ```

pub mod captures;
pub mod order;
pub mod pacmod;
pub mod record;
pub mod vn300;

/// Nanoseconds of a capture stamp in µs, for message headers: 0 before the epoch, saturating
/// past 2554 (the readers refuse stamps beyond 2262 already).
pub(crate) fn ns_from_us(us: i64) -> u64 {
    (us.max(0) as u64).saturating_mul(1000)
}
