//! The 3D filter as a [`FilterModel`]: the IMU as control input, 3D position, velocity and
//! attitude, wheel speed with the non-holonomic constraint, the bicycle yaw rate against the
//! gyro, ZUPT/ZARU, the start, and the 3D pose.

use super::filter::{FilterModel, Fix, Fusion, KalmanOps, Start};
use super::params::Ctx;
use crate::kalman::{Measurement, Update};
use crate::state::Layout;
use crate::strapdown::state::{
    self, ACCEL_BIAS, ATTITUDE, GYRO_BIAS, INS_ERROR, NS, POSITION, STEER_OFFSET, VELOCITY,
    WHEEL_SCALE, YAW,
};
use crate::strapdown::{self as sd, Control, State3, Strapdown, rotation};
use nalgebra::{SMatrix, SVector, Vector3};
use trolley_geo::Datum;
use trolley_msgs::{InsSolution, Pose, ins_valid, pose_flags};

/// The initial σ of the states a start does not measure.
mod initial {
    /// Velocity's variance per axis, m²/s².
    pub const VELOCITY_VARIANCE: f64 = 0.5;
    /// Accelerometer bias, m/s².
    pub const ACCEL_BIAS: f64 = 0.1;
    /// Gyro bias, rad/s.
    pub const GYRO_BIAS: f64 = 0.01;
    /// Wheel-speed scale.
    pub const WHEEL_SCALE: f64 = 0.05;
    /// Road-wheel angle offset, rad.
    pub const STEER_OFFSET: f64 = 0.02;
    /// Roll and pitch: given by the INS, levelled from the specific force, or neither, rad.
    pub const TILT: [f64; 3] = [0.01, 0.03, 0.1];
}

/// The INS attitude's σ when it reports none (roll, pitch, yaw), and the floors of roll and
/// pitch (the yaw's is `estimator.ins.yaw_sigma_floor`), rad.
const ATTITUDE_SIGMA_DEFAULT_DEG: [f64; 3] = [0.5, 0.5, 2.0];
const TILT_SIGMA_FLOOR_DEG: f64 = 0.05;

/// The gated update of `m`.
fn gated<const M: usize>(k: &mut Strapdown, ctx: &Ctx<'_>, m: Measurement<'_, NS, M>) -> Fusion {
    Fusion::Done(k.fuse(m, ctx.gate(M), &ctx.noise.lim))
}

/// The control input of a prediction: the fresh IMU sample (held), or without one constant
/// velocity; position and attitude held at standstill.
fn control(k: &Strapdown, ctx: &Ctx<'_>) -> Control {
    match ctx.imu {
        Some((accel, gyro)) => Control {
            accel,
            gyro,
            still: ctx.stationary,
        },
        None => Control::hold(&k.x),
    }
}

impl FilterModel for Strapdown {
    /// Position from the fix, yaw from the heading, roll and pitch from `start.tilt` or,
    /// without one, from the newest specific force (the cart is nearly unaccelerated when the
    /// first fix arrives), velocity along the body axis at the wheel speed.
    fn start(start: &Start) -> Self {
        let Start {
            pos,
            pos_sigma,
            arm,
            heading,
            heading_sigma,
            tilt,
            speed,
            force,
            ins_error_sigma,
            wheel_scale,
        } = *start;
        let [given, levelled, unknown] = initial::TILT;
        let (roll, pitch, tilt_sigma) = match (tilt, force) {
            (Some((r, p)), _) => (r, p, given),
            (None, Some(f)) => {
                let (r, p) = sd::level(f);
                (r, p, levelled)
            }
            (None, None) => (0.0, 0.0, unknown),
        };
        let r = sd::rotation_of(roll, pitch, heading);
        let p = Vector3::from(pos) - r * Vector3::from(arm);
        let v = r * Vector3::new(speed, 0.0, 0.0);
        let mut x = State3::zeros();
        let mut var = [0.0; NS];
        for k in 0..3 {
            x[POSITION.at(k)] = p[k];
            x[VELOCITY.at(k)] = v[k];
            var[POSITION.at(k)] = pos_sigma[k] * pos_sigma[k];
            var[VELOCITY.at(k)] = initial::VELOCITY_VARIANCE;
            var[ACCEL_BIAS.at(k)] = initial::ACCEL_BIAS.powi(2);
            var[GYRO_BIAS.at(k)] = initial::GYRO_BIAS.powi(2);
            var[INS_ERROR.at(k)] = ins_error_sigma * ins_error_sigma;
        }
        x[ATTITUDE.at(0)] = roll;
        x[ATTITUDE.at(1)] = pitch;
        x[YAW] = trolley_geo::wrap(heading);
        var[ATTITUDE.at(0)] = tilt_sigma * tilt_sigma;
        var[ATTITUDE.at(1)] = tilt_sigma * tilt_sigma;
        var[YAW] = heading_sigma * heading_sigma;
        x[WHEEL_SCALE.idx] = wheel_scale;
        var[WHEEL_SCALE.idx] = initial::WHEEL_SCALE.powi(2);
        var[STEER_OFFSET.idx] = initial::STEER_OFFSET.powi(2);
        Strapdown::new(x, var)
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
        3
    }

