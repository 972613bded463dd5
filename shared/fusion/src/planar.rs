//! The planar model (`dimensions = 2`): its state, its motion model, and its measurement models
//! as pure `(h(x), ∂h/∂x)` functions, beside the 3D filter's in [`crate::strapdown`].
//!
//! State (rear-axle reference point, local ENU), laid out in [`state`]: east and north (m),
//! heading (rad, 0 = east, CCW), forward speed (m/s, signed), yaw rate (rad/s), gyro z bias
//! (rad/s), wheel-speed scale (reported / true, ≈ 1), road-wheel angle offset (rad); the INS's
//! position error east and north (m, a first-order Gauss–Markov process: the VN-300's own
//! solution errs smoothly and slowly, not white). The bias, scale and offset are slow states the
//! filter calibrates online. Units: m, rad, m/s, rad/s; ENU world, FLU body; arms from the rear
//! axle (the reference point).

use crate::kalman::{GaussMarkov, Kalman, Limits};
use nalgebra::{SMatrix, SVector};
use trolley_geo::wrap;

/// The planar state's blocks, each defined once.
pub mod state {
    use crate::state::{Block, Layout, Named};

    /// East, north of the reference point, m.
    pub const POSITION: Block = Block::first(2);
    /// Heading, rad (0 = east, counter-clockwise).
    pub const HEADING: Block = POSITION.then(1);
    /// Forward speed, m/s (signed).
    pub const SPEED: Block = HEADING.then(1);
    /// Yaw rate, rad/s.
    pub const YAW_RATE: Block = SPEED.then(1);
    /// Gyro z bias, rad/s.
    pub const GYRO_BIAS: Block = YAW_RATE.then(1);
    /// Wheel-speed scale, reported / true.
    pub const WHEEL_SCALE: Block = GYRO_BIAS.then(1);
    /// Road-wheel angle offset, rad.
    pub const STEER_OFFSET: Block = WHEEL_SCALE.then(1);
    /// The INS's position error, east and north, m.
    pub const INS_ERROR: Block = STEER_OFFSET.then(2);
    /// Number of states.
    pub const N: usize = INS_ERROR.end();

    /// East (the first position state).
    pub const E: usize = POSITION.at(0);
    /// North.
    pub const NO: usize = POSITION.at(1);
    /// Heading.
    pub const TH: usize = HEADING.idx;
    /// Forward speed.
    pub const V: usize = SPEED.idx;
    /// Yaw rate.
    pub const W: usize = YAW_RATE.idx;

    const fn named(name: &'static str, block: Block, unit: &'static str) -> Named {
        Named { name, block, unit }
    }

    /// The slowly varying states the filter calibrates while it runs.
    const CALIBRATION: [Named; 3] = [
        named("gyro_bias", GYRO_BIAS, "rad/s"),
        named("wheel_scale", WHEEL_SCALE, "1"),
        named("steer_offset", STEER_OFFSET, "rad"),
    ];

    /// Every block in order.
    const BLOCKS: [Named; 8] = [
        named("position", POSITION, "m"),
        named("heading", HEADING, "rad"),
        named("speed", SPEED, "m/s"),
        named("yaw_rate", YAW_RATE, "rad/s"),
        CALIBRATION[0],
        CALIBRATION[1],
        CALIBRATION[2],
        named("ins_error", INS_ERROR, "m"),
    ];

    /// The layout.
    pub const LAYOUT: Layout = Layout {
        blocks: &BLOCKS,
        position: POSITION,
        ins_error: INS_ERROR,
        calibration: &CALIBRATION,
    };
}

use state::{E, GYRO_BIAS, INS_ERROR, N, NO, STEER_OFFSET, TH, V, W, WHEEL_SCALE};

/// State vector.
pub type State = SVector<f64, N>;
/// Covariance.
pub type Cov = SMatrix<f64, N, N>;
/// A measurement row block: `M` rows over the planar state.
pub type Jac<const M: usize> = SMatrix<f64, M, N>;
/// The planar filter.
pub type Ekf = Kalman<N>;

