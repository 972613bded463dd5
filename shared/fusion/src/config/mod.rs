//! Estimator and vehicle configuration: `[estimator]` and its sub-tables, `[vehicle]` and
//! `[vehicle.mounts]`. Every key is defined once in its section's table ([`keys`]) with its
//! unit, range, default and doc; [`FusionConfig::validate`] checks the ranges from the tables
//! and the rules between keys by hand.
//!
//! Before the sub-tables, every estimator key was a flat key of `[estimator]` (`q_accel`,
//! `ins_white_sigma_m`, `wheelbase_m`, `gnss_lever_arm_m`, …). Those names are still read, and
//! [`FusionConfig::renamed`] lists each one used with the key that replaces it, for a warning.

pub mod keys;
mod sections;

pub use sections::{
    DatumSection, GatingSection, GeometrySection, GnssSection, ImuSection, InsSection,
    LatencySection, Mounts, ProcessNoiseSection, StationarySection, SteeringMapKind, TimingSection,
    VehicleModelSection, VehicleSection,
};

use crate::section;
use keys::{KeyValue, Range, ReadValue, Row, Value};
use serde::Deserialize;
use serde::de::MapAccess;

/// `mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeSetting {
    /// The best mode the live inputs support, switching at run time.
    Auto,
    /// VN-300 INS + vehicle model.
    Ins,
    /// Raw GNSS (+ compass heading) + IMU + vehicle model.
    Raw,
    /// Vehicle model + IMU only.
    DeadReckoning,
}

/// A name that is not one of an enumerated setting's.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownName {
    /// What was given.
    pub given: String,
    /// The names it may be.
    pub expected: &'static str,
}

impl std::fmt::Display for UnknownName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}: {}", self.given, self.expected)
    }
}

impl std::error::Error for UnknownName {}

impl ModeSetting {
    /// The mode of its configuration name (`auto`, `ins`, `raw`, `dead_reckoning`).
    pub fn parse(name: &str) -> Result<Self, UnknownName> {
        // Through serde, so that the names are the configuration file's (`rename_all`).
        use serde::de::value::{Error, StrDeserializer};
        ModeSetting::deserialize(StrDeserializer::<Error>::new(name)).map_err(|_| UnknownName {
            given: name.to_string(),
            expected: "auto, ins, raw or dead_reckoning",
        })
    }

    /// The configuration name.
    pub fn name(self) -> &'static str {
        match self {
            ModeSetting::Auto => "auto",
            ModeSetting::Ins => "ins",
            ModeSetting::Raw => "raw",
            ModeSetting::DeadReckoning => "dead_reckoning",
        }
    }
}

impl ReadValue for ModeSetting {
    fn read<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        ModeSetting::deserialize(d)
    }
}

impl KeyValue for ModeSetting {
    fn value(&self) -> Value<'_> {
        Value::Name(self.name())
    }
}

/// `dimensions`: which filter runs (written `2` or `3` in the configuration file).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dimensions {
    /// 2: the planar filter (position, heading, speed, yaw rate).
    Planar,
    /// 3: the strapdown filter (position, velocity, attitude, IMU biases; the IMU as control
    /// input).
    Spatial,
}

impl Dimensions {
    /// The setting of its number (2 or 3).
    pub fn from_number(n: u8) -> Option<Self> {
        match n {
            2 => Some(Dimensions::Planar),
            3 => Some(Dimensions::Spatial),
            _ => None,
        }
    }

    /// 2 or 3.
    pub fn number(self) -> u8 {
        match self {
            Dimensions::Planar => 2,
            Dimensions::Spatial => 3,
        }
    }
}

impl std::fmt::Display for Dimensions {
    /// `2` or `3`, as in the configuration file.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.number())
    }
}

impl<'de> Deserialize<'de> for Dimensions {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let n = i64::deserialize(d)?;
        u8::try_from(n)
            .ok()
            .and_then(Dimensions::from_number)
            .ok_or_else(|| {
                serde::de::Error::custom(format!("{n}: must be 2 (planar) or 3 (strapdown)"))
            })
    }
}

impl serde::Serialize for Dimensions {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u8(self.number())
    }
}

impl ReadValue for Dimensions {
    fn read<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Dimensions::deserialize(d)
    }
}

