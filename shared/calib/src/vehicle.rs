//! `trolley calibrate vehicle`: where the VN-300's IMU sits on the cart, where its position
//! is, how it is yawed against the vehicle axis, where GNSS antenna A sits, the wheel-speed
//! scale and latency — from an ordinary drive with turns, no truth — by least squares over the
//! drive, each estimate with its σ, each refused by name when the drive cannot tell it. The
//! steering map and its latency come from [`crate::steering`].
//!
//! What makes them observable is the one kinematic model of the estimator
//! ([`trolley_fusion::planar::point_velocity`]): the rear axle moves without side-slip, a point
//! at (x, y) from it moves at v + ω × (x, y). The VN-300 reports the velocity of its IMU; in
//! its own frame, yawed by ψₘ against the vehicle, that velocity (u, w) is, to first order in
//! ψₘ,
//!
//! * lateral: w = ω·x − ψₘ·u — turns tell x, any motion tells ψₘ;
//! * forward: u − ψₘ·w = v_wheel(t + τ)/s − ω·y (the report at t + τ tells the speed at t)
//!   — turns tell y, driving tells the scale s, speed changes the latency τ.
//!
//! GNSS antenna A and the INS position's point are the IMU's point plus body-fixed offsets:
//! the antenna's velocity minus the IMU's is ω × d turned into the world; the INS position's
//! change over two seconds (while GNSS aids the INS) less the integrated velocity is the change of R(ψ)·d. Turns tell
//! both. (The fixes minus the INS positions would tell the antenna too, but they carry both
//! receivers' slowly varying errors; velocities and short spans do not.)
//!
//! The residuals of a drive are correlated: the σs are [`crate::lsq`]'s, which hold for that.

use crate::lsq::{self, Fit};
use crate::steering::interp;
use crate::{Refusal, Series};
use trolley_fusion::planar::point_velocity;

/// An estimate and its 1σ.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Estimate {
    /// The value.
    pub value: f64,
    /// Its 1σ.
    pub sigma: f64,
}

/// What the drive told about the vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleFit {
    /// The VN-300's IMU, where its velocity is (x forward, y left from the rear axle, m).
    pub imu_point: [Result<Estimate, Refusal>; 2],
    /// Where its position is (the IMU's unless the VN-300 is configured with an offset), m.
    pub ins_point: [Result<Estimate, Refusal>; 2],
    /// The VN-300's yaw against the vehicle axis, rad (its yaw is the vehicle's plus this).
    pub ins_yaw: Result<Estimate, Refusal>,
    /// Reported speed over true speed.
    pub speed_scale: Result<Estimate, Refusal>,
    /// The speed report's latency behind the INS, s.
    pub speed_latency: Result<Estimate, Refusal>,
    /// GNSS antenna A (x, y from the rear axle, m).
    pub gnss_point: [Result<Estimate, Refusal>; 2],
    /// INS samples used while moving.
    pub samples: usize,
    /// Gyro z bias removed, rad/s (from the standstill segments; 0 without any).
    pub gyro_bias: f64,
}

/// The drive must move at least this fast for a sample to count, m/s.
const MOVING_MPS: f64 = 1.0;
/// Turning: the yaw rate's spread over the moving samples must reach this for the lever arm
/// along and across the axis, rad/s.
const MIN_TURNING_RAD_S: f64 = 0.05;
/// Largest σ of a lever arm that is reported, m (the online geometry's too).
const MAX_ARM_SIGMA_M: f64 = trolley_fusion::geometry::DETERMINED_ARM_SIGMA_M;
/// Largest σ of the mounting yaw that is reported, rad (0.3°).
const MAX_YAW_SIGMA_RAD: f64 = trolley_fusion::geometry::DETERMINED_YAW_SIGMA_RAD;
/// Largest σ of the speed scale that is reported.
const MAX_SCALE_SIGMA: f64 = 0.005;
/// Latencies searched, s, and the step.
const MAX_LATENCY_S: f64 = 0.2;
const LATENCY_STEP_S: f64 = 0.005;
/// A latency is identified when 20 ms either way costs more than this, nats.
const LATENCY_IDENTIFIED_NATS: f64 = 1.92;
/// The span over which the INS position's change is compared with its integrated velocity, s.
const POSITION_SPAN_S: f64 = 2.0;
/// After a GNSS outage the INS pulls its position back to the fixes, a motion its velocity
/// does not carry: spans start this long after the last unaided solution, s.
const REAIDED_SETTLE_S: f64 = 30.0;
/// Each end of a span is the average of the INS positions over this long, s.
const POSITION_AVERAGE_S: f64 = 1.0;