/// Process noise densities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessNoise {
    /// Longitudinal acceleration, m/s²/√Hz.
    pub accel: f64,
    /// Yaw acceleration, rad/s²/√Hz.
    pub yaw_accel: f64,
    /// Gyro bias random walk, rad/s/√s.
    pub gyro_bias: f64,
    /// Position random walk (unmodelled motion), m/√s.
    pub position: f64,
    /// Wheel-speed scale random walk, 1/√s.
    pub speed_scale: f64,
    /// Road-wheel offset random walk, rad/√s.
    pub steer_offset: f64,
    /// The INS's position error, per axis.
    pub ins_error: GaussMarkov,
}

impl Ekf {
    /// A planar filter at `x` with diagonal covariance `var`.
    pub fn new(x: State, var: [f64; N]) -> Self {
        let mut angles = [false; N];
        angles[TH] = true;
        Kalman::with_angles(x, var, angles)
    }

    /// Motion model over `dt` (s): constant speed and yaw rate, midpoint heading.
    pub fn f(x: &State, dt: f64) -> State {
        let th_mid = x[TH] + 0.5 * x[W] * dt;
        let mut y = *x;
        y[E] += x[V] * th_mid.cos() * dt;
        y[NO] += x[V] * th_mid.sin() * dt;
        y[TH] = wrap(x[TH] + x[W] * dt);
        y
    }

    /// Jacobian of [`Ekf::f`].
    pub fn jacobian(x: &State, dt: f64) -> Cov {
        let th_mid = x[TH] + 0.5 * x[W] * dt;
        let (s, c) = th_mid.sin_cos();
        let mut j = Cov::identity();
        j[(E, TH)] = -x[V] * s * dt;
        j[(E, V)] = c * dt;
        j[(E, W)] = -x[V] * s * 0.5 * dt * dt;
        j[(NO, TH)] = x[V] * c * dt;
        j[(NO, V)] = s * dt;
        j[(NO, W)] = x[V] * c * 0.5 * dt * dt;
        j[(TH, W)] = dt;
        j
    }

    /// Predicts over `dt` ≥ 0 s.
    pub fn predict(&mut self, dt: f64, q: &ProcessNoise, lim: &Limits) {
        if dt <= 0.0 {
            return;
        }
        let mut f = Self::jacobian(&self.x, dt);
        self.x = Self::f(&self.x, dt);
        let a = q.ins_error.pole(dt);
        for i in INS_ERROR.range() {
            f[(i, i)] = a;
            self.x[i] *= a;
        }
        let mut qm = Cov::zeros();
        // Discrete white-acceleration model for (position, speed) along the heading and
        // (heading, yaw rate); bias and position random walks.
        let (dt2, dt3) = (dt * dt, dt * dt * dt);
        let qa = q.accel * q.accel;
        let qw = q.yaw_accel * q.yaw_accel;
        qm[(V, V)] = qa * dt;
        qm[(W, W)] = qw * dt;
        qm[(TH, TH)] = qw * dt3 / 3.0;
        qm[(TH, W)] = qw * dt2 / 2.0;
        qm[(W, TH)] = qw * dt2 / 2.0;
        let qp = q.position * q.position * dt + qa * dt3 / 3.0;
        qm[(E, E)] = qp;
        qm[(NO, NO)] = qp;
        let (bg, sc, dof) = (GYRO_BIAS.idx, WHEEL_SCALE.idx, STEER_OFFSET.idx);
        qm[(bg, bg)] = q.gyro_bias * q.gyro_bias * dt;
        qm[(sc, sc)] = q.speed_scale * q.speed_scale * dt;
        qm[(dof, dof)] = q.steer_offset * q.steer_offset * dt;
        for i in INS_ERROR.range() {
            qm[(i, i)] = q.ins_error.variance(dt);
        }
        self.p = f * self.p * f.transpose() + qm;
        self.condition(lim);
    }
}

/// The gyro's z rate: ω + b_g, rad/s.
pub fn gyro(x: &State) -> (f64, Jac<1>) {
    let mut hm = Jac::<1>::zeros();
    hm[W] = 1.0;
    hm[GYRO_BIAS.idx] = 1.0;
    (x[W] + x[GYRO_BIAS.idx], hm)
}

