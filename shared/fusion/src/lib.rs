//! trolley's estimator, I/O-free and deterministic: measurements in (with their timestamps),
//! poses out. The live `trolley-estimator` and `trolley replay` run exactly this code.
//!
//! Two filters behind one estimator (`dimensions`): a planar EKF over
//! `[e, n, θ, v, ω, b_g, s, δ₀]` at the rear axle ([`ekf`]), and a 3D strapdown EKF over
//! `[p, v, φ, θ, ψ, b_a, b_g, s, δ₀]` with the IMU as control input ([`strapdown`]). Both are
//! driven by the kinematic bicycle model (PacMOD speed and road-wheel angle), corrected by the
//! VN-300 INS (mode `ins`) or raw GNSS position/velocity and the dual-antenna heading (mode
//! `raw`), with a stationary detector, χ² gating, re-anchoring, and roll-back for late
//! measurements.

pub mod config;
pub mod ekf;
mod estimator;
pub mod planar;
pub mod stationary;
pub mod strapdown;
pub mod tune;

pub use config::{Dimensions, FusionConfig, InvalidSetting, ModeSetting};
pub use estimator::{Estimator, Stats, UpdateStats};
pub use trolley_clock::SensorClock;
pub use trolley_msgs::Input;
