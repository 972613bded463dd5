//! The steering ratio, the steering-wheel offset and the steering-report latency from recorded
//! drives (`trolley calibrate steering`), by least
//! squares of the bicycle-model yaw rate against the gyro
//! (`docs/calibration.md#steering-ratio-offset-and-latency`):
//! ω·L/v = (δ_sw − δ₀)/SR, the report shifted by the latency; the gyro bias is taken from the
//! standstill segments first. The speed is the INS's forward speed when the capture has it
//! (the wheel speed's scale error would bias the ratio), and the wheel-speed scale is reported
//! beside. The bicycle model's heading, integrated over 10 s windows from the INS heading, is
//! reported before and after as a check. Refuses when the data cannot support the estimate.

use crate::lsq::{BLOCKS, jackknife_sigma};
use crate::{Curve, Refusal, Series};
use trolley_pacmod_proto::vehicle::SteeringMap;

/// Gyro z samples: (time s, rad/s, body FLU).
pub type GyroSeries = [(f64, f64)];
/// Vehicle reports: (time s, speed m/s, steering-wheel angle rad).
pub type VehicleSeries = [(f64, f64, f64)];

/// The result of a steering calibration.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SteeringFit {
    /// Hand-wheel / road-wheel ratio.
    pub steering_ratio: f64,
    /// 1σ of the ratio.
    pub steering_ratio_std: f64,
    /// Hand-wheel angle that drives straight, rad.
    pub steering_offset_rad: f64,
    /// 1σ of the offset, rad.
    pub steering_offset_std_rad: f64,
    /// Steering report latency behind the yaw rate, s.
    pub latency_s: f64,
    /// 1σ of the latency, s (from how fast the residual grows away from it).
    pub latency_std_s: f64,
    /// RMS of the yaw-rate residual, rad/s.
    pub residual_rad_s: f64,
    /// Samples used.
    pub samples: usize,
    /// Gyro z bias removed (from the standstill segments), rad/s.
    pub gyro_bias_rad_s: f64,
}

/// The latencies searched are this far apart, s.
const LAG_STEP_S: f64 = 0.005;

/// The latency's σ from the residual's growth around the best lag `best`: a least-squares fit
/// with its variance unknown costs ½·n_eff·ln(MS(τ)/MS(best)) nats at τ ≈ ½·(Δτ/σ)².
fn latency_sigma(by_lag: &[(f64, f64, f64)], best: f64) -> f64 {
    let at = |t: f64| by_lag.iter().find(|(l, _, _)| (l - t).abs() < 1e-9);
    let Some(&(_, ms0, n_eff)) = at(best) else {
        return LAG_STEP_S;
    };
    let cost = |t: f64| at(t).map(|&(_, ms, _)| 0.5 * n_eff * (ms / ms0).ln());
    let h = LAG_STEP_S;
    let curvature = match (cost(best - h), cost(best + h)) {
        (Some(a), Some(b)) => a + b,
        (Some(a), None) | (None, Some(a)) => 2.0 * a,
        (None, None) => 0.0,
    };
    if curvature > 0.0 {
        (h / curvature.sqrt()).max(h / 4.0)
    } else {
        h
    }
}

