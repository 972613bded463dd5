//! [`Nanos`]: a time or a span on a nanosecond clock — the one place where seconds become
//! nanoseconds and back.
//!
//! Every message stamps its instants in nanoseconds (`Header::host_mono_ns`, CLOCK_MONOTONIC;
//! `sensor_time_ns`, the sensor's clock); configuration gives durations in seconds. Code that
//! mixes the two goes through this type instead of writing `1e9` and `1e-9` itself.

use std::ops::{Add, AddAssign, Sub};

/// Nanoseconds: an instant on one clock (CLOCK_MONOTONIC unless said otherwise) or the span
/// between two. Arithmetic saturates: a span never goes negative, an instant never wraps.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Nanos(pub u64);

impl Nanos {
    /// Zero: the clock's origin, or no time at all.
    pub const ZERO: Nanos = Nanos(0);
    /// One second.
    pub const SECOND: Nanos = Nanos(1_000_000_000);
    /// The latest instant (as "never" in a comparison).
    pub const MAX: Nanos = Nanos(u64::MAX);

    /// `s` seconds, truncated to whole nanoseconds; negative or NaN is zero, beyond the range
    /// is [`Nanos::MAX`] (configuration is validated before it gets here).
    pub fn from_secs(s: f64) -> Nanos {
        Nanos((s * 1e9) as u64)
    }

    /// The period of a rate of `hz`, truncated to whole nanoseconds.
    pub fn period_of(hz: f64) -> Nanos {
        Nanos((1e9 / hz) as u64)
    }

    /// `ms` milliseconds.
    pub const fn from_millis(ms: u64) -> Nanos {
        Nanos(ms * 1_000_000)
    }

    /// In seconds.
    pub fn secs(self) -> f64 {
        self.0 as f64 * 1e-9
    }

    /// The nanoseconds.
    pub const fn ns(self) -> u64 {
        self.0
    }

    /// The span from `earlier` to `self`, zero when `earlier` is later.
    pub fn since(self, earlier: Nanos) -> Nanos {
        Nanos(self.0.saturating_sub(earlier.0))
    }

    /// `self + span`, saturating.
    pub fn saturating_add(self, span: Nanos) -> Nanos {
        Nanos(self.0.saturating_add(span.0))
    }

    /// `self − span`, saturating at zero.
    pub fn saturating_sub(self, span: Nanos) -> Nanos {
        Nanos(self.0.saturating_sub(span.0))
    }

    /// The span between the two instants, whichever is later.
    pub fn abs_diff(self, other: Nanos) -> Nanos {
        Nanos(self.0.abs_diff(other.0))
    }
}

impl Add for Nanos {
    type Output = Nanos;
    fn add(self, span: Nanos) -> Nanos {
        self.saturating_add(span)
    }
}

impl AddAssign for Nanos {
    fn add_assign(&mut self, span: Nanos) {
        *self = *self + span;
    }
}

impl Sub for Nanos {
    type Output = Nanos;
    /// The span from `earlier` to `self` (zero when `earlier` is later).
    fn sub(self, earlier: Nanos) -> Nanos {
        self.since(earlier)
    }
}

impl From<std::time::Duration> for Nanos {
    fn from(d: std::time::Duration) -> Nanos {
        Nanos(u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
    }
}

impl std::fmt::Display for Nanos {
    /// Seconds with nine decimals.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}.{:09} s",
            self.0 / 1_000_000_000,
            self.0 % 1_000_000_000
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_convert_as_the_filter_always_did() {
        // (s · 1e9) as u64 truncates; ns · 1e-9 back.
        assert_eq!(Nanos::from_secs(0.06), Nanos(60_000_000));
        assert_eq!(Nanos::from_secs(1.5e-9), Nanos(1));
        assert_eq!(Nanos::from_secs(-1.0), Nanos::ZERO);
        assert_eq!(Nanos::from_secs(f64::NAN), Nanos::ZERO);
        assert_eq!(Nanos::from_secs(1e300), Nanos::MAX);
        assert_eq!(Nanos(2_500_000_000).secs(), 2.5);
        assert_eq!(Nanos::from_millis(20), Nanos(20_000_000));
        assert_eq!(Nanos::period_of(100.0), Nanos(10_000_000));
    }

    #[test]
    fn arithmetic_saturates() {
        assert_eq!(Nanos(5) - Nanos(7), Nanos::ZERO);
        assert_eq!(Nanos(7) - Nanos(5), Nanos(2));
        assert_eq!(Nanos::MAX + Nanos(1), Nanos::MAX);
        assert_eq!(Nanos(3).abs_diff(Nanos(10)), Nanos(7));
        assert_eq!(Nanos(1_000_000_001).to_string(), "1.000000001 s");
    }
}
