//! The one typed vehicle configuration of trolley ([`TrolleyConfig`]): a TOML file with a
//! section per concern — `[serial]`, `[sensor]`, `[health]` (trolley-vn300), `[can]`,
//! `[pacmod]`, `[vehicle]` (trolley-pacmod, `trolley replay`), `[estimator]`, `[output]`
//! (trolley-estimator), `[bus]` (every process), `[foxglove]`, `[process.*]`, `[link]`
//! (`trolley link run`). One file serves every process: each parses all
//! of it (so a typo anywhere is found) and validates the sections it uses.
//!
//! Every key is optional; the defaults are what `deploy/config/*.toml` list (a test checks it).
//! Enumerated settings are serde enums spelled as in the file (`protocol = "pacmod3"`,
//! `steering_map = "quadratic"`, `mode = "ins"`, `dimensions = 3`).
//!
//! ```
//! let cfg: trolley_config::TrolleyConfig =
//!     trolley_config::parse("[serial]\nbaud = 921600\n[estimator]\ndimensions = 3\n").unwrap();
//! cfg.validate_vn300().unwrap();
//! assert_eq!(cfg.serial.baud, 921600);
//! assert_eq!(cfg.estimator.dimensions, trolley_fusion::Dimensions::Spatial);
//! let e = trolley_config::parse::<trolley_config::TrolleyConfig>("[serial]\nbuad = 1\n");
//! assert!(e.unwrap_err().to_string().contains("buad"));
//! ```

mod error;
mod load;
mod sections;

pub use error::ConfigError;
pub use load::{load, parse};
pub use sections::{
    BAUD_RATES, CanSection, FoxgloveSection, HealthSection, LinkSection, OutputSection,
    OutputTiming, PacmodSection, ProcessSection, ProtocolSetting, SensorSection, SerialSection,
    SteeringMapKind, VehicleSection,
};
pub use trolley_bus::BusSection;
pub use trolley_fusion::FusionConfig;

use serde::Deserialize;
use trolley_pacmod_proto::Profile;
use trolley_pacmod_proto::vehicle::{SteeringMap, VehicleConfig};

/// The whole configuration file.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrolleyConfig {
    /// `[serial]`: the VN-300's port (trolley-vn300).
    pub serial: SerialSection,
    /// `[sensor]`: what `--configure` writes to the VN-300 (trolley-vn300).
    pub sensor: SensorSection,
    /// `[health]`: the VN-300 driver's health (trolley-vn300).
    pub health: HealthSection,
    /// `[can]`: the PacMOD frame source (trolley-pacmod).
    pub can: CanSection,
    /// `[pacmod]`: the PacMOD protocol (trolley-pacmod).
    pub pacmod: PacmodSection,
    /// `[vehicle]`: steering map and wheel geometry (trolley-pacmod, `trolley replay`).
    pub vehicle: VehicleSection,
    /// `[estimator]`: the filter (trolley-estimator, `trolley replay`).
    pub estimator: FusionConfig,
    /// `[output]`: the pose publication (trolley-estimator).
    pub output: OutputSection,
    /// `[bus]`: the iceoryx2 domain (every process).
    pub bus: BusSection,
    /// `[foxglove]`: the live view's WebSocket server (trolley-foxglove).
    pub foxglove: FoxgloveSection,
    /// `[process.<name>]`: each service's scheduling, CPUs and locked memory.
    pub process: ProcessSection,
    /// `[link]`: the Zenoh link to other hosts (`trolley link run`).
    pub link: LinkSection,
}

impl TrolleyConfig {
    /// Reads `path` (or the defaults without a file).
    pub fn load(path: Option<&std::path::Path>) -> Result<Self, ConfigError> {
        load(path)
    }

    /// Checks the sections trolley-vn300 uses; the error names the key.
    pub fn validate_vn300(&self) -> Result<(), ConfigError> {
        self.serial.validate()?;
        self.sensor.validate()?;
        self.health.validate()
    }

    /// Checks the sections trolley-pacmod uses.
    pub fn validate_pacmod(&self) -> Result<(), ConfigError> {
        self.can.validate()?;
        self.pacmod.validate()?;
        self.vehicle.validate()
    }

    /// Checks the sections trolley-estimator uses.
    pub fn validate_estimator(&self) -> Result<(), ConfigError> {
        self.estimator.validate()?;
        self.output.validate()
    }

    /// The PacMOD vehicle view of `[vehicle]` and `[pacmod]` (validate first).
    pub fn vehicle_config(&self) -> VehicleConfig {
        let v = &self.vehicle;
        let steering = match v.steering_map {
            SteeringMapKind::Quadratic => SteeringMap::Quadratic {
                a1: v.steering_a1,
                a2: v.steering_a2,
                offset_rad: v.steering_offset_rad,
                max_road_deg: v.max_road_wheel_deg,
            },
            SteeringMapKind::Ratio => SteeringMap::Ratio {
                ratio: v.steering_ratio,
                offset_rad: v.steering_offset_rad,
            },
        };
        VehicleConfig {
            steering,
            wheel_radius_m: v.wheel_radius_m,
            stale_periods: self.pacmod.stale_periods,
            ..VehicleConfig::default()
        }
    }

