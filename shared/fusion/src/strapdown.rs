//! The 3D model (`dimensions = 3`): a strapdown EKF with the IMU as control input, and its
//! measurement models as pure functions `(h(x), ∂h/∂x)`.
//!
//! State (rear-axle reference point, local ENU, body FLU), laid out in [`state`]: position (m)
//! and velocity (m/s) in ENU; roll, pitch, yaw (rad; ZYX Euler angles of the body w.r.t. ENU,
//! R = R_z(ψ)·R_y(θ)·R_x(φ) maps body → world, yaw 0 = east, pitch positive nose down);
//! accelerometer bias (m/s², body); gyro bias (rad/s, body); wheel-speed scale (reported /
//! true); road-wheel angle offset (rad); the INS's position error (m, ENU, first-order
//! Gauss–Markov).
//!
//! Prediction over Δt with the control u = (f, ω) (specific force, m/s², and angular rate,
//! rad/s, body FLU, at the reference point): a_w = R·(f − b_a) + g_w with g_w = (0, 0, −g);
//! p += v·Δt + ½·a_w·Δt²; v += a_w·Δt; (φ, θ, ψ) += E(φ, θ)·(ω − b_g)·Δt. The transition
//! Jacobian is I + D with D sparse (54 entries), so P ← (I + D)·P·(I + D)ᵀ + Q costs O(54·S)
//! instead of O(S³).

use crate::kalman::{GaussMarkov, Kalman, Limits};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use trolley_geo::GRAVITY;

/// The 3D state's blocks, each defined once.
pub mod state {
    use crate::state::{Block, Layout, Named};

    /// East, north, up of the reference point, m.
    pub const POSITION: Block = Block::first(3);
    /// Velocity, ENU, m/s.
    pub const VELOCITY: Block = POSITION.then(3);
    /// Roll, pitch, yaw, rad.
    pub const ATTITUDE: Block = VELOCITY.then(3);
    /// Accelerometer bias, body FLU, m/s².
    pub const ACCEL_BIAS: Block = ATTITUDE.then(3);
    /// Gyro bias, body FLU, rad/s.
    pub const GYRO_BIAS: Block = ACCEL_BIAS.then(3);
    /// Wheel-speed scale, reported / true.
    pub const WHEEL_SCALE: Block = GYRO_BIAS.then(1);
    /// Road-wheel angle offset, rad.
    pub const STEER_OFFSET: Block = WHEEL_SCALE.then(1);
    /// The INS's position error, ENU, m.
    pub const INS_ERROR: Block = STEER_OFFSET.then(3);
    /// Number of states.
    pub const NS: usize = INS_ERROR.end();

    /// Yaw (the attitude's third state).
    pub const YAW: usize = ATTITUDE.at(2);

    const fn named(name: &'static str, block: Block, unit: &'static str) -> Named {
        Named { name, block, unit }
    }

    /// The slowly varying states the filter calibrates while it runs.
    const CALIBRATION: [Named; 4] = [
        named("accel_bias", ACCEL_BIAS, "m/s²"),
        named("gyro_bias", GYRO_BIAS, "rad/s"),
        named("wheel_scale", WHEEL_SCALE, "1"),
        named("steer_offset", STEER_OFFSET, "rad"),
    ];

    /// Every block in order.
    const BLOCKS: [Named; 8] = [
        named("position", POSITION, "m"),
        named("velocity", VELOCITY, "m/s"),
        named("attitude", ATTITUDE, "rad"),
        CALIBRATION[0],
        CALIBRATION[1],
        CALIBRATION[2],
        CALIBRATION[3],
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

use state::{NS, YAW};

/// First index of each block (the Jacobians index them a lot).
const POS: usize = state::POSITION.idx;
const VEL: usize = state::VELOCITY.idx;
const ATT: usize = state::ATTITUDE.idx;
const BA: usize = state::ACCEL_BIAS.idx;
const BG: usize = state::GYRO_BIAS.idx;
const SC: usize = state::WHEEL_SCALE.idx;
const DO: usize = state::STEER_OFFSET.idx;
const INS_ERR: usize = state::INS_ERROR.idx;

/// State vector.
pub type State3 = SVector<f64, NS>;
/// The 3D filter.
pub type Strapdown = Kalman<NS>;

/// A measurement row block: `M` rows over the state.
pub type Jac<const M: usize> = SMatrix<f64, M, NS>;

/// The IMU as control input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Control {
    /// Specific force at the reference point, body FLU, m/s² (bias included: the filter
    /// removes its estimate).
    pub accel: [f64; 3],
    /// Angular rate, body FLU, rad/s (bias included).
    pub gyro: [f64; 3],
    /// The vehicle is known to stand still: position and attitude are held (the velocity
    /// still integrates the force, so that zero-velocity updates observe tilt and bias).
    pub still: bool,
}

impl Control {
    /// The input that keeps `x` moving as it is (no acceleration, no rotation): the
    /// prediction when no fresh IMU sample is available.
    pub fn hold(x: &State3) -> Control {
        let r = rotation(x);
        let f = r.transpose() * Vector3::new(0.0, 0.0, GRAVITY);
        Control {
            accel: [f[0] + x[BA], f[1] + x[BA + 1], f[2] + x[BA + 2]],
            gyro: [x[BG], x[BG + 1], x[BG + 2]],
            still: false,
        }
    }

