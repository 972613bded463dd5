//! The 3D filter's side of each estimator update ([`super::filter::Filter::Spatial`]): the IMU as
//! control input, 3D position/velocity/attitude, wheel speed with the non-holonomic constraint,
//! the bicycle yaw rate against the gyro, ZUPT/ZARU, the start, and the 3D pose.

use super::filter::{Ctx, Fix, Measurement, Start, gated, reset_states};
use super::stats::{Stats, UpdateStats};
use crate::ekf::UpdateOutcome;
use crate::strapdown::{
    self as sd, ATT, BA, BG, Control, DO, NS, POS, SC, State3, Strapdown, VEL, YAW, rotation,
};
use nalgebra::{SMatrix, SVector, Vector3};
use trolley_geo::Datum;
use trolley_msgs::{InsSolution, Pose, VehicleState, ins_valid};

/// The control input of a prediction: the fresh IMU sample (held), or without one constant
/// velocity; position and attitude held at standstill.
pub(super) fn control(k: &Strapdown, ctx: &Ctx<'_>) -> Control {
    match ctx.imu {
        Some((accel, gyro)) => Control {
            accel,
            gyro,
            still: ctx.stationary,
        },
        None => Control::hold(&k.x),
    }
}

/// The gyro bias estimate, rad/s (body FLU).
pub(super) fn gyro_bias(k: &Strapdown) -> [f64; 3] {
    [k.x[BG], k.x[BG + 1], k.x[BG + 2]]
}

/// Starts the 3D filter: position from the fix, yaw from the heading, roll and pitch from
/// `start.tilt` or, without one, from the newest specific force (the cart is nearly
/// unaccelerated when the first fix arrives), velocity along the body axis at the wheel speed.
pub(super) fn start(start: &Start) -> Strapdown {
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
    } = *start;
    let (roll, pitch, tilt_sigma) = match (tilt, force) {
        (Some((r, p)), _) => (r, p, 0.01),
        (None, Some(f)) => {
            let (r, p) = sd::level(f);
            (r, p, 0.03)
        }
        (None, None) => (0.0, 0.0, 0.1),
    };
    let r = sd::rotation_of(roll, pitch, heading);
    let p = Vector3::from(pos) - r * Vector3::from(arm);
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
        var[sd::INS_ERR + k] = ins_error_sigma * ins_error_sigma;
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
    Strapdown::new(x, var)
}

/// Wheel speed, the non-holonomic constraint (while moving) and the bicycle yaw rate against
/// the gyro: ω_z − b_gz − v/L · tan(δ_measured − δ₀) = 0.
pub(super) fn vehicle(
    k: &mut Strapdown,
    ctx: &Ctx<'_>,
    stats: &mut Stats,
    m: &VehicleState,
    speed_ok: bool,
    steering_ok: bool,
) {
    let (cfg, lim) = (ctx.cfg, &ctx.noise.lim);
    if speed_ok {
        let v = m.speed_mps;
        let sv = cfg.speed_sigma + cfg.speed_sigma_scale * v.abs();
        let (h, hm) = sd::wheel_speed(&k.x);
        gated(
            k,
            &mut stats.speed,
            Measurement::scalar(v, h, hm, sv * sv),
            ctx.gate(1),
            lim,
        );
        if !ctx.stationary {
            let (h, hm) = sd::lateral_vertical(&k.x);
            let m = Measurement::isotropic(SVector::zeros(), h, hm, cfg.nhc_sigma.powi(2));
            gated(k, &mut stats.nhc, m, ctx.gate(2), lim);
        }
    }
    let x = k.x;
    let forward = sd::body_velocity(&x).0[0];
    let gyro = ctx.imu.map(|(_, w)| w[2]);
    if let Some(gyro_z) = gyro.filter(|_| steering_ok && forward.abs() > 0.3 && !ctx.stationary) {
        let (h, hm) = sd::bicycle(&x, gyro_z, m.road_wheel_angle_rad, cfg.wheelbase_m);
        // The gyro sample is part of this pseudo-measurement: its noise too.
        let r =
            ctx.bicycle_variance(forward, m.road_wheel_angle_rad - x[DO]) + cfg.gyro_sigma.powi(2);
        gated(
            k,
            &mut stats.bicycle,
            Measurement::scalar(0.0, h, hm, r),
            ctx.gate(1),
            lim,
        );
    }
}

