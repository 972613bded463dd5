//! Configuration of `trolley-vn300` (TOML; every key optional; flags override).

use serde::Deserialize;
use trolley_bus::BusSection;

/// Baud rates register 5 accepts.
pub const BAUD_RATES: [u32; 9] = [
    9600, 19200, 38400, 57600, 115200, 128000, 230400, 460800, 921600,
];

/// `[serial]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SerialSection {
    /// Device path (the udev rule in `deploy/` makes `/dev/vectornav`).
    pub port: String,
    /// Baud rate; the golf-cart output needs ≥ 460800 (≈ 18 kB/s).
    pub baud: u32,
    /// Longest wait of one read, s (bounds shutdown latency).
    pub read_timeout_s: f64,
    /// First reconnect delay, s (doubles up to `reconnect_max_s`).
    pub reconnect_min_s: f64,
    /// Longest reconnect delay, s.
    pub reconnect_max_s: f64,
}

impl Default for SerialSection {
    fn default() -> Self {
        SerialSection {
            port: "/dev/vectornav".into(),
            baud: 460800,
            read_timeout_s: 0.05,
            reconnect_min_s: 0.1,
            reconnect_max_s: 2.0,
        }
    }
}

/// `[sensor]`: what `--configure` writes.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSection {
    /// Configure the binary outputs on start (spec §6).
    pub configure: bool,
    /// The sensor's ImuRate, Hz: 400 (VN-300), 800 (VN-310); 0 = decide from the model register.
    pub imu_rate_hz: u32,
    /// IMU message rate, Hz (≥ 50; must divide the ImuRate).
    pub imu_output_hz: u32,
    /// Which sensor serial port (1 or 2) is wired to this computer.
    pub sensor_port: u8,
    /// Save the configuration to flash (`$VNWNV`; the cart must stand still).
    pub save: bool,
    /// Reply timeout per command, s.
    pub reply_timeout_s: f64,
    /// Tries per command.
    pub retries: u32,
}

impl Default for SensorSection {
    fn default() -> Self {
        SensorSection {
            configure: false,
            imu_rate_hz: 0,
            imu_output_hz: 100,
            sensor_port: 1,
            save: false,
            reply_timeout_s: 0.5,
            retries: 3,
        }
    }
}

/// `[health]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HealthSection {
    /// No packet for this long → the sensor counts as silent, s.
    pub silence_timeout_s: f64,
}

impl Default for HealthSection {
    fn default() -> Self {
        HealthSection {
            silence_timeout_s: 0.5,
        }
    }
}

/// The whole configuration of `trolley-vn300`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Vn300Config {
    /// Serial port.
    pub serial: SerialSection,
    /// Sensor configuration.
    pub sensor: SensorSection,
    /// Health reporting.
    pub health: HealthSection,
    /// Bus domain.
    pub bus: BusSection,
    /// `[can]` of the other processes: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub can: Option<serde::de::IgnoredAny>,
    /// `[pacmod]` of the other processes: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub pacmod: Option<serde::de::IgnoredAny>,
    /// `[vehicle]` of the other processes: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub vehicle: Option<serde::de::IgnoredAny>,
    /// `[estimator]` of the other processes: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub estimator: Option<serde::de::IgnoredAny>,
    /// `[output]` of the other processes: accepted so that one vehicle file serves every process; ignored here.
    #[doc(hidden)]
    pub output: Option<serde::de::IgnoredAny>,
}

impl Vn300Config {
    /// Checks values; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        if !BAUD_RATES.contains(&self.serial.baud) {
            return Err(format!(
                "serial.baud = {}: not a VN-300 baud rate ({BAUD_RATES:?})",
                self.serial.baud
            ));
        }
        if self.serial.port.is_empty() {
            return Err("serial.port is empty".into());
        }
        for (key, v) in [
            ("serial.read_timeout_s", self.serial.read_timeout_s),
            ("serial.reconnect_min_s", self.serial.reconnect_min_s),
            ("serial.reconnect_max_s", self.serial.reconnect_max_s),
            ("sensor.reply_timeout_s", self.sensor.reply_timeout_s),
            ("health.silence_timeout_s", self.health.silence_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 3600.0) {
                return Err(format!("{key} = {v}: must be a positive number of seconds"));
            }
        }
        if self.serial.read_timeout_s > 0.5 {
            return Err("serial.read_timeout_s must be ≤ 0.5 (shutdown must take < 1 s)".into());
        }
        if ![0, 400, 800].contains(&self.sensor.imu_rate_hz) {
            return Err(format!(
                "sensor.imu_rate_hz = {}: 0 (auto), 400 or 800",
                self.sensor.imu_rate_hz
            ));
        }
        if self.sensor.imu_output_hz < 50 || self.sensor.imu_output_hz > 800 {
            return Err(format!(
                "sensor.imu_output_hz = {}: between 50 and 800",
                self.sensor.imu_output_hz
            ));
        }
        if ![1, 2].contains(&self.sensor.sensor_port) {
            return Err(format!(
                "sensor.sensor_port = {}: 1 or 2",
                self.sensor.sensor_port
            ));
        }
        if self.sensor.retries == 0 {
            return Err("sensor.retries must be ≥ 1".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_the_golf_cart() {
        let c = Vn300Config::default();
        c.validate().unwrap();
        assert_eq!(c.serial.baud, 460800);
        assert_eq!(c.sensor.imu_output_hz, 100);
    }

    #[test]
    fn bad_values_name_the_key() {
        let mut c = Vn300Config::default();
        c.serial.baud = 12345;
        assert!(c.validate().unwrap_err().contains("serial.baud"));
        let mut c = Vn300Config::default();
        c.sensor.sensor_port = 3;
        assert!(c.validate().unwrap_err().contains("sensor.sensor_port"));
        let e = trolley_bus::process::parse_toml::<Vn300Config>("[serial]\nbaud_rate = 5\n")
            .unwrap_err();
        assert!(e.contains("baud_rate"), "{e}");
    }
}