    /// Angular rate with the bias estimate removed (zero when `still`), rad/s.
    pub fn rate(&self, x: &State3) -> Vector3<f64> {
        if self.still {
            Vector3::zeros()
        } else {
            Vector3::new(
                self.gyro[0] - x[BG],
                self.gyro[1] - x[BG + 1],
                self.gyro[2] - x[BG + 2],
            )
        }
    }
}

/// Process noise densities of the 3D model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuNoise {
    /// Accelerometer white noise (and unmodelled acceleration), m/s²/√Hz.
    pub accel: f64,
    /// Gyro white noise, rad/s/√Hz.
    pub gyro: f64,
    /// Accelerometer bias random walk, m/s²/√s.
    pub accel_bias: f64,
    /// Gyro bias random walk, rad/s/√s.
    pub gyro_bias: f64,
    /// Position random walk, m/√s.
    pub position: f64,
    /// Wheel-speed scale random walk, 1/√s.
    pub speed_scale: f64,
    /// Road-wheel offset random walk, rad/√s.
    pub steer_offset: f64,
    /// The INS's position error, per axis.
    pub ins_error: GaussMarkov,
}

/// Body → world rotation of the state's attitude.
pub fn rotation(x: &State3) -> Matrix3<f64> {
    rotation_of(x[ATT], x[ATT + 1], x[YAW])
}

/// R = R_z(ψ)·R_y(θ)·R_x(φ).
pub fn rotation_of(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    Matrix3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )
}

/// ∂R/∂φ, ∂R/∂θ, ∂R/∂ψ.
fn rotation_derivatives(x: &State3) -> [Matrix3<f64>; 3] {
    let (sr, cr) = x[ATT].sin_cos();
    let (sp, cp) = x[ATT + 1].sin_cos();
    let (sy, cy) = x[YAW].sin_cos();
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr);
    let ry = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
    let rz = Matrix3::new(cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0);
    let drx = Matrix3::new(0.0, 0.0, 0.0, 0.0, -sr, -cr, 0.0, cr, -sr);
    let dry = Matrix3::new(-sp, 0.0, cp, 0.0, 0.0, 0.0, -cp, 0.0, -sp);
    let drz = Matrix3::new(-sy, -cy, 0.0, cy, -sy, 0.0, 0.0, 0.0, 0.0);
    [rz * ry * drx, rz * dry * rx, drz * ry * rx]
}

/// ∂(R·a)/∂(φ, θ, ψ) for a body vector `a`: column k is ∂R/∂(angle k)·a.
fn rotated_derivative(x: &State3, a: &Vector3<f64>) -> Matrix3<f64> {
    let [dr, dp, dy] = rotation_derivatives(x);
    Matrix3::from_columns(&[dr * a, dp * a, dy * a])
}

/// Body rates → Euler-angle rates, E(φ, θ) (singular at θ = ±90°, irrelevant for a cart).
fn euler_rates(x: &State3) -> Matrix3<f64> {
    let (sr, cr) = x[ATT].sin_cos();
    let (sp, cp) = x[ATT + 1].sin_cos();
    let tp = sp / cp;
    Matrix3::new(1.0, sr * tp, cr * tp, 0.0, cr, -sr, 0.0, sr / cp, cr / cp)
}

