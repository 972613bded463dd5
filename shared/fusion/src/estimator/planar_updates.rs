//! The planar filter's side of each estimator update ([`super::filter::Filter::Planar`]): the
//! models of [`crate::planar`] with their noise and gates, the start, and the planar pose.

use super::filter::{Ctx, Fix, Measurement, Start, gated, reset_states};
use super::stats::{Stats, UpdateStats};
use crate::ekf::{DO, E, Ekf, IE, IN, N, NO, State, TH, UpdateOutcome, V, W};
use crate::planar;
use nalgebra::{SMatrix, SVector};
use trolley_geo::{Datum, wrap};
use trolley_msgs::{Pose, VehicleState};

/// The planar filter at `start`: the reference point behind the fixed point, the heading, the
/// wheel speed; slow states at their nominal values.
pub(super) fn start(start: &Start) -> Ekf {
    let Start {
        pos,
        pos_sigma,
        arm,
        heading,
        heading_sigma,
        speed,
        ins_error_sigma,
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
        1.0,
        0.0,
        0.0,
        0.0,
    ]);
    let var = [
        pos_sigma * pos_sigma,
        pos_sigma * pos_sigma,
        heading_sigma * heading_sigma,
        1.0,
        0.1,
        0.01f64.powi(2),
        0.05f64.powi(2),
        0.02f64.powi(2),
        ins_error_sigma * ins_error_sigma,
        ins_error_sigma * ins_error_sigma,
    ];
    Ekf::new(x, var)
}

/// The gyro's z rate (rad/s) against ω + b_g.
pub(super) fn gyro(k: &mut Ekf, ctx: &Ctx<'_>, stats: &mut Stats, gyro_z: f64) {
    let (h, hm) = planar::gyro(&k.x);
    let r = ctx.cfg.gyro_sigma * ctx.cfg.gyro_sigma;
    let m = Measurement::scalar(gyro_z, h, hm, r);
    gated(k, &mut stats.gyro, m, ctx.gate(1), &ctx.noise.lim);
}

/// Wheel speed (reported = scale × true speed), then the bicycle constraint
/// ω − v/L · tan(δ_measured − δ₀) = 0 while moving.
pub(super) fn vehicle(
    k: &mut Ekf,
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
        let (h, hm) = planar::wheel_speed(&k.x);
        gated(
            k,
            &mut stats.speed,
            Measurement::scalar(v, h, hm, sv * sv),
            ctx.gate(1),
            lim,
        );
    }
    let moving = k.x[V].abs() > 0.3;
    if steering_ok && moving && !ctx.stationary {
        let (h, hm) = planar::bicycle(&k.x, m.road_wheel_angle_rad, cfg.wheelbase_m);
        let r = ctx.bicycle_variance(k.x[V], m.road_wheel_angle_rad - k.x[DO]);
        gated(
            k,
            &mut stats.bicycle,
            Measurement::scalar(0.0, h, hm, r),
            ctx.gate(1),
            lim,
        );
    }
}

/// Horizontal position of the point at `arm` measured by `fix` at `z` (ENU, white σ
/// `sigma`, m).
pub(super) fn position(
    k: &mut Ekf,
    ctx: &Ctx<'_>,
    fix: Fix,
    z: [f64; 3],
    sigma: [f64; 3],
    arm: [f64; 3],
) -> UpdateOutcome {
    let arm = [arm[0], arm[1]];
    let model = match fix {
        Fix::Gnss => planar::position(&k.x, arm),
        Fix::Ins => planar::ins_position(&k.x, arm),
    };
    position_update(k, ctx, z, sigma, model)
}

/// An INS position at standstill: the pose is known not to move, so the sample measures the
/// INS's error alone — the pose's own uncertainty left out of the gain, only ε corrected.
pub(super) fn ins_error_at_rest(
    k: &mut Ekf,
    ctx: &Ctx<'_>,
    z: [f64; 3],
    sigma: [f64; 3],
    arm: [f64; 3],
) -> UpdateOutcome {
    let (h, mut hm) = planar::ins_position(&k.x, [arm[0], arm[1]]);
    for j in (0..IE).chain(IN + 1..hm.ncols()) {
        hm.column_mut(j).fill(0.0);
    }
    k.with_only(&[IE, IN], |k| position_update(k, ctx, z, sigma, (h, hm)))
}

