//! trolley's estimator, I/O-free and deterministic: measurements in (with their timestamps),
//! poses out. The live `trolley-estimator` and `trolley replay` run exactly this code.
//!
//! Two filters behind one interface (`dimensions`): a planar EKF at the rear axle
//! ([`planar`], its state in [`planar::state`]), and a 3D strapdown EKF with the IMU as control
//! input ([`strapdown`], [`strapdown::state`]), both over the Kalman core of [`kalman`]. Both are
//! driven by the kinematic bicycle model (PacMOD speed and road-wheel angle), corrected by the
//! VN-300 INS (mode `ins`) or raw GNSS position/velocity and the dual-antenna heading (mode
//! `raw`), with a stationary detector, χ² gating ([`chi2`]), re-anchoring, and roll-back for late
//! measurements. Every configuration key is defined once in the key tables of [`config`].

pub mod chi2;
pub mod config;
mod estimator;
pub mod kalman;
pub mod planar;
pub mod state;
pub mod stationary;
pub mod strapdown;
pub mod tune;

pub use config::{Dimensions, FusionConfig, InvalidSetting, ModeSetting};
pub use estimator::geometry::{self, Mounting};
pub use estimator::{
    AIDS, Aid, AidStatus, Arrival, Calibration, Estimator, InputStatus, LastUpdate, PerAid, Stats,
    Verdict,
};
pub use trolley_clock::SensorClock;
pub use trolley_msgs::{Input, Nanos, PerSource, Source};
