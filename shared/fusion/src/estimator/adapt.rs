//! What the inputs say about the noise the filter should assume.
//!
//! [`NoiseScale`]: a measurement's white noise as its innovations show it. The INS's white noise is set small
//! (a real VN-300's error is smooth), but another unit, its firmware or a bad sky may make it
//! noisier; a filter that believes it too much rejects nearly every fix. [`NoiseScale`] tracks
//! the factor on σ at which the normalised innovations' median is the χ² median — a quantile
//! tracker (Robbins–Monro): up a little after an innovation above the median, down a little
//! after one below — never below 1 (the configured σ is the floor), at most [`NoiseScale::MAX`].

use crate::chi2;
use crate::kalman::UpdateOutcome;

/// How far the INS's error may range now, from its own position σ (PosU). In open sky a
/// VN-300's PosU sits near a floor of its own; in and after a GNSS outage (an underpass, trees)
/// it grows while the INS drifts and shrinks while it pulls back. What PosU reports above its
/// floor is error the INS knows it has: the filter lets its INS-error states range that far
/// (never less than the configured σ) instead of pulling the pose after the INS.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct InsErrorBound {
    /// The floor of PosU: follows it down at once, up with [`InsErrorBound::RISE_TAU_S`], m.
    floor: Option<f64>,
}

impl InsErrorBound {
    /// Time constant with which the floor follows a PosU above it, s.
    const RISE_TAU_S: f64 = 60.0;

    /// Takes the INS's PosU (m) `dt` s after the last; returns the INS error's σ per axis (m):
    /// the configured `sigma`, or PosU's excess over its floor when that is larger.
    pub fn observe(&mut self, pos_std: f64, dt: f64, sigma: f64) -> f64 {
        if !(pos_std.is_finite() && pos_std > 0.0) {
            return sigma;
        }
        let floor = match self.floor {
            Some(f) if f < pos_std => {
                f + (pos_std - f) * (1.0 - (-dt.max(0.0) / Self::RISE_TAU_S).exp())
            }
            _ => pos_std,
        };
        self.floor = Some(floor);
        (pos_std * pos_std - floor * floor)
            .max(0.0)
            .sqrt()
            .max(sigma)
    }
}

/// The factor on a measurement's configured σ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct NoiseScale {
    log_factor: f64,
}

impl Default for NoiseScale {
    fn default() -> Self {
        NoiseScale { log_factor: 0.0 }
    }
}

impl NoiseScale {
    /// The largest factor.
    pub const MAX: f64 = 30.0;

    /// Step of ln(factor) per update: from 1 to 10 in ≈ 90 updates (≈ 2 s of a 50 Hz INS)
    /// when every innovation is large, and as fast back.
    const STEP: f64 = 0.05;

    /// The factor now.
    pub fn factor(&self) -> f64 {
        self.log_factor.exp()
    }

    /// Takes an update's outcome (`dim`: its dimension): rejected or above the χ² median
    /// raises the factor, below lowers it.
    pub fn observe(&mut self, out: UpdateOutcome, dim: usize) {
        let above = match out {
            UpdateOutcome::Applied(d2) => d2 > chi2::median(dim),
            UpdateOutcome::Rejected(_) => true,
            UpdateOutcome::Singular => return,
        };
        let step = if above { Self::STEP } else { -Self::STEP };
        self.log_factor = (self.log_factor + step).clamp(0.0, Self::MAX.ln());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ins_error_bound_is_the_configured_sigma_in_open_sky() {
        let mut b = InsErrorBound::default();
        for k in 0..500 {
            let posu = 0.5 + 0.01 * ((k as f64) * 0.3).sin();
            assert!((b.observe(posu, 0.02, 0.25) - 0.25).abs() < 0.15, "k {k}");
        }
        assert_eq!(b.observe(f64::NAN, 0.02, 0.25), 0.25);
    }

    #[test]
    fn the_ins_error_bound_grows_with_posu_after_an_outage_and_shrinks_back() {
        let mut b = InsErrorBound::default();
        for _ in 0..500 {
            b.observe(0.5, 0.02, 0.25);
        }
        // Back from a 6 s outage: PosU 2.5 m, pulling back with τ 5 s.
        let first = b.observe(2.5, 6.0, 0.25);
        assert!((2.2..2.5).contains(&first), "{first}");
        let mut last = first;
        for k in 1..=1000 {
            let posu = 0.5 + 2.0 * (-(k as f64) * 0.02 / 5.0).exp();
            last = b.observe(posu, 0.02, 0.25);
        }
        assert!((last - 0.25).abs() < 1e-9, "{last}");
    }

    /// The factor the tracker settles at when the true σ is `truth` × the configured one.
    fn settles_at(truth: f64) -> f64 {
        let mut s = NoiseScale::default();
        // A deterministic 2-D Gaussian stream (Box–Muller over a Weyl sequence).
        let mut u = 0.1f64;
        let mut tail = Vec::new();
        for k in 0..4000 {
            u = (u + 0.618_033_988_749_895).fract();
            let v = (u * 7.0 + 0.31).fract();
            let r2 = -2.0 * (1.0 - u).max(1e-12).ln();
            let (a, b) = (
                (std::f64::consts::TAU * v).cos(),
                (std::f64::consts::TAU * v).sin(),
            );
            let y = [r2.sqrt() * a * truth, r2.sqrt() * b * truth];
            let f = s.factor();
            let d2 = (y[0] * y[0] + y[1] * y[1]) / (f * f);
            s.observe(UpdateOutcome::Applied(d2), 2);
            if k >= 3000 {
                tail.push(s.factor());
            }
        }
        tail.iter().sum::<f64>() / tail.len() as f64
    }

    #[test]
    fn it_finds_a_noise_ten_times_the_configured_and_stays_at_one_for_the_configured() {
        let ten = settles_at(10.0);
        assert!((ten / 10.0 - 1.0).abs() < 0.15, "settled at {ten}");
        let one = settles_at(1.0);
        assert!(one < 1.3, "settled at {one}");
        let less = settles_at(0.2);
        assert_eq!(less, 1.0, "never below the configured σ");
    }

    #[test]
    fn rejections_raise_it_and_it_is_bounded() {
        let mut s = NoiseScale::default();
        for _ in 0..10_000 {
            s.observe(UpdateOutcome::Rejected(1e9), 2);
        }
        assert!((s.factor() - NoiseScale::MAX).abs() < 1e-9);
        s.observe(UpdateOutcome::Singular, 2);
        assert!((s.factor() - NoiseScale::MAX).abs() < 1e-9);
    }
}
