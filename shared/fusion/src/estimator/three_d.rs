//! The estimator's handlers for the 3D filter (`dimensions = 3`): the IMU as control input,
//! 3D position/velocity/attitude updates, wheel speed with the non-holonomic constraint, the
//! bicycle yaw rate against the gyro, ZUPT/ZARU, initialisation, and the 3D pose. When to
//! apply what (modes, gates, standstill holds, re-anchoring) is decided in the parent module,
//! the same for both filters.

use super::{Estimator, Measurement, Start, gated, reset_states};
use crate::ekf::UpdateOutcome;
use crate::strapdown::{
    self as sd, ATT, BA, BG, Control, DO, NS, POS, SC, State3, Strapdown, VEL, YAW, rotation,
};
use nalgebra::{SMatrix, SVector, Vector3};
use trolley_msgs::{InsSolution, Pose, VehicleState, ins_valid, pose_flags};

impl Estimator {
    /// The newest IMU sample when it is fresh at `t` (ns): (force, rate), body FLU.
    fn fresh_imu(&self, t: u64) -> Option<([f64; 3], [f64; 3])> {
        let timeout = (self.cfg.input_timeout_s * 1e9) as u64;
        self.core
            .imu
            .filter(|(ti, _, _)| t.saturating_sub(*ti) <= timeout)
            .map(|(_, f, w)| (f, w))
    }

    /// The control input for a prediction ending at `t` ns: the newest IMU sample (held), the
    /// attitude held at standstill; without a fresh sample, constant velocity.
    pub(super) fn control(&self, t: u64) -> Control {
        let still = self.core.stationary.is_stationary();
        match (self.fresh_imu(t), self.core.sd.as_ref()) {
            (Some((accel, gyro)), _) => Control { accel, gyro, still },
            (None, Some(kf)) => Control::hold(&kf.x),
            (None, None) => Control {
                accel: [0.0, 0.0, trolley_geo::GRAVITY],
                gyro: [0.0; 3],
                still,
            },
        }
    }

    /// Stores a corrected IMU sample as the control input, moved to the reference point: the
    /// centripetal acceleration of the IMU's lever arm, ω × (ω × r), removed (the angular
    /// acceleration term ω̇ × r is not: differencing the gyro would add more noise than it
    /// removes).
    pub(super) fn imu_3d(&mut self, t: u64, accel: [f64; 3], gyro: [f64; 3]) {
        let bias = self.core.sd.as_ref().map_or(Vector3::zeros(), |kf| {
            Vector3::new(kf.x[BG], kf.x[BG + 1], kf.x[BG + 2])
        });
        let w = Vector3::from(gyro) - bias;
        let r = Vector3::from(self.cfg.imu_lever_arm_m);
        let f = Vector3::from(accel) - w.cross(&w.cross(&r));
        self.core.imu = Some((t, [f[0], f[1], f[2]], gyro));
    }

    fn kf3(&mut self) -> &mut Strapdown {
        self.core.sd.as_mut().expect("3D filter initialised")
    }

