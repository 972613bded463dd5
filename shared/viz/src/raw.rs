//! The raw inputs of a drive as MCAP channels, so that a recording can be replayed: the VN-300
//! capture's serial chunks and the candump log's CAN frames (`trolley export`), or the inputs
//! and publication instants of the live estimator in the record format (`trolley record
//! --mcap`). JSON messages with a JSON Schema each, so that any MCAP reader decodes them.
//!
//! A chunk or a frame carries exactly what its capture line carries — the host receive time in
//! µs, the port or interface name, the bytes — so that the line is rebuilt from the message
//! ([`SerialChunk::capture_line`], [`CanFrame::candump_line`]) and a replay of the recording
//! reads the same lines as a replay of the capture files.

#[cfg(feature = "foxglove")]
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema};
use serde::{Deserialize, Serialize};
#[cfg(feature = "foxglove")]
use std::sync::Arc;
use trolley_capture::Micros;
use trolley_capture::candump::{self, CanFrame as WireFrame};

/// Topic names of the raw inputs (yours, not Foxglove's).
pub mod topics {
    /// `trolley.SerialChunk`: the VN-300 port's bytes as the capture recorded them.
    pub const VN300: &str = "/trolley/raw/vn300";
    /// `trolley.CanFrame`: the PacMOD bus's frames as candump recorded them.
    pub const CAN: &str = "/trolley/raw/can";
    /// `trolley.RecordEvent`: the live estimator's inputs and publication instants (logged at the
    /// time they were recorded), one
    /// record line each (`trolley_ingest::record`).
    pub const RECORD: &str = "/trolley/record";
}

/// One chunk of the VN-300's serial port: a capture line, or a block of a raw binary file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SerialChunk {
    /// Host receive time of the chunk's last byte, µs since the Unix epoch (CLOCK_REALTIME);
    /// `null` for a block of a raw binary file (the sensor's clock is the only one).
    pub receive_time_us: Option<i64>,
    /// The port's name in the capture (`vn300`).
    pub port: String,
    /// The bytes, base64 in JSON.
    #[serde(with = "base64_bytes")]
    pub data: Vec<u8>,
}

impl SerialChunk {
    /// The capture line of this chunk (no newline); `None` for a raw block.
    pub fn capture_line(&self) -> Option<String> {
        let t = self.receive_time_us?;
        Some(trolley_capture::serial::format_line(
            Micros(t),
            &self.port,
            &self.data,
        ))
    }
}

/// One CAN frame (a candump line).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CanFrame {
    /// Host receive time, µs since the Unix epoch (CLOCK_REALTIME).
    pub receive_time_us: i64,
    /// The interface's name (`can0`).
    pub interface: String,
    /// Arbitration id (11 or 29 bits).
    pub id: u32,
    /// 29-bit id.
    pub extended: bool,
    /// Remote transmission request.
    pub remote: bool,
    /// Error frame.
    pub error: bool,
    /// The data bytes (0–8), base64 in JSON.
    #[serde(with = "base64_bytes")]
    pub data: Vec<u8>,
}

impl CanFrame {
    /// The message of a candump record.
    pub fn from_record(r: &candump::Record) -> Self {
        CanFrame {
            receive_time_us: r.t.0,
            interface: r.iface.clone(),
            id: r.frame.id,
            extended: r.frame.extended,
            remote: r.frame.remote,
            error: r.frame.error,
            data: r.frame.payload().to_vec(),
        }
    }

    /// The candump line of this frame (no newline); `None` for more than 8 data bytes.
    pub fn candump_line(&self) -> Option<String> {
        if self.data.len() > 8 {
            return None;
        }
        let mut data = [0u8; 8];
        data[..self.data.len()].copy_from_slice(&self.data);
        let frame = WireFrame {
            id: self.id,
            extended: self.extended,
            remote: self.remote,
            error: self.error,
            len: self.data.len() as u8,
            data,
        };
        Some(candump::format_line(
            Micros(self.receive_time_us),
            &self.interface,
            &frame,
        ))
    }
}

