//! Groups and the field-size table (`docs/protocols.md#32-fields-per-group`).

/// An output group, by its SDK index (bit position across the group bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Group {
    /// Group 1, Common (index 0).
    Common,
    /// Group 2, Time (index 1).
    Time,
    /// Group 3, IMU (index 2).
    Imu,
    /// Group 4, GNSS1 — receiver of antenna A (index 3).
    Gnss1,
    /// Group 5, Attitude (index 4).
    Attitude,
    /// Group 6, INS (index 5).
    Ins,
    /// Group 7, GNSS2 — receiver of antenna B (index 6).
    Gnss2,
    /// GNSS3, second group byte bit 4 (index 12).
    Gnss3,
}

impl Group {
    /// All groups in wire order.
    pub const ALL: [Group; 8] = [
        Group::Common,
        Group::Time,
        Group::Imu,
        Group::Gnss1,
        Group::Attitude,
        Group::Ins,
        Group::Gnss2,
        Group::Gnss3,
    ];

    /// SDK group index: bit position across the group bytes (byte k bit b → 8k + b).
    pub fn index(self) -> u8 {
        match self {
            Group::Common => 0,
            Group::Time => 1,
            Group::Imu => 2,
            Group::Gnss1 => 3,
            Group::Attitude => 4,
            Group::Ins => 5,
            Group::Gnss2 => 6,
            Group::Gnss3 => 12,
        }
    }

    /// The group of an SDK index, if defined.
    pub fn from_index(i: u8) -> Option<Group> {
        Group::ALL.into_iter().find(|g| g.index() == i)
    }

    /// Name as in the reference decodes (`Common`, `Gnss1`, …).
    pub fn name(self) -> &'static str {
        match self {
            Group::Common => "Common",
            Group::Time => "Time",
            Group::Imu => "Imu",
            Group::Gnss1 => "Gnss1",
            Group::Attitude => "Attitude",
            Group::Ins => "Ins",
            Group::Gnss2 => "Gnss2",
            Group::Gnss3 => "Gnss3",
        }
    }

    /// JSON key of `trolley vn300 decode` (`common`, `gnss1`, …).
    pub fn key(self) -> &'static str {
        match self {
            Group::Common => "common",
            Group::Time => "time",
            Group::Imu => "imu",
            Group::Gnss1 => "gnss1",
            Group::Attitude => "attitude",
            Group::Ins => "ins",
            Group::Gnss2 => "gnss2",
            Group::Gnss3 => "gnss3",
        }
    }

    fn is_gnss(self) -> bool {
        matches!(self, Group::Gnss1 | Group::Gnss2 | Group::Gnss3)
    }
}

/// The size of a field on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldSize {
    /// Always this many bytes.
    Fixed(usize),
    /// GNSS SatInfo: 2 + 8·N bytes, N in the field's first byte.
    SatInfo,
    /// GNSS RawMeas: 12 + 28·N bytes, N at byte offset 10 of the field.
    RawMeas,
}

impl FieldSize {
    /// Bytes the field needs before its size is known (the count byte's position + 1).
    pub fn prefix_len(self) -> usize {
        match self {
            FieldSize::Fixed(_) => 0,
            FieldSize::SatInfo => 1,
            FieldSize::RawMeas => 11,
        }
    }

    /// The field's length, given at least `prefix_len()` of its bytes.
    pub fn len(self, field_start: &[u8]) -> usize {
        match self {
            FieldSize::Fixed(n) => n,
            FieldSize::SatInfo => 2 + 8 * field_start[0] as usize,
            FieldSize::RawMeas => 12 + 28 * field_start[10] as usize,
        }
    }
}

