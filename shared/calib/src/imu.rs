//! The IMU's errors from a recorded drive (`trolley calibrate imu`): gyro bias from the standstill
//! segments, and the accelerometer's scale/misalignment matrix and bias by linear least
//! squares on the velocity error (`docs/calibration.md#imu-bias-and-misalignment`).
//!
//! Model (body FLU): f_true = A·(f_meas − b). Over each window of the drive (1 s by default)
//! the IMU's specific force, rotated to ENU with the INS attitude and with gravity added,
//! integrates to the INS's change of velocity:
//! Δv_INS = Σ R_i·(A·f_i + c)·Δt + g_w·T, with c = −A·b. That is linear in (A, c); three
//! equations per window; the time offset between IMU and INS is scanned (±100 ms) and the
//! smallest residual wins.
//!
//! Observability: for a ground vehicle f_z stays within 1 % of g, so A's third column and the
//! bias are not separable (the baseline design's table, fitted with both free, shows exactly
//! that confusion). The third column is fixed to (0, 0, 1) and the bias absorbs its effect:
//! the correction is exact on the ground the cart drives on. The gyro bias is the mean rate at
//! standstill minus the Earth's rotation (Ω = 7.29e-5 rad/s, rotated into the body with the INS
//! attitude and latitude); its σ is the standard error of that mean.

use crate::{Curve, InsRow, Refusal, Series};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
// Standard gravity: a local value differs by < 0.03 m/s²; the z bias absorbs it.
use trolley_geo::{EARTH_RATE, GRAVITY};

/// The result of an IMU calibration: f_true = A·(f_meas − accel_bias),
/// ω_true = ω_meas − gyro_bias (body FLU).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ImuFit {
    /// Accelerometer bias b, m/s² (includes the effect of A's unobservable third column).
    pub accel_bias: [f64; 3],
    /// 1σ of the accelerometer bias, m/s².
    pub accel_bias_std: [f64; 3],
    /// Gyro bias (Earth's rotation removed), rad/s.
    pub gyro_bias: [f64; 3],
    /// 1σ of the gyro bias, rad/s.
    pub gyro_bias_std: [f64; 3],
    /// Scale/misalignment correction A (rows: corrected x, y, z); third column fixed.
    pub misalignment: [[f64; 3]; 3],
    /// 1σ of A (0 where fixed).
    pub misalignment_std: [[f64; 3]; 3],
    /// Time offset: IMU time + offset = INS time, s.
    pub time_offset_s: f64,
    /// RMS velocity-change error per window and axis after calibration, m/s.
    pub residual_mps: f64,
    /// The same without calibration (A = I, b = 0, no offset), m/s.
    pub residual_before_mps: f64,
    /// Windows used.
    pub windows: usize,
    /// Standstill used for the gyro bias, s.
    pub stationary_s: f64,
}

/// Body FLU → ENU for yaw/pitch/roll (ZYX; pitch positive nose down about +y).
fn rotation(ypr: [f64; 3]) -> Matrix3<f64> {
    nalgebra::Rotation3::from_euler_angles(ypr[2], ypr[1], ypr[0]).into_inner()
}

/// The Earth's rotation in the body frame for an INS solution, rad/s.
fn earth_rate_body(r: &InsRow) -> Vector3<f64> {
    let lat = r.lat_deg.to_radians();
    let enu = Vector3::new(0.0, EARTH_RATE * lat.cos(), EARTH_RATE * lat.sin());
    rotation(r.ypr).transpose() * enu
}

type Normal = (SMatrix<f64, 9, 9>, SVector<f64, 9>);

/// One window's three equations y = H·θ, θ = [A00 A01 A10 A11 A20 A21 c0 c1 c2].
#[derive(Debug, Clone, Copy)]
struct Window {
    t: f64,
    h: SMatrix<f64, 3, 9>,
    y: Vector3<f64>,
}

fn theta_identity() -> SVector<f64, 9> {
    pack(&Matrix3::identity(), &Vector3::zeros())
}

/// θ from A (its fixed third column left out) and c; the inverse of [`unpack`].
fn pack(a: &Matrix3<f64>, c: &Vector3<f64>) -> SVector<f64, 9> {
    SVector::<f64, 9>::from_column_slice(&[
        a[(0, 0)],
        a[(0, 1)],
        a[(1, 0)],
        a[(1, 1)],
        a[(2, 0)],
        a[(2, 1)],
        c[0],
        c[1],
        c[2],
    ])
}