    /// Wheel speed, the non-holonomic constraint (while moving) and the bicycle yaw rate
    /// against the gyro.
    pub(super) fn vehicle_3d(&mut self, m: &VehicleState, speed_ok: bool, steering_ok: bool) {
        let Some(kf) = self.core.sd.as_ref() else {
            return;
        };
        let x = kf.x;
        let stationary = self.core.stationary.is_stationary();
        let lim = self.lim;
        if speed_ok {
            let v = m.speed_mps;
            let sv = self.cfg.speed_sigma + self.cfg.speed_sigma_scale * v.abs();
            let (h, hm) = sd::wheel_speed(&x);
            let (gate, gate2) = (self.gate(1), self.gate(2));
            let stats = &mut self.core.stats.speed;
            let kf = self.core.sd.as_mut().unwrap();
            gated(kf, stats, scalar(v, h, hm, sv * sv), gate, &lim);
            if !stationary {
                let (h, hm) = sd::lateral_vertical(&kf.x);
                let m = isotropic(SVector::zeros(), h, hm, self.cfg.nhc_sigma.powi(2));
                gated(kf, &mut self.core.stats.nhc, m, gate2, &lim);
            }
        }
        let x = self.kf3().x;
        let forward = sd::body_velocity(&x).0[0];
        let gyro = self.fresh_imu(self.core.t).map(|(_, w)| w[2]);
        if let Some(gyro_z) = gyro.filter(|_| steering_ok && forward.abs() > 0.3 && !stationary) {
            // Bicycle constraint: ω_z − b_gz − v/L · tan(δ_measured − δ₀) = 0.
            let l = self.cfg.wheelbase_m;
            let (h, hm) = sd::bicycle(&x, gyro_z, m.road_wheel_angle_rad, l);
            // The gyro sample is part of this pseudo-measurement: its noise too.
            let r = self.bicycle_variance(forward, m.road_wheel_angle_rad - x[DO])
                + self.cfg.gyro_sigma.powi(2);
            let gate = self.gate(1);
            let kf = self.core.sd.as_mut().unwrap();
            gated(
                kf,
                &mut self.core.stats.bicycle,
                scalar(0.0, h, hm, r),
                gate,
                &lim,
            );
        }
    }

    /// 3D position update of the point at `arm` (body, m) measured at `z` (ENU, m, σ `sigma`).
    pub(super) fn position_3d(
        &mut self,
        z: [f64; 3],
        sigma: [f64; 3],
        arm: [f64; 3],
    ) -> UpdateOutcome {
        let gate = self.gate(3);
        let lim = self.lim;
        let kf = self.kf3();
        let (h, hm) = sd::position(&kf.x, arm);
        let r = SMatrix::from_diagonal(&Vector3::from(sigma).component_mul(&Vector3::from(sigma)));
        kf.update(Vector3::from(z), h, hm, r, &[], gate, &lim)
    }

    /// Puts the position on the fix `z` of the point at `arm`, with twice its σ.
    pub(super) fn reanchor_3d(&mut self, z: [f64; 3], sigma: [f64; 3], arm: [f64; 3]) {
        let kf = self.kf3();
        let p = Vector3::from(z) - rotation(&kf.x) * Vector3::from(arm);
        for k in 0..3 {
            kf.x[POS + k] = p[k];
        }
        reset_states(
            kf,
            &[
                (POS, 2.0 * sigma[0]),
                (POS + 1, 2.0 * sigma[1]),
                (POS + 2, 2.0 * sigma[2]),
            ],
        );
    }

    /// GNSS velocity (ENU, m/s, σ `sigma` per axis) of the antenna at `arm`.
    pub(super) fn velocity_3d(&mut self, vel: [f64; 3], sigma: f64, arm: [f64; 3]) {
        let lim = self.lim;
        let t = self.core.t;
        let x = self.kf3().x;
        let gyro = self
            .fresh_imu(t)
            .map_or([x[BG], x[BG + 1], x[BG + 2]], |(_, w)| w);
        let (h, hm) = sd::velocity(&x, arm, gyro);
        let (z, r) = (Vector3::from(vel), sigma * sigma);
        let kf = self.core.sd.as_mut().unwrap();
        let stats = &mut self.core.stats.gnss_vel;
        if self.cfg.gnss_velocity_up {
            gated(kf, stats, first_rows::<3>(z, h, hm, r), self.gates[3], &lim);
        } else {
            gated(kf, stats, first_rows::<2>(z, h, hm, r), self.gates[2], &lim);
        }
    }