impl KeyValue for Dimensions {
    fn value(&self) -> Value<'_> {
        Value::Integer(self.number() as i64)
    }
}

/// A configuration value that is out of range or inconsistent with another: the key
/// (`estimator.…`, or the flag that set it) and a one-line message naming it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InvalidSetting {
    /// The dotted key (or flag).
    pub key: String,
    /// What is wrong, naming the key.
    pub message: String,
}

impl InvalidSetting {
    /// `key` is wrong: `message` says how (and names it).
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        InvalidSetting {
            key: key.into(),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for InvalidSetting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for InvalidSetting {}

/// A flat `[estimator]` key of before the sub-tables that a file used: its name and the key
/// that replaces it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Renamed {
    /// The flat key, as written (`estimator.q_accel`).
    pub old: String,
    /// The key that replaces it (`estimator.process_noise.accel`).
    pub new: String,
}

/// The flat keys a file used ([`FusionConfig::renamed`]). Two configurations with the same
/// values are equal however their keys were spelled.
#[derive(Debug, Clone, Default)]
pub struct RenamedKeys(pub Vec<Renamed>);

impl PartialEq for RenamedKeys {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

section! {
    /// The estimator: which filter, in which mode.
    pub struct FusionConfig = "estimator" {
        /// auto | ins | raw | dead_reckoning: the best mode the inputs support (switching at run time), the VN-300's INS with the vehicle model, raw GNSS with the IMU and the vehicle model, or the vehicle model and the IMU alone.
        mode: ModeSetting = ModeSetting::Auto, "", Range::Any;
        /// 2: the planar filter (position, heading, speed, yaw rate); 3: the strapdown filter (position, velocity, attitude, IMU biases; the IMU as control input).
        dimensions: Dimensions = Dimensions::Planar, "", Range::Any;
    }
    tables {
        /// `[estimator.datum]`.
        datum: DatumSection,
        /// `[estimator.timing]`.
        timing: TimingSection,
        /// `[estimator.latency]`.
        latency: LatencySection,
        /// `[estimator.gating]`.
        gating: GatingSection,
        /// `[estimator.process_noise]`.
        process_noise: ProcessNoiseSection,
        /// `[estimator.imu]`.
        imu: ImuSection,
        /// `[estimator.vehicle_model]`.
        vehicle_model: VehicleModelSection,
        /// `[estimator.gnss]`.
        gnss: GnssSection,
        /// `[estimator.ins]`.
        ins: InsSection,
        /// `[estimator.stationary]`.
        stationary: StationarySection,
        /// `[estimator.geometry]`.
        geometry: GeometrySection,
    }
    also {
        /// The vehicle (`[vehicle]` and `[vehicle.mounts]`, tables of their own in the file).
        vehicle: VehicleSection,
        /// The flat keys of before the sub-tables this configuration was read with.
        renamed: RenamedKeys,
    }
}

impl FusionConfig {
    /// The flat `[estimator]` keys of before the sub-tables that this configuration was read
    /// with, each with the key that replaces it.
    pub fn renamed(&self) -> &[Renamed] {
        &self.renamed.0
    }

    /// Every key of the estimator's and the vehicle's tables, in the file's order, with the
    /// defaults.
    pub fn key_table() -> Vec<Row> {
        FusionConfig::default().rows()
    }

    /// Every key of the estimator's and the vehicle's tables, in the file's order: this
    /// configuration's values and the defaults. The vehicle's first, as the files list them.
    pub fn rows(&self) -> Vec<Row> {
        let mut rows = self.vehicle.all_rows();
        rows.extend(self.all_rows());
        rows
    }

    /// The number behind a scalar number key (`estimator.process_noise.accel`), to read or
    /// move (`trolley tune`); `None` for any other key.
    pub fn number_mut(&mut self, path: &str) -> Option<&mut f64> {
        if let Some(rest) = path.strip_prefix("estimator.") {
            self.number_at(rest)
        } else {
            self.vehicle.number_at(path.strip_prefix("vehicle.")?)
        }
    }

    /// The number behind a scalar number key.
    pub fn number(&self, path: &str) -> Option<f64> {
        self.clone().number_mut(path).map(|v| *v)
    }

