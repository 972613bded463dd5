//! `VehicleState`: the drive-by-wire view of the cart from the PacMOD reports.

use crate::header::{Header, impl_message};
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Index of each signal in [`VehicleState::signal_time_ns`], and its bit in `header.valid`
/// (`1 << index`: the signal has been received at least once) and in `stale` (`1 << index`:
/// not received for 3 report periods).
pub mod vehicle_signal {
    /// Steering report (steering-wheel angles).
    pub const STEERING: usize = 0;
    /// Vehicle speed report.
    pub const SPEED: usize = 1;
    /// Wheel speed report.
    pub const WHEEL_SPEED: usize = 2;
    /// Brake report.
    pub const BRAKE: usize = 3;
    /// Accelerator report.
    pub const ACCEL: usize = 4;
    /// Shift (gear) report.
    pub const SHIFT: usize = 5;
    /// Global report (enable, override, faults).
    pub const GLOBAL: usize = 6;
    /// Yaw-rate report.
    pub const YAW_RATE: usize = 7;
    /// Number of tracked signals.
    pub const COUNT: usize = 8;
}

/// One vehicle signal, typed: its index in `signal_time_ns` (the [`vehicle_signal`] constants)
/// and its bit, `1 << index`, in `header.valid` and `stale`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Signal {
    /// Steering report.
    Steering = vehicle_signal::STEERING as u8,
    /// Vehicle speed report.
    Speed = vehicle_signal::SPEED as u8,
    /// Wheel speed report.
    WheelSpeed = vehicle_signal::WHEEL_SPEED as u8,
    /// Brake report.
    Brake = vehicle_signal::BRAKE as u8,
    /// Accelerator report.
    Accel = vehicle_signal::ACCEL as u8,
    /// Shift (gear) report.
    Shift = vehicle_signal::SHIFT as u8,
    /// Global report.
    Global = vehicle_signal::GLOBAL as u8,
    /// Yaw-rate report.
    YawRate = vehicle_signal::YAW_RATE as u8,
}

impl Signal {
    /// Every signal, in index order.
    pub const ALL: [Signal; vehicle_signal::COUNT] = [
        Signal::Steering,
        Signal::Speed,
        Signal::WheelSpeed,
        Signal::Brake,
        Signal::Accel,
        Signal::Shift,
        Signal::Global,
        Signal::YawRate,
    ];

    /// Its index in [`VehicleState::signal_time_ns`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Its bit in `header.valid` and `stale`.
    pub const fn bit(self) -> u32 {
        1 << self as u32
    }

    /// The set of `signals`.
    pub const fn set(signals: &[Signal]) -> u32 {
        let mut bits = 0;
        let mut k = 0;
        while k < signals.len() {
            bits |= signals[k].bit();
            k += 1;
        }
        bits
    }
}

/// Bits of [`VehicleState::flags`].
pub mod vehicle_flags {
    /// PacMOD enabled (by-wire control active).
    pub const ENABLED: u32 = 1 << 0;
    /// A driver override is active on some system.
    pub const OVERRIDE: u32 = 1 << 1;
    /// Some system reports a fault (input, output or command-timeout fault).
    pub const FAULT: u32 = 1 << 2;
    /// A command timeout is reported.
    pub const COMMAND_TIMEOUT: u32 = 1 << 3;
    /// The vehicle speed signal is marked valid by PacMOD.
    pub const SPEED_VALID: u32 = 1 << 4;
    /// The CAN bus is in an error state (bus-off / error passive / interface down).
    pub const BUS_ERROR: u32 = 1 << 5;
    /// `speed_mps` was reported unsigned and is negative because the shift report says
    /// reverse.
    pub const SPEED_SIGN_FROM_GEAR: u32 = 1 << 6;
}

/// Gear as reported by the shift report.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gear {
    /// Park.
    Park = 0,
    /// Reverse.
    Reverse = 1,
    /// Neutral.
    Neutral = 2,
    /// Forward / drive.
    Forward = 3,
    /// Low.
    Low = 4,
    /// Unknown or not reported.
    Unknown = 255,
}

impl Gear {
    /// The gear of its code (`VehicleState::gear`).
    pub fn from_code(code: u8) -> Gear {
        [
            Gear::Park,
            Gear::Reverse,
            Gear::Neutral,
            Gear::Forward,
            Gear::Low,
        ]
        .into_iter()
        .find(|g| *g as u8 == code)
        .unwrap_or(Gear::Unknown)
    }