    /// The INS attitude (roll, pitch, yaw; σ from the INS, floored and inflated).
    pub(super) fn attitude_3d(&mut self, m: &InsSolution) {
        let std = if m.header.has(ins_valid::ATTITUDE_STD) {
            m.attitude_std_rpy
        } else {
            [0.5f64.to_radians(), 0.5f64.to_radians(), 2f64.to_radians()]
        };
        let floor = [
            0.05f64.to_radians(),
            0.05f64.to_radians(),
            self.cfg.yaw_sigma_floor,
        ];
        let var: [f64; 3] =
            std::array::from_fn(|k| (std[k].max(floor[k]) * self.cfg.ins_inflation).powi(2));
        let gate = self.gate(3);
        let lim = self.lim;
        let kf = self.core.sd.as_mut().unwrap();
        let (h, hm) = sd::direct::<3>(&kf.x, ATT);
        let m = Measurement {
            z: Vector3::new(m.ypr[2], m.ypr[1], m.ypr[0]),
            h,
            hm,
            r: SMatrix::from_diagonal(&Vector3::from(var)),
            angles: &[0, 1, 2],
        };
        gated(kf, &mut self.core.stats.attitude, m, gate, &lim);
    }

    /// A yaw measurement (dual-antenna compass), rad, variance `r`.
    pub(super) fn yaw_3d(&mut self, yaw: f64, r: f64) {
        let gate = self.gate(1);
        let lim = self.lim;
        let kf = self.core.sd.as_mut().unwrap();
        let (h, hm) = sd::direct::<1>(&kf.x, YAW);
        let mut m = scalar(yaw, h[0], hm, r);
        m.angles = &[0];
        gated(kf, &mut self.core.stats.compass, m, gate, &lim);
    }

    /// At standstill: zero velocity (ZUPT), and the gyro reading is its bias (ZARU).
    pub(super) fn zero_motion_3d(&mut self) {
        let gate = self.gate(3);
        let lim = self.lim;
        let gyro = self.fresh_imu(self.core.t).map(|(_, w)| w);
        let (zv, zw, gs) = (
            self.cfg.zupt_sigma,
            self.cfg.zaru_sigma,
            self.cfg.gyro_sigma,
        );
        let Some(kf) = self.core.sd.as_mut() else {
            return;
        };
        let (h, hm) = sd::direct::<3>(&kf.x, VEL);
        let m = isotropic(SVector::zeros(), h, hm, zv * zv);
        gated(kf, &mut self.core.stats.zupt, m, gate, &lim);
        if let Some(w) = gyro {
            let (h, hm) = sd::direct::<3>(&kf.x, BG);
            let m = isotropic(Vector3::from(w), h, hm, zw * zw + gs * gs);
            gated(kf, &mut self.core.stats.zupt, m, gate, &lim);
        }
    }

    /// Starts the 3D filter: position from the fix, yaw from the heading, roll and pitch from
    /// `start.tilt` or, without one, from the newest specific force (the cart is nearly
    /// unaccelerated when the first fix arrives), velocity along the body axis at the wheel
    /// speed.
    pub(super) fn initialize_3d(&mut self, t: u64, start: Start) {
        let Start {
            pos,
            pos_sigma,
            arm,
            heading,
            heading_sigma,
            tilt,
        } = start;
        let (roll, pitch, tilt_sigma) = match (tilt, self.core.imu) {
            (Some((r, p)), _) => (r, p, 0.01),
            (None, Some((_, f, _))) => {
                let (r, p) = sd::level(f);
                (r, p, 0.03)
            }
            (None, None) => (0.0, 0.0, 0.1),
        };
        let r = sd::rotation_of(roll, pitch, heading);
        let p = Vector3::from(pos) - r * Vector3::from(arm);
        let speed = self.core.last_speed.map_or(0.0, |(_, v)| v);
        let v = r * Vector3::new(speed, 0.0, 0.0);
        let mut x = State3::zeros();
        let mut var = [0.0; NS];
        for k in 0..3 {
            x[POS + k] = p[k];
            x[VEL + k] = v[k];
            var[POS + k] = pos_sigma[k] * pos_sigma[k];
            var[VEL + k] = 0.5;
            var[BA + k] = 0.1f64.powi(2);
            var[BG + k] = 0.01f64.powi(2);
        }
        x[ATT] = roll;
        x[ATT + 1] = pitch;
        x[YAW] = trolley_geo::wrap(heading);
        var[ATT] = tilt_sigma * tilt_sigma;
        var[ATT + 1] = tilt_sigma * tilt_sigma;
        var[YAW] = heading_sigma * heading_sigma;
        x[SC] = 1.0;
        var[SC] = 0.05f64.powi(2);
        var[DO] = 0.02f64.powi(2);
        self.core.sd = Some(Strapdown::new(x, var));
        self.core.t = self.core.t.max(t);
    }