/// 3D position of the point at `arm` (body, m) measured at `z` (ENU, m, σ `sigma`).
pub(super) fn position(
    k: &mut Strapdown,
    ctx: &Ctx<'_>,
    fix: Fix,
    z: [f64; 3],
    sigma: [f64; 3],
    arm: [f64; 3],
) -> UpdateOutcome {
    let model = match fix {
        Fix::Gnss => sd::position(&k.x, arm),
        Fix::Ins => sd::ins_position(&k.x, arm),
    };
    position_update(k, ctx, z, sigma, model)
}

/// An INS position at standstill: the pose is known not to move, so the sample measures the
/// INS's error alone — the pose's own uncertainty left out of the gain, only ε corrected.
pub(super) fn ins_error_at_rest(
    k: &mut Strapdown,
    ctx: &Ctx<'_>,
    z: [f64; 3],
    sigma: [f64; 3],
    arm: [f64; 3],
) -> UpdateOutcome {
    let (h, mut hm) = sd::ins_position(&k.x, arm);
    let eps = sd::INS_ERR..sd::INS_ERR + 3;
    for j in (0..hm.ncols()).filter(|j| !eps.contains(j)) {
        hm.column_mut(j).fill(0.0);
    }
    let free: [usize; 3] = std::array::from_fn(|i| sd::INS_ERR + i);
    k.with_only(&free, |k| position_update(k, ctx, z, sigma, (h, hm)))
}

/// The gated update of a position `z` (white σ `sigma`, m) with its model.
fn position_update(
    k: &mut Strapdown,
    ctx: &Ctx<'_>,
    z: [f64; 3],
    sigma: [f64; 3],
    (h, hm): (Vector3<f64>, SMatrix<f64, 3, NS>),
) -> UpdateOutcome {
    let r = SMatrix::from_diagonal(&Vector3::from(sigma).component_mul(&Vector3::from(sigma)));
    k.update(Vector3::from(z), h, hm, r, &[], ctx.gate(3), &ctx.noise.lim)
}

/// Puts the position on the fix `z` of the point at `arm`, with twice its σ.
pub(super) fn reanchor(k: &mut Strapdown, z: [f64; 3], sigma: [f64; 3], arm: [f64; 3]) {
    let p = Vector3::from(z) - rotation(&k.x) * Vector3::from(arm);
    for i in 0..3 {
        k.x[POS + i] = p[i];
    }
    reset_states(
        k,
        &[
            (POS, 2.0 * sigma[0]),
            (POS + 1, 2.0 * sigma[1]),
            (POS + 2, 2.0 * sigma[2]),
        ],
    );
}

/// Velocity (ENU, m/s, σ `sigma` per axis) of the point at `arm`, counted in `stats`;
/// horizontal only unless `vertical`.
#[allow(clippy::too_many_arguments)]
pub(super) fn velocity(
    k: &mut Strapdown,
    ctx: &Ctx<'_>,
    stats: &mut UpdateStats,
    vel: [f64; 3],
    sigma: f64,
    arm: [f64; 3],
    vertical: bool,
) {
    let x = k.x;
    let gyro = ctx.imu.map_or([x[BG], x[BG + 1], x[BG + 2]], |(_, w)| w);
    let (h, hm) = sd::velocity(&x, arm, gyro);
    let (z, r, lim) = (Vector3::from(vel), sigma * sigma, &ctx.noise.lim);
    if vertical {
        gated(k, stats, first_rows::<3>(z, h, hm, r), ctx.gates[3], lim);
    } else {
        gated(k, stats, first_rows::<2>(z, h, hm, r), ctx.gates[2], lim);
    }
}

