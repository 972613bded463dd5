//! The demo's summary: errors against the truth for raw GNSS, the INS and each fused mode,
//! motion at rest, end-to-end latency; `summary.json`, a table, and the figures
//! (`trajectory.png`, and with titles, axes and legends `trajectory.svg`, `error.svg`,
//! `latency.svg`).

use crate::figures::{self, Series, colors};
use anyhow::Context;
use std::path::Path;
use trolley_msgs::Health;

/// A (t, east, north) track.
type Track = Vec<(f64, f64, f64)>;

fn read_csv(path: &Path) -> anyhow::Result<(Vec<String>, Vec<Vec<String>>)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let mut lines = text.lines();
    let head = lines
        .next()
        .ok_or_else(|| anyhow::anyhow!("{}: empty", path.display()))?
        .split(',')
        .map(str::to_string)
        .collect();
    Ok((
        head,
        lines
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect(),
    ))
}

fn col(head: &[String], name: &str) -> usize {
    head.iter().position(|h| h == name).unwrap_or(usize::MAX)
}

fn num(row: &[String], i: usize) -> f64 {
    row.get(i).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN)
}

struct TruthRow {
    t: f64,
    e: f64,
    n: f64,
    speed: f64,
}

fn truth_at(truth: &[TruthRow], t: f64) -> Option<(f64, f64)> {
    let i = truth.partition_point(|r| r.t < t);
    if i == 0 || i >= truth.len() {
        return None;
    }
    let (a, b) = (&truth[i - 1], &truth[i]);
    let f = (t - a.t) / (b.t - a.t).max(1e-9);
    Some((a.e + f * (b.e - a.e), a.n + f * (b.n - a.n)))
}

fn load_truth(path: &Path) -> anyhow::Result<Vec<TruthRow>> {
    let (h, rows) = read_csv(path)?;
    let (t, e, n, sp) = (
        col(&h, "t"),
        col(&h, "east"),
        col(&h, "north"),
        col(&h, "speed"),
    );
    Ok(rows
        .iter()
        .map(|r| TruthRow {
            t: num(r, t),
            e: num(r, e),
            n: num(r, n),
            speed: num(r, sp),
        })
        .collect())
}

/// Horizontal error (RMS, max; m) of a `poses.csv` against a `truth.csv` (same time base and
/// ENU origin), from 3 s after the truth starts; rows still initialising are left out.
pub fn horizontal_error(poses_csv: &Path, truth_csv: &Path) -> anyhow::Result<(f64, f64)> {
    let truth = load_truth(truth_csv)?;
    let t_start = truth.first().map_or(0.0, |r| r.t) + 3.0;
    let errors: Vec<f64> = poses(poses_csv)?
        .iter()
        .filter(|p| p.0 >= t_start)
        .filter_map(|p| truth_at(&truth, p.0).map(|(e, n)| (p.1 - e).hypot(p.2 - n)))
        .collect();
    Ok(stats(&errors))
}

fn poses(path: &Path) -> anyhow::Result<Track> {
    let (h, rows) = read_csv(path)?;
    let (t, e, n, m) = (
        col(&h, "t"),
        col(&h, "east"),
        col(&h, "north"),
        col(&h, "mode"),
    );
    Ok(rows
        .iter()
        .filter(|r| r.get(m).is_some_and(|m| m != "initializing"))
        .map(|r| (num(r, t), num(r, e), num(r, n)))
        .filter(|x| x.0.is_finite())
        .collect())
}

fn stats(errors: &[f64]) -> (f64, f64) {
    if errors.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    (rms, errors.iter().copied().fold(0.0, f64::max))
}

/// Stops of the truth longer than 3 s: (from, to), starting 1.5 s after the stop (dwell) and
/// not before `t_start` + 1.5 s (the initial stop overlaps start-up and initialisation).
fn rests(truth: &[TruthRow], t_start: f64) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut start = None;
    for r in truth {
        match (r.speed.abs() < 1e-6, start) {
            (true, None) => start = Some(r.t),
            (false, Some(s)) => {
                let from = (s + 1.5).max(t_start + 1.5);
                if r.t - from > 1.5 {
                    out.push((from, r.t));
                }
                start = None;
            }
            _ => {}
        }
    }
    if let (Some(s), Some(last)) = (start, truth.last()) {
        let from = (s + 1.5).max(t_start + 1.5);
        if last.t - from > 1.5 {
            out.push((from, last.t));
        }
    }
    out
}

