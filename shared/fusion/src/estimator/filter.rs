//! The filter behind the estimator, chosen once (`dimensions`): [`Filter::Planar`] (the 8-state
//! EKF of [`crate::ekf`], measurement models in [`crate::planar`]) or [`Filter::Spatial`] (the
//! 17-state strapdown filter of [`crate::strapdown`]). The estimator's handlers decide *when*
//! a measurement is applied; the methods here apply it to whichever filter runs
//! (`planar_updates`, `spatial_updates`).

use super::stats::{Stats, UpdateStats, record};
use super::{planar_updates as p2, spatial_updates as p3};
use crate::config::FusionConfig;
use crate::ekf::{Ekf, IE, IN, Kalman, Limits, ProcessNoise, UpdateOutcome};
use crate::strapdown::{INS_ERR, ImuNoise, Strapdown};
use nalgebra::{SMatrix, SVector};
use trolley_geo::Datum;
use trolley_msgs::{InsSolution, Pose, VehicleState, pose_flags};

/// Where an absolute position comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Fix {
    /// A GNSS receiver's fix (its antenna).
    Gnss,
    /// The VN-300's INS solution: the point plus the INS's own slowly varying error, which the
    /// filter carries as states.
    Ins,
}

/// Which filter a configuration runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    /// `dimensions = 2`.
    Planar,
    /// `dimensions = 3`.
    Spatial,
}

/// The running filter. Stored inline (one per core; boxing the 3D filter would add a heap
/// allocation to every roll-back snapshot).
#[derive(Debug, Clone, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub(crate) enum Filter {
    /// Planar EKF over `[e, n, θ, v, ω, b_g, s, δ₀]`.
    Planar(Ekf),
    /// Strapdown EKF over `[p, v, φ, θ, ψ, b_a, b_g, s, δ₀]`.
    Spatial(Strapdown),
}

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

/// What an update needs to know besides the filter.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ctx<'a> {
    /// The configuration.
    pub cfg: &'a FusionConfig,
    /// Process noise and limits.
    pub noise: &'a Noise,
    /// χ² gates by measurement dimension (index 1–3).
    pub gates: &'a [f64; 4],
    /// The newest IMU sample when fresh: (specific force at the reference point, rate), body
    /// FLU, m/s² and rad/s (the strapdown filter's control input).
    pub imu: Option<([f64; 3], [f64; 3])>,
    /// The stationary detector's verdict.
    pub stationary: bool,
    /// The INS error's σ per axis now (the configured one, or more while the INS says its
    /// error is larger), m.
    pub ins_error_sigma: f64,
}

impl Ctx<'_> {
    /// The gate of an `dim`-dimensional measurement.
    pub fn gate(&self, dim: usize) -> f64 {
        self.gates[dim.min(3)]
    }

    /// Variance of the bicycle yaw rate (rad²/s²) at forward speed `v` (m/s) and road-wheel
    /// angle `d` (rad, offset removed): the model's own σ plus the road-wheel σ through
    /// ∂(v/L·tan d)/∂d.
    pub fn bicycle_variance(&self, v: f64, d: f64) -> f64 {
        let sd = v.abs() / self.cfg.wheelbase_m * self.cfg.road_wheel_sigma / d.cos().powi(2);
        self.cfg.bicycle_yaw_rate_sigma.powi(2) + sd * sd
    }
}

/// Where a filter starts: a fix, the heading, and (3D) the tilt when known.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Start {
    /// The fix, ENU, m.
    pub pos: [f64; 3],
    /// Its σ (east, north, up), m.
    pub pos_sigma: [f64; 3],
    /// The fixed point in the body frame from the reference point, m.
    pub arm: [f64; 3],
    /// Heading, rad (ENU, 0 = east, CCW).
    pub heading: f64,
    /// Its σ, rad.
    pub heading_sigma: f64,
    /// Roll and pitch, rad; `None`: from the accelerometer.
    pub tilt: Option<(f64, f64)>,
    /// Forward speed, m/s (the newest wheel speed).
    pub speed: f64,
    /// The newest specific force, body FLU, m/s² (levels the 3D filter without a tilt).
    pub force: Option<[f64; 3]>,
    /// The INS position error's σ per axis, m (its states start at zero with it).
    pub ins_error_sigma: f64,
}

