//! The one typed vehicle configuration of trolley ([`TrolleyConfig`]): a TOML file with a
//! section per concern — `[serial]`, `[sensor]`, `[health]` (trolley-vn300), `[can]`,
//! `[pacmod]`, `[vehicle]` and `[vehicle.mounts]` (trolley-pacmod, the estimator, `trolley
//! replay`), `[estimator]` and its sub-tables, `[output]` (trolley-estimator), `[bus]` (every
//! process), `[foxglove]`, `[process.*]`, `[link]` (`trolley link run`). One file serves every
//! process: each parses all of it (so a typo anywhere is found) and validates the sections it
//! uses.
//!
//! Every key is optional; the defaults are what `deploy/config/*.toml` list (a test checks it).
//! The estimator's and the vehicle's keys are defined once in the key tables of
//! [`trolley_fusion::config`], with their units, ranges and docs. Enumerated settings are serde
//! enums spelled as in the file (`protocol = "pacmod3"`, `steering_map = "quadratic"`, `mode =
//! "ins"`, `dimensions = 3`).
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
pub use load::{MAX_TEXT_BYTES, load, parse, read_bounded};
pub use sections::{
    BAUD_RATES, CanSection, FoxgloveSection, HealthSection, LinkSection, OutputSection,
    OutputTiming, PacmodSection, ProcessSection, ProtocolSetting, SensorSection, SerialSection,
};
pub use trolley_bus::BusSection;
pub use trolley_fusion::FusionConfig;
pub use trolley_fusion::config::{Mounts, Renamed, SteeringMapKind, VehicleSection};

use serde::Deserialize;
use trolley_pacmod_proto::Profile;
use trolley_pacmod_proto::vehicle::{SteeringMap, VehicleConfig};

/// The whole configuration file. `[vehicle]` is read into the estimator's configuration
/// ([`FusionConfig::vehicle`], [`TrolleyConfig::vehicle`]): the vehicle the estimator models is
/// the one the PacMOD driver describes.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(from = "ConfigFile")]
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
    /// `[estimator]` and its sub-tables: the filter (trolley-estimator, `trolley replay`), with
    /// `[vehicle]` (steering map, wheels, wheelbase, mounts) in its `vehicle`.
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

/// The file as it is written: `[vehicle]` a table of its own.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct ConfigFile {
    serial: SerialSection,
    sensor: SensorSection,
    health: HealthSection,
    can: CanSection,
    pacmod: PacmodSection,
    vehicle: VehicleSection,
    estimator: FusionConfig,
    output: OutputSection,
    bus: BusSection,
    foxglove: FoxgloveSection,
    process: ProcessSection,
    link: LinkSection,
}

impl From<ConfigFile> for TrolleyConfig {
    fn from(f: ConfigFile) -> Self {
        let mut estimator = f.estimator;
        // The flat `[estimator]` keys of before `[vehicle]` (wheelbase_m, the lever arms) were
        // read into the estimator's vehicle; they win over `[vehicle]`.
        let flat = std::mem::replace(&mut estimator.vehicle, f.vehicle);
        for r in &estimator.renamed.0 {
            estimator.vehicle.take_flat(&flat, &r.new);
        }
        TrolleyConfig {
            serial: f.serial,
            sensor: f.sensor,
            health: f.health,
            can: f.can,
            pacmod: f.pacmod,
            estimator,
            output: f.output,
            bus: f.bus,
            foxglove: f.foxglove,
            process: f.process,
            link: f.link,
        }
    }
}

impl TrolleyConfig {
    /// Reads `path` (or the defaults without a file); a flat `[estimator]` key of before the
    /// sub-tables is read and logged as a warning naming the key that replaces it.
    pub fn load(path: Option<&std::path::Path>) -> Result<Self, ConfigError> {
        let cfg: TrolleyConfig = load(path)?;
        cfg.validate_bus()?;
        for r in cfg.renamed() {
            tracing::warn!(
                "{}: {} is now {} (the flat key still works)",
                path.map_or("".into(), |p| p.display().to_string()),
                r.old,
                r.new
            );
        }
        Ok(cfg)
    }