/// Acceleration in ENU with gravity removed, m/s².
fn world_accel(x: &State3, u: &Control) -> Vector3<f64> {
    let f = Vector3::new(
        u.accel[0] - x[BA],
        u.accel[1] - x[BA + 1],
        u.accel[2] - x[BA + 2],
    );
    rotation(x) * f - Vector3::new(0.0, 0.0, GRAVITY)
}

/// Motion model over `dt` s.
pub fn f(x: &State3, u: &Control, dt: f64) -> State3 {
    let a = world_accel(x, u);
    let de = euler_rates(x) * u.rate(x) * dt;
    let mut y = *x;
    let moving = if u.still { 0.0 } else { 1.0 };
    for k in 0..3 {
        y[POS + k] += moving * (x[VEL + k] * dt + 0.5 * a[k] * dt * dt);
        y[VEL + k] += a[k] * dt;
        y[ATT + k] = trolley_geo::wrap(x[ATT + k] + de[k]);
    }
    y
}

/// The non-identity part D of the transition Jacobian ∂f/∂x = I + D, as (row, column, value).
#[derive(Debug, Clone)]
pub struct Transition {
    entries: [(usize, usize, f64); 54],
    len: usize,
}

impl Transition {
    fn push(&mut self, i: usize, j: usize, v: f64) {
        self.entries[self.len] = (i, j, v);
        self.len += 1;
    }

    /// The entries.
    pub fn entries(&self) -> &[(usize, usize, f64)] {
        &self.entries[..self.len]
    }

    /// I + D as a dense matrix (tests).
    pub fn dense(&self) -> SMatrix<f64, NS, NS> {
        let mut m = SMatrix::<f64, NS, NS>::identity();
        for &(i, j, v) in self.entries() {
            m[(i, j)] += v;
        }
        m
    }
}

/// The transition Jacobian of [`f`].
pub fn transition(x: &State3, u: &Control, dt: f64) -> Transition {
    let mut d = Transition {
        entries: [(0, 0, 0.0); 54],
        len: 0,
    };
    let r = rotation(x);
    let fb = Vector3::new(
        u.accel[0] - x[BA],
        u.accel[1] - x[BA + 1],
        u.accel[2] - x[BA + 2],
    );
    let dfb = rotated_derivative(x, &fb);
    // At standstill the position is held: no position rows.
    let (half, dtp) = if u.still {
        (0.0, 0.0)
    } else {
        (0.5 * dt * dt, dt)
    };
    for k in 0..3 {
        d.push(POS + k, VEL + k, dtp);
    }
    for a in 0..3 {
        for k in 0..3 {
            d.push(POS + k, ATT + a, half * dfb[(k, a)]);
            d.push(VEL + k, ATT + a, dt * dfb[(k, a)]);
        }
    }
    for i in 0..3 {
        for j in 0..3 {
            d.push(POS + i, BA + j, -half * r[(i, j)]);
            d.push(VEL + i, BA + j, -dt * r[(i, j)]);
        }
    }
    if !u.still {
        let w = u.rate(x);
        let (sr, cr) = x[ATT].sin_cos();
        let (sp, cp) = x[ATT + 1].sin_cos();
        let a = w[1] * sr + w[2] * cr; // q sφ + r cφ
        let b = w[1] * cr - w[2] * sr; // q cφ − r sφ
        // ∂(E ω)/∂φ and ∂(E ω)/∂θ.
        d.push(ATT, ATT, dt * b * sp / cp);
        d.push(ATT, ATT + 1, dt * a / (cp * cp));
        d.push(ATT + 1, ATT, -dt * a);
        d.push(ATT + 2, ATT, dt * b / cp);
        d.push(ATT + 2, ATT + 1, dt * a * sp / (cp * cp));
        let e = euler_rates(x);
        for i in 0..3 {
            for j in 0..3 {
                if e[(i, j)] != 0.0 {
                    d.push(ATT + i, BG + j, -dt * e[(i, j)]);
                }
            }
        }
    }
    d
}

impl Strapdown {
    /// A 3D filter at `x` with diagonal covariance `var`.
    pub fn new(x: State3, var: [f64; NS]) -> Self {
        let mut angles = [false; NS];
        for a in angles.iter_mut().skip(ATT).take(3) {
            *a = true;
        }
        Kalman::with_angles(x, var, angles)
    }

