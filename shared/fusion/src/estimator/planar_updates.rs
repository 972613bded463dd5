//! The planar filter as a [`FilterModel`]: the models of [`crate::planar`] with their noise and
//! gates, the start, and the planar pose.

use super::filter::{FilterModel, Fix, Fusion, KalmanOps, Start};
use super::params::Ctx;
use crate::kalman::{Measurement, Update};
use crate::planar::state::{self, E, INS_ERROR, N, NO, STEER_OFFSET, TH, V, W};
use crate::planar::{self, Ekf, State};
use crate::state::Layout;
use nalgebra::{SMatrix, SVector};
use trolley_geo::{Datum, wrap};
use trolley_msgs::{InsSolution, Pose};

/// The initial σ of the states a start does not measure.
mod initial {
    /// Forward speed, m/s.
    pub const SPEED: f64 = 1.0;
    /// Yaw rate's variance, rad²/s².
    pub const YAW_RATE_VARIANCE: f64 = 0.1;
    /// Gyro bias, rad/s.
    pub const GYRO_BIAS: f64 = 0.01;
    /// Wheel-speed scale.
    pub const WHEEL_SCALE: f64 = 0.05;
    /// Road-wheel angle offset, rad.
    pub const STEER_OFFSET: f64 = 0.02;
}

/// The pose covariance's fixed variances of what the planar filter does not estimate: up
/// (m²), roll and pitch (rad²); the twist's vertical speed (m²/s²) and roll and pitch rates
/// (rad²/s²).
const UNESTIMATED_VARIANCE: (f64, f64, f64, f64) = (100.0, 0.01, 1.0, 0.01);

/// The gated update of `m`.
fn gated<const M: usize>(k: &mut Ekf, ctx: &Ctx<'_>, m: Measurement<'_, N, M>) -> Fusion {
    Fusion::Done(k.fuse(m, ctx.gate(M), &ctx.noise.lim))
}

impl FilterModel for Ekf {
    /// The reference point behind the fixed point, the heading, the wheel speed; slow states
    /// at their nominal values.
    fn start(start: &Start) -> Self {
        let Start {
            pos,
            pos_sigma,
            arm,
            heading,
            heading_sigma,
            speed,
            ins_error_sigma,
            wheel_scale,
            ..
        } = *start;
        let pos_sigma = pos_sigma[0].max(pos_sigma[1]);
        let (s, c) = heading.sin_cos();
        let x = State::from([
            pos[0] - (c * arm[0] - s * arm[1]),
            pos[1] - (s * arm[0] + c * arm[1]),
            wrap(heading),
            speed,
            0.0,
            0.0,
            wheel_scale,
            0.0,
            0.0,
            0.0,
        ]);
        let var = [
            pos_sigma * pos_sigma,
            pos_sigma * pos_sigma,
            heading_sigma * heading_sigma,
            initial::SPEED * initial::SPEED,
            initial::YAW_RATE_VARIANCE,
            initial::GYRO_BIAS.powi(2),
            initial::WHEEL_SCALE.powi(2),
            initial::STEER_OFFSET.powi(2),
            ins_error_sigma * ins_error_sigma,
            ins_error_sigma * ins_error_sigma,
        ];
        Ekf::new(x, var)
    }