mod base64_bytes {
    use base64::Engine as _;
    use base64::engine::general_purpose::STANDARD as BASE64;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&BASE64.encode(bytes))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        let text = String::deserialize(d)?;
        BASE64.decode(text).map_err(serde::de::Error::custom)
    }
}

#[cfg(feature = "foxglove")]
mod channels {
    //! The raw-input channels (needs the Foxglove SDK).
    use super::*;

    fn schema(title: &str, schema: serde_json::Value) -> Schema {
        Schema::new(
            title,
            "jsonschema",
            serde_json::to_vec(&schema).unwrap_or_default(),
        )
    }

    fn time_us() -> serde_json::Value {
        serde_json::json!({"type": "integer", "description": "host receive time, µs since the Unix epoch"})
    }

    fn time_us_or_null() -> serde_json::Value {
        serde_json::json!({"type": ["integer", "null"], "description": "host receive time, µs since the Unix epoch; null for raw binary"})
    }

    fn bytes() -> serde_json::Value {
        serde_json::json!({"type": "string", "contentEncoding": "base64"})
    }

    /// The JSON Schema of [`SerialChunk`].
    pub fn serial_chunk_schema() -> Schema {
        schema(
            "trolley.SerialChunk",
            serde_json::json!({
                "title": "trolley.SerialChunk",
                "type": "object",
                "properties": {
                    "receive_time_us": time_us_or_null(),
                    "port": {"type": "string"},
                    "data": bytes(),
                },
                "required": ["receive_time_us", "port", "data"],
            }),
        )
    }

    /// The JSON Schema of [`CanFrame`].
    pub fn can_frame_schema() -> Schema {
        schema(
            "trolley.CanFrame",
            serde_json::json!({
                "title": "trolley.CanFrame",
                "type": "object",
                "properties": {
                    "receive_time_us": time_us(),
                    "interface": {"type": "string"},
                    "id": {"type": "integer", "minimum": 0, "maximum": 536870911u32},
                    "extended": {"type": "boolean"},
                    "remote": {"type": "boolean"},
                    "error": {"type": "boolean"},
                    "data": bytes(),
                },
                "required": ["receive_time_us", "interface", "id", "extended", "remote", "error", "data"],
            }),
        )
    }

    /// The JSON Schema of a record event: one key (`imu`, `gnss`, `ins`, `vehicle`, `publish`)
    /// whose value is the message.
    pub fn record_event_schema() -> Schema {
        let message = serde_json::json!({"type": "object"});
        let one_of: Vec<serde_json::Value> = ["imu", "gnss", "ins", "vehicle", "publish"]
            .iter()
            .map(|k| {
                serde_json::json!({
                    "type": "object",
                    "properties": {*k: message.clone()},
                    "required": [k],
                    "additionalProperties": false,
                })
            })
            .collect();
        schema(
            "trolley.RecordEvent",
            serde_json::json!({"title": "trolley.RecordEvent", "oneOf": one_of}),
        )
    }

    /// The raw-input channels in one Foxglove context; each is made when first logged to, so a
    /// file holds only the channels it has messages on.
    pub struct RawChannels {
        ctx: Arc<Context>,
        vn300: Option<Arc<RawChannel>>,
        can: Option<Arc<RawChannel>>,
        record: Option<Arc<RawChannel>>,
        /// Messages logged.
        pub logged: u64,
    }

    fn channel(ctx: &Arc<Context>, topic: &str, schema: Schema) -> Arc<RawChannel> {
        ChannelBuilder::new(topic)
            .context(ctx)
            .message_encoding("json")
            .schema(schema)
            .build_raw()
            .expect("a JSON channel with a schema")
    }

    /// The MCAP log time of a receive time in µs (clamped at the epoch).
    fn log_time_us(t_us: i64) -> PartialMetadata {
        PartialMetadata {
            log_time: Some(u64::try_from(t_us).unwrap_or(0).saturating_mul(1000)),
        }
    }

    impl RawChannels {
        /// No channel yet, in `ctx`.
        pub fn new(ctx: &Arc<Context>) -> Self {
            RawChannels {
                ctx: ctx.clone(),
                vn300: None,
                can: None,
                record: None,
                logged: 0,
            }
        }