    fn pose_flags(&self) -> u32 {
        pose_flags::THREE_D
    }

    fn predict(&mut self, dt: f64, ctx: &Ctx<'_>) {
        let u = control(self, ctx);
        let mut q = ctx.noise.spatial;
        q.ins_error.sigma = ctx.ins_error_sigma;
        Strapdown::predict(self, dt, &u, &q, &ctx.noise.lim);
    }

    /// The IMU is this filter's control input ([`super::filter::ImuUse::Control`]), not a
    /// measurement.
    fn gyro(&mut self, _: &Ctx<'_>, _: f64) -> Fusion {
        Fusion::Unsupported
    }

    /// Reported = scale × forward body speed.
    fn wheel_speed(&mut self, ctx: &Ctx<'_>, v: f64) -> Fusion {
        let m = &ctx.cfg.vehicle_model;
        let sv = m.speed_sigma + m.speed_sigma_scale * v.abs();
        let (h, hm) = sd::wheel_speed(&self.x);
        gated(self, ctx, Measurement::scalar(v, h, hm, sv * sv))
    }

    /// Lateral and vertical body speed both zero.
    fn nhc(&mut self, ctx: &Ctx<'_>) -> Fusion {
        let (h, hm) = sd::lateral_vertical(&self.x);
        let sigma = ctx.cfg.vehicle_model.nhc_sigma;
        gated(
            self,
            ctx,
            Measurement::isotropic(SVector::zeros(), h, hm, sigma.powi(2)),
        )
    }

    /// ω_z − b_gz − v/L · tan(δ_measured − δ₀) = 0, with the fresh gyro sample (its noise
    /// too: it is part of this pseudo-measurement).
    fn bicycle(&mut self, ctx: &Ctx<'_>, delta: f64) -> Fusion {
        let Some((_, gyro)) = ctx.imu else {
            return Fusion::NeedsImu;
        };
        let x = self.x;
        let forward = sd::body_velocity(&x).0[0];
        let (h, hm) = sd::bicycle(&x, gyro[2], delta, ctx.cfg.vehicle.wheelbase_m);
        let r = ctx.bicycle_variance(forward, delta - x[STEER_OFFSET.idx])
            + ctx.cfg.imu.gyro_sigma.powi(2);
        gated(self, ctx, Measurement::scalar(0.0, h, hm, r))
    }

    fn forward_speed(&self) -> f64 {
        sd::body_velocity(&self.x).0[0]
    }

    fn heading(&self) -> f64 {
        self.x[YAW]
    }

