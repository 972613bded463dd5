//! Linear least squares over a drive, with σs that hold when the residuals are correlated.
//!
//! A drive's residuals are correlated over seconds (50 Hz samples of slowly varying sensor
//! errors) and over tens of seconds (an INS heading that wanders), so the textbook σ, which
//! counts every sample as independent, is far too small. Each σ here is the larger of two
//! estimates: the textbook σ inflated by the samples over their effective number (from the
//! residuals' lag-1 autocorrelation: short correlations), and the delete-a-block jackknife
//! over [`BLOCKS`] contiguous stretches of the drive (correlations up to a stretch's length).

use nalgebra::{DMatrix, DVector};

/// Contiguous stretches of the drive the jackknife leaves out in turn.
pub const BLOCKS: usize = 10;

/// The normal equations of a set of rows: AᵀA, Aᵀz, zᵀz and the number of rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Normal {
    ata: DMatrix<f64>,
    atz: DVector<f64>,
    ztz: f64,
    n: usize,
}

impl Normal {
    /// No rows, `k` unknowns.
    pub fn new(k: usize) -> Self {
        Normal {
            ata: DMatrix::zeros(k, k),
            atz: DVector::zeros(k),
            ztz: 0.0,
            n: 0,
        }
    }

    /// Adds the row `a·x = z`.
    pub fn add(&mut self, a: &[f64], z: f64) {
        let k = a.len();
        for i in 0..k {
            self.atz[i] += a[i] * z;
            for j in 0..k {
                self.ata[(i, j)] += a[i] * a[j];
            }
        }
        self.ztz += z * z;
        self.n += 1;
    }

    /// These rows without those of `part`.
    fn without(&self, part: &Normal) -> Normal {
        Normal {
            ata: &self.ata - &part.ata,
            atz: &self.atz - &part.atz,
            ztz: self.ztz - part.ztz,
            n: self.n - part.n,
        }
    }

    /// The solution, (AᵀA)⁻¹ and the residual sum of squares; `None` when singular or with
    /// fewer than ten rows per unknown.
    pub fn solve(&self) -> Option<(DVector<f64>, DMatrix<f64>, f64)> {
        if self.n < 10 * self.atz.len() {
            return None;
        }
        let inv = self.ata.clone().try_inverse()?;
        let x = &inv * &self.atz;
        let rss = (self.ztz - x.dot(&self.atz)).max(0.0);
        x.iter().all(|v| v.is_finite()).then_some((x, inv, rss))
    }
}

/// The rows of a fit split into [`BLOCKS`] contiguous stretches, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Blocked {
    blocks: Vec<Normal>,
    total: Normal,
}

impl Blocked {
    /// From time-ordered rows of `k` regressors and an observation.
    pub fn new<const K: usize>(rows: &[([f64; K], f64)]) -> Self {
        let per_block = rows.len().div_ceil(BLOCKS).max(1);
        let mut blocks: Vec<Normal> = Vec::with_capacity(BLOCKS);
        let mut total = Normal::new(K);
        for chunk in rows.chunks(per_block) {
            let mut b = Normal::new(K);
            for (a, z) in chunk {
                b.add(a, *z);
                total.add(a, *z);
            }
            blocks.push(b);
        }
        Blocked { blocks, total }
    }

    /// The fit of all the rows.
    pub fn all(&self) -> &Normal {
        &self.total
    }

    /// The rows without block `i`.
    pub fn without_block(&self, i: usize) -> Normal {
        self.total.without(&self.blocks[i])
    }

    /// How many blocks there are.
    pub fn len(&self) -> usize {
        self.blocks.len()
    }

    /// No rows at all.
    pub fn is_empty(&self) -> bool {
        self.total.n == 0
    }
}

/// A fit's solution, each unknown's σ, its residual sum of squares, the effective number of
/// independent residuals and the normal equations by block.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// The solution.
    pub x: DVector<f64>,
    /// Each unknown's σ.
    pub sigma: DVector<f64>,
    /// Residual sum of squares.
    pub rss: f64,
    /// Effective number of independent residuals.
    pub n_eff: f64,
    /// The normal equations by block (for a jackknife of something chosen over fits).
    pub blocks: Blocked,
}

/// Rows whose residual is beyond this many robust σ (1.4826 × the median absolute residual)
/// of a first fit are left out of the second: a GNSS outage's drift, a multipath jump, a
/// wheel slipping.
pub const OUTLIER_SIGMAS: f64 = 4.0;

/// Least squares of time-ordered `rows` (regressors, observation), outliers left out (see
/// [`OUTLIER_SIGMAS`]); `None` when singular or too few rows.
pub fn fit<const K: usize>(rows: &[([f64; K], f64)]) -> Option<Fit> {
    let first = fit_all(rows)?;
    let residual = |(a, z): &([f64; K], f64)| z - (0..K).map(|i| a[i] * first.x[i]).sum::<f64>();
    let mut abs: Vec<f64> = rows.iter().map(|r| residual(r).abs()).collect();
    abs.sort_by(f64::total_cmp);
    let limit = OUTLIER_SIGMAS * 1.4826 * abs[abs.len() / 2];
    let inliers: Vec<([f64; K], f64)> = rows
        .iter()
        .filter(|r| residual(r).abs() <= limit)
        .copied()
        .collect();
    if inliers.len() == rows.len() {
        return Some(first);
    }
    fit_all(&inliers)
}