        /// A serial chunk on [`topics::VN300`], logged at its receive time (a raw block at 0).
        pub fn serial(&mut self, c: &SerialChunk) {
            let ctx = &self.ctx;
            let ch = self
                .vn300
                .get_or_insert_with(|| channel(ctx, topics::VN300, serial_chunk_schema()));
            if let Ok(bytes) = serde_json::to_vec(c) {
                ch.log_with_meta(&bytes, log_time_us(c.receive_time_us.unwrap_or(0)));
                self.logged += 1;
            }
        }

        /// A CAN frame on [`topics::CAN`], logged at its receive time.
        pub fn can(&mut self, f: &CanFrame) {
            let ctx = &self.ctx;
            let ch = self
                .can
                .get_or_insert_with(|| channel(ctx, topics::CAN, can_frame_schema()));
            if let Ok(bytes) = serde_json::to_vec(f) {
                ch.log_with_meta(&bytes, log_time_us(f.receive_time_us));
                self.logged += 1;
            }
        }

        /// A record line (`trolley_ingest::record::Event::to_line`) on [`topics::RECORD`], logged
        /// at `log_time_ns` (CLOCK_REALTIME).
        pub fn record(&mut self, line: &str, log_time_ns: u64) {
            let ctx = &self.ctx;
            let ch = self
                .record
                .get_or_insert_with(|| channel(ctx, topics::RECORD, record_event_schema()));
            ch.log_with_meta(
                line.as_bytes(),
                PartialMetadata {
                    log_time: Some(log_time_ns),
                },
            );
            self.logged += 1;
        }
    }
}

#[cfg(feature = "foxglove")]
pub use channels::{RawChannels, can_frame_schema, record_event_schema, serial_chunk_schema};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_serial_chunk_gives_back_its_capture_line() {
        let line = "(1700000000.250000) vn300 FA140E0001";
        let (t, port, data) = trolley_capture::serial::parse_line(line).unwrap();
        let c = SerialChunk {
            receive_time_us: Some(t.0),
            port,
            data,
        };
        let json = serde_json::to_string(&c).unwrap();
        assert_eq!(
            json,
            r#"{"receive_time_us":1700000000250000,"port":"vn300","data":"+hQOAAE="}"#
        );
        let back: SerialChunk = serde_json::from_str(&json).unwrap();
        assert_eq!(back.capture_line().as_deref(), Some(line));
        let raw = SerialChunk {
            receive_time_us: None,
            ..back
        };
        let json = serde_json::to_string(&raw).unwrap();
        assert!(json.contains(r#""receive_time_us":null"#), "{json}");
        assert_eq!(serde_json::from_str::<SerialChunk>(&json).unwrap(), raw);
        assert!(raw.capture_line().is_none());
    }

    #[test]
    fn a_can_frame_gives_back_its_candump_line() {
        for line in [
            "(1700000000.250000) can0 06A#0102030405060708",
            "(1700000000.260000) can1 12345678#DEAD",
            "(1700000000.270000) can0 123#R",
        ] {
            let r = candump::parse_line(line).unwrap();
            let f = CanFrame::from_record(&r);
            let back: CanFrame = serde_json::from_str(&serde_json::to_string(&f).unwrap()).unwrap();
            assert_eq!(back, f);
            let rebuilt = candump::parse_line(&back.candump_line().unwrap()).unwrap();
            assert_eq!(rebuilt, r, "{line}");
        }
    }

    #[test]
    fn more_than_eight_bytes_give_no_candump_line() {
        let f = CanFrame {
            receive_time_us: 0,
            interface: "can0".into(),
            id: 1,
            extended: false,
            remote: false,
            error: false,
            data: vec![0; 9],
        };
        assert!(f.candump_line().is_none());
    }

    #[test]
    fn bad_base64_is_an_error_not_a_panic() {
        let r: Result<SerialChunk, _> =
            serde_json::from_str(r#"{"receive_time_us":1,"port":"p","data":"@@"}"#);
        assert!(r.is_err());
    }
}
