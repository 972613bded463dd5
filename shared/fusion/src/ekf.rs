//! The Kalman filter core shared by both models (the gated Joseph-form update, covariance
//! conditioning) and the planar model: state, prediction.
//!
//! State (rear-axle reference point, local ENU): `[e, n, θ, v, ω, b_g, s, δ₀, εₑ, εₙ]` — east
//! and north (m), heading (rad, 0 = east, CCW), forward speed (m/s, signed), yaw rate (rad/s),
//! gyro z bias (rad/s), wheel-speed scale (reported / true, ≈ 1), road-wheel angle offset
//! (rad); the INS's position error east and north (m, a first-order Gauss–Markov process: the
//! VN-300's own solution errs smoothly and slowly, not white). The bias, scale and offset are
//! slow states the filter calibrates online.

use nalgebra::{SMatrix, SVector};
use trolley_geo::wrap;

/// Number of states.
pub const N: usize = 10;
/// Index of east.
pub const E: usize = 0;
/// Index of north.
pub const NO: usize = 1;
/// Index of heading.
pub const TH: usize = 2;
/// Index of forward speed.
pub const V: usize = 3;
/// Index of yaw rate.
pub const W: usize = 4;
/// Index of the gyro bias.
pub const BG: usize = 5;
/// Index of the wheel-speed scale.
pub const SC: usize = 6;
/// Index of the road-wheel angle offset.
pub const DO: usize = 7;
/// Index of the INS's east position error (north follows).
pub const IE: usize = 8;
/// Index of the INS's north position error.
pub const IN: usize = 9;

/// State vector.
pub type State = SVector<f64, N>;
/// Covariance.
pub type Cov = SMatrix<f64, N, N>;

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

/// A first-order Gauss–Markov process: ẋ = −x/τ + w, stationary σ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussMarkov {
    /// Stationary standard deviation (the state's unit).
    pub sigma: f64,
    /// Correlation time, s.
    pub tau_s: f64,
}

impl GaussMarkov {
    /// The decay over `dt` s, e^(−dt/τ).
    pub fn pole(&self, dt: f64) -> f64 {
        (-dt / self.tau_s).exp()
    }

    /// The variance the process gains over `dt` s, σ²·(1 − e^(−2dt/τ)).
    pub fn variance(&self, dt: f64) -> f64 {
        self.sigma * self.sigma * (1.0 - self.pole(dt).powi(2))
    }
}

/// Bounds that keep the covariance sane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest variance on any state.
    pub max_variance: f64,
    /// Smallest variance on any state.
    pub min_variance: f64,
}

/// Result of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UpdateOutcome {
    /// Applied; the normalised innovation squared.
    Applied(f64),
    /// Rejected by the gate; its d².
    Rejected(f64),
    /// S not positive definite or non-finite: skipped.
    Singular,
}

/// A Kalman filter over `S` states: state, covariance, and the update shared by the planar
/// model ([`Ekf`]) and the strapdown model ([`crate::strapdown::Strapdown`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Kalman<const S: usize> {
    /// State.
    pub x: SVector<f64, S>,
    /// Covariance.
    pub p: SMatrix<f64, S, S>,
    /// States that updates leave alone (their gain rows are zeroed; the Joseph form keeps P
    /// consistent for any gain): the position while the cart stands still, so that speed and
    /// zero-velocity updates cannot nudge it through their correlations.
    pub frozen: [bool; S],
    /// Angle states, re-wrapped to (−π, π] after every update.
    pub angles: [bool; S],
    /// The innovations' log-likelihood so far (what `trolley tune` maximises).
    pub likelihood: Likelihood,
}

/// The Gaussian log-likelihood of a filter's innovations: Σ −½(d² + ln|S| + M·ln 2π) over
/// the updates applied; a gated-out innovation counts at the gate (its likelihood under the
/// model is at most that), so a noise model cannot gain by rejecting what it cannot explain.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Likelihood {
    /// The sum, nats.
    pub log_sum: f64,
    /// Innovations counted.
    pub count: u64,
}

impl Likelihood {
    fn add(&mut self, d2: f64, log_det_s: f64, dim: usize) {
        const LN_TAU: f64 = 1.837_877_066_409_345_3;
        self.log_sum += -0.5 * (d2 + log_det_s + dim as f64 * LN_TAU);
        self.count += 1;
    }
}

/// The planar filter.
pub type Ekf = Kalman<N>;

impl Ekf {
    /// A planar filter at `x` with diagonal covariance `var`.
    pub fn new(x: State, var: [f64; N]) -> Self {
        let mut angles = [false; N];
        angles[TH] = true;
        Kalman::with_angles(x, var, angles)
    }