/// Fits from (t, gyro z) and (t, speed, steering-wheel angle) series; `Err(reason)` when the
/// data cannot support it.
pub fn fit(
    gyro: &[(f64, f64)],
    vehicle: &[(f64, f64, f64)],
    wheelbase: f64,
) -> Result<SteeringFit, Refusal> {
    if gyro.len() < 100 || vehicle.len() < 100 {
        return Err("too little data (need IMU and PacMOD reports)".into());
    }
    // Gyro bias from standstill: speed ≈ 0 for ±0.3 s around the sample (the speed report lags).
    let still_at = |t: f64| {
        [t - 0.3, t, t + 0.3]
            .iter()
            .all(|&s| speed_at(vehicle, s).is_some_and(|v| v.abs() < 0.01))
    };
    let still: Vec<f64> = gyro
        .iter()
        .filter(|(t, _)| still_at(*t))
        .map(|(_, w)| *w)
        .collect();
    let bias = if still.len() >= 50 {
        still.iter().sum::<f64>() / still.len() as f64
    } else {
        0.0
    };
    let moving = vehicle.iter().filter(|v| v.1.abs() > 1.0).count();
    if moving < 100 {
        return Err("standing still: fewer than 100 reports above 1 m/s".into());
    }
    let sw: Vec<f64> = vehicle
        .iter()
        .filter(|v| v.1.abs() > 1.0)
        .map(|v| v.2.abs())
        .collect();
    let mut sorted = sw.clone();
    sorted.sort_by(f64::total_cmp);
    let p95 = sorted[(sorted.len() as f64 * 0.95) as usize];
    if p95 < 0.5 {
        return Err(format!(
            "steering never beyond a few degrees (95 % of |steering wheel| < {:.1}°): the ratio is not observable on straight driving",
            p95.to_degrees()
        )
        .into());
    }
    let mut f = fit_lags(gyro, vehicle, wheelbase, bias, |_| true)
        .ok_or_else(|| Refusal::from("no usable moving samples"))?;
    // The residuals are correlated over seconds and the gyro bias drifts between standstills:
    // the σs are at least the delete-a-block jackknife's (`crate::lsq`), each tenth of the
    // drive left out in turn.
    let (t0, t1) = (gyro[0].0, gyro[gyro.len() - 1].0);
    let span = (t1 - t0) / BLOCKS as f64;
    let without: Vec<Vec<f64>> = (0..BLOCKS)
        .filter_map(|i| {
            let (a, b) = (t0 + i as f64 * span, t0 + (i + 1) as f64 * span);
            let g = fit_lags(gyro, vehicle, wheelbase, bias, |t| t < a || t >= b)?;
            Some(vec![g.steering_ratio, g.steering_offset_rad, g.latency_s])
        })
        .collect();
    if let Some(j) = jackknife_sigma(without.into_iter(), 3) {
        f.steering_ratio_std = f.steering_ratio_std.max(j[0]);
        f.steering_offset_std_rad = f.steering_offset_std_rad.max(j[1]);
        f.latency_std_s = f.latency_std_s.max(j[2]);
    }
    let relative = f.steering_ratio_std / f.steering_ratio.abs();
    if relative.is_nan() || relative > MAX_RATIO_STD {
        return Err(format!(
            "the drive cannot tell the ratio: {:.2} ± {:.2} ({:.1} %, need ≤ {:.0} %) — drive longer or with more turns",
            f.steering_ratio,
            f.steering_ratio_std,
            100.0 * relative,
            100.0 * MAX_RATIO_STD
        )
        .into());
    }
    Ok(f)
}