/// Fits the vehicle's mounts and wheel-speed scale and latency to the drive `s`.
pub fn fit(s: &Series) -> Result<VehicleFit, Refusal> {
    if s.ins.len() < 500 || s.imu.len() < 500 {
        return Err("too little data: the drive needs the VN-300's INS and IMU".into());
    }
    let gyro_bias = gyro_bias(s);
    // The moving INS samples in the VN-300's frame: (t, u, w, ω, heading).
    let rows: Vec<Row> = s
        .ins
        .iter()
        .filter_map(|r| {
            let (sn, cs) = r.ypr[0].sin_cos();
            let (u, w) = (r.v[0] * cs + r.v[1] * sn, -r.v[0] * sn + r.v[1] * cs);
            if u.abs() < MOVING_MPS {
                return None;
            }
            let omega = s.yaw_rate_at(r.t)? - gyro_bias;
            Some(Row {
                t: r.t,
                u,
                w,
                omega,
            })
        })
        .collect();
    if rows.len() < 200 {
        return Err(format!(
            "too little driving: {} INS samples above {MOVING_MPS} m/s, need 200",
            rows.len()
        )
        .into());
    }
    let turning = spread(rows.iter().map(|r| r.omega));
    let no_turns = || -> Refusal { too_few_turns(turning).into() };

    // Lateral: w = ω·x − ψₘ·u, with the model's own columns (a point at (1, 0) and the
    // reference point's sideways speed per radian of yaw).
    let lateral = lsq::fit(
        &rows
            .iter()
            .map(|r| {
                let x_col = point_velocity(0.0, r.omega, [1.0, 0.0])[1];
                ([x_col, -r.u], r.w)
            })
            .collect::<Vec<_>>(),
    );
    let (imu_x, ins_yaw) = match &lateral {
        Some(f) => (
            accept(
                estimate(f, 0),
                MAX_ARM_SIGMA_M,
                "m",
                turning >= MIN_TURNING_RAD_S,
                no_turns,
            ),
            accept(estimate(f, 1), MAX_YAW_SIGMA_RAD, "rad", true, || {
                "the mounting yaw is not determined".into()
            }),
        ),
        None => (
            Err("the lateral velocity fit is singular".into()),
            Err("the lateral velocity fit is singular".into()),
        ),
    };
    let yaw_mount = ins_yaw.as_ref().map_or(0.0, |e| e.value);
    let (sin_m, cos_m) = yaw_mount.sin_cos();

    // Forward, in the vehicle's axes (the VN-300's turned back by ψₘ):
    // u_v = v_wheel(t + τ)/s − ω·y, for every latency τ; the best one kept.
    let forward_at = |tau: f64| {
        let rows: Vec<([f64; 2], f64)> = rows
            .iter()
            .filter_map(|r| {
                // The report at t + τ tells the speed at t.
                let (reported, _) = interp(&s.vehicle, r.t + tau)?;
                // A speed reported unsigned takes the INS's direction.
                let v = reported.abs().copysign(r.u);
                let y_col = point_velocity(0.0, r.omega, [0.0, 1.0])[0];
                Some(([v, y_col], cos_m * r.u - sin_m * r.w))
            })
            .collect();
        lsq::fit(&rows)
    };
    let (speed_scale, speed_latency, imu_y) = if s.vehicle.len() < 100 {
        let why = || "no PacMOD speed reports in the drive (--can)".to_string();
        (Err(why().into()), Err(why().into()), Err(why().into()))
    } else {
        let taus: Vec<f64> = (0..=(MAX_LATENCY_S / LATENCY_STEP_S).round() as usize)
            .map(|k| k as f64 * LATENCY_STEP_S)
            .collect();
        let fits: Vec<(f64, Fit)> = taus
            .iter()
            .filter_map(|&tau| forward_at(tau).map(|f| (tau, f)))
            .collect();
        match fits
            .iter()
            .min_by(|a, b| a.1.rss.total_cmp(&b.1.rss))
            .cloned()
        {
            None => {
                let why = "the forward velocity fit is singular";
                (Err(why.into()), Err(why.into()), Err(why.into()))
            }
            Some((tau, best)) => {
                // s = 1/k.
                let scale = estimate(&best, 0).map(|k| Estimate {
                    value: 1.0 / k.value,
                    sigma: k.sigma / (k.value * k.value),
                });
                let scale = accept(scale, MAX_SCALE_SIGMA, "", true, || {
                    "the wheel-speed scale is not determined".into()
                });
                let latency = latency_estimate(&fits, tau, &best);
                let y = accept(
                    estimate(&best, 1),
                    MAX_ARM_SIGMA_M,
                    "m",
                    turning >= MIN_TURNING_RAD_S,
                    no_turns,
                );
                (scale, latency, y)
            }
        }
    };

    let arms = Arms {
        s,
        imu: [&imu_x, &imu_y],
        yaw_mount,
        turning,
        gyro_bias,
    };
    let (gnss_point, ins_point) = (arms.gnss_antenna(), arms.ins_position());
    Ok(VehicleFit {
        imu_point: [imu_x, imu_y],
        ins_point,
        ins_yaw,
        speed_scale,
        speed_latency,
        gnss_point,
        samples: rows.len(),
        gyro_bias,
    })
}

