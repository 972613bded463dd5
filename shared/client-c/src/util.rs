//! Helpers a controller needs beside the data: clocks, a pose's age and verdict, names.

use std::ffi::{CStr, c_char};
use std::time::Duration;
use trolley_client::{Header, Pose, PoseCheck, PoseMode, Unusable};

/// The pose may be acted on.
pub const TROLLEY_POSE_USABLE: i32 = 0;
/// Older than the allowed age: the estimator is late, stopped or gone.
pub const TROLLEY_POSE_STALE: i32 = 1;
/// The filter is still initialising.
pub const TROLLEY_POSE_INITIALIZING: i32 = 2;
/// The IMU or the vehicle input timed out (the pose is only a prediction).
pub const TROLLEY_POSE_INPUT_TIMED_OUT: i32 = 3;

/// The library's version (`"0.1.0"`). Never NULL.
#[unsafe(no_mangle)]
pub extern "C" fn trolley_version() -> *const c_char {
    const V: &CStr =
        match CStr::from_bytes_with_nul(concat!(env!("CARGO_PKG_VERSION"), "\0").as_bytes()) {
            Ok(v) => v,
            Err(_) => c"unknown",
        };
    V.as_ptr()
}

/// CLOCK_MONOTONIC now, ns: the clock of every `header.host_mono_ns`.
#[unsafe(no_mangle)]
pub extern "C" fn trolley_now_monotonic_ns() -> u64 {
    trolley_client::now_monotonic_ns()
}

/// Seconds since `header.host_mono_ns` (0 for a header from the future; NaN for NULL).
///
/// # Safety
/// `header` is NULL or points to a header.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_age_s(header: *const Header) -> f64 {
    // SAFETY: NULL or valid by contract.
    unsafe { header.as_ref() }.map_or(f64::NAN, |h| trolley_client::age(h).as_secs_f64())
}

/// Whether a pose may be acted on, with the client library's default rules (initialised, IMU
/// and vehicle inputs alive, dead reckoning accepted) and at most `max_age_s` old:
/// `TROLLEY_POSE_USABLE` or the first reason it is not (`TROLLEY_POSE_STALE` for NULL).
///
/// # Safety
/// `pose` is NULL or points to a pose.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_pose_verdict(pose: *const Pose, max_age_s: f64) -> i32 {
    // SAFETY: NULL or valid by contract.
    let Some(pose) = (unsafe { pose.as_ref() }) else {
        return TROLLEY_POSE_STALE;
    };
    let check = PoseCheck {
        max_age: Duration::try_from_secs_f64(max_age_s).unwrap_or(Duration::ZERO),
        ..PoseCheck::default()
    };
    match check.verdict(pose) {
        Ok(()) => TROLLEY_POSE_USABLE,
        Err(Unusable::Stale { .. }) => TROLLEY_POSE_STALE,
        Err(Unusable::Initializing) => TROLLEY_POSE_INITIALIZING,
        Err(Unusable::InputTimedOut { .. } | Unusable::DeadReckoning) => {
            TROLLEY_POSE_INPUT_TIMED_OUT
        }
    }
}

/// The name of a `trolley_Pose.mode` value as in `poses.csv` (`"ins"`, `"raw"`,
/// `"dead_reckoning"`, `"initializing"`). Never NULL.
#[unsafe(no_mangle)]
pub extern "C" fn trolley_pose_mode_name(mode: u8) -> *const c_char {
    let name: &'static CStr = match PoseMode::from_u8(mode) {
        PoseMode::Initializing => c"initializing",
        PoseMode::Ins => c"ins",
        PoseMode::Raw => c"raw",
        PoseMode::DeadReckoning => c"dead_reckoning",
    };
    name.as_ptr()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_names_match_the_csv_names() {
        for m in [
            PoseMode::Initializing,
            PoseMode::Ins,
            PoseMode::Raw,
            PoseMode::DeadReckoning,
        ] {
            // SAFETY: never NULL, static.
            let c = unsafe { CStr::from_ptr(trolley_pose_mode_name(m as u8)) };
            assert_eq!(c.to_str().unwrap(), m.name());
        }
    }

    #[test]
    fn verdicts() {
        let mut p = Pose {
            mode: PoseMode::Ins as u8,
            ..Pose::default()
        };
        p.header.host_mono_ns = trolley_now_monotonic_ns();
        // SAFETY: valid pointers to a local.
        unsafe {
            assert_eq!(trolley_pose_verdict(&p, 1.0), TROLLEY_POSE_USABLE);
            p.header.host_mono_ns -= 2_000_000_000;
            assert_eq!(trolley_pose_verdict(&p, 1.0), TROLLEY_POSE_STALE);
            assert_eq!(
                trolley_pose_verdict(std::ptr::null(), 1.0),
                TROLLEY_POSE_STALE
            );
            assert!(trolley_age_s(&p.header) >= 2.0);
        }
    }
}