/// The ratio, offset and latency fit over the gyro samples whose time passes `keep`, the lag
/// searched; `None` without enough moving samples.
fn fit_lags(
    gyro: &[(f64, f64)],
    vehicle: &[(f64, f64, f64)],
    wheelbase: f64,
    bias: f64,
    keep: impl Fn(f64) -> bool,
) -> Option<SteeringFit> {
    let mut best: Option<(f64, SteeringFit)> = None;
    // (lag, mean square residual, effective samples) of every lag.
    let mut by_lag: Vec<(f64, f64, f64)> = Vec::new();
    for k in 0..=40 {
        let lag = k as f64 * LAG_STEP_S;
        // The report lags the yaw response: the wheel angle behind ω(t) is reported at t + lag.
        let mut rows = Vec::with_capacity(gyro.len());
        for &(t, w) in gyro.iter().filter(|(t, _)| keep(*t)) {
            // Speed at the gyro's time, the hand-wheel angle `lag` later.
            let (Some((v, _)), Some((_, sw))) = (interp(vehicle, t), interp(vehicle, t + lag))
            else {
                continue;
            };
            if v.abs() < 1.0 {
                continue;
            }
            rows.push((sw, ((w - bias) * wheelbase / v).atan(), v));
        }
        if rows.len() < 200 {
            continue;
        }
        // δ = atan(ω·L/v) = a·sw + b, exactly linear in the hand-wheel angle for a ratio map.
        let n = rows.len() as f64;
        let (sx, sy) = rows.iter().fold((0.0, 0.0), |(a, b), r| (a + r.0, b + r.1));
        let (mx, my) = (sx / n, sy / n);
        let sxx: f64 = rows.iter().map(|r| (r.0 - mx).powi(2)).sum();
        let sxy: f64 = rows.iter().map(|r| (r.0 - mx) * (r.1 - my)).sum();
        if sxx <= 0.0 {
            continue;
        }
        let a = sxy / sxx;
        let b = my - a * mx;
        let resid: Vec<f64> = rows.iter().map(|r| r.1 - (a * r.0 + b)).collect();
        // The residuals are correlated from sample to sample (the model's errors are slow):
        // the variance of the fit grows by (1 + ρ)/(1 − ρ) for a lag-1 correlation ρ.
        let inflation = correlation_inflation(&resid);
        let s2 = resid.iter().map(|e| e * e).sum::<f64>() / (n - 2.0) * inflation;
        let var_a = s2 / sxx;
        let var_b = s2 * (1.0 / n + mx * mx / sxx);
        let cov_ab = -mx * s2 / sxx;
        let ratio = 1.0 / a;
        let offset = -b / a;
        // Yaw-rate residual (rad/s): road-wheel residual × v / L (dω/dδ ≈ v/L near centre).
        let resid_w = (rows
            .iter()
            .zip(&resid)
            .map(|(r, e)| (e * r.2 / wheelbase).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        let fit = SteeringFit {
            steering_ratio: ratio,
            steering_ratio_std: var_a.sqrt() / (a * a),
            steering_offset_rad: offset,
            // δ₀ = −b/a: ∂/∂a = b/a², ∂/∂b = −1/a.
            steering_offset_std_rad: ((b / (a * a)).powi(2) * var_a + var_b / (a * a)
                - 2.0 * b / (a * a * a) * cov_ab)
                .max(0.0)
                .sqrt(),
            latency_s: lag,
            latency_std_s: 0.0,
            residual_rad_s: resid_w,
            samples: rows.len(),
            gyro_bias_rad_s: bias,
        };
        by_lag.push((lag, resid_w * resid_w, n / inflation));
        if best.as_ref().is_none_or(|(r, _)| resid_w < *r) {
            best = Some((resid_w, fit));
        }
    }
    let (_, mut f) = best?;
    f.latency_std_s = latency_sigma(&by_lag, f.latency_s);
    Some(f)
}

/// The largest 1σ of the ratio, as a fraction of it, that a fit may report.
pub const MAX_RATIO_STD: f64 = 0.02;

/// The factor by which correlated residuals inflate a least-squares variance: (1 + ρ)/(1 − ρ)
/// for their lag-1 autocorrelation ρ (clamped to [0, 0.99]); 1 for white residuals.
pub(crate) fn correlation_inflation(resid: &[f64]) -> f64 {
    let var: f64 = resid.iter().map(|e| e * e).sum();
    if resid.len() < 3 || var <= 0.0 {
        return 1.0;
    }
    let lag1: f64 = resid.windows(2).map(|w| w[0] * w[1]).sum();
    let rho = (lag1 / var).clamp(0.0, 0.99);
    (1.0 + rho) / (1.0 - rho)
}

/// The GEM-form steering map fitted with the ratio fit's offset, latency and gyro bias:
/// hand-wheel° − offset = a1·δ° + a2·δ°·|δ°| (the quadratic mirrored for negative angles,
/// `docs/protocols.md#102-steering-map`), δ = atan(ω·L/v). `None` when the road-wheel angles
/// stay within 5°.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SteeringMapFit {
    /// Linear coefficient (the ratio near centre).
    pub a1: f64,
    /// Quadratic coefficient, 1/deg.
    pub a2: f64,
    /// 1σ of a1.
    pub a1_std: f64,
    /// 1σ of a2, 1/deg.
    pub a2_std: f64,
    /// Largest road-wheel angle in the data, deg.
    pub max_road_deg: f64,
}

/// Fits [`SteeringMapFit`] (see there).
pub fn fit_map(
    gyro: &GyroSeries,
    vehicle: &VehicleSeries,
    wheelbase: f64,
    f: &SteeringFit,
) -> Option<SteeringMapFit> {
    let mut rows = Vec::new();
    for &(t, w) in gyro {
        let (Some((v, _)), Some((_, sw))) = (interp(vehicle, t), interp(vehicle, t + f.latency_s))
        else {
            continue;
        };
        if v.abs() < 1.0 {
            continue;
        }
        let d = ((w - f.gyro_bias_rad_s) * wheelbase / v)
            .atan()
            .to_degrees();
        rows.push(([d, d * d.abs()], (sw - f.steering_offset_rad).to_degrees()));
    }
    let max_road_deg = rows.iter().map(|r| r.0[0].abs()).fold(0.0, f64::max);
    if rows.len() < 200 || max_road_deg < 5.0 {
        return None;
    }
    let m = nalgebra::Matrix2::from_fn(|i, j| rows.iter().map(|r| r.0[i] * r.0[j]).sum::<f64>());
    let b = nalgebra::Vector2::from_fn(|i, _| rows.iter().map(|r| r.0[i] * r.1).sum::<f64>());
    let inv = m.try_inverse()?;
    let a = inv * b;
    let s2 = rows
        .iter()
        .map(|r| (r.1 - a[0] * r.0[0] - a[1] * r.0[1]).powi(2))
        .sum::<f64>()
        / (rows.len() - 2) as f64;
    Some(SteeringMapFit {
        a1: a[0],
        a2: a[1],
        a1_std: (s2 * inv[(0, 0)]).max(0.0).sqrt(),
        a2_std: (s2 * inv[(1, 1)]).max(0.0).sqrt(),
        max_road_deg,
    })
}

fn speed_at(vehicle: &VehicleSeries, t: f64) -> Option<f64> {
    interp(vehicle, t).map(|(v, _)| v)
}

/// Speed and steering-wheel angle at `t`, linearly interpolated (None outside or across a
/// gap of more than 0.2 s).
pub(crate) fn interp(vehicle: &VehicleSeries, t: f64) -> Option<(f64, f64)> {
    let i = vehicle.partition_point(|v| v.0 < t);
    if i == 0 || i >= vehicle.len() {
        return None;
    }
    let (a, b) = (vehicle[i - 1], vehicle[i]);
    if b.0 - a.0 > 0.2 {
        return None; // a gap in the reports
    }
    let f = (t - a.0) / (b.0 - a.0);
    Some((a.1 + f * (b.1 - a.1), a.2 + f * (b.2 - a.2)))
}

/// What the report adds to the fit: the wheel-speed scale and the heading check.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SteeringReport {
    /// The fit.
    #[serde(flatten)]
    pub fit: SteeringFit,
    /// PacMOD wheel speed / INS forward speed (1 = exact); absent without the INS.
    pub wheel_speed_scale: Option<f64>,
    /// RMS heading error of the bicycle model integrated over 10 s windows from the INS
    /// heading, with the prior ratio (no offset, no latency) and with the fit, rad.
    pub heading_rms_rad: Option<[f64; 2]>,
    /// The ratio that minimises that running heading error instead (offset and latency from
    /// the fit): the baseline design's criterion, as a cross-check of the yaw-rate fit.
    pub steering_ratio_heading: Option<f64>,
    /// Heading error at the end of the whole drive, the model integrated from the INS heading
    /// at its start, with the prior ratio and with the fit, rad.
    pub final_heading_error_rad: Option<[f64; 2]>,
    /// The quadratic steering map, when the road wheel went beyond 5°.
    pub steering_map_quadratic: Option<SteeringMapFit>,
}

