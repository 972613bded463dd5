//! The χ² distribution as the gates need it: upper quantiles (the gate of a d-dimensional
//! update at a tail probability) and medians (what a well-modelled innovation's d² sits at half
//! the time).

/// Upper χ² quantile for `dof` degrees of freedom at tail probability `p`: the usual table at
/// its probabilities, the exact survival functions of 1–3 dof inverted by bisection otherwise,
/// Wilson–Hilferty above 3.
pub fn quantile(dof: usize, p: f64) -> f64 {
    let table: [(f64, [f64; 3]); 4] = [
        (1e-2, [6.63, 9.21, 11.34]),
        (1e-3, [10.83, 13.82, 16.27]),
        (1e-6, [23.93, 27.63, 30.66]),
        (1e-10, [41.82, 46.05, 49.54]),
    ];
    if (1..=3).contains(&dof)
        && let Some((_, q)) = table.iter().find(|(tp, _)| (tp - p).abs() < p * 1e-9)
    {
        return q[dof - 1];
    }
    let survival = |x: f64| -> f64 {
        let r = (x / 2.0).sqrt();
        match dof {
            1 => erfc(r),
            2 => (-x / 2.0).exp(),
            _ => erfc(r) + (2.0 * x / std::f64::consts::PI).sqrt() * (-x / 2.0).exp(),
        }
    };
    if dof <= 3 {
        let (mut lo, mut hi) = (0.0f64, 500.0f64);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if survival(mid) > p {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        return 0.5 * (lo + hi);
    }
    let z = normal_upper_quantile(p);
    let k = dof as f64;
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// The median of χ² with `dof` degrees of freedom (1–3; 3 for more).
pub fn median(dof: usize) -> f64 {
    match dof {
        1 => 0.454_936,
        2 => 1.386_294,
        _ => 2.365_974,
    }
}

/// The gates of the updates by dimension at tail probability `p`: `gates[d]` for a
/// d-dimensional update, d = 1…3 (`gates[0]` is unused).
pub fn gates(p: f64) -> [f64; 4] {
    [0.0, quantile(1, p), quantile(2, p), quantile(3, p)]
}

fn normal_upper_quantile(p: f64) -> f64 {
    // Q(z) = ½ erfc(z/√2) = p, by bisection (deterministic).
    let (mut lo, mut hi) = (0.0f64, 40.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if 0.5 * erfc(mid / std::f64::consts::SQRT_2) > p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Complementary error function (Numerical Recipes erfcc, |error| < 1.2e-7 relative).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.26551223
            + t * (1.00002368
                + t * (0.37409196
                    + t * (0.09678418
                        + t * (-0.18628806
                            + t * (0.27886807
                                + t * (-1.13520398
                                    + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277)))))))))
            .exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_and_the_survival_functions_agree() {
        assert_eq!(quantile(2, 1e-3), 13.82);
        for (dof, p, want) in [(1, 1e-3, 10.83), (2, 1e-2, 9.21), (3, 1e-6, 30.66)] {
            let approx = quantile(dof, p * 1.000001);
            assert!(
                (approx - want).abs() / want < 0.01,
                "{dof} {p}: {approx} vs {want}"
            );
        }
    }

    #[test]
    fn the_medians_are_the_half_quantiles() {
        for dof in 1..=3 {
            let q = quantile(dof, 0.5);
            assert!((q - median(dof)).abs() < 1e-4, "{dof}: {q}");
        }
        // Wilson–Hilferty above 3 dof: χ²₁₀ at 5 % is 18.31.
        assert!((quantile(10, 0.05) - 18.31).abs() < 0.05);
    }
}
