//! `trolley tune --vn300 CAP [--can LOG] [--mode M] [--dimensions 2|3] [--config FILE] [--json]`:
//! the estimator's noise keys and latencies fitted to a recorded drive by its innovations
//! ([`trolley_fusion::tune`]), printed as an `[estimator]` TOML snippet or one JSON object;
//! refused (exit 3, `{"refused": …}`) when the drive cannot identify them.

use crate::cmd::replay::load_inputs;
use crate::context::{Context, ExitCode};
use std::path::PathBuf;
use trolley_fusion::tune::{Plan, Tuned, tune_with};

/// Arguments of `trolley tune`.
#[derive(clap::Args, Debug, Clone)]
pub struct TuneArgs {
    /// VN-300 serial capture of the drive.
    #[arg(long, value_name = "CAPTURE")]
    pub vn300: PathBuf,
    /// PacMOD `candump -L` log of the same drive.
    #[arg(long, value_name = "CANDUMP")]
    pub can: Option<PathBuf>,
    /// Estimator mode to tune (overrides the configuration; `auto`: the one the drive uses).
    #[arg(long)]
    pub mode: Option<String>,
    /// Filter: 2 (planar) or 3 (strapdown).
    #[arg(long)]
    pub dimensions: Option<u8>,
    /// One JSON object on stdout instead of the TOML snippet.
    #[arg(long)]
    pub json: bool,
    /// How to read the captures.
    #[command(flatten)]
    pub read: crate::captures::ReadArgs,
}

/// The JSON form: `{"keys": {…}, "log_likelihood": [before, after], "nis": {type: [before,
/// after]}, "mode", "unidentified": [name, …], "why": {name: reason}}`.
fn json(t: &Tuned) -> serde_json::Value {
    let keys: serde_json::Map<String, serde_json::Value> = t
        .keys
        .iter()
        .map(|k| (k.name.to_string(), serde_json::json!(k.value)))
        .collect();
    let nis: serde_json::Map<String, serde_json::Value> = t
        .after
        .nis
        .iter()
        .map(|(name, after)| {
            let before = t.before.nis.iter().find(|(n, _)| n == name).map(|x| x.1);
            (name.to_string(), serde_json::json!([before, after]))
        })
        .collect();
    serde_json::json!({
        "keys": keys,
        "log_likelihood": [t.before.log_likelihood, t.after.log_likelihood],
        "nis": nis,
        "mode": t.mode.name(),
        "unidentified": t.unidentified.iter().map(|u| u.name).collect::<Vec<_>>(),
        "why": t
            .unidentified
            .iter()
            .map(|u| (u.name.to_string(), serde_json::json!(u.why)))
            .collect::<serde_json::Map<_, _>>(),
    })
}

/// Runs the command with the configuration's estimator and vehicle settings; exit code 3 when
/// the drive cannot be tuned.
pub fn run(ctx: &Context, args: &TuneArgs) -> anyhow::Result<ExitCode> {
    let fusion = ctx.fusion(args.mode.as_deref(), args.dimensions)?;
    let vehicle = ctx.vehicle();

    let inputs = load_inputs(Some(&args.vn300), args.can.as_deref(), &args.read, vehicle)?;
    let mut progress = crate::cmd::calibrate::Progress::start("tuning");
    let tuned = tune_with(&inputs, &fusion, &Plan::default(), |line| {
        progress.step(line)
    });
    progress.done();
    match tuned {
        Ok(t) if args.json => println!("{}", json(&t)),
        Ok(t) => print!("{}", t.toml()),
        Err(refused) => {
            if args.json {
                println!("{}", serde_json::json!({ "refused": refused.0 }));
            } else {
                eprintln!("trolley tune: refused: {refused}");
            }
            return Ok(3);
        }
    }
    Ok(0)
}
