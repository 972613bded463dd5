//! The memory layout of every message, as data: each struct's size, alignment and fields
//! (name, offset, size, Rust type). The tests check that the fields tile the struct exactly —
//! no implicit padding anywhere, which is what lets C, C++ and Python mirror the layout field
//! for field — and the C/C++ header and the Python mirrors are checked against these tables.

use crate::{
    AidRecord, CalibrationRecord, EstimatorStatus, GnssFix, Header, Health, ImuSample, InputRecord,
    InsSolution, Message, Metric, Pose, VehicleState,
};
use core::mem::{align_of, offset_of, size_of};

/// One field of a message struct.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    /// Field name.
    pub name: &'static str,
    /// Byte offset from the start of the struct.
    pub offset: usize,
    /// Size in bytes.
    pub size: usize,
    /// Its Rust type as written (`f64`, `[f64; 3]`, `Header`, `[Metric; MAX_METRICS]`).
    pub ty: &'static str,
}

/// The layout of one `#[repr(C)]` struct.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Rust struct name.
    pub name: &'static str,
    /// The versioned type name on the bus (`trolley::Pose/v1`), empty for embedded structs.
    pub type_name: &'static str,
    /// `size_of`.
    pub size: usize,
    /// `align_of`.
    pub align: usize,
    /// Fields in declaration order.
    pub fields: &'static [Field],
}

macro_rules! layout {
    ($t:ident, $type_name:expr, { $($f:ident : $ft:ty),* $(,)? }) => {
        Layout {
            name: stringify!($t),
            type_name: $type_name,
            size: size_of::<$t>(),
            align: align_of::<$t>(),
            fields: &[$(Field {
                name: stringify!($f),
                offset: offset_of!($t, $f),
                size: size_of::<$ft>(),
                ty: stringify!($ft),
            }),*],
        }
    };
}

/// [`Header`].
pub const HEADER: Layout = layout!(Header, "", {
    seq: u64, sensor_time_ns: u64, host_mono_ns: u64, host_real_ns: u64, valid: u32, source: u32,
});

/// [`ImuSample`].
pub const IMU_SAMPLE: Layout = layout!(ImuSample, ImuSample::TYPE_NAME, {
    header: Header, accel: [f64; 3], gyro: [f64; 3], delta_theta: [f64; 3],
    delta_velocity: [f64; 3], delta_time_s: f64, temperature_c: f64, pressure_pa: f64,
    time_gps_ns: u64,
});

/// [`GnssFix`].
pub const GNSS_FIX: Layout = layout!(GnssFix, GnssFix::TYPE_NAME, {
    header: Header, tow_ns: u64, week: u16, fix_type: u8, num_sats: u8, time_status: u8,
    leap_seconds: i8, _reserved: [u8; 2], lat_deg: f64, lon_deg: f64, alt_m: f64,
    velocity_enu: [f64; 3], position_std_enu: [f64; 3], velocity_std: f64, dop: [f64; 7],
});

/// [`InsSolution`].
pub const INS_SOLUTION: Layout = layout!(InsSolution, InsSolution::TYPE_NAME, {
    header: Header, time_gps_ns: u64, status_raw: u16, mode: u8, status_flags: u8,
    _reserved: [u8; 4], orientation: [f64; 4], ypr: [f64; 3], attitude_std_rpy: [f64; 3],
    lat_deg: f64, lon_deg: f64, alt_m: f64, velocity_enu: [f64; 3], velocity_body: [f64; 3],
    position_std: f64, velocity_std: f64, linear_accel_body: [f64; 3],
});

/// [`VehicleState`].
pub const VEHICLE_STATE: Layout = layout!(VehicleState, VehicleState::TYPE_NAME, {
    header: Header, steering_wheel_manual_rad: f64, steering_wheel_commanded_rad: f64,
    steering_wheel_output_rad: f64, road_wheel_angle_rad: f64, speed_mps: f64,
    wheel_speed_mps: [f64; 4], brake: f64, accelerator: f64, yaw_rate_rps: f64,
    signal_time_ns: [u64; 8], flags: u32, stale: u32, gear: u8, protocol: u8,
    _reserved: [u8; 6],
});

