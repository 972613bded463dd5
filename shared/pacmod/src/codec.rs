//! Decoding and encoding frames by the tables: one shift and mask per signal.

use crate::defs::{MessageDef, MessageKind, Profile, SignalDef};

/// Most signals one message has in any table.
pub const MAX_SIGNALS: usize = 48;

/// Why a frame was not decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeError {
    /// No message of the profile has this id.
    UnknownId(u16),
    /// A command frame (from the autonomy computer), recognised and skipped.
    Command(u16),
    /// A message of the DBC without a layout here.
    NoLayout(u16),
    /// Shorter than the message's minimum length.
    TooShort {
        /// Id.
        id: u16,
        /// Bytes needed.
        need: u8,
        /// Bytes present.
        got: u8,
    },
}

impl std::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DecodeError::UnknownId(id) => write!(f, "unknown id 0x{id:03X}"),
            DecodeError::Command(id) => write!(f, "command frame 0x{id:03X}"),
            DecodeError::NoLayout(id) => write!(f, "no layout for 0x{id:03X}"),
            DecodeError::TooShort { id, need, got } => {
                write!(f, "0x{id:03X}: {got} bytes, needs {need}")
            }
        }
    }
}

impl std::error::Error for DecodeError {}

/// A decoded report: the message definition and each signal's raw and physical value. Signals
/// beyond the frame's length (allowed by a short minimum length) are absent.
#[derive(Debug, Clone, Copy)]
pub struct Report {
    /// The message.
    pub def: &'static MessageDef,
    raw: [i64; MAX_SIGNALS],
    present: u64,
}

impl Report {
    /// Physical value of signal `i` (raw × scale + offset), if present in the frame.
    #[inline]
    pub fn value_at(&self, i: usize) -> Option<f64> {
        (self.present & (1 << i) != 0).then(|| physical(&self.def.signals[i], self.raw[i]))
    }

    /// Raw value of signal `i`.
    #[inline]
    pub fn raw_at(&self, i: usize) -> Option<i64> {
        (self.present & (1 << i) != 0).then_some(self.raw[i])
    }

    /// Physical value of the signal called `name` (DBC name).
    pub fn get(&self, name: &str) -> Option<f64> {
        self.def.signal(name).and_then(|i| self.value_at(i))
    }

    /// Physical value when present and not a sentinel (RESERVED/ERROR/NOT_AVAIL).
    pub fn valid(&self, name: &str) -> Option<f64> {
        let i = self.def.signal(name)?;
        let raw = self.raw_at(i)?;
        (!self.def.signals[i].sentinels.contains(&raw)).then(|| physical(&self.def.signals[i], raw))
    }

    /// Flag value (non-zero) of the signal called `name`.
    pub fn flag(&self, name: &str) -> Option<bool> {
        self.get(name).map(|v| v != 0.0)
    }