impl Start {
    pub fn new(pos: [f64; 3], pos_sigma: [f64; 3], arm: [f64; 3], heading: (f64, f64)) -> Self {
        Start {
            pos,
            pos_sigma,
            arm,
            heading: heading.0,
            heading_sigma: heading.1,
            tilt: None,
            speed: 0.0,
            force: None,
            ins_error_sigma: 0.0,
        }
    }
}

impl Filter {
    /// A filter of `kind` started at `start`.
    pub fn start(kind: Kind, start: &Start) -> Filter {
        match kind {
            Kind::Planar => Filter::Planar(p2::start(start)),
            Kind::Spatial => Filter::Spatial(p3::start(start)),
        }
    }

    /// The planar filter, when it runs.
    pub fn planar(&self) -> Option<&Ekf> {
        match self {
            Filter::Planar(k) => Some(k),
            Filter::Spatial(_) => None,
        }
    }

    /// The strapdown filter, when it runs.
    pub fn spatial(&self) -> Option<&Strapdown> {
        match self {
            Filter::Planar(_) => None,
            Filter::Spatial(k) => Some(k),
        }
    }

    /// Pose flags of this filter ([`pose_flags::THREE_D`] for the 3D filter).
    pub fn pose_flags(&self) -> u32 {
        match self {
            Filter::Planar(_) => 0,
            Filter::Spatial(_) => pose_flags::THREE_D,
        }
    }

    /// Dimensions of a position fix in this filter (2: horizontal only).
    pub fn position_dims(&self) -> usize {
        match self {
            Filter::Planar(_) => 2,
            Filter::Spatial(_) => 3,
        }
    }

    /// State and covariance finite.
    pub fn is_finite(&self) -> bool {
        match self {
            Filter::Planar(k) => k.is_finite(),
            Filter::Spatial(k) => k.is_finite(),
        }
    }

    /// Freezes (or releases) the position against updates (standstill).
    pub fn freeze_position(&mut self, on: bool) {
        match self {
            Filter::Planar(k) => k.freeze_position(on),
            Filter::Spatial(k) => k.freeze_position(on),
        }
    }

    /// Predicts over `dt` s (the strapdown filter with `ctx.imu` as control input).
    pub fn predict(&mut self, dt: f64, ctx: &Ctx<'_>) {
        match self {
            Filter::Planar(k) => {
                let mut q = ctx.noise.planar;
                q.ins_error.sigma = ctx.ins_error_sigma;
                k.predict(dt, &q, &ctx.noise.lim);
            }
            Filter::Spatial(k) => {
                let u = p3::control(k, ctx);
                let mut q = ctx.noise.spatial;
                q.ins_error.sigma = ctx.ins_error_sigma;
                k.predict(dt, &u, &q, &ctx.noise.lim);
            }
        }
    }

    /// The gyro's z rate (rad/s, calibrated): an update of the planar filter; the strapdown
    /// filter takes the IMU as its control input instead.
    pub fn gyro(&mut self, ctx: &Ctx<'_>, stats: &mut Stats, gyro_z: f64) {
        if let Filter::Planar(k) = self {
            p2::gyro(k, ctx, stats, gyro_z);
        }
    }

    /// The gyro bias the strapdown filter estimates (zero for the planar filter), rad/s.
    pub fn imu_gyro_bias(&self) -> [f64; 3] {
        match self {
            Filter::Planar(_) => [0.0; 3],
            Filter::Spatial(k) => p3::gyro_bias(k),
        }
    }

    /// A vehicle report: wheel speed (`speed_ok`) and the bicycle constraint (`steering_ok`).
    pub fn vehicle(
        &mut self,
        ctx: &Ctx<'_>,
        stats: &mut Stats,
        m: &VehicleState,
        speed_ok: bool,
        steering_ok: bool,
    ) {
        match self {
            Filter::Planar(k) => p2::vehicle(k, ctx, stats, m, speed_ok, steering_ok),
            Filter::Spatial(k) => p3::vehicle(k, ctx, stats, m, speed_ok, steering_ok),
        }
    }

