//! The filter behind the estimator: one interface, [`FilterModel`] — predict, each measurement
//! update, the resets, the pose out — implemented by the planar EKF (`planar_updates`, over
//! [`crate::planar`]) and the 3D strapdown filter (`spatial_updates`, over
//! [`crate::strapdown`]). The estimator's handlers decide *when* a measurement is applied and
//! count what it did; the models say *how*. A measurement a model has no state for returns
//! [`Fusion::Unsupported`]: a visible choice in its implementation, not a missing arm.
//!
//! [`Filter`], chosen once by `dimensions`, holds either filter inline and hands it out as a
//! `dyn FilterModel` in one place.

use super::params::Ctx;
use crate::kalman::{Kalman, Likelihood, Update};
use crate::planar::Ekf;
use crate::state::{Block, Layout};
use crate::strapdown::Strapdown;
use trolley_geo::Datum;
use trolley_msgs::{InsSolution, Pose};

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

impl Kind {
    /// What the filter does with the IMU.
    pub fn imu_use(self) -> ImuUse {
        match self {
            Kind::Planar => ImuUse::GyroUpdate,
            Kind::Spatial => ImuUse::Control,
        }
    }
}

/// What a filter does with the IMU's samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ImuUse {
    /// The gyro's z rate is a measurement of the yaw rate (the planar filter).
    GyroUpdate,
    /// The sample (specific force and rate) is the control input of the prediction (3D).
    Control,
}

/// What a filter did with a measurement it was offered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Fusion {
    /// Updated (or gated out, or singular): what the update saw.
    Done(Update),
    /// The model has no state this measurement constrains (the planar filter and the
    /// non-holonomic constraint, which is about lateral and vertical speed).
    Unsupported,
    /// The model needs a fresh IMU sample for this measurement and has none.
    NeedsImu,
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
    /// The wheel-speed scale the state starts at (reported / true).
    pub wheel_scale: f64,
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
            wheel_scale: 1.0,
        }
    }
}

/// What both filters' Kalman cores offer the common code.
pub(crate) trait KalmanOps {
    /// State and covariance finite.
    fn is_finite(&self) -> bool;
    /// The innovations' log-likelihood so far.
    fn likelihood(&self) -> Likelihood;
    /// Freezes (or releases) `block` against updates.
    fn freeze(&mut self, block: Block, on: bool);
    /// Sets `block` to `value` with σ `sigma`, uncorrelated with the rest.
    fn reset_to(&mut self, block: Block, value: f64, sigma: f64);
    /// State `i` and its σ.
    fn estimate(&self, i: usize) -> (f64, f64);
}

impl<const S: usize> KalmanOps for Kalman<S> {
    fn is_finite(&self) -> bool {
        Kalman::is_finite(self)
    }

    fn likelihood(&self) -> Likelihood {
        self.likelihood
    }

    fn freeze(&mut self, block: Block, on: bool) {
        Kalman::freeze(self, block, on);
    }

    fn reset_to(&mut self, block: Block, value: f64, sigma: f64) {
        for i in block.range() {
            self.x[i] = value;
        }
        self.reset(&[(block, sigma)]);
    }

    fn estimate(&self, i: usize) -> (f64, f64) {
        Kalman::estimate(self, i)
    }
}

/// A filter model: what the estimator asks of the planar and the 3D filter alike. Units SI;
/// positions and velocities ENU, arms body FLU from the reference point (the rear axle).
pub(crate) trait FilterModel {
    /// A filter started at `start`.
    fn start(start: &Start) -> Self
    where
        Self: Sized;

    /// Its state's layout.
    fn layout(&self) -> &'static Layout;

    /// Its Kalman core.
    fn kalman(&self) -> &dyn KalmanOps;

    /// Its Kalman core, to change.
    fn kalman_mut(&mut self) -> &mut dyn KalmanOps;

    /// Dimensions of a position fix (2: horizontal only).
    fn position_dims(&self) -> usize;

    /// Pose flags of this filter ([`trolley_msgs::pose_flags::THREE_D`] for the 3D filter).
    fn pose_flags(&self) -> u32;