    /// (signal, physical value) for every present signal, in table order.
    pub fn values(&self) -> impl Iterator<Item = (&'static SignalDef, f64)> + '_ {
        self.def
            .signals
            .iter()
            .enumerate()
            .filter_map(|(i, s)| self.value_at(i).map(|v| (s, v)))
    }
}

/// raw × scale + offset, computed as raw / (1/scale) when that is exact (so −1234 × 0.001
/// prints as −1.234).
#[inline]
fn physical(s: &SignalDef, raw: i64) -> f64 {
    let v = if s.inv_scale != 0.0 {
        raw as f64 / s.inv_scale
    } else {
        raw as f64 * s.scale
    };
    v + s.offset
}

#[inline]
fn extract(word: u64, s: &SignalDef) -> i64 {
    let shift = 64 - (s.start as u32 + s.len as u32);
    let mask = if s.len == 64 {
        u64::MAX
    } else {
        (1u64 << s.len) - 1
    };
    let raw = (word >> shift) & mask;
    if s.signed && s.len < 64 && raw & (1 << (s.len - 1)) != 0 {
        (raw | !mask) as i64
    } else {
        raw as i64
    }
}

/// Decodes one frame by `profile`.
#[inline]
pub fn decode(profile: Profile, id: u16, data: &[u8]) -> Result<Report, DecodeError> {
    let Some(def) = profile.message(id) else {
        return Err(if profile.other_messages().iter().any(|(i, _)| *i == id) {
            DecodeError::NoLayout(id)
        } else {
            DecodeError::UnknownId(id)
        });
    };
    if def.kind == MessageKind::Command {
        return Err(DecodeError::Command(id));
    }
    decode_message(def, data)
}

/// Decodes a frame as `def` (reports and commands alike), checking the minimum length.
#[inline]
pub fn decode_message(def: &'static MessageDef, data: &[u8]) -> Result<Report, DecodeError> {
    let id = def.id;
    let len = data.len().min(8);
    if len < def.min_len as usize {
        return Err(DecodeError::TooShort {
            id,
            need: def.min_len,
            got: len as u8,
        });
    }
    let mut bytes = [0u8; 8];
    bytes[..len].copy_from_slice(&data[..len]);
    let word = u64::from_be_bytes(bytes);
    let mut r = Report {
        def,
        raw: [0; MAX_SIGNALS],
        present: 0,
    };
    for (i, s) in def.signals.iter().enumerate() {
        if s.bytes_needed() <= len {
            r.raw[i] = extract(word, s);
            r.present |= 1 << i;
        }
    }
    Ok(r)
}

/// Encodes a message from (DBC signal name, physical value) pairs; signals not given are 0.
/// Values are rounded to the nearest raw step and clamped to the field. Returns the DBC-length
/// data.
pub fn encode(def: &MessageDef, values: &[(&str, f64)]) -> Vec<u8> {
    let mut word = 0u64;
    for (name, value) in values {
        let Some(i) = def.signal(name) else { continue };
        let s = &def.signals[i];
        let raw_f = ((value - s.offset) / s.scale).round();
        let (lo, hi) = if s.signed {
            (-(1i64 << (s.len - 1)), (1i64 << (s.len - 1)) - 1)
        } else {
            (
                0,
                if s.len == 64 {
                    i64::MAX
                } else {
                    (1i64 << s.len) - 1
                },
            )
        };
        let raw = if raw_f.is_nan() {
            0
        } else {
            (raw_f as i64).clamp(lo, hi)
        };
        let mask = (1u64 << s.len) - 1;
        let shift = 64 - (s.start as u32 + s.len as u32);
        word &= !(mask << shift);
        word |= ((raw as u64) & mask) << shift;
    }
    word.to_be_bytes()[..def.dlc.min(8) as usize].to_vec()
}

/// Encodes the message called `name` (DBC name or shared key) of `profile`.
pub fn encode_frame(
    profile: Profile,
    name: &str,
    values: &[(&str, f64)],
) -> Option<(u16, Vec<u8>)> {
    let def = profile.message_named(name)?;
    Some((def.id, encode(def, values)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_examples() {
        let p = Profile::Pacmod3V12_3_0;
        let r = decode(p, 0x22C, &[0x01, 0xFB, 0x2E, 0x09, 0xC4, 0x09, 0xC2, 0x00]).unwrap();
        assert_eq!(r.get("ENABLED"), Some(1.0));
        assert_eq!(r.get("MANUAL_INPUT"), Some(-1.234));
        assert_eq!(r.get("COMMANDED_VALUE"), Some(2.5));
        assert_eq!(r.get("OUTPUT_VALUE"), Some(2.498));
        let s = decode(p, 0x400, &[0xFF, 0x88, 0x01]).unwrap();
        assert_eq!(s.get("VEHICLE_SPEED"), Some(-1.2));
        assert_eq!(s.get("VEHICLE_SPEED_VALID"), Some(1.0));
        let n = decode(Profile::Pacmod3V14_1_0, 0x400, &[0x7F, 0xFF]).unwrap();
        assert_eq!(n.valid("VEHICLE_SPEED"), None, "14.x NOT_AVAIL sentinel");
        // A signed signal whose DBC value table is written unsigned (int16 wheel speed,
        // NOT_AVAIL = 65535): the sentinel matches the sign-extended raw value.
        let w = decode(
            Profile::Pacmod3V14_1_0,
            0x407,
            &[0xFF, 0xFF, 0x00, 0x64, 0, 0, 0, 0],
        )
        .unwrap();
        assert_eq!(w.raw_at(0), Some(-1));
        assert_eq!(
            w.valid("WHEEL_SPD_AXLE_1_LEFT"),
            None,
            "NOT_AVAIL, not −0.01 rad/s"
        );
        assert_eq!(w.valid("WHEEL_SPD_AXLE_1_RIGHT"), Some(1.0));
        let b = decode(p, 0x204, &[0x02, 0x01, 0x90, 0x00, 0x00, 0x01, 0x90, 0x00]).unwrap();
        assert_eq!(
            (
                b.flag("OVERRIDE_ACTIVE"),
                b.get("MANUAL_INPUT"),
                b.get("OUTPUT_VALUE")
            ),
            (Some(true), Some(0.4), Some(0.4))
        );
        let m = decode(
            Profile::Pacmod2V2_0_1,
            0x06E,
            &[0x07, 0x15, 0, 0, 0x07, 0x15, 0, 0],
        )
        .unwrap();
        assert_eq!(
            (m.get("MANUAL_INPUT"), m.get("OUTPUT_VALUE")),
            (Some(1.813), Some(1.813))
        );
    }

    #[test]
    fn short_unknown_and_command_frames_are_refused() {
        let p = Profile::Pacmod3V12_3_0;
        assert_eq!(
            decode(p, 0x22C, &[1, 0, 0x10]).unwrap_err(),
            DecodeError::TooShort {
                id: 0x22C,
                need: 7,
                got: 3
            }
        );
        assert_eq!(
            decode(p, 0x5A5, &[0; 8]).unwrap_err(),
            DecodeError::UnknownId(0x5A5)
        );
        assert_eq!(
            decode(p, 0x12C, &[0; 5]).unwrap_err(),
            DecodeError::Command(0x12C)
        );
        // A 2-byte speed frame decodes the speed but not VALID.
        let s = decode(p, 0x400, &[0x01, 0xBF]).unwrap();
        assert_eq!(s.get("VEHICLE_SPEED"), Some(4.47));
        assert_eq!(s.get("VEHICLE_SPEED_VALID"), None);
    }

    #[test]
    fn encode_round_trips_every_message_of_every_profile() {
        for p in Profile::ALL {
            for def in p.messages() {
                let values: Vec<(&str, f64)> = def
                    .signals
                    .iter()
                    .enumerate()
                    .map(|(i, s)| {
                        let raw = if s.signed {
                            -((i as i64 % 3) + 1)
                        } else {
                            (i as i64 * 7) % (1 << s.len.min(8))
                        };
                        (s.name, raw as f64 * s.scale + s.offset)
                    })
                    .collect();
                let data = encode(def, &values);
                let mut padded = data.clone();
                padded.resize(8, 0);
                match decode(p, def.id, &padded) {
                    Ok(r) => {
                        for (name, v) in &values {
                            let got = r.get(name).unwrap();
                            assert!(
                                (got - v).abs() < 1e-9,
                                "{p:?} {} {name}: {got} != {v}",
                                def.name
                            );
                        }
                    }
                    Err(DecodeError::Command(_)) => assert_eq!(def.kind, MessageKind::Command),
                    Err(e) => panic!("{p:?} {}: {e}", def.name),
                }
            }
        }
    }
}