/// The ratio in [0.8, 1.2]·`ratio0` with the smallest running heading error (golden section).
fn heading_ratio(s: &Series, vehicle: &VehicleSeries, wheelbase: f64, m: (f64, f64, f64)) -> f64 {
    let (_, offset, lag) = m;
    let cost = |r: f64| heading_rms(s, vehicle, wheelbase, (r, offset, lag));
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (0.8 * m.0, 1.2 * m.0);
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (cost(c), cost(d));
    for _ in 0..40 {
        if fc < fd {
            (b, d, fd) = (d, c, fc);
            c = b - g * (b - a);
            fc = cost(c);
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + g * (b - a);
            fd = cost(d);
        }
    }
    0.5 * (a + b)
}

/// Heading error at the end of the drive, the model integrated from the first INS heading, rad.
fn final_heading_error(
    s: &Series,
    vehicle: &VehicleSeries,
    wheelbase: f64,
    m: (f64, f64, f64),
) -> f64 {
    let (Some(first), Some(last)) = (s.ins.first(), s.ins.last()) else {
        return f64::NAN;
    };
    let mut heading = first.ypr[0];
    for w in s.ins.windows(2) {
        heading += model_rate(vehicle, 0.5 * (w[0].t + w[1].t), wheelbase, m) * (w[1].t - w[0].t);
    }
    trolley_geo::wrap(heading - last.ypr[0])
}