    fn layout(&self) -> &'static Layout {
        &state::LAYOUT
    }

    fn kalman(&self) -> &dyn KalmanOps {
        self
    }

    fn kalman_mut(&mut self) -> &mut dyn KalmanOps {
        self
    }

    fn position_dims(&self) -> usize {
        2
    }

    fn pose_flags(&self) -> u32 {
        0
    }

    fn predict(&mut self, dt: f64, ctx: &Ctx<'_>) {
        let mut q = ctx.noise.planar;
        q.ins_error.sigma = ctx.ins_error_sigma;
        Ekf::predict(self, dt, &q, &ctx.noise.lim);
    }

    /// The gyro's z rate against ω + b_g.
    fn gyro(&mut self, ctx: &Ctx<'_>, gyro_z: f64) -> Fusion {
        let (h, hm) = planar::gyro(&self.x);
        let r = ctx.cfg.imu.gyro_sigma * ctx.cfg.imu.gyro_sigma;
        gated(self, ctx, Measurement::scalar(gyro_z, h, hm, r))
    }

    /// Reported = scale × true speed.
    fn wheel_speed(&mut self, ctx: &Ctx<'_>, v: f64) -> Fusion {
        let m = &ctx.cfg.vehicle_model;
        let sv = m.speed_sigma + m.speed_sigma_scale * v.abs();
        let (h, hm) = planar::wheel_speed(&self.x);
        gated(self, ctx, Measurement::scalar(v, h, hm, sv * sv))
    }

    /// The planar state has no lateral or vertical speed to constrain.
    fn nhc(&mut self, _: &Ctx<'_>) -> Fusion {
        Fusion::Unsupported
    }

    /// ω − v/L · tan(δ_measured − δ₀) = 0.
    fn bicycle(&mut self, ctx: &Ctx<'_>, delta: f64) -> Fusion {
        let (h, hm) = planar::bicycle(&self.x, delta, ctx.cfg.vehicle.wheelbase_m);
        let r = ctx.bicycle_variance(self.x[V], delta - self.x[STEER_OFFSET.idx]);
        gated(self, ctx, Measurement::scalar(0.0, h, hm, r))
    }

    fn forward_speed(&self) -> f64 {
        self.x[V]
    }

    fn heading(&self) -> f64 {
        self.x[TH]
    }

    fn position(
        &mut self,
        ctx: &Ctx<'_>,
        fix: Fix,
        z: [f64; 3],
        sigma: [f64; 3],
        arm: [f64; 3],
    ) -> Fusion {
        let arm = [arm[0], arm[1]];
        let model = match fix {
            Fix::Gnss => planar::position(&self.x, arm),
            Fix::Ins => planar::ins_position(&self.x, arm),
        };
        Fusion::Done(position_update(self, ctx, z, sigma, model))
    }

    /// The pose is known not to move, so the sample measures the INS's error alone — the
    /// pose's own uncertainty left out of the gain, only ε corrected.
    fn ins_error_at_rest(
        &mut self,
        ctx: &Ctx<'_>,
        z: [f64; 3],
        sigma: [f64; 3],
        arm: [f64; 3],
    ) -> Fusion {
        let (h, mut hm) = planar::ins_position(&self.x, [arm[0], arm[1]]);
        for j in (0..hm.ncols()).filter(|j| !INS_ERROR.contains(*j)) {
            hm.column_mut(j).fill(0.0);
        }
        Fusion::Done(self.with_only(INS_ERROR, |k| position_update(k, ctx, z, sigma, (h, hm))))
    }

    /// Horizontal only.
    fn velocity(
        &mut self,
        ctx: &Ctx<'_>,
        vel: [f64; 3],
        sigma: f64,
        arm: [f64; 3],
        _vertical: bool,
    ) -> Fusion {
        let (h, hm) = planar::velocity(&self.x, [arm[0], arm[1]]);
        let m = Measurement::isotropic(SVector::from([vel[0], vel[1]]), h, hm, sigma * sigma);
        gated(self, ctx, m)
    }

    /// The yaw alone (the planar filter has no roll or pitch), σ inflated.
    fn ins_attitude(&mut self, ctx: &Ctx<'_>, m: &InsSolution, yaw_sigma: f64) -> Fusion {
        let r = (yaw_sigma * ctx.cfg.ins.inflation).powi(2);
        self.compass(ctx, m.ypr[0], r)
    }

    /// The innovation wrapped.
    fn compass(&mut self, ctx: &Ctx<'_>, yaw: f64, r: f64) -> Fusion {
        let (h, hm) = planar::direct(&self.x, TH);
        let mut m = Measurement::scalar(yaw, h, hm, r);
        m.angles = &[0];
        gated(self, ctx, m)
    }

    /// On the forward speed v.
    fn zupt(&mut self, ctx: &Ctx<'_>) -> Fusion {
        let sigma = ctx.cfg.stationary.zupt_sigma;
        let (h, hm) = planar::direct(&self.x, V);
        gated(self, ctx, Measurement::scalar(0.0, h, hm, sigma * sigma))
    }

    /// On the yaw rate ω.
    fn zaru(&mut self, ctx: &Ctx<'_>) -> Fusion {
        let sigma = ctx.cfg.stationary.zaru_sigma;
        let (h, hm) = planar::direct(&self.x, W);
        gated(self, ctx, Measurement::scalar(0.0, h, hm, sigma * sigma))
    }

    fn reanchor(&mut self, z: [f64; 3], sigma: [f64; 3], arm: [f64; 3]) {
        let (s, c) = self.x[TH].sin_cos();
        self.x[E] = z[0] - (c * arm[0] - s * arm[1]);
        self.x[NO] = z[1] - (s * arm[0] + c * arm[1]);
        self.reset(&[
            (state::POSITION.part(0), 2.0 * sigma[0]),
            (state::POSITION.part(1), 2.0 * sigma[1]),
        ]);
    }

    fn imu_gyro_bias(&self) -> [f64; 3] {
        [0.0; 3]
    }

    /// Covariance over (e, n, u, roll, pitch, yaw): up and the tilts get fixed large variances
    /// (the planar filter has none); twist: velocity from (θ, v), yaw rate from ω.
    fn pose(&self, ctx: &Ctx<'_>, dt: f64, datum: &Datum) -> Pose {
        let (x, p) = if dt > 0.0 {
            let mut e = self.clone();
            Ekf::predict(&mut e, dt, &ctx.noise.planar, &ctx.noise.lim);
            (e.x, e.p)
        } else {
            (self.x, self.p)
        };
        let (s, c) = x[TH].sin_cos();
        let arm = ctx.cfg.vehicle.mounts.output_m;
        let east = x[E] + c * arm[0] - s * arm[1];
        let north = x[NO] + s * arm[0] + c * arm[1];
        let (lat, lon, alt) = datum.to_lla([east, north, 0.0]);
        let yaw = x[TH];
        let (w, z) = ((yaw / 2.0).cos(), (yaw / 2.0).sin());
        let mut pose = Pose {
            datum_lla: [datum.lat_deg, datum.lon_deg, datum.alt_m],
            lat_deg: lat,
            lon_deg: lon,
            alt_m: alt,
            position_enu: [east, north, 0.0],
            orientation: [0.0, 0.0, z, w],
            ypr: [yaw, 0.0, 0.0],
            velocity_enu: [x[V] * c, x[V] * s, 0.0],
            angular_rate_body: [0.0, 0.0, x[W]],
            ..Pose::default()
        };
        let (up, tilt, vertical, tilt_rate) = UNESTIMATED_VARIANCE;
        let idx = [Some(E), Some(NO), None, None, None, Some(TH)];
        let fixed = [0.0, 0.0, up, tilt, tilt, 0.0];
        for (i, a) in idx.iter().enumerate() {
            for (j, b) in idx.iter().enumerate() {
                pose.pose_covariance[i][j] = match (a, b) {
                    (Some(a), Some(b)) => p[(*a, *b)],
                    _ if i == j => fixed[i],
                    _ => 0.0,
                };
            }
        }
        let jv = SMatrix::<f64, 2, 2>::new(-x[V] * s, c, x[V] * c, s);
        let pv = SMatrix::<f64, 2, 2>::new(p[(TH, TH)], p[(TH, V)], p[(V, TH)], p[(V, V)]);
        let cv = jv * pv * jv.transpose();
        pose.velocity_covariance[0][0] = cv[(0, 0)];
        pose.velocity_covariance[0][1] = cv[(0, 1)];
        pose.velocity_covariance[1][0] = cv[(1, 0)];
        pose.velocity_covariance[1][1] = cv[(1, 1)];
        pose.velocity_covariance[2][2] = vertical;
        pose.velocity_covariance[3][3] = tilt_rate;
        pose.velocity_covariance[4][4] = tilt_rate;
        pose.velocity_covariance[5][5] = p[(W, W)];
        pose
    }
}

