//! Whether a pose may be acted on: its age, the estimator's mode and its timeout flags.

use std::fmt;
use std::time::Duration;
use trolley_msgs::{Header, Pose, PoseMode, now_monotonic_ns, pose_flags};

/// Time since the message was published or received (`header.host_mono_ns`, CLOCK_MONOTONIC,
/// comparable between processes on one host). Zero for a header stamped in the future.
///
/// ```
/// let mut h = trolley_client::Header::default();
/// h.host_mono_ns = trolley_client::now_monotonic_ns();
/// assert!(trolley_client::age(&h).as_secs_f64() < 1.0);
/// ```
pub fn age(header: &Header) -> Duration {
    Duration::from_nanos(now_monotonic_ns().saturating_sub(header.host_mono_ns))
}

/// Why a pose must not be acted on.
///
/// ```
/// let why = trolley_client::Unusable::Stale { age_s: 0.12 };
/// assert_eq!(why.to_string(), "stale: 120.0 ms old");
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Unusable {
    /// Older than [`PoseCheck::max_age`]: the estimator is late, stopped or gone.
    Stale {
        /// The pose's age, s.
        age_s: f64,
    },
    /// The filter has no datum or no heading yet (`INITIALIZING` flag or mode).
    Initializing,
    /// An input the pose depends on timed out (the `*_TIMEOUT` bits of `flags` that the check
    /// treats as fatal).
    InputTimedOut {
        /// The timeout bits set.
        flags: u32,
    },
    /// The estimator fell back to dead reckoning and the check does not accept it.
    DeadReckoning,
}

impl fmt::Display for Unusable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Unusable::Stale { age_s } => write!(f, "stale: {:.1} ms old", age_s * 1e3),
            Unusable::Initializing => f.write_str("estimator initialising"),
            Unusable::InputTimedOut { flags } => write!(f, "input timed out (flags {flags:#x})"),
            Unusable::DeadReckoning => f.write_str("dead reckoning only"),
        }
    }
}

impl std::error::Error for Unusable {}

/// The rules a controller applies before acting on a pose.
///
/// The defaults: at most 50 ms old (five periods of the 100 Hz output), initialised, IMU and
/// vehicle inputs alive (without them the pose is a prediction), dead reckoning accepted (the
/// pose is still continuous; its covariance grows).
///
/// ```
/// use trolley_client::{Pose, PoseCheck, PoseMode, Unusable, pose_flags};
/// let mut pose = Pose::default();
/// pose.mode = PoseMode::Ins as u8;
/// pose.header.host_mono_ns = trolley_client::now_monotonic_ns();
/// let check = PoseCheck::default();
/// assert_eq!(check.verdict(&pose), Ok(()));
/// pose.flags |= pose_flags::INITIALIZING;
/// assert_eq!(check.verdict(&pose), Err(Unusable::Initializing));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseCheck {
    /// Oldest pose acted on.
    pub max_age: Duration,
    /// Timeout bits of [`pose_flags`] that make a pose unusable.
    pub fatal_timeouts: u32,
    /// Whether a dead-reckoning pose is acceptable.
    pub accept_dead_reckoning: bool,
}

impl Default for PoseCheck {
    fn default() -> Self {
        PoseCheck {
            max_age: Duration::from_millis(50),
            fatal_timeouts: pose_flags::IMU_TIMEOUT | pose_flags::VEHICLE_TIMEOUT,
            accept_dead_reckoning: true,
        }
    }
}

impl PoseCheck {
    /// `Ok(())` when the pose may be acted on now, else the first reason it may not (stale
    /// first: an old pose's other fields say nothing about now).
    ///
    /// ```
    /// use std::time::Duration;
    /// use trolley_client::{Pose, PoseCheck, PoseMode, Unusable};
    /// let mut pose = Pose::default();
    /// pose.mode = PoseMode::Ins as u8;
    /// pose.header.host_mono_ns = trolley_client::now_monotonic_ns() - 200_000_000;
    /// assert!(matches!(PoseCheck::default().verdict(&pose), Err(Unusable::Stale { .. })));
    /// let lax = PoseCheck { max_age: Duration::from_secs(1), ..PoseCheck::default() };
    /// assert_eq!(lax.verdict(&pose), Ok(()));
    /// ```
    pub fn verdict(&self, pose: &Pose) -> Result<(), Unusable> {
        let age = age(&pose.header);
        if age > self.max_age {
            return Err(Unusable::Stale {
                age_s: age.as_secs_f64(),
            });
        }
        let mode = PoseMode::from_u8(pose.mode);
        if pose.flags & pose_flags::INITIALIZING != 0 || mode == PoseMode::Initializing {
            return Err(Unusable::Initializing);
        }
        let timed_out = pose.flags & self.fatal_timeouts;
        if timed_out != 0 {
            return Err(Unusable::InputTimedOut { flags: timed_out });
        }
        if mode == PoseMode::DeadReckoning && !self.accept_dead_reckoning {
            return Err(Unusable::DeadReckoning);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fresh(mode: PoseMode) -> Pose {
        let mut p = Pose {
            mode: mode as u8,
            ..Pose::default()
        };
        p.header.host_mono_ns = now_monotonic_ns();
        p
    }

    #[test]
    fn fatal_timeouts_and_dead_reckoning_follow_the_settings() {
        let check = PoseCheck::default();
        let mut p = fresh(PoseMode::Ins);
        p.flags = pose_flags::GNSS_TIMEOUT | pose_flags::INS_TIMEOUT;
        assert_eq!(check.verdict(&p), Ok(()), "absolute inputs may pause");
        p.flags |= pose_flags::VEHICLE_TIMEOUT;
        assert_eq!(
            check.verdict(&p),
            Err(Unusable::InputTimedOut {
                flags: pose_flags::VEHICLE_TIMEOUT
            })
        );
        let dr = fresh(PoseMode::DeadReckoning);
        assert_eq!(check.verdict(&dr), Ok(()));
        let strict = PoseCheck {
            accept_dead_reckoning: false,
            ..check
        };
        assert_eq!(strict.verdict(&dr), Err(Unusable::DeadReckoning));
        assert_eq!(
            check.verdict(&fresh(PoseMode::Initializing)),
            Err(Unusable::Initializing)
        );
    }

    #[test]
    fn a_future_stamp_has_zero_age() {
        let h = Header {
            host_mono_ns: now_monotonic_ns() + 1_000_000_000,
            ..Header::default()
        };
        assert_eq!(age(&h), Duration::ZERO);
    }
}