    /// Checks the bus domain every process joins (`[bus]`, with `TROLLEY_BUS_PREFIX` and
    /// `TROLLEY_BUS_ROOT` over it): the error names the key and the variable.
    pub fn validate_bus(&self) -> Result<(), ConfigError> {
        self.bus.domain().check().map_err(|(what, why)| {
            let (key, var) = match what {
                "bus prefix" => ("bus.prefix", trolley_bus::ENV_PREFIX),
                "bus root" => ("bus.root", trolley_bus::ENV_ROOT),
                _ => ("bus.namespace", ""),
            };
            let via = if var.is_empty() {
                String::new()
            } else {
                format!(" (or {var})")
            };
            ConfigError::invalid(key, format!("{key}{via}: {why}"))
        })
    }

    /// The flat `[estimator]` keys of before the sub-tables that the file used.
    pub fn renamed(&self) -> &[Renamed] {
        self.estimator.renamed()
    }

    /// `[vehicle]`: the steering map, the wheels, the wheelbase and the mounts.
    pub fn vehicle(&self) -> &VehicleSection {
        &self.estimator.vehicle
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
        self.vehicle().check_all().map_err(|e| self.as_written(e))?;
        Ok(())
    }

    /// Checks the sections trolley-estimator uses.
    pub fn validate_estimator(&self) -> Result<(), ConfigError> {
        self.estimator.validate().map_err(|e| self.as_written(e))?;
        self.output.validate()
    }

    /// `e`, naming also the flat key of before the sub-tables when the file set the value
    /// through one (`vehicle.wheelbase_m = -3: … (written as estimator.wheelbase_m)`).
    fn as_written(&self, mut e: trolley_fusion::InvalidSetting) -> ConfigError {
        let flat = self.renamed().iter().find(|r| {
            let new = r.new.split('[').next().unwrap_or(&r.new);
            new == e.key
        });
        if let Some(r) = flat {
            e.message = format!("{} (written as {})", e.message, r.old);
        }
        ConfigError::Invalid(e)
    }

    /// The PacMOD vehicle view of `[vehicle]` and `[pacmod]`, the profile `[pacmod]` fixes
    /// included (validate first).
    pub fn vehicle_config(&self) -> VehicleConfig {
        let v = self.vehicle();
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
            profile: self.fixed_profile(),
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
                "estimator.datum.alt_m",
            ),
            (
                "[estimator.datum]\nlat_deg = nan\nlon_deg = -96.0\n",
                "estimator.datum.lat_deg",
            ),
            (
                "[estimator]\noutput_point_m = [1e300, 0.0]\n",
                "vehicle.mounts.output_m",
            ),
            (
                "[vehicle.mounts]\ngnss_m = [0.0, inf, 0.0]\n",
                "vehicle.mounts.gnss_m",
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
    fn the_flat_keys_of_before_the_sub_tables_still_work_and_are_named() {
        let flat: TrolleyConfig = parse(
            "[vehicle]\nwheelbase_m = 2.0\n[estimator]\nq_accel = 0.5\nwheelbase_m = 2.5\nins_lever_arm_m = [2.0, 0.4]\nins_lever_arm_up_m = 1.1\n",
        )
        .unwrap();
        let nested: TrolleyConfig = parse(
            "[vehicle]\nwheelbase_m = 2.5\n[vehicle.mounts]\nins_m = [2.0, 0.4, 1.1]\n[estimator.process_noise]\naccel = 0.5\n",
        )
        .unwrap();
        assert_eq!(flat, nested);
        assert_eq!(flat.vehicle().wheelbase_m, 2.5, "the flat key wins");
        assert_eq!(flat.vehicle().mounts.ins_m, [2.0, 0.4, 1.1]);
        let mut renamed: Vec<&str> = flat.renamed().iter().map(|r| r.new.as_str()).collect();
        renamed.sort();
        assert_eq!(
            renamed,
            [
                "estimator.process_noise.accel",
                "vehicle.mounts.ins_m[0..2]",
                "vehicle.mounts.ins_m[2]",
                "vehicle.wheelbase_m",
            ]
        );
        assert!(nested.renamed().is_empty());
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
        c.estimator.vehicle.steering_ratio = f64::NAN;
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
        c.estimator.vehicle.wheelbase_m = -1.0;
        assert_eq!(
            c.validate_estimator().unwrap_err().key(),
            Some("vehicle.wheelbase_m")
        );
    }
}
