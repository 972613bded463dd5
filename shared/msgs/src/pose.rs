//! `Pose`: the fused output of the estimator.

use crate::header::{Header, impl_message};
use iceoryx2::prelude::ZeroCopySend;
use serde::Serialize;

/// Bits of [`Pose::flags`] (also the `flags` column of `poses.csv`).
pub mod pose_flags {
    /// The stationary detector says the cart stands still.
    pub const STATIONARY: u32 = 1 << 0;
    /// The last GNSS measurement was rejected by the gate.
    pub const GNSS_REJECTED: u32 = 1 << 1;
    /// The last INS measurement was rejected by the gate.
    pub const INS_REJECTED: u32 = 1 << 2;
    /// The IMU input timed out.
    pub const IMU_TIMEOUT: u32 = 1 << 3;
    /// The GNSS input timed out.
    pub const GNSS_TIMEOUT: u32 = 1 << 4;
    /// The INS input timed out.
    pub const INS_TIMEOUT: u32 = 1 << 5;
    /// The vehicle-state input timed out.
    pub const VEHICLE_TIMEOUT: u32 = 1 << 6;
    /// The filter re-anchored to GNSS after a run of rejections.
    pub const REANCHORED: u32 = 1 << 7;
    /// The filter is still initialising (no datum or no heading yet); values are not usable.
    pub const INITIALIZING: u32 = 1 << 8;
    /// 3D filter (otherwise planar 2D).
    pub const THREE_D: u32 = 1 << 9;
}

/// Index of each input in [`Pose::input_host_mono_ns`] / [`Pose::input_seq`].
pub mod pose_inputs {
    /// IMU samples.
    pub const IMU: usize = 0;
    /// GNSS fixes.
    pub const GNSS: usize = 1;
    /// INS solutions.
    pub const INS: usize = 2;
    /// Vehicle state.
    pub const VEHICLE: usize = 3;
}

/// Estimator mode.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseMode {
    /// Not initialised.
    Initializing = 0,
    /// VN-300 INS + vehicle model.
    Ins = 1,
    /// Raw IMU + raw GNSS + vehicle model.
    Raw = 2,
    /// Vehicle model (+ IMU) only.
    DeadReckoning = 3,
}

impl PoseMode {
    /// The mode name used in `poses.csv` and the configuration.
    pub fn name(self) -> &'static str {
        match self {
            PoseMode::Initializing => "initializing",
            PoseMode::Ins => "ins",
            PoseMode::Raw => "raw",
            PoseMode::DeadReckoning => "dead_reckoning",
        }
    }

    /// From the wire value.
    pub fn from_u8(v: u8) -> Self {
        match v {
            1 => PoseMode::Ins,
            2 => PoseMode::Raw,
            3 => PoseMode::DeadReckoning,
            _ => PoseMode::Initializing,
        }
    }
}

/// The fused pose of the cart's reference point (rear-axle centre unless configured otherwise).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize)]
#[type_name("trolley::Pose/v1")]
pub struct Pose {
    /// Common header (`sensor_time_ns` = filter time, host monotonic ns; `host_*` = publish time).
    pub header: Header,
    /// Datum (origin of the ENU frame): latitude deg, longitude deg, altitude m (ellipsoid).
    pub datum_lla: [f64; 3],
    /// Latitude, degrees (WGS-84).
    pub lat_deg: f64,
    /// Longitude, degrees (WGS-84).
    pub lon_deg: f64,
    /// Altitude, m above the ellipsoid.
    pub alt_m: f64,
    /// Position, m, ENU relative to the datum.
    pub position_enu: [f64; 3],
    /// Orientation quaternion `[x, y, z, w]`: body FLU → world ENU.
    pub orientation: [f64; 4],
    /// Yaw, pitch, roll, rad (yaw 0 = east, CCW positive).
    pub ypr: [f64; 3],
    /// Velocity, m/s, ENU.
    pub velocity_enu: [f64; 3],
    /// Angular rate, rad/s, body FLU.
    pub angular_rate_body: [f64; 3],
    /// Pose covariance, row-major 6×6 over (east, north, up, roll, pitch, yaw): m², rad², m·rad.
    pub pose_covariance: [[f64; 6]; 6],
    /// Twist covariance, row-major 6×6 over (v_east, v_north, v_up, ω_x, ω_y, ω_z).
    pub velocity_covariance: [[f64; 6]; 6],
    /// Host receive time (CLOCK_MONOTONIC ns: the input's `header.host_mono_ns`) of the newest
    /// sample of each input included ([`pose_inputs`]).
    pub input_host_mono_ns: [u64; 4],
    /// Header `seq` of the newest sample of each input included.
    pub input_seq: [u64; 4],
    /// [`pose_flags`] bits.
    pub flags: u32,
    /// [`PoseMode`] as u8.
    pub mode: u8,
    /// Padding (zero).
    pub _reserved: [u8; 3],
}
impl_message!(Pose, "trolley::Pose/v1");
