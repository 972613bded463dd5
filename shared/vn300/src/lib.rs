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
//! Conversion to trolley's conventions (ENU, FLU, radians) is not done here: see the
//! `trolley-vn300` driver's `convert` module.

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