    /// Predicts over `dt` ≥ 0 s with the IMU input `u`.
    pub fn predict(&mut self, dt: f64, u: &Control, q: &ImuNoise, lim: &Limits) {
        if dt <= 0.0 {
            return;
        }
        let d = transition(&self.x, u, dt);
        let e = euler_rates(&self.x);
        self.x = f(&self.x, u, dt);
        // (I + D)·P·(I + D)ᵀ = P + DP + (DP)ᵀ + D·(DP)ᵀ. D's rows are the first 9 states
        // (position, velocity, attitude), so DP has 9 non-zero rows and D·(DP)ᵀ is 9 × 9; P is
        // symmetric, so row j of P is its (contiguous) column j.
        const R9: usize = 9;
        let mut dp = [[0.0; NS]; R9];
        let ps = self.p.as_slice();
        for &(i, j, v) in d.entries() {
            let col = &ps[j * NS..(j + 1) * NS];
            for (out, pv) in dp[i].iter_mut().zip(col) {
                *out += v * pv;
            }
        }
        let mut ddp = [[0.0; R9]; R9];
        for &(i, j, v) in d.entries() {
            for (out, row) in ddp[i].iter_mut().zip(dp.iter()) {
                *out += v * row[j];
            }
        }
        let mut b = self.p;
        let bs = b.as_mut_slice();
        for (i, row) in dp.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                bs[c * NS + i] += v;
                bs[i * NS + c] += v;
            }
        }
        for i in 0..R9 {
            for c in 0..R9 {
                bs[c * NS + i] += 0.5 * (ddp[i][c] + ddp[c][i]);
            }
        }
        // Q: white specific force into (p, v); gyro noise through E; random walks.
        let (dt2, dt3) = (dt * dt, dt * dt * dt);
        let qa = q.accel * q.accel;
        let qp = q.position * q.position * dt + qa * dt3 / 3.0;
        for k in 0..3 {
            b[(POS + k, POS + k)] += qp;
            b[(VEL + k, VEL + k)] += qa * dt;
            b[(POS + k, VEL + k)] += qa * dt2 / 2.0;
            b[(VEL + k, POS + k)] += qa * dt2 / 2.0;
            b[(BA + k, BA + k)] += q.accel_bias * q.accel_bias * dt;
            b[(BG + k, BG + k)] += q.gyro_bias * q.gyro_bias * dt;
        }
        let qe = e * e.transpose() * (q.gyro * q.gyro * dt);
        for i in 0..3 {
            for j in 0..3 {
                b[(ATT + i, ATT + j)] += qe[(i, j)];
            }
        }
        b[(SC, SC)] += q.speed_scale * q.speed_scale * dt;
        b[(DO, DO)] += q.steer_offset * q.steer_offset * dt;
        // The INS error decays by a = e^(−dt/τ): its rows and columns of P scale by a (D
        // leaves them alone), and it gains σ²(1 − a²).
        let a = q.ins_error.pole(dt);
        for i in INS_ERR..INS_ERR + 3 {
            self.x[i] *= a;
            for j in 0..NS {
                b[(i, j)] *= a;
                b[(j, i)] *= a;
            }
            b[(i, i)] += q.ins_error.variance(dt);
        }
        self.p = b;
        self.clamp(lim);
    }
}

/// Position of a point at `arm` (body FLU from the reference point, m) in ENU.
pub fn position(x: &State3, arm: [f64; 3]) -> (SVector<f64, 3>, Jac<3>) {
    let a = Vector3::from(arm);
    let h = Vector3::new(x[POS], x[POS + 1], x[POS + 2]) + rotation(x) * a;
    let mut hm = Jac::<3>::zeros();
    hm.fixed_view_mut::<3, 3>(0, POS)
        .copy_from(&Matrix3::identity());
    hm.fixed_view_mut::<3, 3>(0, ATT)
        .copy_from(&rotated_derivative(x, &a));
    (h, hm)
}

/// The INS's position of its point at `arm`: the point plus the INS's own error ε, ENU, m.
pub fn ins_position(x: &State3, arm: [f64; 3]) -> (SVector<f64, 3>, Jac<3>) {
    let (mut h, mut hm) = position(x, arm);
    for k in 0..3 {
        h[k] += x[INS_ERR + k];
        hm[(k, INS_ERR + k)] = 1.0;
    }
    (h, hm)
}

