//! `trolley calibrate steering|imu|vehicle`: the parameters the vehicle model and the estimator need,
//! from recorded captures (the fits are `trolley-calib`'s). Each tool prints a table and a TOML
//! snippet for the vehicle config, or one JSON object with `--json`; it refuses (exit 3,
//! `{"refused": …}`) when the data cannot support the estimate; `--plot FILE.png` draws the
//! fit before and after calibration.

pub mod imu;
mod plot;
pub mod steering;
pub mod vehicle;

pub use imu::ImuArgs;
pub use steering::SteeringArgs;
pub use vehicle::VehicleArgs;

use crate::captures::ReadArgs;
use crate::cmd::replay::load_inputs;
use std::path::Path;
use trolley_calib::Series;
use trolley_pacmod_proto::vehicle::VehicleConfig;

/// Reads a VN-300 capture and (optionally) a candump log into the fits' series, the log
/// decoded as `vehicle` (and `read`'s `--protocol`) says.
pub fn load_series(
    vn300: &Path,
    can: Option<&Path>,
    read: &ReadArgs,
    vehicle: VehicleConfig,
) -> anyhow::Result<Series> {
    let inputs = load_inputs(Some(vn300), can, read, vehicle)?;
    let series = Series::from_inputs(&inputs);
    if series.non_finite > 0 {
        eprintln!(
            "--vn300 {}: {} messages with NaN or infinite values left out",
            vn300.display(),
            series.non_finite
        );
    }
    Ok(series)
}

/// A step's progress on a terminal (stderr): its name, then how long it took. Silent when
/// stderr is not a terminal.
pub struct Progress {
    what: &'static str,
    start: std::time::Instant,
    shown: bool,
}

impl Progress {
    /// Starts `what`.
    pub fn start(what: &'static str) -> Self {
        use std::io::IsTerminal;
        let shown = std::io::stderr().is_terminal();
        if shown {
            eprint!("{what} …");
        }
        Progress {
            what,
            start: std::time::Instant::now(),
            shown,
        }
    }

    /// Shows where it is (`line`, after its name).
    pub fn step(&mut self, line: &str) {
        if self.shown {
            eprint!(
                "\r{} … {line}, {:.0} s\x1b[K",
                self.what,
                self.start.elapsed().as_secs_f64()
            );
        }
    }

    /// Ends it.
    pub fn done(self) {
        if self.shown {
            eprintln!(
                "\r{} done in {:.1} s",
                self.what,
                self.start.elapsed().as_secs_f64()
            );
        }
    }
}

/// Prints a refusal (stderr, or `{"refused": …}` with `--json`); the exit code is 3.
fn refuse(tool: &str, reason: &str, json: bool) -> i32 {
    if json {
        println!("{}", serde_json::json!({ "refused": reason }));
    } else {
        eprintln!("trolley calibrate {tool}: refused: {reason}");
    }
    3
}
