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
    /// `[output]` of the estimator's file (accepted so one file serves both; unused here).
    pub output: Option<toml::Value>,
}

impl CliConfig {
    /// Loads `path` (or the defaults when absent).
    pub fn load(path: Option<&Path>) -> Result<Self, String> {
        trolley_bus::process::load_toml(path)
    }

    /// The bus domain.
    pub fn bus(&self) -> BusConfig {
        self.bus.domain()
    }
}
