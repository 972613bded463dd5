//! What the estimator runs with and never changes: the configuration, the process noise and
//! covariance limits derived from it, the χ² gates, and which filter runs ([`Params`]); and
//! what an update needs to know besides the filter, built in one place ([`Ctx`]).

use super::filter::Kind;
use crate::chi2;
use crate::config::{Dimensions, FusionConfig};
use crate::kalman::Limits;
use crate::planar::ProcessNoise;
use crate::strapdown::ImuNoise;

/// Process noise of both models and the covariance limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Noise {
    /// Planar model.
    pub planar: ProcessNoise,
    /// Strapdown model.
    pub spatial: ImuNoise,
    /// Covariance bounds.
    pub lim: Limits,
}

/// The estimator's immutable parameters.
#[derive(Debug, Clone)]
pub(crate) struct Params {
    /// The configuration.
    pub cfg: FusionConfig,
    /// Which filter runs.
    pub kind: Kind,
    /// Process noise and limits.
    pub noise: Noise,
    /// χ² gates by measurement dimension (index 1–3).
    pub gates: [f64; 4],
}

impl Params {
    /// The parameters of `cfg` (validated).
    pub fn new(cfg: FusionConfig) -> Self {
        let pn = &cfg.process_noise;
        let noise = Noise {
            planar: ProcessNoise {
                accel: pn.accel,
                yaw_accel: pn.yaw_accel,
                gyro_bias: pn.gyro_bias,
                position: pn.position,
                speed_scale: pn.speed_scale,
                steer_offset: pn.steer_offset,
                ins_error: cfg.ins.error(),
            },
            spatial: ImuNoise {
                accel: pn.imu_accel,
                gyro: pn.imu_gyro,
                accel_bias: pn.accel_bias,
                gyro_bias: pn.gyro_bias,
                position: pn.position,
                speed_scale: pn.speed_scale,
                steer_offset: pn.steer_offset,
                ins_error: cfg.ins.error(),
            },
            lim: Limits {
                max_variance: pn.max_variance,
                min_variance: MIN_VARIANCE,
            },
        };
        Params {
            kind: match cfg.dimensions {
                Dimensions::Planar => Kind::Planar,
                Dimensions::Spatial => Kind::Spatial,
            },
            noise,
            gates: chi2::gates(cfg.gating.gate_p),
            cfg,
        }
    }
}

/// Smallest variance of any state.
const MIN_VARIANCE: f64 = 1e-12;

/// What an update needs to know besides the filter: the parameters, and what the estimator
/// knows now (the IMU sample, standstill, the INS error's σ).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ctx<'a> {
    /// The configuration.
    pub cfg: &'a FusionConfig,
    /// Process noise and limits.
    pub noise: &'a Noise,
    /// χ² gates by measurement dimension (index 1–3).
    gates: &'a [f64; 4],
    /// The newest IMU sample when fresh: (specific force at the reference point, rate), body
    /// FLU, m/s² and rad/s (the strapdown filter's control input).
    pub imu: Option<([f64; 3], [f64; 3])>,
    /// The stationary detector's verdict.
    pub stationary: bool,
    /// The INS error's σ per axis now (the configured one, or more while the INS says its
    /// error is larger), m.
    pub ins_error_sigma: f64,
}

impl<'a> Ctx<'a> {
    /// The context of `params` with the estimator's view now.
    pub fn new(
        params: &'a Params,
        imu: Option<([f64; 3], [f64; 3])>,
        stationary: bool,
        ins_error_sigma: f64,
    ) -> Self {
        Ctx {
            cfg: &params.cfg,
            noise: &params.noise,
            gates: &params.gates,
            imu,
            stationary,
            ins_error_sigma,
        }
    }

    /// The gate of an `dim`-dimensional measurement.
    pub fn gate(&self, dim: usize) -> f64 {
        self.gates[dim.min(3)]
    }

    /// Variance of the bicycle yaw rate (rad²/s²) at forward speed `v` (m/s) and road-wheel
    /// angle `d` (rad, offset removed): the model's own σ plus the road-wheel σ through
    /// ∂(v/L·tan d)/∂d.
    pub fn bicycle_variance(&self, v: f64, d: f64) -> f64 {
        let m = &self.cfg.vehicle_model;
        let sd = v.abs() / self.cfg.vehicle.wheelbase_m * m.road_wheel_sigma / d.cos().powi(2);
        m.bicycle_yaw_rate_sigma.powi(2) + sd * sd
    }
}