/// The reported wheel speed: scale × forward speed, m/s.
pub fn wheel_speed(x: &State) -> (f64, Jac<1>) {
    let sc = WHEEL_SCALE.idx;
    let mut hm = Jac::<1>::zeros();
    hm[V] = x[sc];
    hm[sc] = x[V];
    (x[sc] * x[V], hm)
}

/// The bicycle constraint (≈ 0): ω − v/L·tan(δ − δ₀) for the reported road-wheel angle
/// `delta` (rad) and wheelbase `l` (m).
pub fn bicycle(x: &State, delta: f64, l: f64) -> (f64, Jac<1>) {
    let d = delta - x[STEER_OFFSET.idx];
    let (t, sec2) = (d.tan(), 1.0 / d.cos().powi(2));
    let mut hm = Jac::<1>::zeros();
    hm[V] = -t / l;
    hm[W] = 1.0;
    hm[STEER_OFFSET.idx] = x[V] / l * sec2;
    (x[W] - x[V] / l * t, hm)
}

/// East and north of a point at `arm` (body x, y from the reference point, m).
pub fn position(x: &State, arm: [f64; 2]) -> (SVector<f64, 2>, Jac<2>) {
    let (s, c) = x[TH].sin_cos();
    let h = SVector::from([
        x[E] + c * arm[0] - s * arm[1],
        x[NO] + s * arm[0] + c * arm[1],
    ]);
    let mut hm = Jac::<2>::zeros();
    hm[(0, E)] = 1.0;
    hm[(0, TH)] = -s * arm[0] - c * arm[1];
    hm[(1, NO)] = 1.0;
    hm[(1, TH)] = c * arm[0] - s * arm[1];
    (h, hm)
}

/// The INS's east and north of its point at `arm`: the point plus the INS's own error
/// (εₑ, εₙ), m.
pub fn ins_position(x: &State, arm: [f64; 2]) -> (SVector<f64, 2>, Jac<2>) {
    let (mut h, mut hm) = position(x, arm);
    for k in 0..2 {
        h[k] += x[INS_ERROR.at(k)];
        hm[(k, INS_ERROR.at(k))] = 1.0;
    }
    (h, hm)
}

/// The velocity in the body frame (forward, left) of a point at `arm` (body x, y from the rear
/// axle, m) of a vehicle moving at forward speed `v` (m/s) and yaw rate `w` (rad/s): the rear
/// axle moves without side-slip, the point at v + ω × arm = (v − ω·y, ω·x). The kinematic model
/// every position and velocity of a mounted sensor rests on ([`velocity`] is its world-frame
/// form; `trolley calibrate vehicle` fits the mounts with it).
pub fn point_velocity(v: f64, w: f64, arm: [f64; 2]) -> [f64; 2] {
    [v - w * arm[1], w * arm[0]]
}

/// East and north velocity of a point at `arm` (body x, y from the reference point, m): the
/// reference point's v·(cos θ, sin θ) plus ω × arm, m/s ([`point_velocity`] turned into ENU).
pub fn velocity(x: &State, arm: [f64; 2]) -> (SVector<f64, 2>, Jac<2>) {
    let (s, c) = x[TH].sin_cos();
    let (v, w) = (x[V], x[W]);
    // d/dθ of the arm in the world, (−s·ax − c·ay, c·ax − s·ay): the point's velocity for ω.
    let lever = [-s * arm[0] - c * arm[1], c * arm[0] - s * arm[1]];
    let mut hm = Jac::<2>::zeros();
    hm[(0, TH)] = -v * s - w * (c * arm[0] - s * arm[1]);
    hm[(0, V)] = c;
    hm[(0, W)] = lever[0];
    hm[(1, TH)] = v * c + w * (-s * arm[0] - c * arm[1]);
    hm[(1, V)] = s;
    hm[(1, W)] = lever[1];
    (
        SVector::from([v * c + w * lever[0], v * s + w * lever[1]]),
        hm,
    )
}

