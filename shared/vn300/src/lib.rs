//! The VectorNav VN-300 serial protocol, bytes in and typed values out, without I/O.
//!
//! * [`Framer`]: feed arbitrary chunks of the serial stream, get binary packets and ASCII lines;
//!   resynchronises after noise, false sync bytes, corrupt and truncated packets; counts.
//! * [`Packet`]: every field of every group of the binary output, typed, in wire units
//!   (degrees, NED, FRD body, as the sensor sends them); [`Packet::decode`] and
//!   [`Packet::encode`]; [`PacketView`] walks the fields of a packet without copying.
//! * [`ascii`]: `$VN…` commands with XOR8 or CRC16 checksums, replies, `$VNERR` codes, and the
//!   binary-output registers 75–77.
//!
//! Conversion to trolley's conventions (ENU, FLU, radians) is not done here: see
//! `trolley-ingest`'s `vn300` module.
//!
//! A packet encoded, broken up by noise and a cut, and found again:
//!
//! ```
//! use trolley_vn300_proto::{Common, Framer, Packet};
//!
//! let packet = Packet {
//!     common: Some(Common {
//!         time_startup: Some(1_000_000_000),
//!         ypr: Some([90.0, 1.5, -0.5]),
//!         ..Common::default()
//!     }),
//!     ..Packet::default()
//! };
//! let bytes = packet.encode();
//! let mut stream = vec![0xFA, 0x01, 0x02]; // a false sync byte and noise
//! stream.extend_from_slice(&bytes);
//!
//! let mut framer = Framer::new();
//! let mut found = Vec::new();
//! // Any chunking: here the packet arrives in two reads.
//! for chunk in stream.chunks(7) {
//!     framer.push(chunk, |f| found.extend(f.packet().and_then(|p| p.decode().ok())));
//! }
//! assert_eq!(found, [packet]);
//! assert_eq!(framer.stats().packets, 1);
//! assert!(framer.stats().bytes_skipped >= 3);
//! ```

pub mod ascii;
pub mod crc;
mod fields;
mod framer;
mod groups;
mod packet;
mod wire;

pub use fields::{FieldSize, Group, field_name, field_size};
pub use framer::{Frame, FrameKind, Framer, FramerStats, MAX_PACKET_LEN};
pub use groups::*;
pub use packet::{DecodeError, FieldRef, Packet, PacketView};
