//! `InsSolution`: the VN-300's own fused solution, converted to ENU/FLU.

use crate::header::{Header, impl_message};
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Validity bits of [`InsSolution`] (`header.valid`).
pub mod ins_valid {
    /// `status_raw`, `mode`, `status_flags` are valid.
    pub const STATUS: u32 = 1 << 0;
    /// `orientation` and `ypr` are valid.
    pub const ATTITUDE: u32 = 1 << 1;
    /// `lat_deg`, `lon_deg`, `alt_m` are valid.
    pub const POSITION: u32 = 1 << 2;
    /// `velocity_enu` is valid.
    pub const VELOCITY: u32 = 1 << 3;
    /// `velocity_body` is valid.
    pub const VELOCITY_BODY: u32 = 1 << 4;
    /// `position_std` is valid.
    pub const POSITION_STD: u32 = 1 << 5;
    /// `velocity_std` is valid.
    pub const VELOCITY_STD: u32 = 1 << 6;
    /// `attitude_std_rpy` is valid.
    pub const ATTITUDE_STD: u32 = 1 << 7;
    /// `linear_accel_body` is valid.
    pub const LINEAR_ACCEL: u32 = 1 << 8;
    /// `time_gps_ns` is valid.
    pub const TIME_GPS: u32 = 1 << 9;
}

/// Decoded InsStatus flags (`status_flags`).
pub mod ins_flags {
    /// GNSS has a proper fix (InsStatus bit 2).
    pub const GNSS_FIX: u8 = 1 << 0;
    /// IMU communication error (bit 4).
    pub const IMU_ERROR: u8 = 1 << 1;
    /// Magnetometer/pressure error (bit 5).
    pub const MAG_PRES_ERROR: u8 = 1 << 2;
    /// GNSS communication error (bit 6).
    pub const GNSS_ERROR: u8 = 1 << 3;
    /// Heading aligned to / aided by the GNSS compass (bit 8).
    pub const GNSS_HEADING_INS: u8 = 1 << 4;
    /// GNSS compass operational (bit 9).
    pub const GNSS_COMPASS: u8 = 1 << 5;
}

/// INS filter mode (InsStatus bits 0–1).
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InsMode {
    /// Not tracking (compass initialising).
    NotTracking = 0,
    /// Aligning.
    Aligning = 1,
    /// Tracking within specification.
    Tracking = 2,
    /// GNSS lost for more than 45 s.
    GnssLost = 3,
}

impl InsMode {
    /// From InsStatus bits 0–1.
    pub fn from_status(raw: u16) -> Self {
        match raw & 0b11 {
            0 => Self::NotTracking,
            1 => Self::Aligning,
            2 => Self::Tracking,
            _ => Self::GnssLost,
        }
    }
}

/// The VN-300 INS solution at the VN-300's location.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("trolley::InsSolution/v1")]
pub struct InsSolution {
    /// Common header (`sensor_time_ns` = TimeStartup).
    pub header: Header,
    /// GPS time, ns since 1980-01-06; valid with `TIME_GPS`.
    pub time_gps_ns: u64,
    /// Raw InsStatus word as on the wire (reserved bits kept).
    pub status_raw: u16,
    /// [`InsMode`] as u8.
    pub mode: u8,
    /// [`ins_flags`] bits.
    pub status_flags: u8,
    /// Padding (zero).
    pub _reserved: [u8; 4],
    /// Attitude quaternion `[x, y, z, w]`: body FLU → world ENU.
    pub orientation: [f64; 4],
    /// Yaw, pitch, roll, rad, ENU/FLU (yaw 0 = east, CCW positive; pitch positive nose down).
    pub ypr: [f64; 3],
    /// 1σ of roll, pitch, yaw, rad.
    pub attitude_std_rpy: [f64; 3],
    /// Latitude, degrees (WGS-84).
    pub lat_deg: f64,
    /// Longitude, degrees (WGS-84).
    pub lon_deg: f64,
    /// Altitude, m above the ellipsoid.
    pub alt_m: f64,
    /// Velocity, m/s, ENU.
    pub velocity_enu: [f64; 3],
    /// Velocity, m/s, body FLU.
    pub velocity_body: [f64; 3],
    /// Position 1σ, m (isotropic).
    pub position_std: f64,
    /// Velocity 1σ, m/s (isotropic).
    pub velocity_std: f64,
    /// Acceleration without gravity, m/s², body FLU.
    pub linear_accel_body: [f64; 3],
}
impl_message!(InsSolution, "trolley::InsSolution/v1");