/// A and c from θ.
fn unpack(th: &SVector<f64, 9>) -> (Matrix3<f64>, Vector3<f64>) {
    (
        Matrix3::new(th[0], th[1], 0.0, th[2], th[3], 0.0, th[4], th[5], 1.0),
        Vector3::new(th[6], th[7], th[8]),
    )
}

/// The velocity-error windows for a time offset `tau` (IMU time + tau = INS time).
fn windows(s: &Series, period: f64, window_s: f64, tau: f64) -> Vec<Window> {
    let mut out = Vec::new();
    let imu = &s.imu;
    let mut i = 0;
    while i < imu.len() {
        let start = imu[i].t;
        let j = i + imu[i..].partition_point(|r| r.t < start + window_s);
        if j >= imu.len() {
            break;
        }
        let span = (imu[j - 1].t - start) + period;
        // Skip windows with a gap in the IMU stream.
        if ((j - i) as f64 * period - span).abs() > 0.5 * period {
            i = j;
            continue;
        }
        let (a, b) = (
            start - 0.5 * period + tau,
            start - 0.5 * period + span + tau,
        );
        let (Some(va), Some(vb)) = (s.ins_at(a), s.ins_at(b)) else {
            i = j;
            continue;
        };
        let mut h = SMatrix::<f64, 3, 9>::zeros();
        let mut known = Vector3::new(0.0, 0.0, -GRAVITY * span);
        let mut ok = true;
        for r in &imu[i..j] {
            let Some(ins) = s.ins_at(r.t + tau) else {
                ok = false;
                break;
            };
            let rot = rotation(ins.ypr);
            let f = r.accel;
            for k in 0..3 {
                for jj in 0..3 {
                    let w = rot[(k, jj)] * period;
                    // A[jj][0], A[jj][1] unknown; A[jj][2] = δ(jj, 2) known.
                    h[(k, 2 * jj)] += w * f[0];
                    h[(k, 2 * jj + 1)] += w * f[1];
                    h[(k, 6 + jj)] += w;
                    if jj == 2 {
                        known[k] += w * f[2];
                    }
                }
            }
        }
        if ok {
            let dv = Vector3::from(vb.v) - Vector3::from(va.v);
            out.push(Window {
                t: start,
                h,
                y: dv - known,
            });
        }
        i = j;
    }
    out
}

/// The least-squares solution for one time offset.
struct Solution {
    /// Residual sum of squares per window, m²/s².
    per_window: f64,
    tau: f64,
    ws: Vec<Window>,
    th: SVector<f64, 9>,
    /// (HᵀH)⁻¹.
    n_inv: SMatrix<f64, 9, 9>,
}

fn normal(ws: &[Window]) -> Normal {
    let mut n = SMatrix::<f64, 9, 9>::zeros();
    let mut b = SVector::<f64, 9>::zeros();
    for w in ws {
        n += w.h.transpose() * w.h;
        b += w.h.transpose() * w.y;
    }
    (n, b)
}

fn rss(ws: &[Window], th: &SVector<f64, 9>) -> f64 {
    ws.iter().map(|w| (w.y - w.h * th).norm_squared()).sum()
}

/// The median IMU sample period, s.
fn imu_period(s: &Series) -> f64 {
    let mut d: Vec<f64> = s.imu.windows(2).map(|w| w[1].t - w[0].t).collect();
    d.sort_by(f64::total_cmp);
    d.get(d.len() / 2).copied().unwrap_or(0.01)
}

/// Gyro bias (Earth's rotation removed) and its σ from the standstill samples; seconds used.
fn gyro_bias(s: &Series, period: f64) -> Result<([f64; 3], [f64; 3], f64), Refusal> {
    let still: Vec<Vector3<f64>> = s
        .imu
        .iter()
        .filter(|r| s.still_at(r.t))
        .filter_map(|r| Some(Vector3::from(r.gyro) - earth_rate_body(&s.ins_at(r.t)?)))
        .collect();
    if (still.len() as f64) * period < 1.0 {
        return Err("no standstill of ≥ 1 s: the gyro bias needs the cart standing still".into());
    }
    let n = still.len() as f64;
    let mean = still.iter().sum::<Vector3<f64>>() / n;
    let var = still
        .iter()
        .map(|w| (w - mean).component_mul(&(w - mean)))
        .sum::<Vector3<f64>>()
        / (n - 1.0);
    Ok((
        mean.into(),
        std::array::from_fn(|k| (var[k] / n).sqrt()),
        n * period,
    ))
}

