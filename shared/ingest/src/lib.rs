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