    /// A reported speed (m/s) with this gear's sign, and whether the gear changed it: negative
    /// in reverse when it was reported unsigned (a PacMOD 2 reports +2 m/s while reversing); a
    /// negative report keeps its sign.
    pub fn sign_speed(self, reported: f64) -> (f64, bool) {
        if self == Gear::Reverse && reported > 0.0 {
            (-reported, true)
        } else {
            (reported, false)
        }
    }
}

/// The cart's drive-by-wire state. Angles CCW positive (left turn positive), rad.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("trolley::VehicleState/v1")]
pub struct VehicleState {
    /// Common header (`host_*` = receive time of the newest frame in this update).
    pub header: Header,
    /// Steering-wheel angle from the driver's hand (manual input), rad, CCW positive.
    pub steering_wheel_manual_rad: f64,
    /// Steering-wheel angle commanded by the controller, rad.
    pub steering_wheel_commanded_rad: f64,
    /// Steering-wheel angle measured at the actuator (output), rad.
    pub steering_wheel_output_rad: f64,
    /// Road-wheel (bicycle) angle from the steering map, rad, CCW positive.
    pub road_wheel_angle_rad: f64,
    /// Vehicle speed, m/s, signed (negative when reversing).
    pub speed_mps: f64,
    /// Wheel speeds front-left, front-right, rear-left, rear-right, m/s (as reported).
    pub wheel_speed_mps: [f64; 4],
    /// Brake output, 0..1.
    pub brake: f64,
    /// Accelerator output, 0..1.
    pub accelerator: f64,
    /// Yaw rate from the PacMOD yaw-rate report, rad/s, CCW positive.
    pub yaw_rate_rps: f64,
    /// Host CLOCK_MONOTONIC ns of the last receipt of each signal ([`vehicle_signal`]); 0 = never.
    pub signal_time_ns: [u64; 8],
    /// [`vehicle_flags`] bits.
    pub flags: u32,
    /// Stale signals: bit `1 << index` of [`vehicle_signal`].
    pub stale: u32,
    /// [`Gear`] as u8.
    pub gear: u8,
    /// PacMOD protocol generation: 2 or 3 (0 = not yet known).
    pub protocol: u8,
    /// Padding (zero).
    pub _reserved: [u8; 6],
}
impl_message!(VehicleState, "trolley::VehicleState/v1");

impl VehicleState {
    /// The report carries `s` (its bit in `header.valid`).
    pub fn reports(&self, s: Signal) -> bool {
        self.header.valid & s.bit() != 0
    }

    /// The report carries `s` and it is not stale.
    pub fn fresh(&self, s: Signal) -> bool {
        self.reports(s) && self.stale & s.bit() == 0
    }
}

impl Default for VehicleState {
    fn default() -> Self {
        VehicleState {
            header: Header::default(),
            steering_wheel_manual_rad: 0.0,
            steering_wheel_commanded_rad: 0.0,
            steering_wheel_output_rad: 0.0,
            road_wheel_angle_rad: 0.0,
            speed_mps: 0.0,
            wheel_speed_mps: [0.0; 4],
            brake: 0.0,
            accelerator: 0.0,
            yaw_rate_rps: 0.0,
            signal_time_ns: [0; 8],
            flags: 0,
            stale: 0,
            gear: Gear::Unknown as u8,
            protocol: 0,
            _reserved: [0; 6],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signals_are_the_contract_indices_and_bits() {
        for (k, s) in Signal::ALL.iter().enumerate() {
            assert_eq!((s.index(), s.bit()), (k, 1 << k));
        }
        let mut v = VehicleState::default();
        v.header.valid = Signal::set(&[Signal::Speed, Signal::Steering]);
        v.stale = Signal::Steering.bit();
        assert!(v.reports(Signal::Speed) && v.fresh(Signal::Speed));
        assert!(v.reports(Signal::Steering) && !v.fresh(Signal::Steering));
        assert!(!v.reports(Signal::Shift));
    }

    #[test]
    fn the_gear_signs_an_unsigned_speed_and_a_negative_one_keeps_its_sign() {
        assert_eq!(Gear::Reverse.sign_speed(1.5), (-1.5, true));
        assert_eq!(Gear::Reverse.sign_speed(-1.5), (-1.5, false));
        assert_eq!(Gear::Forward.sign_speed(1.5), (1.5, false));
        assert_eq!(Gear::from_code(1), Gear::Reverse);
        assert_eq!(Gear::from_code(9), Gear::Unknown);
    }
}
