//! The Kalman filter core both models share: state and covariance, the gated Joseph-form
//! update (which reports what it saw: the innovation, its variance and its test against the
//! gate), covariance conditioning, and the innovations' log-likelihood.

use crate::state::Block;
use nalgebra::{SMatrix, SVector};
use trolley_geo::wrap;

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

/// Most rows an update records of its innovation.
pub const RECORDED_ROWS: usize = 3;

/// What one update did and saw: the outcome, and (its first [`RECORDED_ROWS`] rows) the
/// innovation z − h(x) and its variance, the diagonal of S = H·P·Hᵀ + R.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Update {
    /// Applied, gated out or singular.
    pub outcome: UpdateOutcome,
    /// The measurement's dimension.
    pub dim: usize,
    /// The innovation, per row (angles wrapped), in the measurement's unit; unused rows 0.
    pub innovation: [f64; RECORDED_ROWS],
    /// The innovation's variance per row (the measurement's unit squared); unused rows 0.
    pub variance: [f64; RECORDED_ROWS],
    /// This update's share of the log-likelihood ([`Likelihood`]), nats (0 when singular).
    pub log_likelihood: f64,
    /// The gate it was tested against (d² above it is rejected).
    pub gate: f64,
}

impl Update {
    /// d² over the gate: above 1 the update is rejected (PX4's test ratio); NaN when singular.
    pub fn test_ratio(&self) -> f64 {
        match self.outcome {
            UpdateOutcome::Applied(d2) | UpdateOutcome::Rejected(d2) => d2 / self.gate,
            UpdateOutcome::Singular => f64::NAN,
        }
    }
}

/// A Kalman filter over `S` states: state, covariance, and the update shared by the planar
/// model ([`crate::planar::Ekf`]) and the strapdown model ([`crate::strapdown::Strapdown`]).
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
    /// Adds one innovation; returns its term.
    fn add(&mut self, d2: f64, log_det_s: f64, dim: usize) -> f64 {
        const LN_TAU: f64 = 1.837_877_066_409_345_3;
        let before = self.log_sum;
        self.log_sum += -0.5 * (d2 + log_det_s + dim as f64 * LN_TAU);
        self.count += 1;
        self.log_sum - before
    }
}