/// The vehicle series the fit uses: the INS's forward speed at each report when the capture
/// has the INS (zero where the wheels say standstill: the standstill test stays the wheels'),
/// and the wheel-speed scale |PacMOD| / |INS| over the reports above 1 m/s (by magnitude: a
/// PacMOD that reports its speed unsigned reports +2 m/s while the cart reverses).
pub fn with_reference_speed(s: &Series) -> (Vec<(f64, f64, f64)>, Option<f64>) {
    if s.ins.len() < 100 {
        return (s.vehicle.clone(), None);
    }
    let (mut num, mut den) = (0.0, 0.0);
    let series = s
        .vehicle
        .iter()
        .filter_map(|&(t, v, sw)| {
            let r = if v.abs() < 0.01 {
                0.0
            } else {
                s.ins_at(t)?.forward_speed()
            };
            if r.abs() > 1.0 {
                num += v.abs() * r.abs();
                den += r * r;
            }
            Some((t, r, sw))
        })
        .collect();
    (series, (den > 0.0).then(|| num / den))
}

/// Model yaw rate (rad/s) at `t` for a ratio, offset and latency.
fn model_rate(vehicle: &VehicleSeries, t: f64, wheelbase: f64, m: (f64, f64, f64)) -> f64 {
    let (ratio, offset, lag) = m;
    interp(vehicle, t + lag).map_or(0.0, |(v, sw)| v / wheelbase * ((sw - offset) / ratio).tan())
}

/// RMS heading error of the model integrated from the INS heading over 10 s windows, rad.
fn heading_rms(s: &Series, vehicle: &VehicleSeries, wheelbase: f64, m: (f64, f64, f64)) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    let mut anchor: Option<(f64, f64)> = None; // (window start, model heading)
    let mut last_t = None;
    for r in &s.ins {
        let (start, mut heading) = *anchor.get_or_insert((r.t, r.ypr[0]));
        if r.t - start >= 10.0 {
            anchor = Some((r.t, r.ypr[0]));
            last_t = Some(r.t);
            continue;
        }
        if let Some(t0) = last_t {
            let dt: f64 = r.t - t0;
            heading += model_rate(vehicle, 0.5 * (t0 + r.t), wheelbase, m) * dt;
            anchor = Some((start, heading));
            let e = trolley_geo::wrap(heading - r.ypr[0]);
            sum += e * e;
            n += 1;
        }
        last_t = Some(r.t);
    }
    (sum / n.max(1) as f64).sqrt()
}

/// The whole steering calibration of a drive: the fit (the INS forward speed as the reference
/// speed when the capture has the INS), the wheel-speed scale, the heading checks with
/// `prior_ratio` (no offset, no latency) and with the fit, and the quadratic map.
pub fn calibrate(s: &Series, wheelbase: f64, prior_ratio: f64) -> Result<SteeringReport, Refusal> {
    let gyro = gyro_z(s);
    let (vehicle, scale) = with_reference_speed(s);
    let f = fit(&gyro, &vehicle, wheelbase)?;
    let prior = (prior_ratio, 0.0, 0.0);
    let fitted = (f.steering_ratio, f.steering_offset_rad, f.latency_s);
    let has_ins = s.ins.len() >= 100;
    Ok(SteeringReport {
        heading_rms_rad: has_ins.then(|| {
            [
                heading_rms(s, &vehicle, wheelbase, prior),
                heading_rms(s, &vehicle, wheelbase, fitted),
            ]
        }),
        steering_ratio_heading: has_ins.then(|| heading_ratio(s, &vehicle, wheelbase, fitted)),
        final_heading_error_rad: has_ins.then(|| {
            [
                final_heading_error(s, &vehicle, wheelbase, prior),
                final_heading_error(s, &vehicle, wheelbase, fitted),
            ]
        }),
        wheel_speed_scale: scale,
        steering_map_quadratic: fit_map(&gyro, &vehicle, wheelbase, &f),
        fit: f,
    })
}

/// The gyro z series of a drive: (time s, rad/s).
pub fn gyro_z(s: &Series) -> Vec<(f64, f64)> {
    s.imu.iter().map(|r| (r.t, r.gyro[2])).collect()
}

