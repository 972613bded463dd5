//! [`Input`]: any one of the estimator's four input messages, as captures, records and the
//! live subscribers hand them on.

use crate::{GnssFix, Header, ImuSample, InsSolution, VehicleState, pose_inputs};

/// One measurement of any kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Input {
    /// IMU sample.
    Imu(ImuSample),
    /// GNSS fix.
    Gnss(GnssFix),
    /// INS solution.
    Ins(InsSolution),
    /// Vehicle state.
    Vehicle(VehicleState),
}

impl Input {
    /// Fixed order of inputs with equal timestamps (deterministic processing): IMU, vehicle,
    /// INS, GNSS.
    pub fn priority(&self) -> u8 {
        match self {
            Input::Imu(_) => 0,
            Input::Vehicle(_) => 1,
            Input::Ins(_) => 2,
            Input::Gnss(_) => 3,
        }
    }

    /// Its index in the pose's per-input arrays ([`pose_inputs`]).
    pub fn source(&self) -> usize {
        match self {
            Input::Imu(_) => pose_inputs::IMU,
            Input::Gnss(_) => pose_inputs::GNSS,
            Input::Ins(_) => pose_inputs::INS,
            Input::Vehicle(_) => pose_inputs::VEHICLE,
        }
    }

    /// The message header (times, validity, source).
    pub fn header(&self) -> &Header {
        match self {
            Input::Imu(m) => &m.header,
            Input::Gnss(m) => &m.header,
            Input::Ins(m) => &m.header,
            Input::Vehicle(m) => &m.header,
        }
    }

    /// The message header, to restamp it.
    pub fn header_mut(&mut self) -> &mut Header {
        match self {
            Input::Imu(m) => &mut m.header,
            Input::Gnss(m) => &mut m.header,
            Input::Ins(m) => &mut m.header,
            Input::Vehicle(m) => &mut m.header,
        }
    }
}