/// Largest displacement within any rest window from its first point; NaN without rest windows.
fn motion_at_rest(track: &Track, rests: &[(f64, f64)]) -> f64 {
    if rests.is_empty() {
        return f64::NAN;
    }
    let mut worst = 0.0f64;
    for &(a, b) in rests {
        let pts: Vec<_> = track.iter().filter(|p| p.0 >= a && p.0 <= b).collect();
        if let Some(first) = pts.first() {
            for p in &pts {
                worst = worst.max((p.1 - first.1).hypot(p.2 - first.2));
            }
        }
    }
    worst
}

/// The `q` quantile of sorted samples (nearest rank); NaN when empty.
pub(crate) fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn j(x: f64) -> serde_json::Value {
    if x.is_finite() {
        serde_json::json!((x * 1e4).round() / 1e4)
    } else {
        serde_json::Value::Null
    }
}

/// Writes `summary.json` and the figures in `out`, prints the table.
pub fn report(out: &Path, seconds: f64, est_health: Option<&Health>) -> anyhow::Result<()> {
    let truth = load_truth(&out.join("truth.csv"))?;
    let t_start = truth.first().map_or(0.0, |r| r.t) + 3.0;
    let rests = rests(&truth, t_start);

    let (sh, srows) = read_csv(&out.join("sensors.csv"))?;
    let (st, ssrc, se, sn, serr) = (
        col(&sh, "t"),
        col(&sh, "source"),
        col(&sh, "east"),
        col(&sh, "north"),
        col(&sh, "error"),
    );
    let sensor = |name: &str| -> (Vec<(f64, f64)>, Track) {
        let sel: Vec<&Vec<String>> = srows
            .iter()
            .filter(|r| r.get(ssrc).is_some_and(|s| s == name) && num(r, st) >= t_start)
            .collect();
        (
            sel.iter().map(|r| (num(r, st), num(r, serr))).collect(),
            sel.iter()
                .map(|r| (num(r, st), num(r, se), num(r, sn)))
                .collect(),
        )
    };
    let (gnss_err_t, gnss_track) = sensor("gnss");
    let (ins_err_t, ins_track) = sensor("ins");
    let values = |v: &[(f64, f64)]| -> Vec<f64> { v.iter().map(|p| p.1).collect() };
    let (gnss_err, ins_err) = (values(&gnss_err_t), values(&ins_err_t));
    let fused = poses(&out.join("poses.csv"))?;
    let fused_raw = poses(&out.join("poses_raw.csv"))?;
    let fused_raw_3d = poses(&out.join("poses_raw_3d.csv"))?;
    let errors_t = |track: &Track| -> Vec<(f64, f64)> {
        track
            .iter()
            .filter(|p| p.0 >= t_start)
            .filter_map(|p| truth_at(&truth, p.0).map(|(e, n)| (p.0, (p.1 - e).hypot(p.2 - n))))
            .collect()
    };
    let (fe_t, fre_t) = (errors_t(&fused), errors_t(&fused_raw));
    let (fe, fre, f3e) = (
        values(&fe_t),
        values(&fre_t),
        values(&errors_t(&fused_raw_3d)),
    );
    let ((g_rms, g_max), (i_rms, i_max), (f_rms, f_max), (r_rms, r_max), (r3_rms, r3_max)) = (
        stats(&gnss_err),
        stats(&ins_err),
        stats(&fe),
        stats(&fre),
        stats(&f3e),
    );
    let (m_ins, m_fused, m_raw, m_raw_3d) = (
        motion_at_rest(&ins_track, &rests),
        motion_at_rest(&fused, &rests),
        motion_at_rest(&fused_raw, &rests),
        motion_at_rest(&fused_raw_3d, &rests),
    );

    let samples: Vec<(usize, f64)> = std::fs::read_to_string(out.join("latency_us.txt"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| {
            l.split_once(',')
                .and_then(|(k, v)| Some((k.parse().ok()?, v.parse().ok()?)))
        })
        .collect();
    let mut lat: Vec<f64> = samples.iter().map(|s| s.1).collect();
    lat.sort_by(f64::total_cmp);
    let per_source: serde_json::Map<String, serde_json::Value> = ["imu", "gnss", "ins", "vehicle"]
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let mut v: Vec<f64> = samples.iter().filter(|s| s.0 == k).map(|s| s.1).collect();
            v.sort_by(f64::total_cmp);
            (name.to_string(), serde_json::json!({"p50": j(percentile(&v, 0.5)), "p99": j(percentile(&v, 0.99)), "samples": v.len()}))
        })
        .collect();
    let received = std::fs::read_to_string(out.join("poses.csv"))
        .map(|s| s.lines().count().saturating_sub(1))
        .unwrap_or(0);
    let lost = est_health.and_then(|h| h.get("lost_inputs")).unwrap_or(0.0);
    let summary = serde_json::json!({
        "seconds": seconds,
        "horizontal_rms_m": {"gnss": j(g_rms), "ins": j(i_rms), "fused": j(f_rms), "fused_raw": j(r_rms), "fused_raw_3d": j(r3_rms)},
        "horizontal_max_m": {"gnss": j(g_max), "ins": j(i_max), "fused": j(f_max), "fused_raw": j(r_max), "fused_raw_3d": j(r3_max)},
        "motion_at_rest_m": {"ins": j(m_ins), "fused": j(m_fused), "fused_raw": j(m_raw), "fused_raw_3d": j(m_raw_3d)},
        "latency_us": {"p50": j(percentile(&lat, 0.5)), "p99": j(percentile(&lat, 0.99)), "max": j(lat.last().copied().unwrap_or(f64::NAN)), "samples": lat.len(), "per_input": per_source},
        "messages": {"published": est_health.and_then(|h| h.get("inputs_received")).unwrap_or(0.0) + lost, "received": est_health.and_then(|h| h.get("inputs_received")).unwrap_or(0.0), "lost_inputs": lost, "poses_received": received},
        "rest_periods": rests.len(),
    });
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(&summary).unwrap(),
    )?;
    println!("\n trolley demo — {seconds:.0} s of the simulated campus loop (from t = 3 s)\n");
    println!(
        " {:<22} {:>10} {:>10} {:>16}",
        "source", "RMS [m]", "max [m]", "motion at rest"
    );
    println!(
        " {:<22} {:>10.3} {:>10.3} {:>16}",
        "GNSS (raw fixes)", g_rms, g_max, "-"
    );
    println!(
        " {:<22} {:>10.3} {:>10.3} {:>14.3} m",
        "VN-300 INS", i_rms, i_max, m_ins
    );
    println!(
        " {:<22} {:>10.3} {:>10.3} {:>14.4} m",
        "fused (live, ins)", f_rms, f_max, m_fused
    );
    println!(
        " {:<22} {:>10.3} {:>10.3} {:>14.4} m",
        "fused (replay, raw)", r_rms, r_max, m_raw
    );
    println!(
        " {:<22} {:>10.3} {:>10.3} {:>14.4} m",
        "fused (replay, raw 3D)", r3_rms, r3_max, m_raw_3d
    );
    println!(
        "\n end-to-end latency (driver receipt → consumer holds the pose), {} samples: p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        lat.len(),
        percentile(&lat, 0.5),
        percentile(&lat, 0.99),
        lat.last().copied().unwrap_or(f64::NAN)
    );
    println!(" inputs lost between processes: {lost}; poses received: {received}");
    println!(
        " wrote {}/{{poses.csv, poses_raw.csv, poses_raw_3d.csv, truth.csv, sensors.csv, vn300.cap, pacmod.log, demo.mcap, summary.json, trajectory.png, trajectory.svg, error.svg, latency.svg}}",
        out.display()
    );
    let t0 = truth.first().map_or(0.0, |r| r.t);
    let since =
        |v: &[(f64, f64)]| -> Vec<(f64, f64)> { v.iter().map(|(t, e)| (t - t0, *e)).collect() };
    let error_series = [
        Series::dots("GNSS fixes", colors::GNSS, since(&gnss_err_t)),
        Series::line("VN-300 INS", colors::INS, 1, since(&ins_err_t)),
        Series::line("fused (raw mode, replay)", colors::OTHER, 1, since(&fre_t)),
        Series::line("fused (live)", colors::FUSED, 2, since(&fe_t)),
    ];
    let map = map_series(&truth, &gnss_track, &ins_track, &fused);
    for name in ["trajectory.png", "trajectory.svg"] {
        figures::trajectory(&out.join(name), &map, &error_series[2..])
            .map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
    }
    figures::lines_svg(
        &out.join("error.svg"),
        &figures::Labels {
            title: "Horizontal error against the truth",
            x: "time since start [s]",
            y: "horizontal error [m]",
        },
        &error_series,
        true,
        false,
    )
    .map_err(|e| anyhow::anyhow!("error.svg: {e}"))?;
    let latency_series: Vec<Series> = ["IMU", "GNSS", "INS", "vehicle"]
        .iter()
        .zip([colors::OTHER, colors::GNSS, colors::INS, colors::FUSED])
        .enumerate()
        .map(|(k, (name, color))| {
            let v: Vec<f64> = samples.iter().filter(|s| s.0 == k).map(|s| s.1).collect();
            Series::line(name, color, 2, figures::cdf(&v))
        })
        .filter(|s| !s.points.is_empty())
        .collect();
    figures::lines_svg(
        &out.join("latency.svg"),
        &figures::Labels {
            title: "End-to-end latency: driver receipt → consumer holds the pose",
            x: "latency [µs] (log)",
            y: "fraction of poses",
        },
        &latency_series,
        true,
        true,
    )
    .map_err(|e| anyhow::anyhow!("latency.svg: {e}"))?;
    Ok(())
}

