//! Configuration of `trolley-estimator` (the filter itself is `trolley-fusion`).

pub mod cli;
pub mod janitor;
pub mod record;
use serde::Deserialize;
use trolley_bus::BusSection;
use trolley_fusion::FusionConfig;

/// `[output]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// Fixed publish rate, Hz (the pose is predicted to the publish time).
    pub rate_hz: f64,
    /// Also publish right after each batch of fused inputs (lowest latency).
    pub publish_on_input: bool,
}

impl Default for OutputSection {
    fn default() -> Self {
        OutputSection {
            rate_hz: 100.0,
            publish_on_input: true,
        }
    }
}

/// The whole configuration.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// The filter.
    pub estimator: FusionConfig,
    /// Output.
    pub output: OutputSection,
    /// Bus domain.
    pub bus: BusSection,
    /// `[serial]` of the other processes: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub serial: Option<serde::de::IgnoredAny>,
    /// `[sensor]` of the other processes: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub sensor: Option<serde::de::IgnoredAny>,
    /// `[health]` of the other processes: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub health: Option<serde::de::IgnoredAny>,
    /// `[can]` of the other processes: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub can: Option<serde::de::IgnoredAny>,
    /// `[pacmod]` of the other processes: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub pacmod: Option<serde::de::IgnoredAny>,
    /// `[vehicle]` of the other processes: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub vehicle: Option<serde::de::IgnoredAny>,
}

impl EstimatorConfig {
    /// Checks values; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        self.estimator.validate()?;
        if !(self.output.rate_hz.is_finite() && (1.0..=1000.0).contains(&self.output.rate_hz)) {
            return Err(format!(
                "output.rate_hz = {}: within 1 … 1000",
                self.output.rate_hz
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_valid_bad_keys_named() {
        EstimatorConfig::default().validate().unwrap();
        let e = trolley_bus::process::parse_toml::<EstimatorConfig>("[estimator]\nwheelbase = 3\n")
            .unwrap_err();
        assert!(e.contains("wheelbase"), "{e}");
        let c: EstimatorConfig =
            trolley_bus::process::parse_toml("[estimator]\nmode = \"ins\"\nwheelbase_m = -1.0\n")
                .unwrap();
        assert!(c.validate().unwrap_err().contains("estimator.wheelbase_m"));
        let e =
            trolley_bus::process::parse_toml::<EstimatorConfig>("[estimator]\nmode = \"fast\"\n")
                .unwrap_err();
        assert!(e.contains("fast") || e.contains("mode"), "{e}");
    }
}