    /// Checks values against the key tables and the rules between keys; the error names the
    /// key.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        self.check_all()?;
        self.vehicle.check_all()?;
        let st = &self.stationary;
        if st.moving_speed < st.speed {
            return Err(InvalidSetting::new(
                "estimator.stationary.moving_speed",
                "estimator.stationary.moving_speed must be ≥ estimator.stationary.speed (hysteresis)",
            ));
        }
        match (self.datum.lat_deg, self.datum.lon_deg) {
            (Some(la), Some(lo)) if !(la.abs() <= 90.0 && lo.abs() <= 180.0) => {
                // (NaN fails both comparisons and lands here too.)
                Err(InvalidSetting::new(
                    "estimator.datum.lat_deg",
                    format!("estimator.datum.lat_deg/lon_deg = {la}, {lo}: out of range"),
                ))
            }
            (Some(_), None) | (None, Some(_)) => Err(InvalidSetting::new(
                "estimator.datum.lat_deg",
                "estimator.datum.lat_deg and estimator.datum.lon_deg go together",
            )),
            _ => Ok(()),
        }
    }

    /// The sensors' mounts as frames for a viewer: `(frame, [x, y, z])`, m FLU from the
    /// reference point — `gnss_a` (primary antenna), `ins` (the INS output point), `imu`.
    pub fn mounts(&self) -> [(&'static str, [f64; 3]); 3] {
        let m = &self.vehicle.mounts;
        [("gnss_a", m.gnss_m), ("ins", m.ins_m), ("imu", m.imu_m)]
    }

    /// Applies the `--mode` and `--dimensions` flags of `trolley-estimator` and `trolley
    /// replay` (validate afterwards); errors name the flag that set a bad value.
    pub fn apply_flags(
        &mut self,
        mode: Option<&str>,
        dimensions: Option<u8>,
    ) -> Result<(), InvalidSetting> {
        if let Some(m) = mode {
            self.mode = ModeSetting::parse(m)
                .map_err(|e| InvalidSetting::new("--mode", format!("--mode {e}")))?;
        }
        if let Some(d) = dimensions {
            self.dimensions = Dimensions::from_number(d).ok_or_else(|| {
                InvalidSetting::new(
                    "--dimensions",
                    format!("--dimensions = {d}: must be 2 (planar) or 3 (strapdown)"),
                )
            })?;
        }
        Ok(())
    }

    /// The input's time of validity: host receive time minus the configured latency of its
    /// sensor (the speed and steering parts of a vehicle report each their own).
    pub fn validity_time(&self, input: &trolley_msgs::Input) -> trolley_msgs::Nanos {
        use trolley_msgs::{Input, Nanos, Signal};
        let latency = match input {
            Input::Vehicle(m) if m.reports(Signal::Speed) => self.latency.speed_s,
            Input::Vehicle(_) => self.latency.steering_s,
            Input::Gnss(_) => self.latency.gnss_s,
            _ => 0.0,
        };
        Nanos(input.header().host_mono_ns).saturating_sub(Nanos::from_secs(latency))
    }

    /// A vehicle report whose speed and steering have different latencies, as two inputs:
    /// the speed part (steering bit cleared) and the steering part (speed bit cleared), each
    /// applied at its own time of validity. Other inputs come back whole.
    pub fn split(
        &self,
        input: &trolley_msgs::Input,
    ) -> (trolley_msgs::Input, Option<trolley_msgs::Input>) {
        use trolley_msgs::{Input, Signal};
        let (speed, steering) = (Signal::Speed.bit(), Signal::Steering.bit());
        match input {
            Input::Vehicle(m)
                if m.header.valid & speed != 0
                    && m.header.valid & steering != 0
                    && self.latency.speed_s != self.latency.steering_s =>
            {
                let (mut a, mut b) = (*m, *m);
                a.header.valid &= !steering;
                b.header.valid &= !speed;
                (Input::Vehicle(a), Some(Input::Vehicle(b)))
            }
            _ => (*input, None),
        }
    }

    /// An IMU sample corrected with the configured calibration: (A·(f − b), ω − b_g), turned
    /// from the VN-300's frame into the vehicle's when it is mounted yawed
    /// (`vehicle.mounts.ins_yaw_rad`), body FLU.
    pub fn correct_imu(&self, accel: [f64; 3], gyro: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        self.correct_imu_turned(accel, gyro, self.vehicle.mounts.ins_yaw_rad)
    }

    /// [`FusionConfig::correct_imu`] with the VN-300 mounted yawed by `yaw` (rad).
    pub fn correct_imu_turned(
        &self,
        accel: [f64; 3],
        gyro: [f64; 3],
        yaw: f64,
    ) -> ([f64; 3], [f64; 3]) {
        let imu = &self.imu;
        let a = &imu.accel_matrix;
        let d: [f64; 3] = std::array::from_fn(|k| accel[k] - imu.accel_bias_mps2[k]);
        let f = std::array::from_fn(|r| a[r][0] * d[0] + a[r][1] * d[1] + a[r][2] * d[2]);
        let w = std::array::from_fn(|k| gyro[k] - imu.gyro_bias_rad_s[k]);
        if yaw == 0.0 {
            return (f, w);
        }
        let (s, c) = yaw.sin_cos();
        let turn = |v: [f64; 3]| [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]];
        (turn(f), turn(w))
    }

