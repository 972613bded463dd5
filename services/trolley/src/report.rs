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

/// Longest line read, bytes (a longer one is skipped: no CSV of ours has one).
const MAX_LINE: usize = 64 * 1024;

/// Reads the CSV at `path` line by line, never whole: `row` gets the header and each row's
/// fields (so a poses file costs its parsed values, not its text). A line longer than
/// [`MAX_LINE`] is skipped.
fn each_row(path: &Path, mut row: impl FnMut(&[String], &[&str])) -> anyhow::Result<()> {
    use std::io::{BufRead, Read};
    let what = || path.display().to_string();
    let mut r = std::io::BufReader::new(std::fs::File::open(path).with_context(what)?);
    let mut head: Option<Vec<String>> = None;
    let mut buf = Vec::new();
    loop {
        buf.clear();
        let n = r
            .by_ref()
            .take(MAX_LINE as u64 + 1)
            .read_until(b'\n', &mut buf)
            .with_context(what)?;
        if n == 0 {
            break;
        }
        if buf.len() > MAX_LINE && buf.last() != Some(&b'\n') {
            // Skip the rest of the long line.
            loop {
                let (skip, done) = {
                    let avail = r.fill_buf().with_context(what)?;
                    match avail.iter().position(|&b| b == b'\n') {
                        Some(i) => (i + 1, true),
                        None => (avail.len(), avail.is_empty()),
                    }
                };
                r.consume(skip);
                if done {
                    break;
                }
            }
            continue;
        }
        let line = String::from_utf8_lossy(&buf);
        let line = line.trim_end_matches(['\n', '\r']);
        match &head {
            None => head = Some(line.split(',').map(str::to_string).collect()),
            Some(h) => row(h, &line.split(',').collect::<Vec<_>>()),
        }
    }
    if head.is_none() {
        anyhow::bail!("{}: empty", path.display());
    }
    Ok(())
}

/// The columns `names` of a header (`usize::MAX` for one it lacks).
fn cols<const K: usize>(head: &[String], names: [&str; K]) -> [usize; K] {
    names.map(|n| col(head, n))
}

fn col(head: &[String], name: &str) -> usize {
    head.iter().position(|h| h == name).unwrap_or(usize::MAX)
}

fn num(row: &[&str], i: usize) -> f64 {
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
    let mut rows = Vec::new();
    each_row(path, |h, r| {
        let [t, e, n, sp] = cols(h, ["t", "east", "north", "speed"]);
        rows.push(TruthRow {
            t: num(r, t),
            e: num(r, e),
            n: num(r, n),
            speed: num(r, sp),
        });
    })?;
    Ok(rows)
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
    let mut track = Track::new();
    each_row(path, |h, r| {
        let [t, e, n, m] = cols(h, ["t", "east", "north", "mode"]);
        if r.get(m).is_some_and(|m| *m != "initializing") {
            let p = (num(r, t), num(r, e), num(r, n));
            if p.0.is_finite() {
                track.push(p);
            }
        }
    })?;
    Ok(track)
}

/// The sensors' tracks of a `sensors.csv`: per source (`gnss`, `ins`), (t, east, north, error).
fn sensor_tracks(path: &Path) -> anyhow::Result<[Vec<[f64; 4]>; 2]> {
    let mut out = [Vec::new(), Vec::new()];
    each_row(path, |h, r| {
        let [t, src, e, n, err] = cols(h, ["t", "source", "east", "north", "error"]);
        let k = match r.get(src) {
            Some(&"gnss") => 0,
            Some(&"ins") => 1,
            _ => return,
        };
        out[k].push([num(r, t), num(r, e), num(r, n), num(r, err)]);
    })?;
    Ok(out)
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

    let [gnss_rows, ins_rows] = sensor_tracks(&out.join("sensors.csv"))?;
    let sensor = |rows: &[[f64; 4]]| -> (Vec<(f64, f64)>, Track) {
        let sel = rows.iter().filter(|r| r[0] >= t_start);
        (
            sel.clone().map(|r| (r[0], r[3])).collect(),
            sel.map(|r| (r[0], r[1], r[2])).collect(),
        )
    };
    let (gnss_err_t, gnss_track) = sensor(&gnss_rows);
    let (ins_err_t, ins_track) = sensor(&ins_rows);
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
    let inputs: Vec<&Path> = [Some(poses_csv), truth_csv, sensors_csv]
        .into_iter()
        .flatten()
        .collect();
    let (guard, file) = crate::outputs::OutFile::create("--out", out, &inputs)?;
    drop(file);
    let fused = poses(poses_csv).context("--poses")?;
    if fused.is_empty() {
        anyhow::bail!("--poses {}: no poses", poses_csv.display());
    }
    let truth = match truth_csv {
        Some(p) => load_truth(p).context("--truth")?,
        None => Vec::new(),
    };
    let (mut gnss, mut ins) = (Track::new(), Track::new());
    if let Some(p) = sensors_csv {
        let [g, i] = sensor_tracks(p).context("--sensors")?;
        gnss = g.iter().map(|r| (r[0], r[1], r[2])).collect();
        ins = i.iter().map(|r| (r[0], r[1], r[2])).collect();
    }
    let t0 = fused.first().map_or(0.0, |p| p.0);
    let err: Vec<(f64, f64)> = fused
        .iter()
        .filter_map(|p| truth_at(&truth, p.0).map(|(e, n)| (p.0 - t0, (p.1 - e).hypot(p.2 - n))))
        .collect();
    let errors = [Series::line("fused", colors::FUSED, 2, err)];
    let map = map_series(&truth, &gnss, &ins, &fused);
    figures::trajectory(guard.writing_path(), &map, &errors)
        .map_err(|e| anyhow::anyhow!("--out {}: {e}", out.display()))?;
    guard.commit(None)
}