/// The gated update of a horizontal position `z` (white σ `sigma`, m) with its model.
fn position_update(
    k: &mut Ekf,
    ctx: &Ctx<'_>,
    z: [f64; 3],
    sigma: [f64; 3],
    (h, hm): (SVector<f64, 2>, SMatrix<f64, 2, N>),
) -> UpdateOutcome {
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

/// Moves the position onto the fix `z` of the point at `arm`, with twice its σ.
pub(super) fn reanchor(k: &mut Ekf, z: [f64; 3], sigma: [f64; 3], arm: [f64; 3]) {
    let (s, c) = k.x[TH].sin_cos();
    k.x[E] = z[0] - (c * arm[0] - s * arm[1]);
    k.x[NO] = z[1] - (s * arm[0] + c * arm[1]);
    reset_states(k, &[(E, 2.0 * sigma[0]), (NO, 2.0 * sigma[1])]);
}

/// Horizontal velocity (ENU, m/s, σ `sigma` per axis) of the point at `arm`, counted in
/// `stats`.
pub(super) fn velocity(
    k: &mut Ekf,
    ctx: &Ctx<'_>,
    stats: &mut UpdateStats,
    vel: [f64; 3],
    sigma: f64,
    arm: [f64; 3],
) {
    let (h, hm) = planar::velocity(&k.x, [arm[0], arm[1]]);
    let m = Measurement::isotropic(SVector::from([vel[0], vel[1]]), h, hm, sigma * sigma);
    gated(k, stats, m, ctx.gate(2), &ctx.noise.lim);
}

/// A heading measurement (rad, variance `r`; the innovation wrapped), counted as a compass
/// update.
pub(super) fn yaw(k: &mut Ekf, ctx: &Ctx<'_>, stats: &mut Stats, yaw: f64, r: f64) {
    let (h, hm) = planar::direct(&k.x, TH);
    let mut m = Measurement::scalar(yaw, h, hm, r);
    m.angles = &[0];
    gated(k, &mut stats.compass, m, ctx.gate(1), &ctx.noise.lim);
}

/// Zero-velocity (ZUPT, on v) and zero-angular-rate (ZARU, on ω) updates.
pub(super) fn zero_motion(k: &mut Ekf, ctx: &Ctx<'_>, stats: &mut Stats) {
    let (zv, zw) = (ctx.cfg.zupt_sigma, ctx.cfg.zaru_sigma);
    for (i, sigma) in [(V, zv), (W, zw)] {
        let (h, hm) = planar::direct(&k.x, i);
        let m = Measurement::scalar(0.0, h, hm, sigma * sigma);
        gated(k, &mut stats.zupt, m, ctx.gate(1), &ctx.noise.lim);
    }
}

/// The planar pose `dt` s ahead (predicted on a copy) at the output point. Covariance over
/// (e, n, u, roll, pitch, yaw): up and the tilts get fixed large variances (the planar filter
/// has none); twist: velocity from (θ, v), yaw rate from ω.
pub(super) fn pose(k: &Ekf, ctx: &Ctx<'_>, dt: f64, datum: &Datum) -> Pose {
    let (x, p) = if dt > 0.0 {
        let mut e = k.clone();
        e.predict(dt, &ctx.noise.planar, &ctx.noise.lim);
        (e.x, e.p)
    } else {
        (k.x, k.p)
    };
    let (s, c) = x[TH].sin_cos();
    let arm = ctx.cfg.output_point_m;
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
    let idx = [Some(E), Some(NO), None, None, None, Some(TH)];
    let fixed = [0.0, 0.0, 100.0, 0.01, 0.01, 0.0];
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
    pose.velocity_covariance[2][2] = 1.0;
    pose.velocity_covariance[3][3] = 0.01;
    pose.velocity_covariance[4][4] = 0.01;
    pose.velocity_covariance[5][5] = p[(W, W)];
    pose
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
        let k = start(&s);
        assert!((k.x[E] - 10.0).abs() < 1e-12 && (k.x[NO] - 19.0).abs() < 1e-12);
        assert_eq!(k.x[V], 2.0);
        assert!((k.p[(E, E)] - 0.49).abs() < 1e-12, "the larger σ");
        assert_eq!(k.x.len(), N);
    }
}