    /// Predicts over `dt` s (the 3D filter with `ctx.imu` as control input).
    fn predict(&mut self, dt: f64, ctx: &Ctx<'_>);

    /// The gyro's z rate (rad/s, calibrated) against the yaw rate.
    fn gyro(&mut self, ctx: &Ctx<'_>, gyro_z: f64) -> Fusion;

    /// The reported wheel speed (m/s) against scale × forward speed.
    fn wheel_speed(&mut self, ctx: &Ctx<'_>, speed: f64) -> Fusion;

    /// No lateral or vertical speed of the reference point (while moving).
    fn nhc(&mut self, ctx: &Ctx<'_>) -> Fusion;

    /// The bicycle model's yaw rate v/L·tan(δ − δ₀) for the road-wheel angle `delta` (rad).
    fn bicycle(&mut self, ctx: &Ctx<'_>, delta: f64) -> Fusion;

    /// Forward speed of the reference point, m/s (signed).
    fn forward_speed(&self) -> f64;

    /// Heading, rad (ENU, 0 = east, counter-clockwise).
    fn heading(&self) -> f64;

    /// Position of the point at `arm` measured by `fix` at `z` (ENU, white σ `sigma`, m); the
    /// planar filter uses the horizontal parts.
    fn position(
        &mut self,
        ctx: &Ctx<'_>,
        fix: Fix,
        z: [f64; 3],
        sigma: [f64; 3],
        arm: [f64; 3],
    ) -> Fusion;

    /// An INS fix at standstill, where the pose is held: it corrects only the INS's error
    /// states (what the INS reports moving while the cart stands is the INS's error).
    fn ins_error_at_rest(
        &mut self,
        ctx: &Ctx<'_>,
        z: [f64; 3],
        sigma: [f64; 3],
        arm: [f64; 3],
    ) -> Fusion;

    /// The velocity (ENU, m/s, σ `sigma` per axis) of the point at `arm`; the vertical part
    /// with `vertical` where the filter has one.
    fn velocity(
        &mut self,
        ctx: &Ctx<'_>,
        vel: [f64; 3],
        sigma: f64,
        arm: [f64; 3],
        vertical: bool,
    ) -> Fusion;

    /// The INS attitude (its yaw with σ `yaw_sigma`, and roll and pitch where the filter has
    /// them).
    fn ins_attitude(&mut self, ctx: &Ctx<'_>, m: &InsSolution, yaw_sigma: f64) -> Fusion;

    /// A yaw measurement (dual-antenna compass), rad, variance `r`.
    fn compass(&mut self, ctx: &Ctx<'_>, yaw: f64, r: f64) -> Fusion;

    /// At standstill: zero velocity.
    fn zupt(&mut self, ctx: &Ctx<'_>) -> Fusion;

    /// At standstill: zero angular rate.
    fn zaru(&mut self, ctx: &Ctx<'_>) -> Fusion;

    /// Puts the position on the fix `z` of the point at `arm`, with twice its σ.
    fn reanchor(&mut self, z: [f64; 3], sigma: [f64; 3], arm: [f64; 3]);

    /// The gyro bias the filter applies to the IMU's rate, rad/s (zero for the planar filter,
    /// whose gyro bias is a measurement offset).
    fn imu_gyro_bias(&self) -> [f64; 3];

    /// The pose `dt` s ahead of the filter's time (predicted on a copy), at the configured
    /// output point; flags, times and sequence numbers are the estimator's.
    fn pose(&self, ctx: &Ctx<'_>, dt: f64, datum: &Datum) -> Pose;

    /// Freezes (or releases) the position against updates (standstill).
    fn freeze_position(&mut self, on: bool) {
        let b = self.layout().position;
        self.kalman_mut().freeze(b, on);
    }

    /// The INS is back after a gap: its error is unknown again, zero with σ `sigma` per axis
    /// (m), uncorrelated with the rest.
    fn restart_ins_error(&mut self, sigma: f64) {
        let b = self.layout().ins_error;
        self.kalman_mut().reset_to(b, 0.0, sigma);
    }
}

/// The running filter. Stored inline (one per core; boxing the 3D filter would add a heap
/// allocation to every roll-back snapshot).
#[derive(Debug, Clone, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub(crate) enum Filter {
    /// The planar EKF ([`crate::planar::state`]).
    Planar(Ekf),
    /// The strapdown EKF ([`crate::strapdown::state`]).
    Spatial(Strapdown),
}

impl Filter {
    /// A filter of `kind` started at `start`.
    pub fn start(kind: Kind, start: &Start) -> Filter {
        match kind {
            Kind::Planar => Filter::Planar(Ekf::start(start)),
            Kind::Spatial => Filter::Spatial(Strapdown::start(start)),
        }
    }

    /// The filter as its model.
    pub fn model(&self) -> &dyn FilterModel {
        match self {
            Filter::Planar(k) => k,
            Filter::Spatial(k) => k,
        }
    }

    /// The filter as its model, to update.
    pub fn model_mut(&mut self) -> &mut dyn FilterModel {
        match self {
            Filter::Planar(k) => k,
            Filter::Spatial(k) => k,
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
}
