//! The sections of the vehicle file, each with its defaults (those of `deploy/config/`) and
//! its checks; every error message names `section.key`.

use crate::ConfigError;
use serde::Deserialize;

/// Baud rates the VN-300's register 5 accepts.
pub const BAUD_RATES: [u32; 9] = [
    9600, 19200, 38400, 57600, 115200, 128000, 230400, 460800, 921600,
];

/// `key` (seconds) must be a positive number of at most an hour.
fn positive_seconds(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 && v <= 3600.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            key,
            format!("{key} = {v}: must be a positive number of seconds"),
        ))
    }
}

/// `key` must be a number within `lo ..= hi`.
fn within(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            key,
            format!("{key} = {v}: must be within {lo} … {hi}"),
        ))
    }
}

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

impl SerialSection {
    /// Checks the section; the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !BAUD_RATES.contains(&self.baud) {
            return Err(ConfigError::invalid(
                "serial.baud",
                format!(
                    "serial.baud = {}: not a VN-300 baud rate ({BAUD_RATES:?})",
                    self.baud
                ),
            ));
        }
        if self.port.is_empty() {
            return Err(ConfigError::invalid("serial.port", "serial.port is empty"));
        }
        positive_seconds("serial.read_timeout_s", self.read_timeout_s)?;
        positive_seconds("serial.reconnect_min_s", self.reconnect_min_s)?;
        positive_seconds("serial.reconnect_max_s", self.reconnect_max_s)?;
        if self.reconnect_min_s > self.reconnect_max_s {
            return Err(ConfigError::invalid(
                "serial.reconnect_min_s",
                format!(
                    "serial.reconnect_min_s = {} is above serial.reconnect_max_s = {}",
                    self.reconnect_min_s, self.reconnect_max_s
                ),
            ));
        }
        if self.read_timeout_s > 0.5 {
            return Err(ConfigError::invalid(
                "serial.read_timeout_s",
                "serial.read_timeout_s must be ≤ 0.5 (shutdown must take < 1 s)",
            ));
        }
        Ok(())
    }
}

/// `[sensor]`: what `--configure` writes.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSection {
    /// Configure the binary outputs on start (`docs/protocols.md#54-the-golf-cart-configuration`).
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

impl SensorSection {
    /// Checks the section; the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive_seconds("sensor.reply_timeout_s", self.reply_timeout_s)?;
        if ![0, 400, 800].contains(&self.imu_rate_hz) {
            return Err(ConfigError::invalid(
                "sensor.imu_rate_hz",
                format!(
                    "sensor.imu_rate_hz = {}: 0 (auto), 400 or 800",
                    self.imu_rate_hz
                ),
            ));
        }
        if self.imu_output_hz < 50 || self.imu_output_hz > 800 {
            return Err(ConfigError::invalid(
                "sensor.imu_output_hz",
                format!(
                    "sensor.imu_output_hz = {}: between 50 and 800",
                    self.imu_output_hz
                ),
            ));
        }
        if ![1, 2].contains(&self.sensor_port) {
            return Err(ConfigError::invalid(
                "sensor.sensor_port",
                format!("sensor.sensor_port = {}: 1 or 2", self.sensor_port),
            ));
        }
        if self.retries == 0 {
            return Err(ConfigError::invalid(
                "sensor.retries",
                "sensor.retries must be ≥ 1",
            ));
        }
        Ok(())
    }
}

/// `[health]` of the VN-300 driver.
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

impl HealthSection {
    /// Checks the section; the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive_seconds("health.silence_timeout_s", self.silence_timeout_s)
    }
}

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

impl CanSection {
    /// Checks the section; the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.source.is_empty() {
            return Err(ConfigError::invalid("can.source", "can.source is empty"));
        }
        within("can.burst_gap_s", self.burst_gap_s, 1e-4, 0.03)?;
        within("can.read_timeout_s", self.read_timeout_s, 1e-3, 0.5)?;
        within("can.reconnect_s", self.reconnect_s, 1e-3, 60.0)
    }
}

/// `pacmod.protocol`: which PacMOD generation the bus speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProtocolSetting {
    /// Detect it from the ids seen.
    #[default]
    Auto,
    /// PacMOD 2 (DBC 2.0.1).
    Pacmod2,
    /// PacMOD 3 (the DBC version detected or `pacmod.dbc`).
    Pacmod3,
}

