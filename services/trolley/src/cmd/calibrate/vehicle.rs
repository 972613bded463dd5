//! `trolley calibrate vehicle (--vn300 CAP --can LOG | --mcap FILE) [--json] [--out FILE]`:
//! the vehicle's description measured from an ordinary drive — where the VN-300 and GNSS antenna
//! A sit, the VN-300's mounting yaw, the wheel-speed scale and latency
//! ([`trolley_calib::vehicle`]), the steering map and its latency
//! ([`trolley_calib::steering`]) — each with its σ, each refused by name when the drive cannot
//! tell it. Prints a TOML fragment of the sections the services read (σ as comments), or with
//! `--json` one object; `--out FILE` writes the whole configuration (the `--config` file, or the
//! defaults, with the calibrated keys replaced). Exit 3 when nothing is identified.

use crate::captures::{Captures, Order, ReadArgs};
use crate::context::{Context, ExitCode};
use crate::outputs::write_atomically;
use std::path::PathBuf;
use trolley_bus::process::usage;
use trolley_calib::vehicle::{Estimate, VehicleFit};
use trolley_calib::{Refusal, Series, steering};
use trolley_config::{SteeringMapKind, TrolleyConfig};
use trolley_fusion::config::keys::Value;

/// Arguments of `trolley calibrate vehicle`.
#[derive(clap::Args, Debug, Clone)]
pub struct VehicleArgs {
    /// VN-300 capture of the drive (INS, IMU, GNSS).
    #[arg(long, value_name = "CAPTURE", required_unless_present = "mcap")]
    pub vn300: Option<PathBuf>,
    /// PacMOD candump log of the same drive (speed, steering).
    #[arg(long, value_name = "CANDUMP", required_unless_present = "mcap")]
    pub can: Option<PathBuf>,
    /// An MCAP recording of the drive (`trolley export`) instead of the two files.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["vn300", "can"])]
    pub mcap: Option<PathBuf>,
    /// The filter the configuration is for: 2 or 3 (heights are refused in both: a drive on
    /// level ground does not show them).
    #[arg(long, value_parser = clap::value_parser!(u8).range(2..=3))]
    pub dimensions: Option<u8>,
    /// One JSON object on stdout instead of the TOML fragment.
    #[arg(long)]
    pub json: bool,
    /// Write the whole configuration with the calibrated keys to FILE (atomically).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// How to read the captures.
    #[command(flatten)]
    pub read: ReadArgs,
}

/// One key of the result: its value (one number, or a mount's x, y, z) and the σ of what was
/// measured, or why the drive cannot tell it.
struct KeyResult {
    path: &'static str,
    outcome: Result<(Vec<f64>, Vec<f64>), String>,
}

/// A value as TOML writes it.
fn toml_value(v: &[f64]) -> String {
    match v {
        [x] => Value::Number(*x).toml(),
        xs => Value::Numbers(xs).toml(),
    }
}

/// Runs the command; exit code 3 when the drive identifies nothing.
pub fn run(ctx: &Context, args: &VehicleArgs) -> anyhow::Result<ExitCode> {
    let (config, config_path) = (&ctx.config, ctx.config_path.as_deref());

    let vehicle = config.vehicle_config();
    let mut caps = match &args.mcap {
        Some(p) => Captures::open_mcap(p, &args.read, vehicle)?,
        None => Captures::open(
            args.vn300.as_deref(),
            args.can.as_deref(),
            &args.read,
            vehicle,
        )?,
    };
    if let Some(out) = &args.out {
        crate::outputs::refuse_input("--out", out, &caps.paths())?;
    }
    let inputs: Vec<trolley_fusion::Input> = {
        let progress = crate::cmd::calibrate::Progress::start("reading the drive");
        let v: Vec<_> = caps.ordered(Order::Arrival)?.collect();
        progress.done();
        v
    };
    caps.finish()?;
    let series = Series::from_inputs(&inputs);
    let v = config.vehicle();
    let progress = crate::cmd::calibrate::Progress::start("fitting the mounts and the speed scale");
    let fit = trolley_calib::vehicle::fit(&series);
    progress.done();
    let progress = crate::cmd::calibrate::Progress::start("fitting the steering map");
    // The steering fit takes the INS speed as the reference point's: moved from the IMU's
    // point and axes when the drive told them.
    let steer = match &fit {
        Ok(VehicleFit {
            imu_point: [Ok(x), Ok(y)],
            ins_yaw: Ok(yaw),
            gyro_bias,
            ..
        }) => steering::calibrate(
            &series.seen_from_reference([x.value, y.value], yaw.value, *gyro_bias),
            v.wheelbase_m,
            v.steering_ratio,
        ),
        _ => steering::calibrate(&series, v.wheelbase_m, v.steering_ratio),
    };
    progress.done();
    let results = match &fit {
        Ok(f) => key_results(f, &steer, config),
        Err(refusal) => return Ok(super::refuse("vehicle", &refusal.0, args.json)),
    };
    let identified: Vec<&KeyResult> = results.iter().filter(|r| r.outcome.is_ok()).collect();
    if identified.is_empty() {
        let why = results
            .iter()
            .filter_map(|r| r.outcome.as_ref().err().map(|e| format!("{}: {e}", r.path)))
            .collect::<Vec<_>>()
            .join("; ");
        return Ok(super::refuse(
            "vehicle",
            &format!("the drive identifies no key ({why})"),
            args.json,
        ));
    }
    let samples = fit.as_ref().map_or(0, |f| f.samples);
    if let Some(out) = &args.out {
        let text = whole_config(config_path, &results)?;
        write_atomically("--out", out, text.as_bytes())?;
    }
    if args.json {
        println!("{}", json(&results, samples));
    } else {
        print!("{}", toml_fragment(&results, samples));
    }
    Ok(0)
}