/// The map's series: the truth, the GNSS fixes, the INS, the fused track.
fn map_series(truth: &[TruthRow], gnss: &Track, ins: &Track, fused: &Track) -> Vec<Series> {
    let en = |t: &Track| -> Vec<(f64, f64)> { t.iter().map(|p| (p.1, p.2)).collect() };
    let mut v = Vec::new();
    if !truth.is_empty() {
        let points = truth.iter().map(|r| (r.e, r.n)).collect();
        v.push(Series::line("truth", colors::TRUTH, 3, points));
    }
    if !gnss.is_empty() {
        v.push(Series::dots("GNSS fixes", colors::GNSS, en(gnss)));
    }
    if !ins.is_empty() {
        v.push(Series::line("VN-300 INS", colors::INS, 1, en(ins)));
    }
    v.push(Series::line("fused", colors::FUSED, 2, en(fused)));
    v
}

/// `trolley plot`: the map-like plot of the demo for any `poses.csv` (fused green), with the
/// truth and the sensors when given, and the fused error over time beneath.
pub fn plot_files(
    poses_csv: &Path,
    truth_csv: Option<&Path>,
    sensors_csv: Option<&Path>,
    out: &Path,
) -> anyhow::Result<()> {
    let fused = poses(poses_csv)?;
    if fused.is_empty() {
        anyhow::bail!("--poses {}: no poses", poses_csv.display());
    }
    let truth = match truth_csv {
        Some(p) => load_truth(p)?,
        None => Vec::new(),
    };
    let (mut gnss, mut ins) = (Track::new(), Track::new());
    if let Some(p) = sensors_csv {
        let (h, rows) = read_csv(p)?;
        let (t, src, e, n) = (
            col(&h, "t"),
            col(&h, "source"),
            col(&h, "east"),
            col(&h, "north"),
        );
        for r in &rows {
            let point = (num(r, t), num(r, e), num(r, n));
            match r.get(src).map(String::as_str) {
                Some("gnss") => gnss.push(point),
                Some("ins") => ins.push(point),
                _ => {}
            }
        }
    }
    let t0 = fused.first().map_or(0.0, |p| p.0);
    let err: Vec<(f64, f64)> = fused
        .iter()
        .filter_map(|p| truth_at(&truth, p.0).map(|(e, n)| (p.0 - t0, (p.1 - e).hypot(p.2 - n))))
        .collect();
    let errors = [Series::line("fused", colors::FUSED, 2, err)];
    figures::trajectory(out, &map_series(&truth, &gnss, &ins, &fused), &errors)
        .map_err(|e| anyhow::anyhow!("--out {}: {e}", out.display()))
}