impl ProtocolSetting {
    /// The setting of its name (`auto`, `pacmod2`, `pacmod3`), as in the file.
    pub fn parse(name: &str) -> Result<Self, String> {
        use serde::de::value::{Error, StrDeserializer};
        ProtocolSetting::deserialize(StrDeserializer::<Error>::new(name))
            .map_err(|_| format!("{name:?}: auto, pacmod2 or pacmod3"))
    }

    /// Its name in the file.
    pub fn name(self) -> &'static str {
        match self {
            ProtocolSetting::Auto => "auto",
            ProtocolSetting::Pacmod2 => "pacmod2",
            ProtocolSetting::Pacmod3 => "pacmod3",
        }
    }
}

/// `[pacmod]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PacmodSection {
    /// `auto`, `pacmod2` or `pacmod3`.
    pub protocol: ProtocolSetting,
    /// PacMOD 3 DBC version (`3.4`, `12.3`, `14.1`, …); empty = detect.
    pub dbc: String,
    /// Missed periods before a signal is stale.
    pub stale_periods: f64,
}

impl Default for PacmodSection {
    fn default() -> Self {
        PacmodSection {
            protocol: ProtocolSetting::Auto,
            dbc: String::new(),
            stale_periods: 3.0,
        }
    }
}

impl PacmodSection {
    /// Checks the section; the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !self.dbc.is_empty() && trolley_pacmod_proto::Profile::from_dbc(&self.dbc).is_none() {
            return Err(ConfigError::invalid(
                "pacmod.dbc",
                format!("pacmod.dbc = {:?}: not a PacMOD DBC version", self.dbc),
            ));
        }
        within("pacmod.stale_periods", self.stale_periods, 1.0, 100.0)
    }
}

/// When the estimator publishes the pose (`[output] timing`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputTiming {
    /// `rate_hz` on a fixed grid, plus one pose right after each batch of fused inputs
    /// (`publish_on_input`): the lowest latency, irregular periods (≈ 130 Hz, 0.1–15 ms).
    Event,
    /// Exactly `rate_hz` on a fixed grid of the monotonic clock, each pose predicted to its
    /// publish instant: the steady period a fixed-rate control loop expects.
    Fixed,
}

/// `[output]` of the estimator.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// Publish rate, Hz (the pose is predicted to the publish time).
    pub rate_hz: f64,
    /// `event` (default) or `fixed`: see [`OutputTiming`].
    pub timing: OutputTiming,
    /// With `timing = "event"`: also publish right after each batch of fused inputs (default
    /// true; `timing = "fixed"` never does).
    pub publish_on_input: bool,
}

impl Default for OutputSection {
    fn default() -> Self {
        OutputSection {
            rate_hz: 100.0,
            timing: OutputTiming::Event,
            publish_on_input: true,
        }
    }
}

impl OutputSection {
    /// Checks the section; the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.rate_hz.is_finite() && (1.0..=1000.0).contains(&self.rate_hz)) {
            return Err(ConfigError::invalid(
                "output.rate_hz",
                format!("output.rate_hz = {}: within 1 … 1000", self.rate_hz),
            ));
        }
        Ok(())
    }

    /// Whether a pose follows each batch of fused inputs.
    pub fn publishes_on_input(&self) -> bool {
        self.timing == OutputTiming::Event && self.publish_on_input
    }
}

/// `[foxglove]` of `trolley-foxglove`: where the WebSocket server listens.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FoxgloveSection {
    /// `ADDR:PORT` (default `127.0.0.1:8765`, Foxglove's default; loopback only).
    pub listen: String,
    /// Must be true to listen on anything but loopback: the server has no authentication, so
    /// exposing it to a network is an explicit choice (see the threat model).
    pub allow_remote: bool,
    /// Messages queued per WebSocket client before the oldest are dropped (a slow client never
    /// slows anything else).
    pub client_backlog: usize,
    /// The most messages a second the live view sends per source — poses (with their fix,
    /// transforms and motion), INS solutions, vehicle states — Hz; 0 sends every one. A viewer
    /// draws at ≈ 30 frames a second, and every message sent costs the server CPU per client.
    /// GNSS fixes and health always go out whole; MCAP recordings keep everything.
    pub rate_hz: f64,
}

impl Default for FoxgloveSection {
    fn default() -> Self {
        FoxgloveSection {
            listen: "127.0.0.1:8765".into(),
            allow_remote: false,
            client_backlog: 1024,
            rate_hz: 30.0,
        }
    }
}