/// Every key the command reports, from the fits, as the configuration spells it.
fn key_results(
    f: &VehicleFit,
    steer: &Result<steering::SteeringReport, Refusal>,
    config: &TrolleyConfig,
) -> Vec<KeyResult> {
    let m = &config.vehicle().mounts;
    let height = "heights are not observable from a drive on level ground: kept as configured";
    let pair = |p: &'static str, e: &[Result<Estimate, Refusal>; 2], z: f64| -> KeyResult {
        KeyResult {
            path: p,
            outcome: match e {
                [Ok(x), Ok(y)] => Ok((vec![x.value, y.value, z], vec![x.sigma, y.sigma])),
                [Err(e), _] | [_, Err(e)] => Err(e.0.clone()),
            },
        }
    };
    let scalar = |p: &'static str, e: &Result<Estimate, Refusal>| KeyResult {
        path: p,
        outcome: e
            .as_ref()
            .map(|e| (vec![e.value], vec![e.sigma]))
            .map_err(|r| r.0.clone()),
    };
    let mut out = vec![
        pair("vehicle.mounts.imu_m", &f.imu_point, m.imu_m[2]),
        pair("vehicle.mounts.ins_m", &f.ins_point, m.ins_m[2]),
        scalar("vehicle.mounts.ins_yaw_rad", &f.ins_yaw),
        pair("vehicle.mounts.gnss_m", &f.gnss_point, m.gnss_m[2]),
        scalar("vehicle.speed_scale", &f.speed_scale),
        scalar("estimator.latency.speed_s", &f.speed_latency),
    ];
    for p in ["vehicle.mounts.ins_m[2]", "vehicle.mounts.gnss_m[2]"] {
        out.push(KeyResult {
            path: p,
            outcome: Err(height.into()),
        });
    }
    let v = config.vehicle();
    match steer {
        Err(r) => {
            for p in [
                "vehicle.steering_ratio",
                "vehicle.steering_offset_rad",
                "estimator.latency.steering_s",
            ] {
                out.push(KeyResult {
                    path: p,
                    outcome: Err(r.0.clone()),
                });
            }
        }
        Ok(r) => {
            let s = &r.fit;
            match (v.steering_map, &r.steering_map_quadratic) {
                (SteeringMapKind::Quadratic, Some(q)) => {
                    out.push(KeyResult {
                        path: "vehicle.steering_a1",
                        outcome: Ok((vec![q.a1], vec![q.a1_std])),
                    });
                    out.push(KeyResult {
                        path: "vehicle.steering_a2",
                        outcome: Ok((vec![q.a2], vec![q.a2_std])),
                    });
                }
                (SteeringMapKind::Quadratic, None) => out.push(KeyResult {
                    path: "vehicle.steering_a1",
                    outcome: Err(
                        "the road wheel never went beyond 5°: the quadratic map is not observable"
                            .into(),
                    ),
                }),
                (SteeringMapKind::Ratio, _) => out.push(KeyResult {
                    path: "vehicle.steering_ratio",
                    outcome: Ok((vec![s.steering_ratio], vec![s.steering_ratio_std])),
                }),
            }
            out.push(KeyResult {
                path: "vehicle.steering_offset_rad",
                outcome: Ok((vec![s.steering_offset_rad], vec![s.steering_offset_std_rad])),
            });
            out.push(KeyResult {
                path: "estimator.latency.steering_s",
                outcome: Ok((vec![s.latency_s], vec![s.latency_std_s])),
            });
        }
    }
    out
}