/// Least squares of all of `rows`.
fn fit_all<const K: usize>(rows: &[([f64; K], f64)]) -> Option<Fit> {
    let blocked = Blocked::new(rows);
    let (x, inv, rss) = blocked.all().solve()?;
    let residuals: Vec<f64> = rows
        .iter()
        .map(|(a, z)| z - (0..K).map(|i| a[i] * x[i]).sum::<f64>())
        .collect();
    let n = rows.len();
    let n_eff = effective_samples(&residuals);
    let variance = rss / (n - K) as f64 * (n as f64 / n_eff).max(1.0);
    let jack = jackknife_sigma(
        (0..blocked.len()).filter_map(|i| {
            blocked
                .without_block(i)
                .solve()
                .map(|(x, _, _)| x.iter().copied().collect())
        }),
        K,
    );
    let sigma = DVector::from_fn(K, |k, _| {
        let textbook = (inv[(k, k)] * variance).max(0.0).sqrt();
        jack.as_ref().map_or(textbook, |j| textbook.max(j[k]))
    });
    Some(Fit {
        x,
        sigma,
        rss,
        n_eff,
        blocks: blocked,
    })
}

/// The delete-a-block jackknife σ of each of `k` unknowns from the estimates without one block
/// each: √((B − 1)/B · Σ (θᵢ − θ̄)²); `None` with fewer than 3 estimates.
pub fn jackknife_sigma(estimates: impl Iterator<Item = Vec<f64>>, k: usize) -> Option<Vec<f64>> {
    let est: Vec<Vec<f64>> = estimates.collect();
    let b = est.len();
    if b < 3 {
        return None;
    }
    Some(
        (0..k)
            .map(|i| {
                let mean = est.iter().map(|e| e[i]).sum::<f64>() / b as f64;
                let ss: f64 = est.iter().map(|e| (e[i] - mean).powi(2)).sum();
                ((b - 1) as f64 / b as f64 * ss).sqrt()
            })
            .collect(),
    )
}

/// The effective number of independent samples of a correlated series: n·(1 − ρ)/(1 + ρ)
/// with ρ its lag-1 autocorrelation (an AR(1) view).
pub fn effective_samples(r: &[f64]) -> f64 {
    let n = r.len() as f64;
    let mean = r.iter().sum::<f64>() / n;
    let var: f64 = r.iter().map(|x| (x - mean).powi(2)).sum();
    if var <= 0.0 {
        return n;
    }
    let lag1: f64 = r
        .windows(2)
        .map(|w| (w[0] - mean) * (w[1] - mean))
        .sum::<f64>();
    let rho = (lag1 / var).clamp(0.0, 0.999);
    (n * (1.0 - rho) / (1.0 + rho)).max(2.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(noise: impl Fn(usize) -> f64) -> Vec<([f64; 2], f64)> {
        (0..2000)
            .map(|k| {
                let (a, b) = ((k as f64 * 0.1).sin(), (k as f64 * 0.037).cos());
                ([a, b], 2.0 * a - 3.0 * b + noise(k))
            })
            .collect()
    }

    #[test]
    fn recovers_a_line_and_inflates_for_correlated_residuals() {
        let f = fit(&line(|k| 0.01 * (k as f64 * 0.01).sin())).unwrap();
        assert!(
            (f.x[0] - 2.0).abs() < 0.01 && (f.x[1] + 3.0).abs() < 0.01,
            "{}",
            f.x
        );
        assert!(f.n_eff < 200.0, "correlated: {} of 2000", f.n_eff);
        // The σ covers the error.
        for (k, want) in [(0, 2.0), (1, -3.0)] {
            assert!((f.x[k] - want).abs() < 3.0 * f.sigma[k], "{f:?}");
        }
        // White residuals count fully.
        let white: Vec<f64> = (0..1000)
            .map(|k| if k % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        assert_eq!(effective_samples(&white), 1000.0);
    }

    #[test]
    fn the_jackknife_sees_a_slow_error_the_lag_one_view_misses() {
        // A slow error: constant within each tenth of the rows, ± between them; the textbook
        // σ (even inflated) is far below the estimate's real scatter, the jackknife's is not.
        let step = |k: usize| {
            if (k / 200).is_multiple_of(2) {
                0.05
            } else {
                -0.05
            }
        };
        let rows = line(step);
        let blocked = Blocked::new(&rows);
        assert_eq!(blocked.len(), BLOCKS);
        let (_, inv, rss) = blocked.all().solve().unwrap();
        let f = fit(&rows).unwrap();
        let textbook = (inv[(0, 0)] * rss / 1998.0).sqrt();
        assert!(f.sigma[0] > 3.0 * textbook, "{} vs {textbook}", f.sigma[0]);
    }

    #[test]
    fn normal_equations_refuse_too_few_rows_and_singular_ones() {
        let mut n = Normal::new(2);
        for k in 0..15 {
            n.add(&[k as f64, 1.0], 0.0);
        }
        assert!(n.solve().is_none(), "15 rows for 2 unknowns");
        let mut s = Normal::new(2);
        for k in 0..100 {
            s.add(&[k as f64, 2.0 * k as f64], 1.0);
        }
        assert!(s.solve().is_none(), "collinear columns");
    }
}