    /// Freezes (or releases) the position states against updates.
    pub fn freeze_position(&mut self, on: bool) {
        self.frozen[E] = on;
        self.frozen[NO] = on;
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
        for i in [IE, IN] {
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
        qm[(BG, BG)] = q.gyro_bias * q.gyro_bias * dt;
        qm[(SC, SC)] = q.speed_scale * q.speed_scale * dt;
        qm[(DO, DO)] = q.steer_offset * q.steer_offset * dt;
        qm[(IE, IE)] = q.ins_error.variance(dt);
        qm[(IN, IN)] = q.ins_error.variance(dt);
        self.p = f * self.p * f.transpose() + qm;
        self.condition(lim);
    }
}

impl<const S: usize> Kalman<S> {
    /// A filter at `x` with diagonal covariance `var`; `angles` marks the angle states.
    pub fn with_angles(x: SVector<f64, S>, var: [f64; S], angles: [bool; S]) -> Self {
        Kalman {
            x,
            p: SMatrix::from_diagonal(&SVector::from(var)),
            frozen: [false; S],
            angles,
            likelihood: Likelihood::default(),
        }
    }

    /// Runs `f` (an update) with every state but `free` frozen: the measurement corrects only
    /// those (the Joseph form keeps P consistent for that gain). The frozen set is restored.
    pub fn with_only<R>(&mut self, free: &[usize], f: impl FnOnce(&mut Self) -> R) -> R {
        let saved = self.frozen;
        for (i, frozen) in self.frozen.iter_mut().enumerate() {
            *frozen = !free.contains(&i);
        }
        let out = f(self);
        self.frozen = saved;
        out
    }

    /// Gated update with measurement `z`, prediction `h` (angle rows listed in `angles` are
    /// wrapped), Jacobian `hm` and noise `r`. Rejected when d² > `gate`.
    #[allow(clippy::too_many_arguments)]
    pub fn update<const M: usize>(
        &mut self,
        z: SVector<f64, M>,
        h: SVector<f64, M>,
        hm: SMatrix<f64, M, S>,
        r: SMatrix<f64, M, M>,
        angles: &[usize],
        gate: f64,
        lim: &Limits,
    ) -> UpdateOutcome {
        let mut y = z - h;
        for &a in angles {
            y[a] = wrap(y[a]);
        }
        // P·Hᵀ over H's non-zero entries only (measurement rows touch a few states).
        let mut pht = SMatrix::<f64, S, M>::zeros();
        for m in 0..M {
            for j in 0..S {
                let hv = hm[(m, j)];
                if hv != 0.0 {
                    let col = self.p.column(j);
                    for (out, pv) in pht.column_mut(m).iter_mut().zip(col.iter()) {
                        *out += pv * hv;
                    }
                }
            }
        }
        let s = hm * pht + r;
        if !all_finite(s.as_slice()) || !all_finite(y.as_slice()) {
            return UpdateOutcome::Singular;
        }
        let Some(chol) = s.cholesky() else {
            return UpdateOutcome::Singular;
        };
        let d2 = (y.transpose() * chol.solve(&y))[(0, 0)];
        if !d2.is_finite() {
            return UpdateOutcome::Singular;
        }
        let log_det_s = 2.0
            * chol
                .l_dirty()
                .diagonal()
                .iter()
                .map(|l| l.ln())
                .sum::<f64>();
        if d2 > gate {
            self.likelihood.add(gate, log_det_s, M);
            return UpdateOutcome::Rejected(d2);
        }
        self.likelihood.add(d2, log_det_s, M);
        // K = P Hᵀ S⁻¹, with S⁻¹ from the Cholesky factor (M ≤ 3: one small inverse instead of
        // S·M triangular solves).
        let mut k = pht * chol.inverse();
        for (i, frozen) in self.frozen.iter().enumerate() {
            if *frozen {
                k.row_mut(i).fill(0.0);
            }
        }
        self.x += k * y;
        for (i, angle) in self.angles.iter().enumerate() {
            if *angle {
                self.x[i] = wrap(self.x[i]);
            }
        }
        // Joseph form, expanded: (I − KH)P(I − KH)ᵀ + KRKᵀ = P − K·HP − (K·HP)ᵀ + K·S·Kᵀ with
        // S = HPHᵀ + R. Exact for any gain (the frozen rows make K non-optimal), and O(N²M)
        // instead of O(N³). Element (i, j) is Σₘ (KS)ᵢₘKⱼₘ − KᵢₘPHᵀⱼₘ − PHᵀᵢₘKⱼₘ: column j of
        // the upper triangle as M contiguous axpys (vectorised), then mirrored into the lower
        // one, so P stays exactly symmetric.
        let ks = k * s;
        let (ks, kk, ph) = (ks.as_slice(), k.as_slice(), pht.as_slice());
        let p = self.p.as_mut_slice();
        for j in 0..S {
            let col = &mut p[j * S..j * S + j + 1];
            for m in 0..M {
                let (kj, phj) = (kk[m * S + j], ph[m * S + j]);
                let (ksm, km, phm) = (
                    &ks[m * S..m * S + j + 1],
                    &kk[m * S..m * S + j + 1],
                    &ph[m * S..m * S + j + 1],
                );
                for (((out, a), b), c) in col.iter_mut().zip(ksm).zip(km).zip(phm) {
                    *out += a * kj - b * phj - c * kj;
                }
            }
        }
        for j in 0..S {
            for i in 0..j {
                p[i * S + j] = p[j * S + i];
            }
        }
        self.clamp(lim);
        UpdateOutcome::Applied(d2)
    }