    /// The PacMOD profile fixed by `[pacmod]` (`None`: detect it from the bus).
    pub fn fixed_profile(&self) -> Option<Profile> {
        match (self.pacmod.protocol, self.pacmod.dbc.as_str()) {
            (ProtocolSetting::Pacmod2, _) => Some(Profile::Pacmod2V2_0_1),
            (_, dbc) if !dbc.is_empty() => Profile::from_dbc(dbc),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_for_every_process() {
        let c = TrolleyConfig::default();
        c.validate_vn300().unwrap();
        c.validate_pacmod().unwrap();
        c.validate_estimator().unwrap();
        assert_eq!(c.serial.baud, 460800);
        assert_eq!(c.sensor.imu_output_hz, 100);
    }

    #[test]
    fn enumerated_settings_keep_their_spelling() {
        let c: TrolleyConfig = parse(
            "[pacmod]\nprotocol = \"pacmod2\"\n[vehicle]\nsteering_map = \"quadratic\"\n[estimator]\nmode = \"dead_reckoning\"\ndimensions = 3\n",
        )
        .unwrap();
        assert_eq!(c.pacmod.protocol, ProtocolSetting::Pacmod2);
        assert_eq!(c.fixed_profile(), Some(Profile::Pacmod2V2_0_1));
        assert!(matches!(
            c.vehicle_config().steering,
            SteeringMap::Quadratic { .. }
        ));
        assert_eq!(c.estimator.mode, trolley_fusion::ModeSetting::DeadReckoning);
        for (text, key) in [
            ("[pacmod]\nprotocol = \"pacmod4\"\n", "pacmod.protocol"),
            (
                "[vehicle]\nsteering_map = \"spline\"\n",
                "vehicle.steering_map",
            ),
            ("[estimator]\ndimensions = 4\n", "estimator.dimensions"),
            ("[estimator]\nmode = \"fast\"\n", "estimator.mode"),
        ] {
            let e = parse::<TrolleyConfig>(text).unwrap_err();
            assert_eq!(e.key(), Some(key), "{text}: {e}");
        }
    }

    #[test]
    fn values_a_user_can_type_are_checked_before_anything_starts() {
        for (text, key) in [
            (
                "[estimator]\ngnss_lever_arm_m = [1.0, 0.5, 7.0]\n",
                "estimator.gnss_lever_arm_m",
            ),
            (
                "[estimator]\nimu_lever_arm_m = [1.0]\n",
                "estimator.imu_lever_arm_m",
            ),
            (
                "[estimator]\nimu_accel_matrix = [[1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n",
                "estimator.imu_accel_matrix",
            ),
        ] {
            let e = parse::<TrolleyConfig>(text).unwrap_err();
            assert_eq!(e.key(), Some(key), "{text}: {e}");
        }
        for (text, key) in [
            (
                "[estimator]\ndatum_lat_deg = 30.0\ndatum_lon_deg = -96.0\ndatum_alt_m = nan\n",
                "estimator.datum_alt_m",
            ),
            (
                "[estimator]\ndatum_lat_deg = nan\ndatum_lon_deg = -96.0\n",
                "estimator.datum_lat_deg",
            ),
            (
                "[estimator]\noutput_point_m = [1e300, 0.0]\n",
                "estimator.output_point_m[0]",
            ),
            (
                "[estimator]\ngnss_lever_arm_m = [0.0, inf]\n",
                "estimator.gnss_lever_arm_m[1]",
            ),
        ] {
            let c: TrolleyConfig = parse(text).unwrap();
            let e = c.validate_estimator().unwrap_err();
            assert_eq!(e.key(), Some(key), "{text}: {e}");
        }
        let c: TrolleyConfig =
            parse("[serial]\nreconnect_min_s = 5.0\nreconnect_max_s = 2.0\n").unwrap();
        assert_eq!(
            c.validate_vn300().unwrap_err().key(),
            Some("serial.reconnect_min_s")
        );
    }

    #[test]
    fn bad_values_name_their_key() {
        let mut c = TrolleyConfig::default();
        c.serial.baud = 12345;
        assert_eq!(c.validate_vn300().unwrap_err().key(), Some("serial.baud"));
        let mut c = TrolleyConfig::default();
        c.sensor.sensor_port = 3;
        assert_eq!(
            c.validate_vn300().unwrap_err().key(),
            Some("sensor.sensor_port")
        );
        let mut c = TrolleyConfig::default();
        c.vehicle.steering_ratio = f64::NAN;
        assert_eq!(
            c.validate_pacmod().unwrap_err().key(),
            Some("vehicle.steering_ratio")
        );
        let mut c = TrolleyConfig::default();
        c.output.rate_hz = 0.0;
        assert_eq!(
            c.validate_estimator().unwrap_err().key(),
            Some("output.rate_hz")
        );
        let mut c = TrolleyConfig::default();
        c.estimator.wheelbase_m = -1.0;
        assert_eq!(
            c.validate_estimator().unwrap_err().key(),
            Some("estimator.wheelbase_m")
        );
    }
}
