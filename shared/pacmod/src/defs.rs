//! Message and signal definitions, and the profiles (one per DBC).

use crate::tables;

/// Report or command (the driver reads reports and recognises commands only to skip them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageKind {
    /// `*_RPT`: sent by PacMOD.
    Report,
    /// `*_CMD`: sent by the autonomy computer.
    Command,
}

/// One signal: Motorola (big-endian) bit field, physical = raw × scale + offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalDef {
    /// DBC name (`MANUAL_INPUT`).
    pub name: &'static str,
    /// Lower-case name (JSON key).
    pub key: &'static str,
    /// Offset of the most significant bit when the frame is read as a big-endian bit string.
    pub start: u8,
    /// Length in bits.
    pub len: u8,
    /// Two's complement.
    pub signed: bool,
    /// Scale.
    pub scale: f64,
    /// 1 / scale when that is a whole number (exact decimal results), else 0.
    pub inv_scale: f64,
    /// Offset.
    pub offset: f64,
    /// Unit as the DBC writes it (sometimes wrong:
    /// `docs/protocols.md#81-units-the-dbc-writes-wrongly`).
    pub unit: &'static str,
    /// Raw values that mean RESERVED / ERROR / NOT_AVAIL (DBC 14.x) or an error enumerator.
    pub sentinels: &'static [i64],
}

impl SignalDef {
    /// True for one-bit flags (printed as booleans).
    pub fn is_flag(&self) -> bool {
        self.len == 1 && self.scale == 1.0 && self.offset == 0.0
    }

    /// Bytes the signal needs in a frame.
    pub fn bytes_needed(&self) -> usize {
        (self.start as usize + self.len as usize).div_ceil(8)
    }
}

/// One message of a DBC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MessageDef {
    /// 11-bit id.
    pub id: u16,
    /// DBC name (`STEERING_RPT_1`).
    pub name: &'static str,
    /// Name shared across generations where the meaning is the same (`steering_rpt`).
    pub key: &'static str,
    /// DLC in the DBC.
    pub dlc: u8,
    /// Period in the DBC, ms (0 = not given; ≈ 33 on the bus).
    pub cycle_ms: u16,
    /// Report or command.
    pub kind: MessageKind,
    /// Shortest frame accepted (firmware may send short DLCs or pad;
    /// `docs/protocols.md#112-shortest-frames`).
    pub min_len: u8,
    /// The signals.
    pub signals: &'static [SignalDef],
}

impl MessageDef {
    /// The signal named `name`.
    pub fn signal(&self, name: &str) -> Option<usize> {
        self.signals.iter().position(|s| s.name == name)
    }
}

/// PacMOD generation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// PacMOD 2 (ids 0x063–0x091).
    Pacmod2,
    /// PacMOD 3 (ids 0x010–0x4xx).
    Pacmod3,
}

/// A DBC: the message map used to decode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Profile {
    /// PacMOD 2, DBC as_pacmod_v2 2.0.1.
    Pacmod2V2_0_1,
    /// PacMOD 3, DBC 3.4.x (also 4.x: same core layouts; COMMAND_TIMEOUT absent before 3.4.1.1).
    Pacmod3V3_4_1,
    /// PacMOD 3, DBC 12.3.0 (also 5.0–13.x: same core layouts and VALID bit).
    Pacmod3V12_3_0,
    /// PacMOD 3, DBC 14.1.0 (also 14.0: no VALID bit, sentinels, no YAW_RATE_RPT).
    Pacmod3V14_1_0,
}

impl Profile {
    /// Every profile.
    pub const ALL: [Profile; 4] = [
        Profile::Pacmod2V2_0_1,
        Profile::Pacmod3V3_4_1,
        Profile::Pacmod3V12_3_0,
        Profile::Pacmod3V14_1_0,
    ];

    /// The generation.
    pub fn protocol(self) -> Protocol {
        match self {
            Profile::Pacmod2V2_0_1 => Protocol::Pacmod2,
            _ => Protocol::Pacmod3,
        }
    }

