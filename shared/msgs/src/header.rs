//! The common header that starts every trolley message.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Common header of every message. 40 bytes.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("trolley::Header/v1")]
pub struct Header {
    /// Sequence number per publisher, starting at 0 when the publisher starts; set by the bus.
    pub seq: u64,
    /// The sensor's own clock in ns, where it has one (VN-300: TimeStartup, ns since power-up);
    /// for derived messages (pose) the filter time in ns of the host monotonic clock; 0 = none.
    pub sensor_time_ns: u64,
    /// Host receive time, CLOCK_MONOTONIC ns (system-wide on Linux, comparable across processes):
    /// for driver messages the moment the last byte of the source packet/frame was read.
    pub host_mono_ns: u64,
    /// Host receive time, CLOCK_REALTIME ns since the Unix epoch (same instant as `host_mono_ns`).
    pub host_real_ns: u64,
    /// Validity bits; their meaning is given by each message (`imu_valid`, `gnss_valid`, …).
    pub valid: u32,
    /// Source index: GNSS receiver (1 = antenna A, 2 = antenna B); 0 where there is one source.
    pub source: u32,
}

impl Header {
    /// A header stamped now (both host clocks) with the given sensor time.
    pub fn stamped_now(sensor_time_ns: u64) -> Self {
        Header {
            sensor_time_ns,
            host_mono_ns: now_monotonic_ns(),
            host_real_ns: now_realtime_ns(),
            ..Header::default()
        }
    }

    /// True when every bit of `bits` is set in `valid`.
    pub fn has(&self, bits: u32) -> bool {
        self.valid & bits == bits
    }
}

/// A trolley message: a payload with a [`Header`] and a fixed, versioned type name.
pub trait Message: ZeroCopySend + std::fmt::Debug + Copy + Default + Serialize + 'static {
    /// The versioned type name, e.g. `trolley::Pose/v1` (equal to `ZeroCopySend::type_name()`).
    const TYPE_NAME: &'static str;
    /// The common header.
    fn header(&self) -> &Header;
    /// The common header, mutable.
    fn header_mut(&mut self) -> &mut Header;
}

macro_rules! impl_message {
    ($ty:ty, $name:literal) => {
        impl $crate::header::Message for $ty {
            const TYPE_NAME: &'static str = $name;
            fn header(&self) -> &$crate::header::Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut $crate::header::Header {
                &mut self.header
            }
        }
    };
}
pub(crate) use impl_message;

fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid clock id and a valid, writable timespec; clock_gettime has no other
    // preconditions. Both clocks always exist on Linux.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

/// CLOCK_MONOTONIC in ns (system-wide: comparable between processes).
pub fn now_monotonic_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// CLOCK_REALTIME in ns since the Unix epoch.
pub fn now_realtime_ns() -> u64 {
    clock_ns(libc::CLOCK_REALTIME)
}
