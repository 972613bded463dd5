//! `trolley calibrate steering --vn300 CAPTURE --can CANDUMP`: the steering ratio, the
//! steering-wheel offset and the steering-report latency from recorded drives, by least
//! squares of the bicycle-model yaw rate against the gyro (estimator.md §2.2):
//! ω·L/v = (δ_sw − δ₀)/SR, the report shifted by the latency; the gyro bias is taken from the
//! standstill segments first. Refuses when the data cannot support the estimate.

use crate::replay::load_inputs;
use trolley_fusion::Input;
use trolley_pacmod_proto::vehicle::VehicleConfig;

/// Gyro z samples: (time s, rad/s, body FLU).
pub type GyroSeries = [(f64, f64)];
/// Vehicle reports: (time s, speed m/s, steering-wheel angle rad).
pub type VehicleSeries = [(f64, f64, f64)];

/// Arguments of `trolley calibrate steering`.
#[derive(clap::Args, Debug, Clone)]
pub struct SteeringArgs {
    /// VN-300 capture (IMU).
    #[arg(long, value_name = "CAPTURE")]
    pub vn300: std::path::PathBuf,
    /// PacMOD candump log (speed, steering-wheel angle).
    #[arg(long, value_name = "CANDUMP")]
    pub can: std::path::PathBuf,
    /// Wheelbase, m.
    #[arg(long, default_value_t = 3.404)]
    pub wheelbase: f64,
    /// One JSON object on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
}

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
    /// RMS of the yaw-rate residual, rad/s.
    pub residual_rad_s: f64,
    /// Samples used.
    pub samples: usize,
    /// Gyro z bias removed (from the standstill segments), rad/s.
    pub gyro_bias_rad_s: f64,
}

/// Fits from (t, gyro z) and (t, speed, steering-wheel angle) series; `Err(reason)` when the
/// data cannot support it.
pub fn fit(
    gyro: &[(f64, f64)],
    vehicle: &[(f64, f64, f64)],
    wheelbase: f64,
) -> Result<SteeringFit, String> {
    if gyro.len() < 100 || vehicle.len() < 100 {
        return Err("too little data (need IMU and PacMOD reports)".into());
    }
    let span = vehicle.last().unwrap().0 - vehicle[0].0;
    if span < 20.0 {
        return Err(format!(
            "too short: {span:.0} s of data, need ≥ 20 s of driving"
        ));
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
    if moving < 300 {
        return Err("standing still: fewer than 300 reports above 1 m/s".into());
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
        ));
    }
    let mut best: Option<(f64, SteeringFit)> = None;
    for k in 0..=40 {
        let lag = k as f64 * 0.005;
        // The report lags the yaw response: the wheel angle behind ω(t) is reported at t + lag.
        let mut rows = Vec::with_capacity(gyro.len());
        for &(t, w) in gyro {
            let Some((v, sw)) = interp(vehicle, t + lag) else {
                continue;
            };
            if v.abs() < 1.0 {
                continue;
            }
            rows.push((sw, (w - bias) * wheelbase / v, v));
        }
        if rows.len() < 200 {
            continue;
        }
        // y = a·sw + b (small angles: tan δ ≈ δ; δ ≤ 0.6 rad on a cart).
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
        let s2 = resid.iter().map(|e| e * e).sum::<f64>() / (n - 2.0);
        let var_a = s2 / sxx;
        let var_b = s2 * (1.0 / n + mx * mx / sxx);
        let cov_ab = -mx * s2 / sxx;
        let ratio = 1.0 / a;
        let offset = -b / a;
        // Yaw-rate residual (rad/s): y residual × v / L.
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
            residual_rad_s: resid_w,
            samples: rows.len(),
            gyro_bias_rad_s: bias,
        };
        if best.as_ref().is_none_or(|(r, _)| resid_w < *r) {
            best = Some((resid_w, fit));
        }
    }
    best.map(|(_, f)| f)
        .ok_or_else(|| "no usable moving samples".into())
}

fn speed_at(vehicle: &VehicleSeries, t: f64) -> Option<f64> {
    interp(vehicle, t).map(|(v, _)| v)
}

fn interp(vehicle: &VehicleSeries, t: f64) -> Option<(f64, f64)> {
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

/// Runs the command; exit code 3 when the data cannot support the estimate.
pub fn run_steering(args: &SteeringArgs) -> Result<i32, String> {
    let inputs = load_inputs(Some(&args.vn300), Some(&args.can), VehicleConfig::default())?;
    let mut gyro = Vec::new();
    let mut vehicle = Vec::new();
    for i in &inputs {
        match i {
            Input::Imu(m) => gyro.push((m.header.host_mono_ns as f64 * 1e-9, m.gyro[2])),
            Input::Vehicle(m) => vehicle.push((
                m.header.host_mono_ns as f64 * 1e-9,
                m.speed_mps,
                m.steering_wheel_manual_rad,
            )),
            _ => {}
        }
    }
    match fit(&gyro, &vehicle, args.wheelbase) {
        Ok(f) => {
            if args.json {
                println!("{}", serde_json::to_string(&f).unwrap());
            } else {
                println!(
                    " steering ratio      {:.3} ± {:.3}",
                    f.steering_ratio, f.steering_ratio_std
                );
                println!(
                    " steering offset     {:.4} ± {:.4} rad ({:.2}°)",
                    f.steering_offset_rad,
                    f.steering_offset_std_rad,
                    f.steering_offset_rad.to_degrees()
                );
                println!(" report latency      {:.3} s", f.latency_s);
                println!(
                    " yaw-rate residual   {:.4} rad/s over {} samples (gyro bias {:.5} rad/s removed)",
                    f.residual_rad_s, f.samples, f.gyro_bias_rad_s
                );
                println!("\n# for deploy/config/trolley-pacmod.toml and trolley-estimator.toml");
                println!(
                    "[vehicle]\nsteering_map = \"ratio\"\nsteering_ratio = {:.3}\nsteering_offset_rad = {:.4}\n",
                    f.steering_ratio, f.steering_offset_rad
                );
                println!("[estimator]\nsteering_latency_s = {:.3}", f.latency_s);
            }
            Ok(0)
        }
        Err(reason) => {
            if args.json {
                println!("{}", serde_json::json!({ "refused": reason }));
            } else {
                eprintln!("trolley calibrate steering: refused: {reason}");
            }
            Ok(3)
        }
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
    fn refuses_straight_driving_and_short_or_still_data() {
        let (g, v) = drive(21.2, 0.01, 0.06, 0.05, 120.0);
        assert!(fit(&g, &v, 3.404).unwrap_err().contains("few degrees"));
        let (g, v) = drive(21.2, 0.01, 0.06, 4.0, 10.0);
        assert!(fit(&g, &v, 3.404).unwrap_err().contains("too short"));
        let (g, mut v) = drive(21.2, 0.01, 0.06, 4.0, 60.0);
        v.iter_mut().for_each(|x| x.1 = 0.0);
        assert!(fit(&g, &v, 3.404).unwrap_err().contains("standing still"));
    }
}