/// The largest 1σ of a fitted matrix entry (1 % of scale, 0.57° of misalignment).
pub const MAX_MATRIX_STD: f64 = 0.01;
/// The largest 1σ of the fitted accelerometer bias, m/s².
pub const MAX_BIAS_STD: f64 = 0.05;

/// Fits the IMU errors; `Err(reason)` when the data cannot support it (too little
/// excitation, or estimates whose σ exceeds [`MAX_MATRIX_STD`] / [`MAX_BIAS_STD`]).
pub fn fit(s: &Series, window_s: f64) -> Result<ImuFit, Refusal> {
    if s.ins.len() < 100 {
        return Err("needs the INS solution (attitude and velocity) in the capture".into());
    }
    if s.imu.len() < 1000 {
        return Err("too little IMU data (fewer than 1000 samples)".into());
    }
    let period = imu_period(s);
    let (gb, gb_std, stationary_s) = gyro_bias(s, period)?;
    // Excitation: forward and lateral specific force while moving.
    let moving: Vec<[f64; 3]> = s
        .imu
        .iter()
        .filter(|r| s.ins_at(r.t).is_some_and(|i| i.v[0].hypot(i.v[1]) > 1.0))
        .map(|r| r.accel)
        .collect();
    let std_of = |k: usize| {
        let n = moving.len().max(2) as f64;
        let m = moving.iter().map(|a| a[k]).sum::<f64>() / n;
        (moving.iter().map(|a| (a[k] - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    };
    let (sx, sy) = (std_of(0), std_of(1));
    if sx < 0.2 || sy < 0.2 {
        return Err(format!(
            "not enough acceleration and turning (σ of forward / lateral specific force {sx:.2} / {sy:.2} m/s², need ≥ 0.2): the misalignment is not observable"
        )
        .into());
    }
    let before = windows(s, period, window_s, 0.0);
    let mut best: Option<Solution> = None;
    for k in -20..=20 {
        let tau = k as f64 * 0.005;
        let ws = windows(s, period, window_s, tau);
        if ws.len() < 30 {
            continue;
        }
        let (n, b) = normal(&ws);
        let Some(chol) = n.cholesky() else { continue };
        let th = chol.solve(&b);
        let per_window = rss(&ws, &th) / ws.len() as f64;
        if best.as_ref().is_none_or(|b| per_window < b.per_window) {
            best = Some(Solution {
                per_window,
                tau,
                n_inv: chol.inverse(),
                ws,
                th,
            });
        }
    }
    let Some(Solution {
        tau, ws, th, n_inv, ..
    }) = best
    else {
        return Err("fewer than 30 usable windows (gaps in the INS or IMU stream)".into());
    };
    let m = 3 * ws.len();
    let s2 = rss(&ws, &th) / (m - 9) as f64;
    let cov = n_inv * s2;
    let (a, _) = unpack(&th);
    let bias_of = |th: &SVector<f64, 9>| {
        let (a, c) = unpack(th);
        a.try_inverse().map(|ai| -(ai * c))
    };
    let b = bias_of(&th).ok_or("the fitted matrix is singular")?;
    // σ of b = −A⁻¹c by numerical propagation of the θ covariance.
    let mut jac = SMatrix::<f64, 3, 9>::zeros();
    for p in 0..9 {
        let mut d = SVector::<f64, 9>::zeros();
        d[p] = 1e-6;
        let (hi, lo) = (bias_of(&(th + d)), bias_of(&(th - d)));
        if let (Some(hi), Some(lo)) = (hi, lo) {
            jac.set_column(p, &((hi - lo) / 2e-6));
        }
    }
    let cov_b = jac * cov * jac.transpose();
    let sd = |p: usize| cov[(p, p)].max(0.0).sqrt();
    let per_axis = |r: f64, n: usize| (r / (3 * n).max(1) as f64).sqrt();
    let worst_matrix = (0..6).map(sd).fold(0.0, f64::max);
    let worst_bias = (0..3)
        .map(|k| cov_b[(k, k)].max(0.0).sqrt())
        .fold(0.0, f64::max);
    if worst_matrix.is_nan()
        || worst_bias.is_nan()
        || worst_matrix > MAX_MATRIX_STD
        || worst_bias > MAX_BIAS_STD
    {
        return Err(format!(
            "the drive cannot tell the IMU errors: σ up to {worst_matrix:.4} in the matrix (need ≤ {MAX_MATRIX_STD}), {worst_bias:.3} m/s² in the bias (need ≤ {MAX_BIAS_STD}) — drive longer, with more acceleration and turns"
        )
        .into());
    }
    Ok(ImuFit {
        accel_bias: b.into(),
        accel_bias_std: std::array::from_fn(|k| cov_b[(k, k)].max(0.0).sqrt()),
        gyro_bias: gb,
        gyro_bias_std: gb_std,
        misalignment: std::array::from_fn(|r| std::array::from_fn(|k| a[(r, k)])),
        misalignment_std: [
            [sd(0), sd(1), 0.0],
            [sd(2), sd(3), 0.0],
            [sd(4), sd(5), 0.0],
        ],
        time_offset_s: tau,
        residual_mps: per_axis(rss(&ws, &th), ws.len()),
        residual_before_mps: per_axis(rss(&before, &theta_identity()), before.len()),
        windows: ws.len(),
        stationary_s,
    })
}

impl ImuFit {
    /// The corrected specific force, m/s² (body FLU).
    pub fn correct_accel(&self, f: [f64; 3]) -> [f64; 3] {
        let a = Matrix3::from_fn(|r, k| self.misalignment[r][k]);
        (a * (Vector3::from(f) - Vector3::from(self.accel_bias))).into()
    }

    /// The snippet for the `[estimator.imu]` table of the vehicle config.
    pub fn toml(&self) -> String {
        let v =
            |x: &[f64; 3], p: usize| format!("[{:.p$}, {:.p$}, {:.p$}]", x[0], x[1], x[2], p = p);
        let m = &self.misalignment;
        format!(
            "[estimator.imu]\ngyro_bias_rad_s = {}\naccel_bias_mps2 = {}\naccel_matrix = [{}, {}, {}]\n",
            v(&self.gyro_bias, 7),
            v(&self.accel_bias, 4),
            v(&m[0], 5),
            v(&m[1], 5),
            v(&m[2], 5)
        )
    }
}

/// Forward speed integrated from the IMU over 10 s runs re-anchored to the INS, for a
/// correction (A, b) and time offset.
fn integrated_speed(s: &Series, period: f64, f: &ImuFit) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut v: Option<(f64, Vector3<f64>)> = None;
    for (n, r) in s.imu.iter().enumerate() {
        let Some(ins) = s.ins_at(r.t + f.time_offset_s) else {
            continue;
        };
        let (start, vel) = v.get_or_insert((r.t, Vector3::from(ins.v)));
        if r.t - *start >= 10.0 {
            v = Some((r.t, Vector3::from(ins.v)));
            continue;
        }
        let rot = rotation(ins.ypr);
        let a = rot * Vector3::from(f.correct_accel(r.accel)) + Vector3::new(0.0, 0.0, -GRAVITY);
        *vel += a * period;
        if n % 5 == 0 {
            let (sn, cs) = ins.ypr[0].sin_cos();
            out.push((r.t, vel[0] * cs + vel[1] * sn));
        }
    }
    out
}

/// The plots of an IMU calibration: the velocity-change error per window before and after
/// ([before, after]), and the forward speed integrated from the IMU over 10 s runs against the
/// INS ([reference, before, after]).
pub fn plot_curves(s: &Series, f: &ImuFit, window_s: f64) -> ([Curve; 2], [Curve; 3]) {
    let period = imu_period(s);
    let identity = ImuFit {
        accel_bias: [0.0; 3],
        misalignment: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        time_offset_s: 0.0,
        ..f.clone()
    };
    let err = |ws: &[Window], th: &SVector<f64, 9>| -> Curve {
        ws.iter().map(|w| (w.t, (w.y - w.h * th).norm())).collect()
    };
    let a = Matrix3::from_fn(|r, k| f.misalignment[r][k]);
    let th = pack(&a, &-(a * Vector3::from(f.accel_bias)));
    let reference = s.ins.iter().map(|r| (r.t, r.forward_speed())).collect();
    (
        [
            err(&windows(s, period, window_s, 0.0), &theta_identity()),
            err(&windows(s, period, window_s, f.time_offset_s), &th),
        ],
        [
            reference,
            integrated_speed(s, period, &identity),
            integrated_speed(s, period, f),
        ],
    )
}
