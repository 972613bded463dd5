//! [`Input`]: any one of the estimator's four input messages, as captures, records and the
//! live subscribers hand them on; [`Source`]: which of the four, and [`PerSource`], a value for
//! each.

use crate::{GnssFix, Header, ImuSample, InsSolution, VehicleState, pose_inputs};
use serde::Serialize;

/// Where an input comes from: the four input streams of the estimator, in the order of the
/// pose's per-input arrays ([`pose_inputs`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// IMU samples (`trolley/vn300/imu`).
    Imu,
    /// GNSS fixes (`trolley/vn300/gnss`).
    Gnss,
    /// INS solutions (`trolley/vn300/ins`).
    Ins,
    /// Vehicle state (`trolley/pacmod/vehicle`).
    Vehicle,
}

impl Source {
    /// Every source, in [`pose_inputs`] order.
    pub const ALL: [Source; 4] = [Source::Imu, Source::Gnss, Source::Ins, Source::Vehicle];

    /// Its index in the pose's per-input arrays ([`pose_inputs`]).
    pub const fn index(self) -> usize {
        match self {
            Source::Imu => pose_inputs::IMU,
            Source::Gnss => pose_inputs::GNSS,
            Source::Ins => pose_inputs::INS,
            Source::Vehicle => pose_inputs::VEHICLE,
        }
    }

    /// The short name (`imu`, `gnss`, `ins`, `vehicle`), as in metric names.
    pub const fn name(self) -> &'static str {
        match self {
            Source::Imu => "imu",
            Source::Gnss => "gnss",
            Source::Ins => "ins",
            Source::Vehicle => "vehicle",
        }
    }
}

/// One `T` per [`Source`], indexed by it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct PerSource<T>(pub [T; 4]);

impl<T> PerSource<T> {
    /// `f(source)` for every source.
    pub fn from_fn(mut f: impl FnMut(Source) -> T) -> Self {
        PerSource(Source::ALL.map(&mut f))
    }

    /// (source, value) in [`Source::ALL`] order.
    pub fn iter(&self) -> impl Iterator<Item = (Source, &T)> {
        Source::ALL.into_iter().zip(self.0.iter())
    }

    /// The values in [`Source::ALL`] order.
    pub fn values(&self) -> impl Iterator<Item = &T> {
        self.0.iter()
    }
}

impl<T: Copy + std::iter::Sum<T>> PerSource<T> {
    /// The sum over every source.
    pub fn total(&self) -> T {
        self.0.iter().copied().sum()
    }
}

impl<T> std::ops::Index<Source> for PerSource<T> {
    type Output = T;
    fn index(&self, s: Source) -> &T {
        &self.0[s.index()]
    }
}

impl<T> std::ops::IndexMut<Source> for PerSource<T> {
    fn index_mut(&mut self, s: Source) -> &mut T {
        &mut self.0[s.index()]
    }
}

impl<T: Serialize> Serialize for PerSource<T> {
    /// An object keyed by source name.
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(4))?;
        for (k, v) in self.iter() {
            m.serialize_entry(k.name(), v)?;
        }
        m.end()
    }
}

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

    /// Which input stream it belongs to.
    pub fn source(&self) -> Source {
        match self {
            Input::Imu(_) => Source::Imu,
            Input::Gnss(_) => Source::Gnss,
            Input::Ins(_) => Source::Ins,
            Input::Vehicle(_) => Source::Vehicle,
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