/// The INS attitude (roll, pitch, yaw; σ from the INS, floored and inflated).
pub(super) fn attitude(k: &mut Strapdown, ctx: &Ctx<'_>, stats: &mut Stats, m: &InsSolution) {
    let cfg = ctx.cfg;
    let std = if m.header.has(ins_valid::ATTITUDE_STD) {
        m.attitude_std_rpy
    } else {
        [0.5f64.to_radians(), 0.5f64.to_radians(), 2f64.to_radians()]
    };
    let floor = [
        0.05f64.to_radians(),
        0.05f64.to_radians(),
        cfg.yaw_sigma_floor,
    ];
    let var: [f64; 3] = std::array::from_fn(|i| (std[i].max(floor[i]) * cfg.ins_inflation).powi(2));
    let (h, hm) = sd::direct::<3>(&k.x, ATT);
    let meas = Measurement {
        z: Vector3::new(m.ypr[2], m.ypr[1], m.ypr[0]),
        h,
        hm,
        r: SMatrix::from_diagonal(&Vector3::from(var)),
        angles: &[0, 1, 2],
    };
    gated(k, &mut stats.attitude, meas, ctx.gate(3), &ctx.noise.lim);
}

/// A yaw measurement (dual-antenna compass), rad, variance `r`.
pub(super) fn yaw(k: &mut Strapdown, ctx: &Ctx<'_>, stats: &mut Stats, yaw: f64, r: f64) {
    let (h, hm) = sd::direct::<1>(&k.x, YAW);
    let mut m = Measurement::scalar(yaw, h[0], hm, r);
    m.angles = &[0];
    gated(k, &mut stats.compass, m, ctx.gate(1), &ctx.noise.lim);
}

/// At standstill: zero velocity (ZUPT), and the gyro reading is its bias (ZARU).
pub(super) fn zero_motion(k: &mut Strapdown, ctx: &Ctx<'_>, stats: &mut Stats) {
    let cfg = ctx.cfg;
    let (zv, zw, gs) = (cfg.zupt_sigma, cfg.zaru_sigma, cfg.gyro_sigma);
    let (gate, lim) = (ctx.gate(3), &ctx.noise.lim);
    let (h, hm) = sd::direct::<3>(&k.x, VEL);
    let m = Measurement::isotropic(SVector::zeros(), h, hm, zv * zv);
    gated(k, &mut stats.zupt, m, gate, lim);
    if let Some((_, w)) = ctx.imu {
        let (h, hm) = sd::direct::<3>(&k.x, BG);
        let m = Measurement::isotropic(Vector3::from(w), h, hm, zw * zw + gs * gs);
        gated(k, &mut stats.zupt, m, gate, lim);
    }
}

/// The 3D pose `dt` s ahead (predicted on a copy with the IMU control) at the output point.
/// Covariance over (e, n, u, roll, pitch, yaw); twist over (v_e, v_n, v_u, ω) with the gyro's
/// noise on the rates.
pub(super) fn pose(k: &Strapdown, ctx: &Ctx<'_>, dt: f64, datum: &Datum) -> Pose {
    let u = control(k, ctx);
    let (x, p) = if dt > 0.0 {
        let mut e = k.clone();
        e.predict(dt, &u, &ctx.noise.spatial, &ctx.noise.lim);
        (e.x, e.p)
    } else {
        (k.x, k.p)
    };
    let (roll, pitch, yaw) = (x[ATT], x[ATT + 1], x[YAW]);
    let [ox, oy] = ctx.cfg.output_point_m;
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
        ..Pose::default()
    };
    let pose_idx = [POS, POS + 1, POS + 2, ATT, ATT + 1, YAW];
    let twist_idx = [VEL, VEL + 1, VEL + 2, BG, BG + 1, BG + 2];
    let gyro_var = ctx.cfg.gyro_sigma.powi(2);
    for i in 0..6 {
        for j in 0..6 {
            pose.pose_covariance[i][j] = p[(pose_idx[i], pose_idx[j])];
            pose.velocity_covariance[i][j] =
                p[(twist_idx[i], twist_idx[j])] + if i == j && i >= 3 { gyro_var } else { 0.0 };
        }
    }
    pose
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
        let k = start(&s);
        assert!(
            (k.x[ATT + 1] + 0.05).abs() < 1e-12,
            "pitch {}",
            k.x[ATT + 1]
        );
        assert!(k.x[ATT].abs() < 1e-12);
    }
}
