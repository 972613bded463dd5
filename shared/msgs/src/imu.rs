//! `ImuSample`: one inertial measurement in the body frame (FLU).

use crate::header::{Header, impl_message};
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Validity bits of [`ImuSample`] (`header.valid`).
pub mod imu_valid {
    /// `accel` holds a measurement.
    pub const ACCEL: u32 = 1 << 0;
    /// `gyro` holds a measurement.
    pub const GYRO: u32 = 1 << 1;
    /// `delta_theta`, `delta_velocity` and `delta_time_s` hold the sensor's coning/sculling integrals.
    pub const DELTAS: u32 = 1 << 2;
    /// `temperature_c` holds a measurement.
    pub const TEMPERATURE: u32 = 1 << 3;
    /// `accel`/`gyro` come from the sensor filter's bias-compensated outputs (VN-300 `Accel`,
    /// `AngularRate`) rather than the factory-calibrated uncompensated ones.
    pub const COMPENSATED: u32 = 1 << 4;
    /// `time_gps_ns` is valid.
    pub const TIME_GPS: u32 = 1 << 5;
    /// `pressure_pa` holds a measurement.
    pub const PRESSURE: u32 = 1 << 6;
}

/// One IMU sample. Body frame FLU; `header.sensor_time_ns` is the sensor clock (VN-300 TimeStartup).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("trolley::ImuSample/v1")]
pub struct ImuSample {
    /// Common header.
    pub header: Header,
    /// Specific force, m/s², body FLU, gravity included (a level cart at rest reads ≈ +9.81 on z).
    pub accel: [f64; 3],
    /// Angular rate, rad/s, body FLU.
    pub gyro: [f64; 3],
    /// Integrated rotation since the previous delta output, rad, body FLU.
    pub delta_theta: [f64; 3],
    /// Integrated velocity change since the previous delta output, m/s, body FLU.
    pub delta_velocity: [f64; 3],
    /// Integration interval of the deltas, s.
    pub delta_time_s: f64,
    /// Sensor temperature, °C.
    pub temperature_c: f64,
    /// Barometric pressure, Pa (absolute).
    pub pressure_pa: f64,
    /// GPS time of the sample, ns since 1980-01-06 (no leap seconds); valid with `TIME_GPS`.
    pub time_gps_ns: u64,
}
impl_message!(ImuSample, "trolley::ImuSample/v1");