/// One moving INS sample in the VN-300's frame.
#[derive(Debug, Clone, Copy)]
struct Row {
    t: f64,
    /// Velocity along and across the VN-300's x axis, m/s.
    u: f64,
    w: f64,
    /// Yaw rate, bias removed, rad/s.
    omega: f64,
}

/// Unknown `k` of `f` as an estimate.
fn estimate(f: &Fit, k: usize) -> Result<Estimate, Refusal> {
    let (value, sigma) = (f.x[k], f.sigma[k]);
    if value.is_finite() && sigma.is_finite() {
        Ok(Estimate { value, sigma })
    } else {
        Err("not determined (singular)".into())
    }
}

/// `e` when it is determined (its σ at most `max_sigma`) and `observable`; the refusal says
/// why not.
fn accept(
    e: Result<Estimate, Refusal>,
    max_sigma: f64,
    unit: &str,
    observable: bool,
    not_observable: impl FnOnce() -> Refusal,
) -> Result<Estimate, Refusal> {
    if !observable {
        return Err(not_observable());
    }
    let e = e?;
    if e.sigma > max_sigma {
        return Err(format!(
            "not determined well enough: {:.4} ± {:.4} {unit} (σ above {max_sigma} {unit})",
            e.value, e.sigma
        )
        .into());
    }
    Ok(e)
}

