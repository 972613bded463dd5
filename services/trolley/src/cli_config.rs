//! The `trolley` CLI's configuration file.

use serde::Deserialize;
use std::path::Path;
use trolley_bus::BusConfig;

/// `[bus]`: which iceoryx2 domain to join (defaults: prefix `trolley_`, iceoryx2's root path;
/// the environment variables `TROLLEY_BUS_PREFIX` / `TROLLEY_BUS_ROOT` override).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusSection {
    /// iceoryx2 file prefix.
    pub prefix: Option<String>,
    /// iceoryx2 root path.
    pub root: Option<String>,
}

/// The whole file.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CliConfig {
    /// Bus domain.
    pub bus: BusSection,
}

impl CliConfig {
    /// Loads `path` (or the defaults when absent).
    pub fn load(path: Option<&Path>) -> Result<Self, String> {
        trolley_bus::process::load_toml(path)
    }

    /// The bus domain: file settings, then environment overrides.
    pub fn bus(&self) -> BusConfig {
        let mut b = BusConfig::default();
        if let Some(p) = &self.bus.prefix {
            b.prefix = p.clone();
        }
        if let Some(r) = &self.bus.root {
            b.root = Some(r.clone());
        }
        b.with_env_overrides()
    }
}