    /// Position update of the point at `arm` (body, m) measured by `fix` at `z` (ENU, m, white
    /// σ `sigma`); the planar filter uses the horizontal parts.
    pub fn position(
        &mut self,
        ctx: &Ctx<'_>,
        fix: Fix,
        z: [f64; 3],
        sigma: [f64; 3],
        arm: [f64; 3],
    ) -> UpdateOutcome {
        match self {
            Filter::Planar(k) => p2::position(k, ctx, fix, z, sigma, arm),
            Filter::Spatial(k) => p3::position(k, ctx, fix, z, sigma, arm),
        }
    }

    /// An INS fix at standstill, where the pose is held: it corrects only the INS's error
    /// states (what the INS reports moving while the cart stands is the INS's error).
    pub fn ins_error_at_rest(
        &mut self,
        ctx: &Ctx<'_>,
        z: [f64; 3],
        sigma: [f64; 3],
        arm: [f64; 3],
    ) -> UpdateOutcome {
        match self {
            Filter::Planar(k) => p2::ins_error_at_rest(k, ctx, z, sigma, arm),
            Filter::Spatial(k) => p3::ins_error_at_rest(k, ctx, z, sigma, arm),
        }
    }

    /// The innovations' log-likelihood so far.
    pub fn likelihood(&self) -> crate::ekf::Likelihood {
        match self {
            Filter::Planar(k) => k.likelihood,
            Filter::Spatial(k) => k.likelihood,
        }
    }

    /// The INS is back after a gap: its error is unknown again, zero with σ `sigma` per axis
    /// (m), uncorrelated with the rest.
    pub fn restart_ins_error(&mut self, sigma: f64) {
        match self {
            Filter::Planar(k) => {
                k.x[IE] = 0.0;
                k.x[IN] = 0.0;
                reset_states(k, &[(IE, sigma), (IN, sigma)]);
            }
            Filter::Spatial(k) => {
                let e = INS_ERR;
                for i in e..e + 3 {
                    k.x[i] = 0.0;
                }
                reset_states(k, &[(e, sigma), (e + 1, sigma), (e + 2, sigma)]);
            }
        }
    }

    /// Puts the position on the fix `z` of the point at `arm`, with twice its σ; after an INS
    /// fix, the INS error starts again from zero with its σ `ins_error_sigma`.
    pub fn reanchor(
        &mut self,
        fix: Fix,
        z: [f64; 3],
        sigma: [f64; 3],
        arm: [f64; 3],
        ins_error_sigma: f64,
    ) {
        match self {
            Filter::Planar(k) => p2::reanchor(k, z, sigma, arm),
            Filter::Spatial(k) => p3::reanchor(k, z, sigma, arm),
        }
        if fix == Fix::Ins {
            self.restart_ins_error(ins_error_sigma);
        }
    }

    /// GNSS velocity (ENU, m/s, σ `sigma` per axis) of the antenna at `arm` (the vertical
    /// part with `gnss_velocity_up`).
    pub fn gnss_velocity(
        &mut self,
        ctx: &Ctx<'_>,
        stats: &mut Stats,
        vel: [f64; 3],
        sigma: f64,
        arm: [f64; 3],
    ) {
        let up = ctx.cfg.gnss_velocity_up;
        self.velocity(ctx, &mut stats.gnss_vel, (vel, sigma), arm, up);
    }

    /// The INS's velocity (ENU, m/s, σ `sigma` per axis) of its point at `arm`.
    pub fn ins_velocity(
        &mut self,
        ctx: &Ctx<'_>,
        stats: &mut Stats,
        vel: [f64; 3],
        sigma: f64,
        arm: [f64; 3],
    ) {
        self.velocity(ctx, &mut stats.ins_vel, (vel, sigma), arm, true);
    }

    /// A velocity (ENU, m/s, with its σ per axis) of the point at `arm`, counted in `stats`;
    /// the 3D filter uses the vertical part with `up`.
    fn velocity(
        &mut self,
        ctx: &Ctx<'_>,
        stats: &mut UpdateStats,
        (vel, sigma): ([f64; 3], f64),
        arm: [f64; 3],
        up: bool,
    ) {
        match self {
            Filter::Planar(k) => p2::velocity(k, ctx, stats, vel, sigma, arm),
            Filter::Spatial(k) => p3::velocity(k, ctx, stats, vel, sigma, arm, up),
        }
    }