/// ENU velocity of a point at `arm` (body FLU, m) with the measured body rate `gyro`
/// (rad/s, bias included): v + R·(ω × arm).
pub fn velocity(x: &State3, arm: [f64; 3], gyro: [f64; 3]) -> (SVector<f64, 3>, Jac<3>) {
    let a = Vector3::from(arm);
    let w = Vector3::new(gyro[0] - x[BG], gyro[1] - x[BG + 1], gyro[2] - x[BG + 2]);
    let r = rotation(x);
    let wa = w.cross(&a);
    let h = Vector3::new(x[VEL], x[VEL + 1], x[VEL + 2]) + r * wa;
    let mut hm = Jac::<3>::zeros();
    hm.fixed_view_mut::<3, 3>(0, VEL)
        .copy_from(&Matrix3::identity());
    hm.fixed_view_mut::<3, 3>(0, ATT)
        .copy_from(&rotated_derivative(x, &wa));
    // ∂(ω × a)/∂b_g = [a]×.
    hm.fixed_view_mut::<3, 3>(0, BG)
        .copy_from(&(r * a.cross_matrix()));
    (h, hm)
}

/// Velocity of the reference point in the body frame, Rᵀ·v, m/s.
pub fn body_velocity(x: &State3) -> (SVector<f64, 3>, Jac<3>) {
    let v = Vector3::new(x[VEL], x[VEL + 1], x[VEL + 2]);
    let rt = rotation(x).transpose();
    let h = rt * v;
    let [dr, dp, dy] = rotation_derivatives(x);
    let mut hm = Jac::<3>::zeros();
    hm.fixed_view_mut::<3, 3>(0, VEL).copy_from(&rt);
    hm.fixed_view_mut::<3, 3>(0, ATT)
        .copy_from(&Matrix3::from_columns(&[
            dr.transpose() * v,
            dp.transpose() * v,
            dy.transpose() * v,
        ]));
    (h, hm)
}

/// Reported wheel speed: scale × forward body speed, m/s.
pub fn wheel_speed(x: &State3) -> (f64, Jac<1>) {
    let (vb, hb) = body_velocity(x);
    let mut hm = hb.row(0) * x[SC];
    hm[SC] = vb[0];
    (x[SC] * vb[0], hm)
}

/// Non-holonomic constraint: lateral and vertical body velocity (both ≈ 0), m/s.
pub fn lateral_vertical(x: &State3) -> (SVector<f64, 2>, Jac<2>) {
    let (vb, hb) = body_velocity(x);
    (
        SVector::from([vb[1], vb[2]]),
        hb.fixed_rows::<2>(1).into_owned(),
    )
}

/// Bicycle constraint (≈ 0): measured body yaw rate `gyro_z` (rad/s, bias included) minus the
/// bias minus the kinematic bicycle yaw rate v/L·tan(δ − δ₀) for the reported road-wheel
/// angle `delta` (rad) and wheelbase `l` (m).
pub fn bicycle(x: &State3, gyro_z: f64, delta: f64, l: f64) -> (f64, Jac<1>) {
    let (vb, hb) = body_velocity(x);
    let d = delta - x[DO];
    let (t, sec2) = (d.tan(), 1.0 / d.cos().powi(2));
    let mut hm = hb.row(0) * (-t / l);
    hm[BG + 2] = -1.0;
    hm[DO] = vb[0] / l * sec2;
    (gyro_z - x[BG + 2] - vb[0] / l * t, hm)
}

/// Rows selecting states `first..first + M` (direct observations).
pub fn direct<const M: usize>(x: &State3, first: usize) -> (SVector<f64, M>, Jac<M>) {
    let mut hm = Jac::<M>::zeros();
    let mut h = SVector::<f64, M>::zeros();
    for k in 0..M {
        hm[(k, first + k)] = 1.0;
        h[k] = x[first + k];
    }
    (h, hm)
}