/// [`Pose`].
pub const POSE: Layout = layout!(Pose, Pose::TYPE_NAME, {
    header: Header, datum_lla: [f64; 3], lat_deg: f64, lon_deg: f64, alt_m: f64,
    position_enu: [f64; 3], orientation: [f64; 4], ypr: [f64; 3], velocity_enu: [f64; 3],
    angular_rate_body: [f64; 3], pose_covariance: [[f64; 6]; 6],
    velocity_covariance: [[f64; 6]; 6], input_host_mono_ns: [u64; 4], input_seq: [u64; 4],
    flags: u32, mode: u8, _reserved: [u8; 3],
});

/// [`Metric`].
pub const METRIC: Layout = layout!(Metric, "", { name: [u8; 24], value: f64 });

/// [`Health`].
pub const HEALTH: Layout = layout!(Health, Health::TYPE_NAME, {
    header: Header, process: [u8; 32], pid: u32, state: u32, uptime_s: f64,
    last_error_age_s: f64, metric_count: u32, _reserved: u32,
    metrics: [Metric; crate::MAX_METRICS], last_error: [u8; 128],
});

/// [`InputRecord`].
pub const INPUT_RECORD: Layout = layout!(InputRecord, "", {
    received: u64, invalid: u64, too_old: u64, from_future: u64, last_ns: u64,
    last_arrival: u32, publishers: u32,
});

/// [`AidRecord`].
pub const AID_RECORD: Layout = layout!(AidRecord, "", {
    name: [u8; 16], applied: u64, rejected: u64, singular: u64, nis_mean: f64, last_ns: u64,
    innovation: [f64; 3], innovation_variance: [f64; 3], test_ratio: f64, dim: u32,
    last_verdict: u32,
});

/// [`CalibrationRecord`].
pub const CALIBRATION_RECORD: Layout =
    layout!(CalibrationRecord, "", { name: [u8; 24], value: f64, sigma: f64 });

/// [`EstimatorStatus`].
pub const ESTIMATOR_STATUS: Layout = layout!(EstimatorStatus, EstimatorStatus::TYPE_NAME, {
    header: Header, inputs: [InputRecord; 4], aid_count: u32, calibration_count: u32,
    speed_sign: u32, reversing: u32, aids: [AidRecord; crate::MAX_AIDS], calibration: [CalibrationRecord; crate::MAX_CALIBRATION],
});

/// Every layout: the embedded structs first, then the seven bus payloads.
pub const ALL: [Layout; 12] = [
    HEADER,
    METRIC,
    INPUT_RECORD,
    AID_RECORD,
    CALIBRATION_RECORD,
    IMU_SAMPLE,
    GNSS_FIX,
    INS_SOLUTION,
    VEHICLE_STATE,
    POSE,
    HEALTH,
    ESTIMATOR_STATUS,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_tile_every_struct_without_padding() {
        for l in ALL {
            let mut end = 0;
            for f in l.fields {
                assert_eq!(
                    f.offset, end,
                    "{}.{}: at {} but the previous field ends at {end} (implicit padding)",
                    l.name, f.name, f.offset
                );
                end = f.offset + f.size;
            }
            assert_eq!(
                end, l.size,
                "{}: fields end at {end}, struct is {}",
                l.name, l.size
            );
            assert_eq!(l.align, 8, "{}", l.name);
        }
    }

    #[test]
    fn a_gap_or_a_missing_field_would_be_caught() {
        // The check above on a deliberately incomplete table: Pose without `flags`.
        let fields: Vec<Field> = POSE
            .fields
            .iter()
            .filter(|f| f.name != "flags")
            .copied()
            .collect();
        let ends_contiguously = fields
            .windows(2)
            .all(|w| w[0].offset + w[0].size == w[1].offset);
        assert!(!ends_contiguously);
    }
}
