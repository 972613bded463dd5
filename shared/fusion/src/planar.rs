//! Measurement models of the planar filter ([`crate::ekf`], state
//! `[e, n, θ, v, ω, b_g, s, δ₀, εₑ, εₙ]`)
//! as pure `(h, ∂h/∂x)` functions, beside the 3D filter's in [`crate::strapdown`]. Units: m,
//! rad, m/s, rad/s; ENU world, FLU body; arms from the rear axle (the reference point).

use crate::ekf::{BG, DO, E, IE, IN, N, NO, SC, State, TH, V, W};
use nalgebra::{SMatrix, SVector};

/// A measurement row block: `M` rows over the planar state.
pub type Jac<const M: usize> = SMatrix<f64, M, N>;

/// The gyro's z rate: ω + b_g, rad/s.
pub fn gyro(x: &State) -> (f64, Jac<1>) {
    let mut hm = Jac::<1>::zeros();
    hm[W] = 1.0;
    hm[BG] = 1.0;
    (x[W] + x[BG], hm)
}

/// The reported wheel speed: scale × forward speed, m/s.
pub fn wheel_speed(x: &State) -> (f64, Jac<1>) {
    let mut hm = Jac::<1>::zeros();
    hm[V] = x[SC];
    hm[SC] = x[V];
    (x[SC] * x[V], hm)
}

/// The bicycle constraint (≈ 0): ω − v/L·tan(δ − δ₀) for the reported road-wheel angle
/// `delta` (rad) and wheelbase `l` (m).
pub fn bicycle(x: &State, delta: f64, l: f64) -> (f64, Jac<1>) {
    let d = delta - x[DO];
    let (t, sec2) = (d.tan(), 1.0 / d.cos().powi(2));
    let mut hm = Jac::<1>::zeros();
    hm[V] = -t / l;
    hm[W] = 1.0;
    hm[DO] = x[V] / l * sec2;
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
    h[0] += x[IE];
    h[1] += x[IN];
    hm[(0, IE)] = 1.0;
    hm[(1, IN)] = 1.0;
    (h, hm)
}

/// East and north velocity of a point at `arm` (body x, y from the reference point, m): the
/// reference point's v·(cos θ, sin θ) plus ω × arm, m/s.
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