/// The latency at the optimum `tau` of the fits by latency: identified when 20 ms either way
/// (within the range) costs more than [`LATENCY_IDENTIFIED_NATS`] (a least-squares fit with
/// its variance unknown: ½·n_eff·ln(RSS ratio)); its σ the larger of that cost's curvature's
/// and the jackknife's.
fn latency_estimate(fits: &[(f64, Fit)], tau: f64, best: &Fit) -> Result<Estimate, Refusal> {
    let cost = |t: f64| {
        fits.iter()
            .find(|(x, _)| (x - t).abs() < 1e-9)
            .map(|(_, f)| 0.5 * best.n_eff * (f.rss / best.rss).ln())
    };
    let probes: Vec<f64> = [tau - 0.02, tau + 0.02]
        .into_iter()
        .filter(|t| (-1e-9..=MAX_LATENCY_S + 1e-9).contains(t))
        .filter_map(cost)
        .collect();
    let identified = !probes.is_empty() && probes.iter().all(|c| *c > LATENCY_IDENTIFIED_NATS);
    if !identified {
        return Err(format!(
            "the drive cannot tell the speed report's latency (20 ms from the best, {:.0} ms, costs {} nats; needs speed changes)",
            tau * 1e3,
            probes
                .iter()
                .map(|c| format!("{c:.2}"))
                .collect::<Vec<_>>()
                .join(" and ")
        )
        .into());
    }
    // σ from the cost's curvature: cost ≈ ½·(Δτ/σ)².
    let h = LATENCY_STEP_S;
    let sigma = match (cost(tau - h), cost(tau + h)) {
        (Some(a), Some(b)) if a + b > 0.0 => h / (a + b).sqrt(),
        (Some(a), None) | (None, Some(a)) if a > 0.0 => h / (2.0 * a).sqrt(),
        _ => h,
    };
    // And from the jackknife: the best latency with each stretch of the drive left out.
    let blocks = best.blocks.len();
    let without: Vec<Vec<f64>> = (0..blocks)
        .filter_map(|i| {
            fits.iter()
                .filter_map(|(t, f)| Some((*t, f.blocks.without_block(i).solve()?.2)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(t, _)| vec![t])
        })
        .collect();
    let jack = lsq::jackknife_sigma(without.into_iter(), 1).map_or(0.0, |j| j[0]);
    Ok(Estimate {
        value: tau,
        sigma: sigma.max(jack).max(h / 2.0),
    })
}

/// What the lever-arm fits share: the IMU's point, the mounting yaw, the turning, the gyro
/// bias.
struct Arms<'a> {
    s: &'a Series,
    imu: [&'a Result<Estimate, Refusal>; 2],
    yaw_mount: f64,
    turning: f64,
    gyro_bias: f64,
}

impl Arms<'_> {
    /// The body x, y unit offsets' velocity in the world (ω × offset, turned by the vehicle's
    /// heading) at INS row `r`, the model's own ([`point_velocity`] of a still reference point).
    fn unit_columns(&self, r: &crate::InsRow, omega: f64) -> [[f64; 2]; 2] {
        let (sn, cs) = (r.ypr[0] - self.yaw_mount).sin_cos();
        [[1.0, 0.0], [0.0, 1.0]].map(|p| {
            let b = point_velocity(0.0, omega, p);
            [cs * b[0] - sn * b[1], sn * b[0] + cs * b[1]]
        })
    }

    /// The point at the fitted offset (unknowns 0 and 1 of `rows`' fit) from the IMU's, or
    /// why not: `what` names the rows in a refusal.
    fn offset_point<const K: usize>(
        &self,
        rows: &[([f64; K], f64)],
        what: &str,
    ) -> [Result<Estimate, Refusal>; 2] {
        let refuse = |why: String| [Err(why.clone().into()), Err(why.into())];
        if rows.len() < 100 {
            return refuse(format!(
                "too few {what} while driving ({}, need 100)",
                rows.len()
            ));
        }
        if self.turning < MIN_TURNING_RAD_S {
            return refuse(too_few_turns(self.turning));
        }
        let Some(f) = lsq::fit(rows) else {
            return refuse(format!("the fit of the {what} is singular"));
        };
        std::array::from_fn(|k| {
            let imu = self.imu[k]
                .as_ref()
                .map_err(|e| Refusal(format!("the IMU's point is not known: {e}")))?;
            let d = estimate(&f, k)?;
            accept(
                Ok(Estimate {
                    value: imu.value + d.value,
                    sigma: imu.sigma.hypot(d.sigma),
                }),
                MAX_ARM_SIGMA_M,
                "m",
                true,
                || "not determined".into(),
            )
        })
    }

    /// GNSS antenna A: its velocity minus the IMU's is ω × d turned into the world, plus the
    /// INS acceleration times the fixes' time offset (a nuisance, so that a late receiver does
    /// not read as a lever arm); the antenna is the IMU's point plus d.
    fn gnss_antenna(&self) -> [Result<Estimate, Refusal>; 2] {
        let s = self.s;
        let rows: Vec<([f64; 3], f64)> = s
            .gnss
            .iter()
            .filter_map(|g| {
                let r = s.ins_at(g.t)?;
                if r.forward_speed().abs() < MOVING_MPS || !g.v.iter().all(|v| v.is_finite()) {
                    return None;
                }
                let (before, after) = (s.ins_at(g.t - 0.1)?, s.ins_at(g.t + 0.1)?);
                let accel: [f64; 2] = std::array::from_fn(|k| (after.v[k] - before.v[k]) / 0.2);
                let [cx, cy] = self.unit_columns(&r, s.yaw_rate_at(g.t)? - self.gyro_bias);
                let dv = [g.v[0] - r.v[0], g.v[1] - r.v[1]];
                // East and north rows: (dx, dy, the fixes' time offset).
                Some([
                    ([cx[0], cy[0], accel[0]], dv[0]),
                    ([cx[1], cy[1], accel[1]], dv[1]),
                ])
            })
            .flatten()
            .collect();
        self.offset_point(&rows, "GNSS velocities of antenna A")
    }

    /// The INS position's point: the VN-300 reports its velocity at its IMU and its position
    /// there too unless configured with an offset d. The position less the integrated
    /// velocity is then R(ψ)·d plus the INS's error and a constant; over [`POSITION_SPAN_S`]
    /// its change is (R(ψ₂) − R(ψ₁))·d and the error's change, which is small while GNSS aids
    /// the INS (spans in and after outages and at rest are left out). Each end is averaged
    /// over [`POSITION_AVERAGE_S`], so the position's white noise averages out.
    fn ins_position(&self) -> [Result<Estimate, Refusal>; 2] {
        let ins: Vec<&crate::InsRow> = self.s.ins.iter().filter(|r| r.en[0].is_finite()).collect();
        // Per solution: position less integrated velocity (e, n), R(ψ)'s cos and sin, and the
        // stretch of usable driving it belongs to.
        let mut integral = [0.0; 2];
        let mut last_unaided = f64::NEG_INFINITY;
        let mut stretch = 0usize;
        let mut samples: Vec<(f64, usize, [f64; 4])> = Vec::with_capacity(ins.len());
        for (i, r) in ins.iter().enumerate() {
            if i > 0 {
                let dt = r.t - ins[i - 1].t;
                for (k, x) in integral.iter_mut().enumerate() {
                    *x += 0.5 * (ins[i - 1].v[k] + r.v[k]) * dt;
                }
                if dt > 0.2 {
                    stretch += 1;
                }
            }
            if !r.aided {
                last_unaided = r.t;
            }
            let usable = r.aided
                && r.t - last_unaided >= REAIDED_SETTLE_S
                && r.forward_speed().abs() >= MOVING_MPS;
            if !usable {
                stretch += 1;
                continue;
            }
            let (sn, cs) = (r.ypr[0] - self.yaw_mount).sin_cos();
            let q = [r.en[0] - integral[0], r.en[1] - integral[1], cs, sn];
            samples.push((r.t, stretch, q));
        }
        // Prefix sums for the averages over each end.
        let mut prefix = vec![[0.0; 4]; samples.len() + 1];
        for (i, (_, _, q)) in samples.iter().enumerate() {
            prefix[i + 1] = std::array::from_fn(|k| prefix[i][k] + q[k]);
        }
        // The average of the solutions within ±half the averaging time of `t`, if they are one
        // stretch of driving that covers it.
        let average = |t: f64| -> Option<(usize, [f64; 4])> {
            let h = 0.5 * POSITION_AVERAGE_S;
            let (a, b) = (
                samples.partition_point(|x| x.0 < t - h),
                samples.partition_point(|x| x.0 <= t + h),
            );
            let (first, last) = (samples.get(a)?, samples.get(b.checked_sub(1)?)?);
            if b <= a + 2 || first.1 != last.1 || first.0 - (t - h) > 0.1 || (t + h) - last.0 > 0.1
            {
                return None;
            }
            let n = (b - a) as f64;
            Some((
                first.1,
                std::array::from_fn(|k| (prefix[b][k] - prefix[a][k]) / n),
            ))
        };
        let mut rows: Vec<([f64; 2], f64)> = Vec::new();
        for &(t, _, _) in &samples {
            let (Some((s1, a)), Some((s2, b))) = (average(t), average(t + POSITION_SPAN_S)) else {
                continue;
            };
            if s1 != s2 {
                continue;
            }
            let (dc, ds) = (b[2] - a[2], b[3] - a[3]);
            // East: Δcos·dx − Δsin·dy; north: Δsin·dx + Δcos·dy.
            rows.push(([dc, -ds], b[0] - a[0]));
            rows.push(([ds, dc], b[1] - a[1]));
        }
        self.offset_point(&rows, "INS position spans")
    }
}

/// The refusal of a lever arm on a drive without turns.
fn too_few_turns(turning: f64) -> String {
    format!(
        "the drive has too few turns (yaw rate spread {turning:.3} rad/s, need {MIN_TURNING_RAD_S}): a lever arm shows only in turns"
    )
}

/// The gyro z bias from the standstill segments (INS and wheels still), rad/s; 0 without any.
pub fn gyro_bias(s: &Series) -> f64 {
    let still: Vec<f64> = s
        .imu
        .iter()
        .step_by(10)
        .filter(|r| s.still_at(r.t))
        .map(|r| r.gyro[2])
        .collect();
    if still.len() < 20 {
        0.0
    } else {
        still.iter().sum::<f64>() / still.len() as f64
    }
}

/// The standard deviation of a series.
fn spread(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.collect();
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt()
}
