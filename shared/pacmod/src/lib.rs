//! PacMOD drive-by-wire CAN reports, bytes in and values out, without I/O.
//!
//! * [`Profile`]: one DBC's message map (PacMOD 2 DBC 2.0.1; PacMOD 3 DBC 3.4.1, 12.3.0,
//!   14.1.0), generated from the DBC layouts (`tables.rs`);
//! * [`decode`] / [`encode`]: any report of a profile, Motorola signals, signed, scale and
//!   offset, per-message minimum lengths, 14.x sentinels flagged;
//! * [`Detector`]: tells PacMOD 2 from 3 (and the PacMOD 3 DBC generation) from the ids seen;
//! * [`vehicle`]: the vehicle-level view (steering-wheel and road-wheel angle, speed, gear,
//!   pedals, enable/override/fault) with per-signal receive times and staleness.
//!
//! ```
//! use trolley_pacmod_proto::{Profile, decode, encode};
//!
//! let profile = Profile::Pacmod3V12_3_0;
//! let def = profile.message_named("STEERING_RPT").expect("in the DBC");
//! let frame = encode(def, &[("MANUAL_INPUT", 0.25), ("OUTPUT_VALUE", -1.5)]);
//! let report = decode(profile, def.id, &frame).expect("a report");
//! assert_eq!(report.get("MANUAL_INPUT"), Some(0.25));
//! assert_eq!(report.get("OUTPUT_VALUE"), Some(-1.5));
//! // A frame too short for its id is refused, never read past its end.
//! assert!(decode(profile, def.id, &frame[..2]).is_err());
//! ```

mod codec;
mod defs;
mod detect;
mod tables;
pub mod vehicle;

pub use codec::{DecodeError, MAX_SIGNALS, Report, decode, decode_message, encode, encode_frame};
pub use defs::{MessageDef, MessageKind, Profile, Protocol, SignalDef};
pub use detect::{Detection, Detector};