const COMMON: [(usize, &str); 15] = [
    (8, "TimeStartup"),
    (8, "TimeGps"),
    (8, "TimeSyncIn"),
    (12, "YawPitchRoll"),
    (16, "Quaternion"),
    (12, "AngularRate"),
    (24, "Position"),
    (12, "Velocity"),
    (12, "Accel"),
    (24, "Imu"),
    (20, "MagPres"),
    (28, "DeltaTheta"),
    (2, "InsStatus"),
    (4, "SyncInCnt"),
    (8, "TimeGpsPps"),
];
const TIME: [(usize, &str); 10] = [
    (8, "TimeStartup"),
    (8, "TimeGps"),
    (8, "GpsTow"),
    (2, "GpsWeek"),
    (8, "TimeSyncIn"),
    (8, "TimeGpsPps"),
    (8, "TimeUtc"),
    (4, "SyncInCnt"),
    (4, "SyncOutCnt"),
    (1, "TimeStatus"),
];
const IMU: [(usize, &str); 13] = [
    (2, "ImuStatus"),
    (12, "UncompMag"),
    (12, "UncompAccel"),
    (12, "UncompGyro"),
    (4, "Temp"),
    (4, "Pres"),
    (16, "DeltaTheta"),
    (12, "DeltaVel"),
    (12, "Mag"),
    (12, "Accel"),
    (12, "AngularRate"),
    (2, "SensSat"),
    (40, "Internal12"),
];
const GNSS_FIXED: [(usize, &str); 14] = [
    (8, "TimeUtc"),
    (8, "Tow"),
    (2, "Week"),
    (1, "NumSats"),
    (1, "Fix"),
    (24, "PosLla"),
    (24, "PosEcef"),
    (12, "VelNed"),
    (12, "VelEcef"),
    (12, "PosU"),
    (4, "VelU"),
    (4, "TimeU"),
    (2, "TimeInfo"),
    (28, "Dop"),
];
const ATTITUDE: [(usize, &str); 14] = [
    (2, "VpeStatus"),
    (12, "YawPitchRoll"),
    (16, "Quaternion"),
    (36, "Dcm"),
    (12, "MagNed"),
    (12, "AccelNed"),
    (12, "LinearAccelBody"),
    (12, "LinearAccelNed"),
    (12, "YprU"),
    (12, "Internal9"),
    (28, "Internal10"),
    (24, "Internal11"),
    (12, "Heave"),
    (4, "AttU"),
];
const INS: [(usize, &str); 13] = [
    (2, "InsStatus"),
    (24, "PosLla"),
    (24, "PosEcef"),
    (12, "VelBody"),
    (12, "VelNed"),
    (12, "VelEcef"),
    (12, "MagEcef"),
    (12, "AccelEcef"),
    (12, "LinearAccelEcef"),
    (4, "PosU"),
    (4, "VelU"),
    (68, "Internal11"),
    (64, "Internal12"),
];

fn table(group: Group) -> &'static [(usize, &'static str)] {
    match group {
        Group::Common => &COMMON,
        Group::Time => &TIME,
        Group::Imu => &IMU,
        Group::Attitude => &ATTITUDE,
        Group::Ins => &INS,
        Group::Gnss1 | Group::Gnss2 | Group::Gnss3 => &GNSS_FIXED,
    }
}

/// The wire size of field `field` (0–30, bit-15 extensions numbered 16+) of `group`;
/// `None` when the size is unknown (such a packet cannot be framed).
pub fn field_size(group: Group, field: u8) -> Option<FieldSize> {
    if group.is_gnss() {
        return match field {
            14 => Some(FieldSize::SatInfo),
            16 => Some(FieldSize::RawMeas),
            17 => Some(FieldSize::Fixed(2)),
            18 => Some(FieldSize::Fixed(8)),
            f => GNSS_FIXED
                .get(f as usize)
                .map(|(n, _)| FieldSize::Fixed(*n)),
        };
    }
    table(group)
        .get(field as usize)
        .map(|(n, _)| FieldSize::Fixed(*n))
}

/// The field's name as VectorNav writes it (`TimeStartup`, `PosLla`, …;
/// `docs/protocols.md#32-fields-per-group`).
pub fn field_name(group: Group, field: u8) -> Option<&'static str> {
    if group.is_gnss() {
        match field {
            14 => return Some("SatInfo"),
            16 => return Some("RawMeas"),
            17 => return Some("Status"),
            18 => return Some("AltMsl"),
            _ => {}
        }
    }
    table(group).get(field as usize).map(|(_, n)| *n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn documented_total(group: Group) -> usize {
        (0..31u8)
            .filter(|f| {
                !field_name(group, *f)
                    .unwrap_or("Internal")
                    .starts_with("Internal")
            })
            .filter_map(|f| match field_size(group, f) {
                Some(FieldSize::Fixed(n)) => Some(n),
                _ => None,
            })
            .sum()
    }

    #[test]
    fn totals_match_spec_3_7() {
        assert_eq!(documented_total(Group::Common), 198);
        assert_eq!(documented_total(Group::Time), 59);
        assert_eq!(documented_total(Group::Imu), 112);
        assert_eq!(documented_total(Group::Gnss1), 152);
        assert_eq!(documented_total(Group::Attitude), 142);
        assert_eq!(documented_total(Group::Ins), 130);
    }

    #[test]
    fn extension_bit_is_never_a_field() {
        for g in Group::ALL {
            assert_eq!(field_size(g, 15), None);
        }
        assert_eq!(field_size(Group::Common, 16), None);
        assert_eq!(field_size(Group::Gnss2, 16), Some(FieldSize::RawMeas));
    }

    #[test]
    fn variable_sizes() {
        assert_eq!(FieldSize::SatInfo.len(&[3]), 26);
        let mut raw = [0u8; 11];
        raw[10] = 40;
        assert_eq!(FieldSize::RawMeas.len(&raw), 1132);
    }
}