/// The gated update of a horizontal position `z` (white σ `sigma`, m) with its model.
fn position_update(
    k: &mut Ekf,
    ctx: &Ctx<'_>,
    z: [f64; 3],
    sigma: [f64; 3],
    (h, hm): (SVector<f64, 2>, SMatrix<f64, 2, N>),
) -> Update {
    let r = SMatrix::<f64, 2, 2>::from_diagonal(&SVector::from([
        sigma[0] * sigma[0],
        sigma[1] * sigma[1],
    ]));
    k.update(
        SVector::from([z[0], z[1]]),
        h,
        hm,
        r,
        &[],
        ctx.gate(2),
        &ctx.noise.lim,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_start_puts_the_reference_point_behind_the_antenna() {
        // Facing north with the antenna 1 m ahead: the rear axle is 1 m south of the fix.
        let s = Start {
            speed: 2.0,
            ..Start::new(
                [10.0, 20.0, 0.0],
                [0.5, 0.7, 1.0],
                [1.0, 0.0, 0.0],
                (std::f64::consts::FRAC_PI_2, 0.1),
            )
        };
        let k = Ekf::start(&s);
        assert!((k.x[E] - 10.0).abs() < 1e-12 && (k.x[NO] - 19.0).abs() < 1e-12);
        assert_eq!(k.x[V], 2.0);
        assert!((k.p[(E, E)] - 0.49).abs() < 1e-12, "the larger σ");
        assert_eq!(k.p[(W, W)], initial::YAW_RATE_VARIANCE);
    }
}