    /// The DBC version string.
    pub fn dbc(self) -> &'static str {
        match self {
            Profile::Pacmod2V2_0_1 => "2.0.1",
            Profile::Pacmod3V3_4_1 => "3.4.1",
            Profile::Pacmod3V12_3_0 => "12.3.0",
            Profile::Pacmod3V14_1_0 => "14.1.0",
        }
    }

    /// The profile for a DBC version (`"2"`, `"2.0.1"`, `"3.4"`, `"12.3.0"`, `"14"`, …).
    pub fn from_dbc(v: &str) -> Option<Profile> {
        let major: u32 = v.split('.').next()?.parse().ok()?;
        Some(match major {
            2 => Profile::Pacmod2V2_0_1,
            3 | 4 => Profile::Pacmod3V3_4_1,
            5..=13 => Profile::Pacmod3V12_3_0,
            14 => Profile::Pacmod3V14_1_0,
            _ => return None,
        })
    }

    /// The messages with layouts, sorted by id.
    pub fn messages(self) -> &'static [MessageDef] {
        match self {
            Profile::Pacmod2V2_0_1 => tables::PACMOD2_2_0_1,
            Profile::Pacmod3V3_4_1 => tables::PACMOD3_3_4_1,
            Profile::Pacmod3V12_3_0 => tables::PACMOD3_12_3_0,
            Profile::Pacmod3V14_1_0 => tables::PACMOD3_14_1_0,
        }
    }

    /// Messages of the DBC without a layout here.
    pub fn other_messages(self) -> &'static [(u16, &'static str)] {
        match self {
            Profile::Pacmod2V2_0_1 => tables::PACMOD2_2_0_1_OTHER,
            Profile::Pacmod3V3_4_1 => tables::PACMOD3_3_4_1_OTHER,
            Profile::Pacmod3V12_3_0 => tables::PACMOD3_12_3_0_OTHER,
            Profile::Pacmod3V14_1_0 => tables::PACMOD3_14_1_0_OTHER,
        }
    }

    /// The message with this id.
    #[inline]
    pub fn message(self, id: u16) -> Option<&'static MessageDef> {
        let m = self.messages();
        m.binary_search_by_key(&id, |d| d.id).ok().map(|i| &m[i])
    }

    /// The message called `name` (DBC name or shared key).
    pub fn message_named(self, name: &str) -> Option<&'static MessageDef> {
        self.messages()
            .iter()
            .find(|m| m.name == name || m.key == name)
    }

    /// Ids of the reports (for exact-id socket filters).
    pub fn report_ids(self) -> impl Iterator<Item = u16> {
        self.messages()
            .iter()
            .filter(|m| m.kind == MessageKind::Report)
            .map(|m| m.id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_are_sorted_and_sane() {
        for p in Profile::ALL {
            let m = p.messages();
            assert!(
                m.windows(2).all(|w| w[0].id < w[1].id),
                "{p:?} sorted, unique"
            );
            for d in m {
                let all_signals = d
                    .signals
                    .iter()
                    .map(|s| s.bytes_needed())
                    .max()
                    .unwrap_or(0);
                // A frame of the message's DLC decodes; the minimum is a subset of the signals.
                assert!(
                    d.min_len <= d.dlc && d.dlc <= 8,
                    "{p:?} {}: min_len {} > dlc {}",
                    d.name,
                    d.min_len,
                    d.dlc
                );
                assert!(
                    d.min_len as usize <= all_signals,
                    "{p:?} {}: min_len {} beyond its signals ({all_signals} bytes)",
                    d.name,
                    d.min_len
                );
                assert!(
                    d.signals.is_empty() || d.min_len >= 1,
                    "{p:?} {}: a message with signals needs at least one byte",
                    d.name
                );
                let mut bits = 0u64;
                for s in d.signals {
                    assert!(s.len >= 1 && s.len <= 32, "{} {}", d.name, s.name);
                    assert!(
                        s.bytes_needed() <= d.dlc as usize,
                        "{p:?} {} {}: needs {} bytes, DLC {}",
                        d.name,
                        s.name,
                        s.bytes_needed(),
                        d.dlc
                    );
                    // No two signals share a bit (big-endian bit string, bit 0 = MSB of byte 0).
                    let mask = (u64::MAX >> (64 - s.len)) << (64 - s.start as u32 - s.len as u32);
                    assert_eq!(bits & mask, 0, "{p:?} {} {}: overlaps", d.name, s.name);
                    bits |= mask;
                    // Sentinels in the decoder's raw domain (sign-extended for signed signals).
                    let (lo, hi) = if s.signed {
                        (-(1i64 << (s.len - 1)), 1i64 << (s.len - 1))
                    } else {
                        (0, 1i64 << s.len)
                    };
                    for &v in s.sentinels {
                        assert!(
                            (lo..hi).contains(&v),
                            "{p:?} {} {}: sentinel {v} never decodes",
                            d.name,
                            s.name
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn core_reports_exist_in_every_pacmod3_profile() {
        for p in [
            Profile::Pacmod3V3_4_1,
            Profile::Pacmod3V12_3_0,
            Profile::Pacmod3V14_1_0,
        ] {
            for id in [0x010, 0x200, 0x204, 0x228, 0x22C, 0x400] {
                assert!(p.message(id).is_some(), "{p:?} {id:#x}");
            }
        }
        assert_eq!(
            Profile::Pacmod2V2_0_1.message(0x06E).unwrap().key,
            "steering_rpt"
        );
        assert!(
            Profile::Pacmod3V14_1_0.message(0x40D).is_none(),
            "YAW_RATE_RPT removed in 14"
        );
        assert_eq!(Profile::from_dbc("13.2.0"), Some(Profile::Pacmod3V12_3_0));
    }
}
