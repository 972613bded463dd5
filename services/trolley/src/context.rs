//! What every `trolley` command runs with ([`Context`]) and what it returns ([`ExitCode`]):
//! each command is `cmd::<name>::run(&Context, &Args) -> anyhow::Result<ExitCode>` (after
//! iceoryx2-cli's `command::verb(options, format)`), so the dispatcher in `cli.rs` is one
//! line per command.

use std::path::PathBuf;
use trolley_bus::BusConfig;
use trolley_config::TrolleyConfig;
use trolley_fusion::FusionConfig;
use trolley_pacmod_proto::vehicle::VehicleConfig;

/// A command's exit code: [`SUCCESS`], or [`NOTHING_IDENTIFIED`] (a calibration or a tuning
/// the data cannot support). Failures are errors (`report_failure`: 1, or 2 for bad usage).
pub type ExitCode = i32;
/// The command did what it was asked.
pub const SUCCESS: ExitCode = 0;
/// The data cannot support the answer (`docs/interfaces.md#2-exit-codes`).
pub const NOTHING_IDENTIFIED: ExitCode = 3;

/// The configuration a command runs with.
#[derive(Debug, Clone)]
pub struct Context {
    /// The configuration (`--config FILE`, or the defaults).
    pub config: TrolleyConfig,
    /// The file it was read from.
    pub config_path: Option<PathBuf>,
}

impl Context {
    /// The bus domain to join.
    pub fn bus(&self) -> BusConfig {
        self.config.bus.domain()
    }

    /// The vehicle's description.
    pub fn vehicle(&self) -> VehicleConfig {
        self.config.vehicle_config()
    }

    /// The estimator's configuration with the `--mode` and `--dimensions` flags applied,
    /// checked with the vehicle (errors name the flag or the key, as written).
    pub fn fusion(
        &self,
        mode: Option<&str>,
        dimensions: Option<u8>,
    ) -> anyhow::Result<FusionConfig> {
        let mut config = self.config.clone();
        config
            .estimator
            .apply_flags(mode, dimensions)
            .map_err(trolley_bus::process::usage)?;
        config
            .validate_estimator()
            .map_err(trolley_bus::process::usage)?;
        Ok(config.estimator)
    }
}