/// The plot of a steering calibration: the gyro yaw rate (bias removed) and the bicycle model's
/// with `prior_ratio` and with the fit, every fifth IMU sample: [reference, before, after].
pub fn yaw_rate_curves(
    s: &Series,
    wheelbase: f64,
    prior_ratio: f64,
    f: &SteeringFit,
) -> [Curve; 3] {
    let gyro = gyro_z(s);
    let (vehicle, _) = with_reference_speed(s);
    let rate = |m: (f64, f64, f64)| -> Curve {
        gyro.iter()
            .step_by(5)
            .map(|&(t, _)| (t, model_rate(&vehicle, t, wheelbase, m)))
            .collect()
    };
    let reference = gyro
        .iter()
        .step_by(5)
        .map(|&(t, w)| (t, w - f.gyro_bias_rad_s))
        .collect();
    [
        reference,
        rate((prior_ratio, 0.0, 0.0)),
        rate((f.steering_ratio, f.steering_offset_rad, f.latency_s)),
    ]
}

/// The steering map of a fit, for the PacMOD vehicle view.
pub fn steering_map(f: &SteeringFit) -> SteeringMap {
    SteeringMap::Ratio {
        ratio: f.steering_ratio,
        offset_rad: f.steering_offset_rad,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type Series = (Vec<(f64, f64)>, Vec<(f64, f64, f64)>);

    fn drive(ratio: f64, offset: f64, lag: f64, amplitude: f64, seconds: f64) -> Series {
        let l = 3.404;
        let sw_true = |t: f64| amplitude * (t / 4.0).sin();
        let v = |t: f64| if t < 2.0 { 0.0 } else { 4.0 + (t / 7.0).sin() };
        let gyro: Vec<(f64, f64)> = (0..(seconds * 100.0) as usize)
            .map(|k| {
                let t = k as f64 * 0.01;
                (t, v(t) / l * (sw_true(t) / ratio).tan() + 0.002)
            })
            .collect();
        let vehicle = (0..(seconds * 30.0) as usize)
            .map(|k| {
                let t = k as f64 / 30.0;
                (t, v(t - lag), sw_true(t - lag) + offset)
            })
            .collect();
        (gyro, vehicle)
    }

    #[test]
    fn recovers_ratio_offset_and_latency() {
        let (g, v) = drive(21.2, 0.01, 0.06, 4.0, 120.0);
        let f = fit(&g, &v, 3.404).unwrap();
        assert!((f.steering_ratio - 21.2).abs() < 0.2, "{f:?}");
        assert!((f.steering_offset_rad - 0.01).abs() < 0.005, "{f:?}");
        assert!((f.latency_s - 0.06).abs() <= 0.011, "{f:?}");
        assert!((f.gyro_bias_rad_s - 0.002).abs() < 1e-6);
    }

    #[test]
    fn refuses_on_information_not_on_duration() {
        // 18 s with turns: the data tells the ratio.
        let (g, v) = drive(21.2, 0.01, 0.06, 4.0, 18.0);
        let f = fit(&g, &v, 3.404).unwrap();
        assert!((f.steering_ratio - 21.2).abs() < 0.3, "{f:?}");
        // The same 18 s with a yaw-rate error that does not average out: σ too large.
        let (mut g, v) = drive(21.2, 0.01, 0.06, 4.0, 18.0);
        for (k, x) in g.iter_mut().enumerate() {
            x.1 += 0.05 * (k as f64 * 0.0123).sin() + 0.03 * (k as f64 * 0.071).cos();
        }
        let e = fit(&g, &v, 3.404).unwrap_err().0;
        assert!(e.contains("cannot tell the ratio"), "{e}");
    }

    #[test]
    fn correlated_residuals_inflate_the_variance() {
        let white: Vec<f64> = (0..1000)
            .map(|k| if k % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        assert_eq!(correlation_inflation(&white), 1.0);
        let slow: Vec<f64> = (0..1000).map(|k| (k as f64 * 0.01).sin()).collect();
        assert!(correlation_inflation(&slow) > 100.0);
    }

    #[test]
    fn refuses_straight_driving_and_still_data() {
        let (g, v) = drive(21.2, 0.01, 0.06, 0.05, 120.0);
        assert!(fit(&g, &v, 3.404).unwrap_err().0.contains("few degrees"));
        let (g, mut v) = drive(21.2, 0.01, 0.06, 4.0, 60.0);
        v.iter_mut().for_each(|x| x.1 = 0.0);
        assert!(fit(&g, &v, 3.404).unwrap_err().0.contains("standing still"));
    }
}
