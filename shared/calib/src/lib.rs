//! The calibration fits (`docs/calibration.md`), I/O-free: what the vehicle model and the estimator
//! need, from a recorded drive.
//!
//! * [`Series`]: the drive as the fits see it (IMU, INS, PacMOD reports on one time base),
//!   built from time-ordered [`trolley_msgs::Input`]s;
//! * [`steering`]: steering ratio, steering-wheel offset, report latency and the quadratic
//!   steering map, by least squares of the bicycle yaw rate against the gyro;
//! * [`imu`]: gyro bias at standstill, accelerometer bias and scale/misalignment by least
//!   squares on the INS velocity;
//! * [`vehicle`]: where the VN-300 and GNSS antenna A sit, the VN-300's mounting yaw, the
//!   wheel-speed scale and latency, by least squares of the one kinematic model.
//!
//! A fit that the data cannot support returns a [`Refusal`] with the reason (`trolley calibrate`
//! prints it and exits 3).

pub mod imu;
pub mod lsq;
mod series;
pub mod steering;
pub mod vehicle;

pub use imu::ImuFit;
pub use series::{GnssRow, ImuRow, InsRow, Series};
pub use steering::{SteeringFit, SteeringMapFit, SteeringReport};

/// The data cannot support the estimate: why (a sentence for the user).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal(pub String);

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Refusal {}

impl From<String> for Refusal {
    fn from(reason: String) -> Self {
        Refusal(reason)
    }
}

impl From<&str> for Refusal {
    fn from(reason: &str) -> Self {
        Refusal(reason.into())
    }
}

/// One curve of a calibration plot: (time s, value) points.
pub type Curve = Vec<(f64, f64)>;
