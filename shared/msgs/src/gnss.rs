//! `GnssFix`: one receiver's position/velocity solution.

use crate::header::{Header, impl_message};
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Validity bits of [`GnssFix`] (`header.valid`).
pub mod gnss_valid {
    /// `fix_type` and `num_sats` are valid.
    pub const FIX: u32 = 1 << 0;
    /// `lat_deg`, `lon_deg`, `alt_m` are valid (and the fix type is ≥ 2D).
    pub const POSITION: u32 = 1 << 1;
    /// `velocity_enu` is valid.
    pub const VELOCITY: u32 = 1 << 2;
    /// `position_std_enu` is valid.
    pub const POSITION_STD: u32 = 1 << 3;
    /// `velocity_std` is valid.
    pub const VELOCITY_STD: u32 = 1 << 4;
    /// `dop` is valid.
    pub const DOP: u32 = 1 << 5;
    /// `tow_ns` and `week` are valid (receiver TimeInfo says so).
    pub const TIME: u32 = 1 << 6;
}

/// GNSS fix type, as the VN-300 reports it.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GnssFixType {
    /// No fix.
    NoFix = 0,
    /// Time only.
    TimeOnly = 1,
    /// 2D fix.
    Fix2D = 2,
    /// 3D fix.
    Fix3D = 3,
    /// SBAS-aided 3D fix.
    Sbas = 4,
    /// RTK float.
    RtkFloat = 7,
    /// RTK fixed.
    RtkFixed = 8,
}

impl GnssFixType {
    /// Decodes the wire value; unknown values give `None`.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::NoFix,
            1 => Self::TimeOnly,
            2 => Self::Fix2D,
            3 => Self::Fix3D,
            4 => Self::Sbas,
            7 => Self::RtkFloat,
            8 => Self::RtkFixed,
            _ => return None,
        })
    }

    /// True for fixes that carry a usable position (2D or better).
    pub fn has_position(v: u8) -> bool {
        matches!(Self::from_u8(v), Some(f) if f as u8 >= 2)
    }
}

/// One GNSS receiver's solution. `header.source` = 1 for receiver A (GNSS1), 2 for B (GNSS2).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("trolley::GnssFix/v1")]
pub struct GnssFix {
    /// Common header (`source` = receiver number).
    pub header: Header,
    /// GPS time of week of the solution, ns.
    pub tow_ns: u64,
    /// GPS week number.
    pub week: u16,
    /// Fix type ([`GnssFixType`] as u8).
    pub fix_type: u8,
    /// Satellites used.
    pub num_sats: u8,
    /// Receiver TimeInfo status bits (bit 0 tow valid, bit 1 week valid, bit 2 UTC valid).
    pub time_status: u8,
    /// GPS−UTC leap seconds, s.
    pub leap_seconds: i8,
    /// Padding (zero).
    pub _reserved: [u8; 2],
    /// Latitude, degrees (WGS-84), of the receiver's antenna.
    pub lat_deg: f64,
    /// Longitude, degrees (WGS-84).
    pub lon_deg: f64,
    /// Altitude, m above the WGS-84 ellipsoid.
    pub alt_m: f64,
    /// Velocity, m/s, ENU.
    pub velocity_enu: [f64; 3],
    /// Position 1σ, m, along east, north, up.
    pub position_std_enu: [f64; 3],
    /// Speed 1σ, m/s (isotropic).
    pub velocity_std: f64,
    /// Dilution of precision: geometric, position, time, vertical, horizontal, north, east.
    pub dop: [f64; 7],
}
impl_message!(GnssFix, "trolley::GnssFix/v1");