    /// The INS attitude after an applied INS position: its yaw (planar, σ `yaw_sigma`
    /// inflated), or roll, pitch and yaw (3D).
    pub fn ins_attitude(
        &mut self,
        ctx: &Ctx<'_>,
        stats: &mut Stats,
        m: &InsSolution,
        yaw_sigma: f64,
    ) {
        match self {
            Filter::Planar(k) => {
                let r = (yaw_sigma * ctx.cfg.ins_inflation).powi(2);
                p2::yaw(k, ctx, stats, m.ypr[0], r);
            }
            Filter::Spatial(k) => p3::attitude(k, ctx, stats, m),
        }
    }

    /// A yaw measurement (dual-antenna compass), rad, variance `r`.
    pub fn compass(&mut self, ctx: &Ctx<'_>, stats: &mut Stats, yaw: f64, r: f64) {
        match self {
            Filter::Planar(k) => p2::yaw(k, ctx, stats, yaw, r),
            Filter::Spatial(k) => p3::yaw(k, ctx, stats, yaw, r),
        }
    }

    /// At standstill: zero velocity and zero rate.
    pub fn zero_motion(&mut self, ctx: &Ctx<'_>, stats: &mut Stats) {
        match self {
            Filter::Planar(k) => p2::zero_motion(k, ctx, stats),
            Filter::Spatial(k) => p3::zero_motion(k, ctx, stats),
        }
    }

    /// The pose `dt` s ahead of the filter's time (predicted on a copy), at the configured
    /// output point; flags, times and sequence numbers are the estimator's (`mark`).
    pub fn pose(&self, ctx: &Ctx<'_>, dt: f64, datum: &Datum) -> Pose {
        match self {
            Filter::Planar(k) => p2::pose(k, ctx, dt, datum),
            Filter::Spatial(k) => p3::pose(k, ctx, dt, datum),
        }
    }
}

/// One measurement for [`gated`]: value, prediction, Jacobian, noise, angle rows.
pub(crate) struct Measurement<'a, const S: usize, const M: usize> {
    pub z: SVector<f64, M>,
    pub h: SVector<f64, M>,
    pub hm: SMatrix<f64, M, S>,
    pub r: SMatrix<f64, M, M>,
    pub angles: &'a [usize],
}

impl<const S: usize, const M: usize> Measurement<'static, S, M> {
    /// A measurement whose `M` components are independent with variance `r`.
    pub fn isotropic(
        z: SVector<f64, M>,
        h: SVector<f64, M>,
        hm: SMatrix<f64, M, S>,
        r: f64,
    ) -> Self {
        Measurement {
            z,
            h,
            hm,
            r: SMatrix::identity() * r,
            angles: &[],
        }
    }
}

impl<const S: usize> Measurement<'static, S, 1> {
    /// A scalar measurement `z` of prediction `h`, variance `r`.
    pub fn scalar(z: f64, h: f64, hm: SMatrix<f64, 1, S>, r: f64) -> Self {
        Measurement::isotropic(SVector::from([z]), SVector::from([h]), hm, r)
    }
}

/// The gated update of either filter, counted in `stats`.
pub(crate) fn gated<const S: usize, const M: usize>(
    kf: &mut Kalman<S>,
    stats: &mut UpdateStats,
    m: Measurement<'_, S, M>,
    gate: f64,
    lim: &Limits,
) -> UpdateOutcome {
    let before = kf.likelihood.log_sum;
    let out = kf.update(m.z, m.h, m.hm, m.r, m.angles, gate, lim);
    record(stats, out, M);
    stats.log_likelihood += kf.likelihood.log_sum - before;
    out
}

/// Sets states `(index, σ)` to σ² with no correlation (re-anchoring).
pub(crate) fn reset_states<const S: usize>(kf: &mut Kalman<S>, states: &[(usize, f64)]) {
    for &(i, _) in states {
        for j in 0..S {
            kf.p[(i, j)] = 0.0;
            kf.p[(j, i)] = 0.0;
        }
    }
    for &(i, sigma) in states {
        kf.p[(i, i)] = sigma * sigma;
    }
}