    /// Symmetrises P and clamps its diagonal.
    pub fn condition(&mut self, lim: &Limits) {
        self.p = (self.p + self.p.transpose()) * 0.5;
        self.clamp(lim);
    }

    /// Clamps the diagonal of P to the limits (a row and column scaled together, so P stays
    /// symmetric).
    pub fn clamp(&mut self, lim: &Limits) {
        for i in 0..S {
            let d = self.p[(i, i)];
            if d.is_nan() || d < lim.min_variance {
                self.p[(i, i)] = lim.min_variance;
            } else if d > lim.max_variance {
                let scale = (lim.max_variance / d).sqrt();
                for j in 0..S {
                    self.p[(i, j)] *= scale;
                    self.p[(j, i)] *= scale;
                }
            }
        }
    }

    /// True when state and covariance are finite.
    pub fn is_finite(&self) -> bool {
        all_finite(self.x.as_slice()) && all_finite(self.p.as_slice())
    }
}

/// True when every value is finite: v·0 is 0 for finite v and NaN for ±∞ or NaN, so the sum
/// is 0 exactly when all are finite (four accumulators, no early exit: it vectorises).
fn all_finite(v: &[f64]) -> bool {
    let mut acc = [0.0f64; 4];
    let chunks = v.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        for k in 0..4 {
            acc[k] += c[k] * 0.0;
        }
    }
    for r in rest {
        acc[0] += r * 0.0;
    }
    acc.iter().sum::<f64>() == 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobian_matches_numerical_differentiation() {
        let x = State::from([3.0, -2.0, 0.7, 4.5, 0.3, 0.01, 1.02, 0.003, 0.2, -0.1]);
        let dt = 0.05;
        let j = Ekf::jacobian(&x, dt);
        for k in 0..N {
            let mut dx = State::zeros();
            dx[k] = 1e-6;
            let num = (Ekf::f(&(x + dx), dt) - Ekf::f(&(x - dx), dt)) / 2e-6;
            for i in 0..N {
                assert!(
                    (num[i] - j[(i, k)]).abs() < 1e-6,
                    "∂f{i}/∂x{k}: {} vs {}",
                    num[i],
                    j[(i, k)]
                );
            }
        }
    }

    #[test]
    fn update_pulls_toward_measurement_and_keeps_p_symmetric_pd() {
        let lim = Limits {
            max_variance: 1e6,
            min_variance: 1e-12,
        };
        let mut f = Ekf::new(State::zeros(), [1.0; N]);
        let mut hm = SMatrix::<f64, 2, N>::zeros();
        hm[(0, E)] = 1.0;
        hm[(1, NO)] = 1.0;
        let out = f.update(
            SVector::from([1.0, 2.0]),
            SVector::zeros(),
            hm,
            SMatrix::identity(),
            &[],
            100.0,
            &lim,
        );
        assert!(matches!(out, UpdateOutcome::Applied(_)));
        assert!((f.x[E] - 0.5).abs() < 1e-12 && (f.x[NO] - 1.0).abs() < 1e-12);
        assert!((f.p - f.p.transpose()).norm() < 1e-15);
        assert!(f.p.cholesky().is_some());
        let out = f.update(
            SVector::from([100.0, 0.0]),
            SVector::from([f.x[E], f.x[NO]]),
            hm,
            SMatrix::identity(),
            &[],
            13.8,
            &lim,
        );
        assert!(matches!(out, UpdateOutcome::Rejected(d) if d > 13.8));
    }

    #[test]
    fn finiteness_check_sees_every_non_finite_value() {
        let mut f = Ekf::new(State::zeros(), [1.0; N]);
        assert!(f.is_finite());
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for k in 0..N * N {
                let mut g = f.clone();
                g.p.as_mut_slice()[k] = bad;
                assert!(!g.is_finite(), "{bad} at P[{k}]");
            }
            f.x[N - 1] = bad;
            assert!(!f.is_finite());
            f.x[N - 1] = 0.0;
        }
    }

    #[test]
    fn angle_innovations_wrap() {
        assert!((wrap(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap(-std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        let lim = Limits {
            max_variance: 1e6,
            min_variance: 1e-12,
        };
        let mut f = Ekf::new(
            State::from([0., 0., 3.1, 0., 0., 0., 1., 0., 0., 0.]),
            [1.0; N],
        );
        let mut hm = SMatrix::<f64, 1, N>::zeros();
        hm[TH] = 1.0;
        f.update(
            SVector::from([-3.1]),
            SVector::from([3.1]),
            hm,
            SMatrix::identity() * 1.0,
            &[0],
            100.0,
            &lim,
        );
        assert!(
            f.x[TH].abs() > 3.1,
            "moved across ±π, not through 0: {}",
            f.x[TH]
        );
    }
}