    /// The 3D pose predicted to `t` ns (see [`Estimator::pose_at`]).
    pub(super) fn pose_3d(&self, t: u64) -> Option<Pose> {
        let kf = self.core.sd.as_ref()?;
        let datum = self.core.datum?;
        let dt = (t.saturating_sub(self.core.t) as f64 * 1e-9).min(self.cfg.max_dt_s);
        let u = self.control(t.max(self.core.t));
        let (x, p) = if dt > 0.0 {
            let mut e = kf.clone();
            e.predict(dt, &u, &self.q3, &self.lim);
            (e.x, e.p)
        } else {
            (kf.x, kf.p)
        };
        let (roll, pitch, yaw) = (x[ATT], x[ATT + 1], x[YAW]);
        let [ox, oy] = self.cfg.output_point_m;
        let out =
            Vector3::new(x[POS], x[POS + 1], x[POS + 2]) + rotation(&x) * Vector3::new(ox, oy, 0.0);
        let enu = [out[0], out[1], out[2]];
        let (lat, lon, alt) = datum.to_lla(enu);
        let rate = u.rate(&x);
        let mut pose = Pose {
            datum_lla: [datum.lat_deg, datum.lon_deg, datum.alt_m],
            lat_deg: lat,
            lon_deg: lon,
            alt_m: alt,
            position_enu: enu,
            orientation: quaternion(roll, pitch, yaw),
            ypr: [yaw, pitch, roll],
            velocity_enu: [x[VEL], x[VEL + 1], x[VEL + 2]],
            angular_rate_body: [rate[0], rate[1], rate[2]],
            mode: self.core.mode as u8,
            ..Pose::default()
        };
        pose.header.sensor_time_ns = t.max(self.core.t);
        // Pose covariance over (e, n, u, roll, pitch, yaw); twist over (v_e, v_n, v_u, ω).
        let pose_idx = [POS, POS + 1, POS + 2, ATT, ATT + 1, YAW];
        let twist_idx = [VEL, VEL + 1, VEL + 2, BG, BG + 1, BG + 2];
        let gyro_var = self.cfg.gyro_sigma.powi(2);
        for i in 0..6 {
            for j in 0..6 {
                pose.pose_covariance[i][j] = p[(pose_idx[i], pose_idx[j])];
                pose.velocity_covariance[i][j] =
                    p[(twist_idx[i], twist_idx[j])] + if i == j && i >= 3 { gyro_var } else { 0.0 };
            }
        }
        self.mark(&mut pose, t);
        pose.flags |= pose_flags::THREE_D;
        Some(pose)
    }
}

/// A scalar measurement of the 3D filter.
fn scalar(z: f64, h: f64, hm: sd::Jac<1>, r: f64) -> Measurement<'static, NS, 1> {
    isotropic(SVector::from([z]), SVector::from([h]), hm, r)
}

/// A measurement of the 3D filter whose `M` components are independent with variance `r`.
fn isotropic<const M: usize>(
    z: SVector<f64, M>,
    h: SVector<f64, M>,
    hm: sd::Jac<M>,
    r: f64,
) -> Measurement<'static, NS, M> {
    Measurement {
        z,
        h,
        hm,
        r: SMatrix::identity() * r,
        angles: &[],
    }
}

/// The first `M` rows of a 3-row measurement, each with variance `r`.
fn first_rows<const M: usize>(
    z: Vector3<f64>,
    h: Vector3<f64>,
    hm: sd::Jac<3>,
    r: f64,
) -> Measurement<'static, NS, M> {
    isotropic(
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
}