impl FoxgloveSection {
    /// The address to listen on; the error names the key.
    pub fn address(&self) -> Result<std::net::SocketAddr, ConfigError> {
        let addr: std::net::SocketAddr = self.listen.parse().map_err(|_| {
            ConfigError::invalid(
                "foxglove.listen",
                format!("foxglove.listen = {:?}: not ADDR:PORT", self.listen),
            )
        })?;
        if !addr.ip().is_loopback() && !self.allow_remote {
            return Err(ConfigError::invalid(
                "foxglove.allow_remote",
                format!(
                    "foxglove.listen = {addr} is not loopback: set foxglove.allow_remote = true to expose the unauthenticated server"
                ),
            ));
        }
        if !(16..=1_000_000).contains(&self.client_backlog) {
            return Err(ConfigError::invalid(
                "foxglove.client_backlog",
                format!(
                    "foxglove.client_backlog = {}: within 16 … 1000000",
                    self.client_backlog
                ),
            ));
        }
        if !(0.0..=1000.0).contains(&self.rate_hz) {
            return Err(ConfigError::invalid(
                "foxglove.rate_hz",
                format!(
                    "foxglove.rate_hz = {}: within 0 (every message) … 1000",
                    self.rate_hz
                ),
            ));
        }
        Ok(addr)
    }
}

/// `[process.<name>]`: each service's scheduling — policy, real-time priority, CPU affinity,
/// locked memory (`trolley_bus::realtime::Realtime`; every key optional, the defaults change
/// nothing). Applied by the service at start, before it opens the bus.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProcessSection {
    /// trolley-vn300.
    pub vn300: trolley_bus::realtime::Realtime,
    /// trolley-pacmod.
    pub pacmod: trolley_bus::realtime::Realtime,
    /// trolley-estimator.
    pub estimator: trolley_bus::realtime::Realtime,
    /// trolley-foxglove.
    pub foxglove: trolley_bus::realtime::Realtime,
}

impl ProcessSection {
    /// The settings of `name` (`vn300`, `pacmod`, `estimator`, `foxglove`).
    pub fn of(&self, name: &str) -> Option<&trolley_bus::realtime::Realtime> {
        match name {
            "vn300" => Some(&self.vn300),
            "pacmod" => Some(&self.pacmod),
            "estimator" => Some(&self.estimator),
            "foxglove" => Some(&self.foxglove),
            _ => None,
        }
    }

    /// Applies the settings of `name` to this process; the error (bad configuration) names
    /// the key and what to change.
    pub fn apply(&self, name: &str) -> Result<(), ConfigError> {
        let Some(r) = self.of(name) else {
            return Ok(());
        };
        r.apply(&format!("process.{name}"))
            .map_err(|e| ConfigError::invalid(e.key.clone(), e.to_string()))?;
        Ok(())
    }
}

/// `[link]` of `trolley link run`: iceoryx2's Zenoh link to other hosts.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkSection {
    /// Zenoh configuration (JSON5; deploy/link/zenoh-*.json5). Empty: give `--zenoh-config`
    /// (Zenoh's built-in default scouts every interface by multicast, so there is none).
    pub zenoh_config: String,
    /// Also carry the raw inputs (IMU, GNSS, INS, vehicle state), not only pose and health.
    pub raw: bool,
    /// The link binary; empty: beside `trolley`, then `$PATH`.
    pub bin: String,
    /// How often the link polls, ms: discovery of services and peers, and what sends this
    /// host's samples (10 ms: ≈ 5 ms added on average).
    pub poll_ms: u64,
    /// Also wake the link on every sample published here (`--listener` on the carried
    /// streams' event services): a little lower latency for much more CPU, because the 0.10
    /// link re-reads every service's configuration on each wake-up (docs/deploy.md).
    pub wake_on_publish: bool,
}

impl Default for LinkSection {
    fn default() -> Self {
        LinkSection {
            zenoh_config: String::new(),
            raw: false,
            bin: String::new(),
            poll_ms: 10,
            wake_on_publish: false,
        }
    }
}

impl LinkSection {
    /// Checks the values; the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(1..=1000).contains(&self.poll_ms) {
            return Err(ConfigError::invalid(
                "link.poll_ms",
                format!("link.poll_ms = {}: not in 1 … 1000", self.poll_ms),
            ));
        }
        Ok(())
    }
}