/// Roll and pitch of a vehicle at rest from the specific force `f` (body FLU, m/s²): the
/// force points up, so φ = atan2(f_y, f_z), θ = −atan2(f_x, √(f_y² + f_z²)).
pub fn level(f: [f64; 3]) -> (f64, f64) {
    (f[1].atan2(f[2]), -f[0].atan2(f[1].hypot(f[2])))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_state() -> State3 {
        State3::from_column_slice(&[
            3.0, -2.0, 0.4, 2.5, 1.2, -0.1, 0.05, -0.08, 0.7, 0.02, -0.03, 0.05, 0.001, -0.002,
            0.003, 1.02, 0.004, 0.2, -0.1, 0.05,
        ])
    }

    fn control() -> Control {
        Control {
            accel: [0.6, 0.9, 9.7],
            gyro: [0.02, -0.05, 0.3],
            still: false,
        }
    }

    /// ∂g/∂x by central differences.
    fn numeric<const M: usize>(x: &State3, g: impl Fn(&State3) -> SVector<f64, M>) -> Jac<M> {
        let mut j = Jac::<M>::zeros();
        for k in 0..NS {
            let mut dx = State3::zeros();
            dx[k] = 1e-6;
            let d = (g(&(x + dx)) - g(&(x - dx))) / 2e-6;
            for i in 0..M {
                j[(i, k)] = d[i];
            }
        }
        j
    }

    fn assert_close<const M: usize>(what: &str, a: &Jac<M>, b: &Jac<M>) {
        for i in 0..M {
            for k in 0..NS {
                assert!(
                    (a[(i, k)] - b[(i, k)]).abs() < 1e-6,
                    "{what}: ∂h{i}/∂x{k}: analytic {} vs numeric {}",
                    a[(i, k)],
                    b[(i, k)]
                );
            }
        }
    }

    #[test]
    fn the_layout_covers_the_state_once() {
        assert!(state::LAYOUT.is_contiguous());
        assert_eq!(state::LAYOUT.n(), NS);
        assert_eq!(NS, 20);
    }

    #[test]
    fn transition_matches_numerical_differentiation() {
        let x = sample_state();
        for still in [false, true] {
            let u = Control { still, ..control() };
            let dt = 0.01;
            let analytic = transition(&x, &u, dt).dense();
            let what = format!("transition, still {still}");
            assert_close(&what, &analytic, &numeric(&x, |x| f(x, &u, dt)));
        }
    }

    #[test]
    fn sparse_covariance_propagation_equals_the_dense_product() {
        let x = sample_state();
        let u = control();
        let dt = 0.01;
        // A full, symmetric positive definite P.
        let a = SMatrix::<f64, NS, NS>::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 * 0.01);
        let p = a * a.transpose() + SMatrix::<f64, NS, NS>::identity() * 0.1;
        let fm = transition(&x, &u, dt).dense();
        let dense = fm * p * fm.transpose();
        let mut kf = Strapdown::new(x, [1.0; NS]);
        kf.p = p;
        let zero = ImuNoise {
            accel: 0.0,
            gyro: 0.0,
            accel_bias: 0.0,
            gyro_bias: 0.0,
            position: 0.0,
            speed_scale: 0.0,
            steer_offset: 0.0,
            ins_error: GaussMarkov {
                sigma: 0.0,
                tau_s: f64::INFINITY,
            },
        };
        kf.predict(dt, &u, &zero, &lim());
        assert!((kf.p - dense).norm() < 1e-12, "{}", (kf.p - dense).norm());
    }

    #[test]
    fn measurement_jacobians_match_numerical_differentiation() {
        let x = sample_state();
        let arm = [1.1, 0.4, 1.8];
        let gyro = [0.02, -0.05, 0.3];
        assert_close(
            "position",
            &position(&x, arm).1,
            &numeric(&x, |x| position(x, arm).0),
        );
        assert_close(
            "INS position",
            &ins_position(&x, arm).1,
            &numeric(&x, |x| ins_position(x, arm).0),
        );
        assert_close(
            "velocity",
            &velocity(&x, arm, gyro).1,
            &numeric(&x, |x| velocity(x, arm, gyro).0),
        );
        assert_close(
            "body",
            &body_velocity(&x).1,
            &numeric(&x, |x| body_velocity(x).0),
        );
        assert_close(
            "speed",
            &wheel_speed(&x).1,
            &numeric(&x, |x| SVector::from([wheel_speed(x).0])),
        );
        assert_close(
            "nhc",
            &lateral_vertical(&x).1,
            &numeric(&x, |x| lateral_vertical(x).0),
        );
        assert_close(
            "bicycle",
            &bicycle(&x, 0.31, 0.12, 3.4).1,
            &numeric(&x, |x| SVector::from([bicycle(x, 0.31, 0.12, 3.4).0])),
        );
    }

    #[test]
    fn rotation_is_orthonormal_and_maps_forward_with_yaw_and_pitch() {
        let r = rotation_of(0.1, 0.2, 0.3);
        assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-12);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        // Yaw 90°: forward points north. Pitch +10°: the nose goes down.
        let fwd = rotation_of(0.0, 0.0, std::f64::consts::FRAC_PI_2) * Vector3::x();
        assert!((fwd - Vector3::y()).norm() < 1e-12);
        let nose = rotation_of(0.0, 10f64.to_radians(), 0.0) * Vector3::x();
        assert!(nose[2] < -0.17);
    }

    fn lim() -> Limits {
        Limits {
            max_variance: 1e8,
            min_variance: 1e-12,
        }
    }

    fn noise() -> ImuNoise {
        ImuNoise {
            accel: 0.05,
            gyro: 3e-4,
            accel_bias: 1e-4,
            gyro_bias: 5e-5,
            position: 0.0,
            speed_scale: 1e-4,
            steer_offset: 1e-5,
            ins_error: GaussMarkov {
                sigma: 0.25,
                tau_s: 20.0,
            },
        }
    }

    #[test]
    fn tilted_at_rest_with_the_matching_force_stays_put() {
        let (roll, pitch) = (0.05, -0.08);
        let mut x = State3::zeros();
        x[ATT] = roll;
        x[ATT + 1] = pitch;
        x[YAW] = 1.0;
        x[SC] = 1.0;
        let up = rotation(&x).transpose() * Vector3::new(0.0, 0.0, GRAVITY);
        assert!((level([up[0], up[1], up[2]]).0 - roll).abs() < 1e-12);
        assert!((level([up[0], up[1], up[2]]).1 - pitch).abs() < 1e-12);
        let mut kf = Strapdown::new(x, [0.01; NS]);
        let u = Control {
            accel: [up[0], up[1], up[2]],
            gyro: [0.0; 3],
            still: false,
        };
        for _ in 0..1000 {
            kf.predict(0.01, &u, &noise(), &lim());
        }
        assert!((kf.x - x).norm() < 1e-9, "{:?}", kf.x - x);
        assert!(kf.p.cholesky().is_some());
    }

    #[test]
    fn a_coordinated_turn_on_a_slope_is_integrated() {
        // Constant speed v on a circle of yaw rate w, on a road pitched nose-up by 3°
        // (climbing); the body rate and specific force of that motion fed back.
        let (v, w, pitch) = (4.0, 0.2, -3f64.to_radians());
        let mut x = State3::zeros();
        x[ATT + 1] = pitch;
        x[SC] = 1.0;
        let r0 = rotation(&x);
        let vel = r0 * Vector3::new(v, 0.0, 0.0);
        for k in 0..3 {
            x[VEL + k] = vel[k];
        }
        let mut kf = Strapdown::new(x, [0.01; NS]);
        let dt = 0.005;
        let steps = (2.0 * std::f64::consts::PI / w / dt) as usize;
        for _ in 0..steps {
            // Body rate: the yaw rate about world up, expressed in the body.
            let r = rotation(&kf.x);
            let wb = r.transpose() * Vector3::new(0.0, 0.0, w);
            // World acceleration: centripetal, horizontal, towards the circle's centre.
            let vw = Vector3::new(kf.x[VEL], kf.x[VEL + 1], kf.x[VEL + 2]);
            let aw = Vector3::new(0.0, 0.0, w).cross(&vw);
            let fb = r.transpose() * (aw + Vector3::new(0.0, 0.0, GRAVITY));
            let u = Control {
                accel: [fb[0], fb[1], fb[2]],
                gyro: [wb[0], wb[1], wb[2]],
                still: false,
            };
            kf.predict(dt, &u, &noise(), &lim());
        }
        // One full turn: back near the start horizontally, climbed v·sin(3°)·T.
        let t = steps as f64 * dt;
        let climb = v * 3f64.to_radians().sin() * t;
        let horiz = kf.x[POS].hypot(kf.x[POS + 1]);
        assert!(horiz < 0.5, "horizontal closure {horiz} m");
        assert!(
            (kf.x[POS + 2] - climb).abs() < 0.2,
            "up {} vs {climb}",
            kf.x[POS + 2]
        );
        assert!((kf.x[ATT + 1] - pitch).abs() < 0.01);
    }
}
