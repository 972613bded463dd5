//! The `trolley` CLI's configuration file.

use serde::Deserialize;
use std::path::Path;
use trolley_bus::{BusConfig, BusSection};

/// The whole file (every key optional).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CliConfig {
    /// `[bus]`: the iceoryx2 domain.
    pub bus: BusSection,
    /// `[estimator]`: the filter used by `trolley replay` (same keys as `trolley-estimator`).
    pub estimator: trolley_fusion::FusionConfig,
    /// `[vehicle]`: the steering map and wheel geometry `trolley replay` decodes the PacMOD log
    /// with (same keys as `trolley-pacmod`).
    pub vehicle: trolley_pacmod::config::VehicleSection,
    /// `[output]` of the estimator's file (accepted so one file serves both; unused here).
    pub output: Option<toml::Value>,
    /// `[serial]` of the drivers: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub serial: Option<serde::de::IgnoredAny>,
    /// `[sensor]` of the drivers: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub sensor: Option<serde::de::IgnoredAny>,
    /// `[health]` of the drivers: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub health: Option<serde::de::IgnoredAny>,
    /// `[can]` of the drivers: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub can: Option<serde::de::IgnoredAny>,
    /// `[pacmod]` of the drivers: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub pacmod: Option<serde::de::IgnoredAny>,
}

impl CliConfig {
    /// Loads `path` (or the defaults when absent).
    pub fn load(path: Option<&Path>) -> Result<Self, String> {
        trolley_bus::process::load_toml(path)
    }

    /// The PacMOD vehicle view of the `[vehicle]` section; the error names the key.
    pub fn vehicle_config(&self) -> Result<trolley_pacmod_proto::vehicle::VehicleConfig, String> {
        let c = trolley_pacmod::config::PacmodConfig {
            vehicle: self.vehicle.clone(),
            ..Default::default()
        };
        c.validate()?;
        Ok(c.vehicle_config())
    }

    /// The bus domain.
    pub fn bus(&self) -> BusConfig {
        self.bus.domain()
    }
}
