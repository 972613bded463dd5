//! Configuration of `trolley-pacmod` (TOML; every key optional; flags override).

use serde::Deserialize;
use trolley_bus::BusSection;
use trolley_pacmod_proto::vehicle::{SteeringMap, VehicleConfig};

/// `[can]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CanSection {
    /// Frame source: an interface name (`can0`), `candump:FILE` or `unix:PATH`.
    pub source: String,
    /// Pace a `candump:` replay by its timestamps.
    pub realtime: bool,
    /// SO_RCVBUF for SocketCAN, bytes.
    pub recv_buffer_bytes: usize,
    /// A burst of reports is complete after this long without frames, s.
    pub burst_gap_s: f64,
    /// Longest wait of one read, s: shorter than `burst_gap_s`, so the end of a burst is seen
    /// (and the update published) within a few ms.
    pub read_timeout_s: f64,
    /// Reopen delay after the interface went away, s.
    pub reconnect_s: f64,
}

impl Default for CanSection {
    fn default() -> Self {
        CanSection {
            source: "can0".into(),
            realtime: false,
            recv_buffer_bytes: 1 << 20,
            burst_gap_s: 0.005,
            read_timeout_s: 0.004,
            reconnect_s: 0.5,
        }
    }
}

/// `[pacmod]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PacmodSection {
    /// `auto`, `pacmod2` or `pacmod3`.
    pub protocol: String,
    /// PacMOD 3 DBC version (`3.4`, `12.3`, `14.1`, …); empty = detect.
    pub dbc: String,
    /// Missed periods before a signal is stale.
    pub stale_periods: f64,
}

impl Default for PacmodSection {
    fn default() -> Self {
        PacmodSection {
            protocol: "auto".into(),
            dbc: String::new(),
            stale_periods: 3.0,
        }
    }
}

/// `[vehicle]`: the steering map and wheel geometry.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleSection {
    /// `ratio` (constant steering ratio) or `quadratic` (sw_deg = a2·δ² + a1·δ).
    pub steering_map: String,
    /// Steering ratio (hand-wheel / road-wheel), for `ratio`.
    pub steering_ratio: f64,
    /// Hand-wheel angle that drives straight, rad.
    pub steering_offset_rad: f64,
    /// `quadratic`: linear coefficient.
    pub steering_a1: f64,
    /// `quadratic`: quadratic coefficient, 1/deg.
    pub steering_a2: f64,
    /// Largest road-wheel angle, deg.
    pub max_road_wheel_deg: f64,
    /// Wheel radius for wheel speeds in m/s, m.
    pub wheel_radius_m: f64,
}

impl Default for VehicleSection {
    fn default() -> Self {
        VehicleSection {
            steering_map: "ratio".into(),
            steering_ratio: 21.5,
            steering_offset_rad: 0.0,
            steering_a1: 21.775,
            steering_a2: -0.1084,
            max_road_wheel_deg: 35.0,
            wheel_radius_m: 0.2794,
        }
    }
}

/// The whole configuration.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PacmodConfig {
    /// CAN source.
    pub can: CanSection,
    /// Protocol.
    pub pacmod: PacmodSection,
    /// Vehicle geometry.
    pub vehicle: VehicleSection,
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
    /// `[estimator]` of the other processes: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub estimator: Option<serde::de::IgnoredAny>,
    /// `[output]` of the other processes: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub output: Option<serde::de::IgnoredAny>,
}

impl PacmodConfig {
    /// Checks values; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        if self.can.source.is_empty() {
            return Err("can.source is empty".into());
        }
        if !["auto", "pacmod2", "pacmod3"].contains(&self.pacmod.protocol.as_str()) {
            return Err(format!(
                "pacmod.protocol = {:?}: auto, pacmod2 or pacmod3",
                self.pacmod.protocol
            ));
        }
        if !self.pacmod.dbc.is_empty()
            && trolley_pacmod_proto::Profile::from_dbc(&self.pacmod.dbc).is_none()
        {
            return Err(format!(
                "pacmod.dbc = {:?}: not a PacMOD DBC version",
                self.pacmod.dbc
            ));
        }
        for (key, v, lo, hi) in [
            ("can.burst_gap_s", self.can.burst_gap_s, 1e-4, 0.03),
            ("can.read_timeout_s", self.can.read_timeout_s, 1e-3, 0.5),
            ("can.reconnect_s", self.can.reconnect_s, 1e-3, 60.0),
            (
                "pacmod.stale_periods",
                self.pacmod.stale_periods,
                1.0,
                100.0,
            ),
            (
                "vehicle.steering_ratio",
                self.vehicle.steering_ratio,
                1.0,
                100.0,
            ),
            (
                "vehicle.steering_offset_rad",
                self.vehicle.steering_offset_rad,
                -1.0,
                1.0,
            ),
            ("vehicle.steering_a1", self.vehicle.steering_a1, 1.0, 100.0),
            ("vehicle.steering_a2", self.vehicle.steering_a2, -1.0, 1.0),
            (
                "vehicle.max_road_wheel_deg",
                self.vehicle.max_road_wheel_deg,
                1.0,
                90.0,
            ),
            (
                "vehicle.wheel_radius_m",
                self.vehicle.wheel_radius_m,
                0.05,
                2.0,
            ),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(format!("{key} = {v}: must be within {lo} … {hi}"));
            }
        }
        if !["ratio", "quadratic"].contains(&self.vehicle.steering_map.as_str()) {
            return Err(format!(
                "vehicle.steering_map = {:?}: ratio or quadratic",
                self.vehicle.steering_map
            ));
        }
        Ok(())
    }

    /// The vehicle view's settings.
    pub fn vehicle_config(&self) -> VehicleConfig {
        let v = &self.vehicle;
        let steering = match v.steering_map.as_str() {
            "quadratic" => SteeringMap::Quadratic {
                a1: v.steering_a1,
                a2: v.steering_a2,
                offset_rad: v.steering_offset_rad,
                max_road_deg: v.max_road_wheel_deg,
            },
            _ => SteeringMap::Ratio {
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_valid_and_bad_values_named() {
        PacmodConfig::default().validate().unwrap();
        let mut c = PacmodConfig::default();
        c.pacmod.protocol = "pacmod4".into();
        assert!(c.validate().unwrap_err().contains("pacmod.protocol"));
        let mut c = PacmodConfig::default();
        c.vehicle.steering_ratio = f64::NAN;
        assert!(c.validate().unwrap_err().contains("vehicle.steering_ratio"));
        let e =
            trolley_bus::process::parse_toml::<PacmodConfig>("[can]\nsorce = \"x\"\n").unwrap_err();
        assert!(e.contains("sorce"));
    }
}