/// One measurement: value, prediction, Jacobian, noise, and which rows are angles (their
/// innovation is wrapped).
pub struct Measurement<'a, const S: usize, const M: usize> {
    /// The measured value z.
    pub z: SVector<f64, M>,
    /// The prediction h(x).
    pub h: SVector<f64, M>,
    /// ∂h/∂x.
    pub hm: SMatrix<f64, M, S>,
    /// The measurement noise's covariance R.
    pub r: SMatrix<f64, M, M>,
    /// Angle rows.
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

    /// Freezes (or releases) the states of `block` against updates.
    pub fn freeze(&mut self, block: Block, on: bool) {
        for i in block.range() {
            self.frozen[i] = on;
        }
    }

    /// Runs `f` (an update) with every state but those of `free` frozen: the measurement
    /// corrects only those (the Joseph form keeps P consistent for that gain). The frozen set
    /// is restored.
    pub fn with_only<R>(&mut self, free: Block, f: impl FnOnce(&mut Self) -> R) -> R {
        let saved = self.frozen;
        for (i, frozen) in self.frozen.iter_mut().enumerate() {
            *frozen = !free.contains(i);
        }
        let out = f(self);
        self.frozen = saved;
        out
    }

    /// Sets the states `(block, σ)` to their value with variance σ² and no correlation (a
    /// reset: re-anchoring, an INS back after a gap).
    pub fn reset(&mut self, states: &[(Block, f64)]) {
        for &(b, _) in states {
            for i in b.range() {
                for j in 0..S {
                    self.p[(i, j)] = 0.0;
                    self.p[(j, i)] = 0.0;
                }
            }
        }
        for &(b, sigma) in states {
            for i in b.range() {
                self.p[(i, i)] = sigma * sigma;
            }
        }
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
    ) -> Update {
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
        let mut update = Update {
            outcome: UpdateOutcome::Singular,
            dim: M,
            innovation: [0.0; RECORDED_ROWS],
            variance: [0.0; RECORDED_ROWS],
            log_likelihood: 0.0,
            gate,
        };
        for k in 0..M.min(RECORDED_ROWS) {
            update.innovation[k] = y[k];
            update.variance[k] = s[(k, k)];
        }
        if !all_finite(s.as_slice()) || !all_finite(y.as_slice()) {
            return update;
        }
        let Some(chol) = s.cholesky() else {
            return update;
        };
        let d2 = (y.transpose() * chol.solve(&y))[(0, 0)];
        if !d2.is_finite() {
            return update;
        }
        let log_det_s = 2.0
            * chol
                .l_dirty()
                .diagonal()
                .iter()
                .map(|l| l.ln())
                .sum::<f64>();
        if d2 > gate {
            update.log_likelihood = self.likelihood.add(gate, log_det_s, M);
            update.outcome = UpdateOutcome::Rejected(d2);
            return update;
        }
        update.log_likelihood = self.likelihood.add(d2, log_det_s, M);
        update.outcome = UpdateOutcome::Applied(d2);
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
        update
    }

    /// The gated update of `m` ([`Kalman::update`]).
    pub fn fuse<const M: usize>(
        &mut self,
        m: Measurement<'_, S, M>,
        gate: f64,
        lim: &Limits,
    ) -> Update {
        self.update(m.z, m.h, m.hm, m.r, m.angles, gate, lim)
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

    /// State `i` and its σ.
    pub fn estimate(&self, i: usize) -> (f64, f64) {
        (self.x[i], self.p[(i, i)].max(0.0).sqrt())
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

    const N: usize = 4;
    const XY: Block = Block::first(2);
    const ANGLE: Block = XY.then(1);

    fn lim() -> Limits {
        Limits {
            max_variance: 1e6,
            min_variance: 1e-12,
        }
    }

    fn filter() -> Kalman<N> {
        let mut angles = [false; N];
        angles[ANGLE.idx] = true;
        Kalman::with_angles(SVector::zeros(), [1.0; N], angles)
    }

    fn position_rows() -> SMatrix<f64, 2, N> {
        let mut hm = SMatrix::<f64, 2, N>::zeros();
        hm[(0, XY.at(0))] = 1.0;
        hm[(1, XY.at(1))] = 1.0;
        hm
    }

    #[test]
    fn an_update_pulls_toward_the_measurement_keeps_p_symmetric_and_reports_what_it_saw() {
        let mut f = filter();
        let hm = position_rows();
        let z = SVector::from([1.0, 2.0]);
        let u = f.update(
            z,
            SVector::zeros(),
            hm,
            SMatrix::identity(),
            &[],
            100.0,
            &lim(),
        );
        assert!(matches!(u.outcome, UpdateOutcome::Applied(_)));
        assert_eq!(u.innovation, [1.0, 2.0, 0.0]);
        assert_eq!(u.variance, [2.0, 2.0, 0.0], "P + R on each row");
        assert!(
            (u.test_ratio() - 2.5 / 100.0).abs() < 1e-12,
            "d² = 1/2 + 4/2"
        );
        assert!((u.log_likelihood - f.likelihood.log_sum).abs() < 1e-12);
        assert!((f.x[0] - 0.5).abs() < 1e-12 && (f.x[1] - 1.0).abs() < 1e-12);
        assert!((f.p - f.p.transpose()).norm() < 1e-15);
        assert!(f.p.cholesky().is_some());
        let u = f.update(
            SVector::from([100.0, 0.0]),
            SVector::from([f.x[0], f.x[1]]),
            hm,
            SMatrix::identity(),
            &[],
            13.8,
            &lim(),
        );
        assert!(matches!(u.outcome, UpdateOutcome::Rejected(d) if d > 13.8));
        assert!(u.test_ratio() > 1.0);
    }

    #[test]
    fn finiteness_check_sees_every_non_finite_value() {
        let mut f = filter();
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
        let mut f = filter();
        f.x[ANGLE.idx] = 3.1;
        let mut hm = SMatrix::<f64, 1, N>::zeros();
        hm[ANGLE.idx] = 1.0;
        let u = f.update(
            SVector::from([-3.1]),
            SVector::from([3.1]),
            hm,
            SMatrix::identity(),
            &[0],
            100.0,
            &lim(),
        );
        assert!(u.innovation[0] > 0.0, "−3.1 − 3.1 wraps to +0.08");
        assert!(
            f.x[ANGLE.idx].abs() > 3.1,
            "moved across ±π: {}",
            f.x[ANGLE.idx]
        );
    }

    #[test]
    fn a_reset_block_is_uncorrelated_with_the_given_sigma() {
        let mut f = filter();
        f.p.fill(0.5);
        f.reset(&[(XY, 2.0)]);
        assert_eq!(f.p[(0, 0)], 4.0);
        assert_eq!(f.p[(0, 1)], 0.0);
        assert_eq!(f.p[(1, 3)], 0.0);
        assert_eq!(f.p[(2, 3)], 0.5, "other states untouched");
    }

    #[test]
    fn only_the_free_block_moves() {
        let mut f = filter();
        f.p.fill(0.5);
        for i in 0..N {
            f.p[(i, i)] = 1.0;
        }
        let hm = position_rows();
        let before = f.x;
        f.with_only(Block { idx: 1, dof: 1 }, |f| {
            f.update(
                SVector::from([1.0, 1.0]),
                SVector::zeros(),
                hm,
                SMatrix::identity(),
                &[],
                100.0,
                &lim(),
            )
        });
        assert_eq!(f.x[0], before[0]);
        assert_ne!(f.x[1], before[1]);
        assert_eq!(f.frozen, [false; N], "restored");
    }
}