/// The results as `{"keys": {…}, "sigma": {…}, "refused": {…}, "samples": N}`.
fn json(results: &[KeyResult], samples: usize) -> serde_json::Value {
    let (mut keys, mut sigma, mut refused) = (
        serde_json::Map::new(),
        serde_json::Map::new(),
        serde_json::Map::new(),
    );
    for r in results {
        match &r.outcome {
            Ok((v, s)) => {
                let value = match v.as_slice() {
                    [x] => serde_json::json!(x),
                    xs => serde_json::json!(xs),
                };
                keys.insert(r.path.into(), value);
                sigma.insert(
                    r.path.into(),
                    if s.len() == 1 {
                        serde_json::json!(s[0])
                    } else {
                        serde_json::json!(s)
                    },
                );
            }
            Err(why) => {
                refused.insert(r.path.into(), serde_json::json!(why));
            }
        }
    }
    serde_json::json!({"keys": keys, "sigma": sigma, "refused": refused, "samples": samples})
}

/// The calibrated keys as TOML of their sections, σ and refusals as comments.
fn toml_fragment(results: &[KeyResult], samples: usize) -> String {
    let mut out = format!("# trolley calibrate vehicle: {samples} INS samples while driving\n");
    for r in results.iter().filter(|r| r.outcome.is_err()) {
        out.push_str(&format!(
            "# not calibrated: {}: {}\n",
            r.path,
            r.outcome.as_ref().err().unwrap()
        ));
    }
    // Each table once (TOML allows no other), in the order the keys first name them.
    let mut tables: Vec<&str> = Vec::new();
    for r in results.iter().filter(|r| r.outcome.is_ok()) {
        let table = r.path.rsplit_once('.').map_or("", |(t, _)| t);
        if !tables.contains(&table) {
            tables.push(table);
        }
    }
    for table in tables {
        out.push_str(&format!("[{table}]\n"));
        for r in results {
            let Ok((v, s)) = &r.outcome else { continue };
            let Some((_, key)) = r.path.rsplit_once('.').filter(|(t, _)| *t == table) else {
                continue;
            };
            let sigma: Vec<String> = s.iter().map(|x| format!("{x:.3e}")).collect();
            out.push_str(&format!(
                "{key} = {}  # σ {}\n",
                toml_value(v),
                sigma.join(", ")
            ));
        }
    }
    out
}

/// The configuration file of `--config` (or the key table's defaults) with the calibrated keys
/// replaced: comments and the other keys kept; a flat `[estimator]` key of before the
/// sub-tables that a calibrated key replaces is removed (it would win over the new one).
fn whole_config(path: Option<&std::path::Path>, results: &[KeyResult]) -> anyhow::Result<String> {
    let text = match path {
        Some(p) => crate::inputs::read_text("--config", p)?,
        None => crate::cmd::config::render(
            &crate::cmd::config::rows(&TrolleyConfig::default(), crate::cmd::config::Tables::All),
            crate::cmd::config::Format::Toml,
        ),
    };
    let mut doc: toml_edit::DocumentMut = text
        .parse()
        .map_err(|e| usage(anyhow::anyhow!("--config: {e}")))?;
    let flat = trolley_fusion::FusionConfig::key_table();
    for r in results {
        let Ok((v, _)) = &r.outcome else { continue };
        let (table, key) = r.path.rsplit_once('.').unwrap_or(("", r.path));
        let mut item = doc.as_item_mut();
        for part in table.split('.') {
            let t = item
                .as_table_like_mut()
                .ok_or_else(|| anyhow::anyhow!("--config: {part} is not a table"))?;
            if t.get(part).is_none() {
                t.insert(part, toml_edit::Item::Table(toml_edit::Table::new()));
            }
            item = t.get_mut(part).expect("inserted");
        }
        let value: toml_edit::Value = toml_value(v)
            .parse()
            .map_err(|e| anyhow::anyhow!("{}: {e}", r.path))?;
        item[key] = toml_edit::value(value);
        // The flat key of before, if the file has one.
        let legacy = flat
            .iter()
            .find(|row| row.path() == r.path)
            .and_then(|row| row.legacy);
        let composite: &[&str] = match r.path {
            "vehicle.mounts.ins_m" => &["ins_lever_arm_m", "ins_lever_arm_up_m"],
            "vehicle.mounts.gnss_m" => &["gnss_lever_arm_m", "gnss_lever_arm_up_m"],
            _ => &[],
        };
        if let Some(est) = doc.get_mut("estimator").and_then(|e| e.as_table_like_mut()) {
            for old in legacy.iter().copied().chain(composite.iter().copied()) {
                est.remove(old);
            }
        }
    }
    let out = doc.to_string();
    // What is written must load.
    trolley_config::parse::<TrolleyConfig>(&out)
        .map_err(|e| anyhow::anyhow!("the calibrated configuration does not load: {e}"))?;
    Ok(out)
}