    fn position(
        &mut self,
        ctx: &Ctx<'_>,
        fix: Fix,
        z: [f64; 3],
        sigma: [f64; 3],
        arm: [f64; 3],
    ) -> Fusion {
        let model = match fix {
            Fix::Gnss => sd::position(&self.x, arm),
            Fix::Ins => sd::ins_position(&self.x, arm),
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
        let (h, mut hm) = sd::ins_position(&self.x, arm);
        for j in (0..hm.ncols()).filter(|j| !INS_ERROR.contains(*j)) {
            hm.column_mut(j).fill(0.0);
        }
        Fusion::Done(self.with_only(INS_ERROR, |k| position_update(k, ctx, z, sigma, (h, hm))))
    }

    /// v + R·(ω × arm) with the fresh gyro sample (or the bias estimate without one);
    /// horizontal only unless `vertical`.
    fn velocity(
        &mut self,
        ctx: &Ctx<'_>,
        vel: [f64; 3],
        sigma: f64,
        arm: [f64; 3],
        vertical: bool,
    ) -> Fusion {
        let x = self.x;
        let bg = GYRO_BIAS.idx;
        let gyro = ctx.imu.map_or([x[bg], x[bg + 1], x[bg + 2]], |(_, w)| w);
        let (h, hm) = sd::velocity(&x, arm, gyro);
        let (z, r) = (Vector3::from(vel), sigma * sigma);
        if vertical {
            gated(self, ctx, first_rows::<3>(z, h, hm, r))
        } else {
            gated(self, ctx, first_rows::<2>(z, h, hm, r))
        }
    }

    /// Roll, pitch and yaw, σ from the INS (floored and inflated); `yaw_sigma` is the planar
    /// filter's.
    fn ins_attitude(&mut self, ctx: &Ctx<'_>, m: &InsSolution, _yaw_sigma: f64) -> Fusion {
        let cfg = ctx.cfg;
        let std = if m.header.has(ins_valid::ATTITUDE_STD) {
            m.attitude_std_rpy
        } else {
            ATTITUDE_SIGMA_DEFAULT_DEG.map(f64::to_radians)
        };
        let floor = [
            TILT_SIGMA_FLOOR_DEG.to_radians(),
            TILT_SIGMA_FLOOR_DEG.to_radians(),
            cfg.ins.yaw_sigma_floor,
        ];
        let var: [f64; 3] =
            std::array::from_fn(|i| (std[i].max(floor[i]) * cfg.ins.inflation).powi(2));
        let (h, hm) = sd::direct::<3>(&self.x, ATTITUDE.idx);
        let meas = Measurement {
            z: Vector3::new(m.ypr[2], m.ypr[1], m.ypr[0]),
            h,
            hm,
            r: SMatrix::from_diagonal(&Vector3::from(var)),
            angles: &[0, 1, 2],
        };
        gated(self, ctx, meas)
    }

    fn compass(&mut self, ctx: &Ctx<'_>, yaw: f64, r: f64) -> Fusion {
        let (h, hm) = sd::direct::<1>(&self.x, YAW);
        let mut m = Measurement::scalar(yaw, h[0], hm, r);
        m.angles = &[0];
        gated(self, ctx, m)
    }

    /// Zero velocity, ENU.
    fn zupt(&mut self, ctx: &Ctx<'_>) -> Fusion {
        let zv = ctx.cfg.stationary.zupt_sigma;
        let (h, hm) = sd::direct::<3>(&self.x, VELOCITY.idx);
        gated(
            self,
            ctx,
            Measurement::isotropic(SVector::zeros(), h, hm, zv * zv),
        )
    }

    /// The gyro's reading at rest is its bias.
    fn zaru(&mut self, ctx: &Ctx<'_>) -> Fusion {
        let Some((_, w)) = ctx.imu else {
            return Fusion::NeedsImu;
        };
        let (zw, gs) = (ctx.cfg.stationary.zaru_sigma, ctx.cfg.imu.gyro_sigma);
        let (h, hm) = sd::direct::<3>(&self.x, GYRO_BIAS.idx);
        gated(
            self,
            ctx,
            Measurement::isotropic(Vector3::from(w), h, hm, zw * zw + gs * gs),
        )
    }

    fn reanchor(&mut self, z: [f64; 3], sigma: [f64; 3], arm: [f64; 3]) {
        let p = Vector3::from(z) - rotation(&self.x) * Vector3::from(arm);
        for i in 0..3 {
            self.x[POSITION.at(i)] = p[i];
        }
        self.reset(&[
            (POSITION.part(0), 2.0 * sigma[0]),
            (POSITION.part(1), 2.0 * sigma[1]),
            (POSITION.part(2), 2.0 * sigma[2]),
        ]);
    }

    fn imu_gyro_bias(&self) -> [f64; 3] {
        let b = GYRO_BIAS.idx;
        [self.x[b], self.x[b + 1], self.x[b + 2]]
    }

    /// Predicted on a copy with the IMU control. Covariance over (e, n, u, roll, pitch, yaw);
    /// twist over (v_e, v_n, v_u, ω) with the gyro's noise on the rates.
    fn pose(&self, ctx: &Ctx<'_>, dt: f64, datum: &Datum) -> Pose {
        let u = control(self, ctx);
        let (x, p) = if dt > 0.0 {
            let mut e = self.clone();
            Strapdown::predict(&mut e, dt, &u, &ctx.noise.spatial, &ctx.noise.lim);
            (e.x, e.p)
        } else {
            (self.x, self.p)
        };
        let a = ATTITUDE.idx;
        let (roll, pitch, yaw) = (x[a], x[a + 1], x[YAW]);
        let [ox, oy] = ctx.cfg.vehicle.mounts.output_m;
        let pos = POSITION.idx;
        let out =
            Vector3::new(x[pos], x[pos + 1], x[pos + 2]) + rotation(&x) * Vector3::new(ox, oy, 0.0);
        let enu = [out[0], out[1], out[2]];
        let (lat, lon, alt) = datum.to_lla(enu);
        let rate = u.rate(&x);
        let vel = VELOCITY.idx;
        let mut pose = Pose {
            datum_lla: [datum.lat_deg, datum.lon_deg, datum.alt_m],
            lat_deg: lat,
            lon_deg: lon,
            alt_m: alt,
            position_enu: enu,
            orientation: quaternion(roll, pitch, yaw),
            ypr: [yaw, pitch, roll],
            velocity_enu: [x[vel], x[vel + 1], x[vel + 2]],
            angular_rate_body: [rate[0], rate[1], rate[2]],
            ..Pose::default()
        };
        let bg = GYRO_BIAS.idx;
        let pose_idx = [pos, pos + 1, pos + 2, a, a + 1, YAW];
        let twist_idx = [vel, vel + 1, vel + 2, bg, bg + 1, bg + 2];
        let gyro_var = ctx.cfg.imu.gyro_sigma.powi(2);
        for i in 0..6 {
            for j in 0..6 {
                pose.pose_covariance[i][j] = p[(pose_idx[i], pose_idx[j])];
                pose.velocity_covariance[i][j] =
                    p[(twist_idx[i], twist_idx[j])] + if i == j && i >= 3 { gyro_var } else { 0.0 };
            }
        }
        pose
    }
}

/// The gated update of a position `z` (white σ `sigma`, m) with its model.
fn position_update(
    k: &mut Strapdown,
    ctx: &Ctx<'_>,
    z: [f64; 3],
    sigma: [f64; 3],
    (h, hm): (Vector3<f64>, SMatrix<f64, 3, NS>),
) -> Update {
    let r = SMatrix::from_diagonal(&Vector3::from(sigma).component_mul(&Vector3::from(sigma)));
    k.update(Vector3::from(z), h, hm, r, &[], ctx.gate(3), &ctx.noise.lim)
}

/// The first `M` rows of a 3-row measurement, each with variance `r`.
fn first_rows<const M: usize>(
    z: Vector3<f64>,
    h: Vector3<f64>,
    hm: sd::Jac<3>,
    r: f64,
) -> Measurement<'static, NS, M> {
    Measurement::isotropic(
        z.fixed_rows::<M>(0).into_owned(),
        h.fixed_rows::<M>(0).into_owned(),
        hm.fixed_rows::<M>(0).into_owned(),
        r,
    )
}