    /// Reads a flat `[estimator]` key of before the sub-tables into the key that replaces it,
    /// and notes the rename. False when `name` is not one.
    fn read_other<'de, A: MapAccess<'de>>(
        &mut self,
        name: &str,
        map: &mut A,
    ) -> Result<bool, A::Error> {
        let new = if self.datum.read_legacy(name, map)? {
            DatumSection::new_key_of(name)
        } else if self.timing.read_legacy(name, map)? {
            TimingSection::new_key_of(name)
        } else if self.gating.read_legacy(name, map)? {
            GatingSection::new_key_of(name)
        } else if self.latency.read_legacy(name, map)? {
            LatencySection::new_key_of(name)
        } else if self.process_noise.read_legacy(name, map)? {
            ProcessNoiseSection::new_key_of(name)
        } else if self.imu.read_legacy(name, map)? {
            ImuSection::new_key_of(name)
        } else if self.vehicle_model.read_legacy(name, map)? {
            VehicleModelSection::new_key_of(name)
        } else if self.gnss.read_legacy(name, map)? {
            GnssSection::new_key_of(name)
        } else if self.ins.read_legacy(name, map)? {
            InsSection::new_key_of(name)
        } else if self.stationary.read_legacy(name, map)? {
            StationarySection::new_key_of(name)
        } else if self.vehicle.read_legacy(name, map)? {
            VehicleSection::new_key_of(name)
        } else if let Some(new) = self.vehicle.mounts.read_flat(name, map)? {
            new
        } else {
            return Ok(false);
        };
        self.renamed.0.push(Renamed {
            old: format!("estimator.{name}"),
            new,
        });
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<FusionConfig, toml::de::Error> {
        toml::from_str(text)
    }

    #[test]
    fn defaults_valid_bad_values_named() {
        FusionConfig::default().validate().unwrap();
        let mut c = FusionConfig::default();
        c.vehicle.wheelbase_m = -1.0;
        let e = c.validate().unwrap_err();
        assert_eq!(e.key, "vehicle.wheelbase_m");
        assert!(e.message.contains("vehicle.wheelbase_m = -1"), "{e}");
        let mut c = FusionConfig::default();
        c.datum.lat_deg = Some(40.0);
        assert!(c.validate().is_err());
        let mut c = FusionConfig::default();
        c.imu.accel_matrix[1][1] = f64::NAN;
        let e = c.validate().unwrap_err();
        assert!(
            e.message.contains("estimator.imu.accel_matrix[1][1]"),
            "{e}"
        );
        assert_eq!(e.key, "estimator.imu.accel_matrix");
        let mut c = FusionConfig::default();
        c.gating.gate_p = 0.5;
        assert_eq!(c.validate().unwrap_err().key, "estimator.gating.gate_p");
    }

    #[test]
    fn mode_names_parse_as_in_the_configuration() {
        assert_eq!(
            ModeSetting::parse("dead_reckoning"),
            Ok(ModeSetting::DeadReckoning)
        );
        assert_eq!(ModeSetting::parse("ins"), Ok(ModeSetting::Ins));
        let e = ModeSetting::parse("Raw").unwrap_err().to_string();
        assert!(e.contains("\"Raw\"") && e.contains("dead_reckoning"), "{e}");
    }

    #[test]
    fn imu_correction_is_a_times_f_minus_b() {
        let mut c = FusionConfig::default();
        c.imu.gyro_bias_rad_s = [0.1, 0.0, -0.01];
        c.imu.accel_bias_mps2 = [0.5, 0.0, 0.0];
        c.imu.accel_matrix = [[1.0, 0.1, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]];
        let (f, w) = c.correct_imu([1.5, 1.0, 9.8], [0.1, 0.2, 0.0]);
        assert_eq!(f, [1.1, 2.0, 9.8]);
        assert_eq!(w, [0.0, 0.2, 0.01]);
        assert_eq!(
            FusionConfig::default().correct_imu([1.0, 2.0, 3.0], [4.0, 5.0, 6.0]),
            ([1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
        );
    }

    #[test]
    fn sub_tables_and_the_flat_keys_of_before_give_the_same_configuration() {
        let nested = parse(
            "mode = \"ins\"\n[process_noise]\naccel = 0.5\n[ins]\nwhite_sigma_m = 0.03\n[latency]\nsteering_s = 0.04\n",
        )
        .unwrap();
        let flat = parse(
            "mode = \"ins\"\nq_accel = 0.5\nins_white_sigma_m = 0.03\nsteering_latency_s = 0.04\nwheelbase_m = 2.5\ngnss_lever_arm_m = [1.5, -0.2]\ngnss_lever_arm_up_m = 1.8\n",
        )
        .unwrap();
        assert_eq!(nested.process_noise.accel, 0.5);
        assert_eq!(flat.process_noise, nested.process_noise);
        assert_eq!(flat.ins, nested.ins);
        assert_eq!(flat.latency, nested.latency);
        assert_eq!(flat.vehicle.wheelbase_m, 2.5);
        assert_eq!(flat.vehicle.mounts.gnss_m, [1.5, -0.2, 1.8]);
        assert!(nested.renamed().is_empty());
        let renamed: Vec<(&str, &str)> = flat
            .renamed()
            .iter()
            .map(|r| (r.old.as_str(), r.new.as_str()))
            .collect();
        assert!(renamed.contains(&("estimator.q_accel", "estimator.process_noise.accel")));
        assert!(renamed.contains(&("estimator.wheelbase_m", "vehicle.wheelbase_m")));
        assert!(renamed.contains(&("estimator.gnss_lever_arm_up_m", "vehicle.mounts.gnss_m[2]")));
    }

    #[test]
    fn unknown_keys_and_bad_lengths_are_refused() {
        let e = parse("q_acel = 1.0\n").unwrap_err().to_string();
        assert!(e.contains("q_acel"), "{e}");
        let e = parse("[ins]\nwhite = 1.0\n").unwrap_err().to_string();
        assert!(e.contains("white"), "{e}");
        assert!(parse("gnss_lever_arm_m = [1.0, 0.5, 7.0]\n").is_err());
        assert!(parse("[imu]\naccel_bias_mps2 = [1.0]\n").is_err());
        assert!(
            parse("[imu]\naccel_matrix = [[1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n")
                .is_err()
        );
        assert!(parse("dimensions = 4\n").is_err());
    }

    #[test]
    fn every_key_is_in_the_table_once_with_a_doc_and_every_flat_key_maps_to_one() {
        let rows = FusionConfig::key_table();
        let mut paths: Vec<String> = rows.iter().map(|r| r.path()).collect();
        let n = paths.len();
        paths.sort();
        paths.dedup();
        assert_eq!(paths.len(), n, "a key twice");
        assert!(
            rows.iter().all(|r| !r.doc.is_empty()),
            "a key without a doc"
        );
        // Every flat key of before is read, into the key the table names.
        for r in rows
            .iter()
            .filter(|r| r.legacy.is_some() && !r.default.is_empty())
        {
            let old = r.legacy.unwrap();
            let c =
                parse(&format!("{old} = {}\n", r.default)).unwrap_or_else(|e| panic!("{old}: {e}"));
            assert_eq!(c.renamed()[0].new, r.path(), "{old}");
        }
        // The number accessor finds every scalar number key.
        let mut c = FusionConfig::default();
        for r in &rows {
            if r.default.parse::<f64>().is_ok() && !r.unit.is_empty() && !r.default.contains('[') {
                assert!(c.number_mut(&r.path()).is_some(), "{}", r.path());
            }
        }
        assert_eq!(c.number("estimator.process_noise.accel"), Some(1.0));
        assert_eq!(c.number("estimator.nope"), None);
    }
}