/// State `i` observed directly.
pub fn direct(x: &State, i: usize) -> (f64, Jac<1>) {
    let mut hm = Jac::<1>::zeros();
    hm[i] = 1.0;
    (x[i], hm)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> State {
        State::from([3.0, -2.0, 0.7, 4.5, 0.3, 0.01, 1.02, 0.003, 0.2, -0.1])
    }

    /// ∂g/∂x by central differences.
    fn numeric<const M: usize>(x: &State, g: impl Fn(&State) -> SVector<f64, M>) -> Jac<M> {
        let mut j = Jac::<M>::zeros();
        for k in 0..N {
            let mut dx = State::zeros();
            dx[k] = 1e-6;
            let d = (g(&(x + dx)) - g(&(x - dx))) / 2e-6;
            for i in 0..M {
                j[(i, k)] = d[i];
            }
        }
        j
    }

    fn check<const M: usize>(name: &str, analytic: Jac<M>, numeric: Jac<M>) {
        assert!(
            (analytic - numeric).abs().max() < 1e-6,
            "{name}: {analytic} vs {numeric}"
        );
    }

    fn scalar(h: (f64, Jac<1>)) -> (SVector<f64, 1>, Jac<1>) {
        (SVector::from([h.0]), h.1)
    }

    #[test]
    fn the_layout_covers_the_state_once() {
        assert!(state::LAYOUT.is_contiguous());
        assert_eq!(state::LAYOUT.n(), N);
        assert_eq!(N, 10);
    }

    #[test]
    fn the_motion_jacobian_matches_numerical_differentiation() {
        let x = sample();
        let dt = 0.05;
        let j = Ekf::jacobian(&x, dt);
        check::<N>(
            "motion",
            SMatrix::from_fn(|i, k| j[(i, k)]),
            numeric(&x, |x| Ekf::f(x, dt)),
        );
    }

    #[test]
    fn every_jacobian_matches_numerical_differentiation() {
        let x = sample();
        let arm = [1.0, 0.5];
        check("gyro", gyro(&x).1, numeric(&x, |x| scalar(gyro(x)).0));
        check(
            "wheel speed",
            wheel_speed(&x).1,
            numeric(&x, |x| scalar(wheel_speed(x)).0),
        );
        check(
            "bicycle",
            bicycle(&x, 0.1, 3.4).1,
            numeric(&x, |x| scalar(bicycle(x, 0.1, 3.4)).0),
        );
        check(
            "position",
            position(&x, arm).1,
            numeric(&x, |x| position(x, arm).0),
        );
        check(
            "INS position",
            ins_position(&x, arm).1,
            numeric(&x, |x| ins_position(x, arm).0),
        );
        check(
            "velocity",
            velocity(&x, arm).1,
            numeric(&x, |x| velocity(x, arm).0),
        );
        check(
            "direct",
            direct(&x, TH).1,
            numeric(&x, |x| scalar(direct(x, TH)).0),
        );
    }

    #[test]
    fn the_world_velocity_is_the_body_velocity_turned_by_the_heading() {
        let x = sample();
        let arm = [1.3, -0.4];
        let (s, c) = x[TH].sin_cos();
        let [u, w] = point_velocity(x[V], x[W], arm);
        let (h, _) = velocity(&x, arm);
        assert!((h[0] - (c * u - s * w)).abs() < 1e-12 && (h[1] - (s * u + c * w)).abs() < 1e-12);
    }

    #[test]
    fn an_antenna_ahead_of_a_cart_facing_north_is_north_of_it() {
        let mut x = sample();
        x[E] = 0.0;
        x[NO] = 0.0;
        x[TH] = std::f64::consts::FRAC_PI_2;
        let (h, _) = position(&x, [2.0, 0.0]);
        assert!(h[0].abs() < 1e-12 && (h[1] - 2.0).abs() < 1e-12, "{h}");
        let (v, _) = velocity(&x, [0.0, 0.0]);
        assert!(v[0].abs() < 1e-12 && (v[1] - 4.5).abs() < 1e-12, "{v}");
        // 2 m ahead while turning left at 0.3 rad/s: 0.6 m/s to the west besides.
        let (v, _) = velocity(&x, [2.0, 0.0]);
        assert!(
            (v[0] + 0.6).abs() < 1e-12 && (v[1] - 4.5).abs() < 1e-12,
            "{v}"
        );
    }
}