/// The unit quaternion [x, y, z, w] of ZYX Euler angles (rad).
fn quaternion(roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
    let (sr, cr) = (roll / 2.0).sin_cos();
    let (sp, cp) = (pitch / 2.0).sin_cos();
    let (sy, cy) = (yaw / 2.0).sin_cos();
    [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_rotates_like_the_euler_matrix() {
        let (r, p, y) = (0.1, -0.2, 2.5);
        let [qx, qy, qz, qw] = quaternion(r, p, y);
        let q =
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz));
        let m = q.to_rotation_matrix().into_inner();
        assert!((m - sd::rotation_of(r, p, y)).norm() < 1e-12);
    }

    #[test]
    fn a_tilted_start_without_an_ins_levels_from_the_force() {
        // Resting nose up by 0.05 rad (pitch −0.05: positive pitch is nose down): the force
        // leans forward in the body.
        let g = trolley_geo::GRAVITY;
        let f = [g * 0.05f64.sin(), 0.0, g * 0.05f64.cos()];
        let s = Start {
            force: Some(f),
            ..Start::new([0.0; 3], [1.0; 3], [0.0; 3], (0.0, 0.1))
        };
        let k = Strapdown::start(&s);
        let a = ATTITUDE.idx;
        assert!((k.x[a + 1] + 0.05).abs() < 1e-12, "pitch {}", k.x[a + 1]);
        assert!(k.x[a].abs() < 1e-12);
    }
}
