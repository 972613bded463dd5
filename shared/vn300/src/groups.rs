//! Typed groups and composite fields, in wire units and wire order
//! (`docs/protocols.md#3-vn-300-fields`).
//!
//! Each group struct has one `Option` per field, declared in ascending field number; the
//! `group!` macro derives decoding, encoding and the field mask from that one list, so the three
//! cannot disagree. Units are the sensor's: degrees, NED world, FRD body, gauss, kPa, °C, ns.

use crate::wire::{Raw, Reader, Wire};
use serde::Serialize;

macro_rules! composite {
    ($(#[$m:meta])* $name:ident { $($(#[$fm:meta])* $f:ident : $t:ty),* $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
        pub struct $name { $($(#[$fm])* pub $f: $t),* }

        impl Wire for $name {
            fn read(r: &mut Reader<'_>) -> Option<Self> {
                Some($name { $($f: <$t as Wire>::read(r)?),* })
            }
            fn write(&self, out: &mut Vec<u8>) {
                $(self.$f.write(out);)*
            }
        }
    };
}

macro_rules! group {
    ($(#[$m:meta])* $name:ident { $($bit:literal => $(#[$fm:meta])* $f:ident : $t:ty),* $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Default, PartialEq, Serialize)]
        pub struct $name {
            $(
                $(#[$fm])*
                #[serde(skip_serializing_if = "Option::is_none")]
                pub $f: Option<$t>,
            )*
        }

        impl $name {
            /// Field numbers of this group, ascending (the declaration order).
            pub const FIELDS: &'static [u8] = &[$($bit),*];

            /// Decodes the fields selected by `mask` (bit n = field n) from `r`.
            pub(crate) fn decode(mask: u32, r: &mut Reader<'_>) -> Option<Self> {
                let mut g = Self::default();
                $(
                    if mask & (1u32 << $bit) != 0 {
                        g.$f = Some(<$t as Wire>::read(r)?);
                    }
                )*
                Some(g)
            }

            /// The field mask of the present fields (bit n = field n).
            pub fn mask(&self) -> u32 {
                let mut m = 0u32;
                $(if self.$f.is_some() { m |= 1u32 << $bit; })*
                m
            }

            /// Appends the present fields in wire order.
            pub(crate) fn encode(&self, out: &mut Vec<u8>) {
                $(if let Some(v) = &self.$f { v.write(out); })*
            }

            /// Bits this struct knows (decodable fields).
            pub(crate) const KNOWN: u32 = 0 $(| (1u32 << $bit))*;
        }
    };
}

composite! {
    /// Uncompensated accelerometer and gyro (Common `Imu`).
    ImuPair {
        /// m/s², body FRD.
        uncomp_accel: [f32; 3],
        /// rad/s, body FRD.
        uncomp_gyro: [f32; 3],
    }
}

composite! {
    /// Magnetometer, temperature, pressure (Common `MagPres`).
    MagPres {
        /// gauss, body FRD.
        mag: [f32; 3],
        /// °C.
        temp: f32,
        /// kPa.
        pres: f32,
    }
}

composite! {
    /// Coning/sculling integrals (Common `DeltaTheta`).
    Deltas {
        /// Integration time, s.
        dtime: f32,
        /// Delta angle, deg, body FRD (or NED per register 82).
        dtheta: [f32; 3],
        /// Delta velocity, m/s.
        dvel: [f32; 3],
    }
}

composite! {
    /// IMU `DeltaTheta`: integration time and delta angle.
    DeltaTheta {
        /// s.
        dtime: f32,
        /// deg.
        dtheta: [f32; 3],
    }
}

composite! {
    /// UTC time (year − 2000). Valid only when the time status says so.
    TimeUtc {
        /// Year − 2000.
        year: i8,
        /// 1–12.
        month: u8,
        /// 1–31.
        day: u8,
        /// 0–23.
        hour: u8,
        /// 0–59.
        minute: u8,
        /// 0–60.
        second: u8,
        /// 0–999.
        ms: u16,
    }
}

composite! {
    /// GNSS TimeInfo.
    TimeInfo {
        /// Bit 0 tow valid, bit 1 week valid, bit 2 UTC valid.
        status: u8,
        /// GPS − UTC, s.
        leap_seconds: i8,
    }
}

composite! {
    /// Dilution of precision.
    Dop {
        /// Geometric.
        gdop: f32,
        /// Position.
        pdop: f32,
        /// Time.
        tdop: f32,
        /// Vertical.
        vdop: f32,
        /// Horizontal.
        hdop: f32,
        /// North.
        ndop: f32,
        /// East.
        edop: f32,
    }
}

composite! {
    /// Attitude `Heave`.
    Heave {
        /// m.
        heave: f32,
        /// m/s.
        heave_rate: f32,
        /// m.
        delayed_heave: f32,
    }
}

composite! {
    /// One satellite of `SatInfo`.
    SatInfoEntry {
        /// 0 GPS, 1 SBAS, 2 Galileo, 3 BeiDou, 4 IMES, 5 QZSS, 6 GLONASS.
        sys: u8,
        /// Space vehicle id.
        sv_id: u8,
        /// Bit 0 healthy, 1 almanac, 2 ephemeris, 3 differential, 4 used, 5 az/el valid, 6 RTK.
        flags: u8,
        /// Carrier-to-noise, dB-Hz.
        cno: u8,
        /// Quality indicator.
        qi: u8,
        /// Elevation, deg.
        el: i8,
        /// Azimuth, deg.
        az: i16,
    }
}

composite! {
    /// One measurement of `RawMeas`.
    RawMeasEntry {
        /// Constellation (as SatInfo).
        sys: u8,
        /// Space vehicle id.
        sv_id: u8,
        /// Frequency band.
        band: u8,
        /// Tracking channel.
        chan: u8,
        /// GLONASS frequency number.
        freq_num: i8,
        /// Carrier-to-noise, dB-Hz.
        cno: u8,
        /// Bit 0 searching, 1 tracking, 2 time valid, 3 code lock, 4 phase lock, …
        flags: u16,
        /// Pseudorange, m.
        pr: f64,
        /// Carrier phase, cycles.
        cp: f64,
        /// Doppler, Hz.
        dp: f32,
    }
}

/// GNSS `SatInfo` (variable size: 2 + 8·N bytes).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SatInfo {
    /// Number of satellites (= `sats.len()` on the wire).
    pub num_sats: u8,
    /// Reserved byte.
    pub reserved: u8,
    /// The satellites.
    pub sats: Vec<SatInfoEntry>,
}

impl Wire for SatInfo {
    fn read(r: &mut Reader<'_>) -> Option<Self> {
        let num_sats = u8::read(r)?;
        let reserved = u8::read(r)?;
        let sats = (0..num_sats)
            .map(|_| SatInfoEntry::read(r))
            .collect::<Option<_>>()?;
        Some(SatInfo {
            num_sats,
            reserved,
            sats,
        })
    }
    fn write(&self, out: &mut Vec<u8>) {
        let n = self.sats.len().min(255);
        (n as u8).write(out);
        self.reserved.write(out);
        self.sats[..n].iter().for_each(|s| s.write(out));
    }
}

/// GNSS `RawMeas` (variable size: 12 + 28·N bytes).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RawMeas {
    /// Time of week, s.
    pub tow: f64,
    /// GPS week.
    pub week: u16,
    /// Number of measurements (= `meas.len()` on the wire).
    pub num_meas: u8,
    /// Reserved byte.
    pub reserved: u8,
    /// The measurements.
    pub meas: Vec<RawMeasEntry>,
}

impl Wire for RawMeas {
    fn read(r: &mut Reader<'_>) -> Option<Self> {
        let tow = f64::read(r)?;
        let week = u16::read(r)?;
        let num_meas = u8::read(r)?;
        let reserved = u8::read(r)?;
        let meas = (0..num_meas)
            .map(|_| RawMeasEntry::read(r))
            .collect::<Option<_>>()?;
        Some(RawMeas {
            tow,
            week,
            num_meas,
            reserved,
            meas,
        })
    }
    fn write(&self, out: &mut Vec<u8>) {
        let n = self.meas.len().min(255);
        self.tow.write(out);
        self.week.write(out);
        (n as u8).write(out);
        self.reserved.write(out);
        self.meas[..n].iter().for_each(|m| m.write(out));
    }
}

group! {
    /// Group 1, Common: a convenience subset of the other groups.
    Common {
        0 => /** ns since power-up. */ time_startup: u64,
        1 => /** ns since the GPS epoch. */ time_gps: u64,
        2 => /** ns since the last SyncIn. */ time_sync_in: u64,
        3 => /** Yaw, pitch, roll, deg, body w.r.t. NED. */ ypr: [f32; 3],
        4 => /** x, y, z, w (scalar last), body w.r.t. NED. */ quaternion: [f32; 4],
        5 => /** rad/s, bias-compensated, body FRD. */ angular_rate: [f32; 3],
        6 => /** lat deg, lon deg, alt m (ellipsoid). */ position: [f64; 3],
        7 => /** m/s, NED. */ velocity: [f32; 3],
        8 => /** m/s², compensated, body FRD, with gravity. */ accel: [f32; 3],
        9 => /** Uncompensated accel and gyro. */ imu: ImuPair,
        10 => /** Magnetometer, temperature, pressure. */ mag_pres: MagPres,
        11 => /** Delta angle and velocity. */ delta_theta: Deltas,
        12 => /** InsStatus bits. */ ins_status: u16,
        13 => /** SyncIn count. */ sync_in_cnt: u32,
        14 => /** ns since the last PPS. */ time_gps_pps: u64,
    }
}

group! {
    /// Group 2, Time.
    Time {
        0 => /** ns since power-up. */ time_startup: u64,
        1 => /** ns since the GPS epoch. */ time_gps: u64,
        2 => /** ns into the GPS week. */ gps_tow: u64,
        3 => /** GPS week. */ gps_week: u16,
        4 => /** ns since the last SyncIn. */ time_sync_in: u64,
        5 => /** ns since the last PPS. */ time_gps_pps: u64,
        6 => /** UTC. */ time_utc: TimeUtc,
        7 => /** SyncIn count. */ sync_in_cnt: u32,
        8 => /** SyncOut count. */ sync_out_cnt: u32,
        9 => /** Bit 0 timeOk, 1 dateOk, 2 utcTimeValid. */ time_status: u8,
    }
}

group! {
    /// Group 3, IMU.
    Imu {
        0 => /** Sensor status bits. */ imu_status: u16,
        1 => /** gauss, body. */ uncomp_mag: [f32; 3],
        2 => /** m/s², body FRD, factory calibration only. */ uncomp_accel: [f32; 3],
        3 => /** rad/s, body FRD, factory calibration only. */ uncomp_gyro: [f32; 3],
        4 => /** °C. */ temp: f32,
        5 => /** kPa. */ pres: f32,
        6 => /** Integration time and delta angle (deg). */ delta_theta: DeltaTheta,
        7 => /** m/s. */ delta_vel: [f32; 3],
        8 => /** gauss, compensated. */ mag: [f32; 3],
        9 => /** m/s², compensated, with gravity. */ accel: [f32; 3],
        10 => /** rad/s, compensated. */ angular_rate: [f32; 3],
        11 => /** Saturation flags. */ sens_sat: u16,
        12 => /** A field the manual reserves (internal): kept as raw bytes so packets re-encode. */ #[serde(skip)] internal12: Raw<40>,
    }
}

group! {
    /// Groups 4, 7 (and GNSS3): one GNSS receiver.
    Gnss {
        0 => /** Receiver UTC. */ time_utc: TimeUtc,
        1 => /** ns, GPS time of week. */ tow: u64,
        2 => /** GPS week. */ week: u16,
        3 => /** Satellites. */ num_sats: u8,
        4 => /** 0 none, 1 time, 2 2D, 3 3D, 4 SBAS, 7 RTK float, 8 RTK fixed. */ fix: u8,
        5 => /** lat deg, lon deg, alt m (ellipsoid). */ pos_lla: [f64; 3],
        6 => /** m, ECEF. */ pos_ecef: [f64; 3],
        7 => /** m/s, NED. */ vel_ned: [f32; 3],
        8 => /** m/s, ECEF. */ vel_ecef: [f32; 3],
        9 => /** m, 1σ, N, E, D. */ pos_u: [f32; 3],
        10 => /** m/s, 1σ. */ vel_u: f32,
        11 => /** s, 1σ (f32 per the current SDK). */ time_u: f32,
        12 => /** Validity and leap seconds. */ time_info: TimeInfo,
        13 => /** Dilution of precision. */ dop: Dop,
        14 => /** Satellites in view. */ sat_info: SatInfo,
        16 => /** Raw measurements. */ raw_meas: RawMeas,
        17 => /** Receiver status bits. */ status: u16,
        18 => /** m above mean sea level. */ alt_msl: f64,
    }
}

group! {
    /// Group 5, Attitude.
    Attitude {
        0 => /** VPE status (VN-100). */ vpe_status: u16,
        1 => /** Yaw, pitch, roll, deg. */ ypr: [f32; 3],
        2 => /** x, y, z, w (scalar last). */ quaternion: [f32; 4],
        3 => /** Column-major DCM, NED → body. */ dcm: [f32; 9],
        4 => /** gauss, NED. */ mag_ned: [f32; 3],
        5 => /** m/s², NED, with gravity. */ accel_ned: [f32; 3],
        6 => /** m/s², body, gravity removed. */ linear_accel_body: [f32; 3],
        7 => /** m/s², NED, gravity removed. */ linear_accel_ned: [f32; 3],
        8 => /** deg, 1σ of yaw, pitch, roll. */ ypr_u: [f32; 3],
        9 => /** A field the manual reserves (internal): kept as raw bytes so packets re-encode. */ #[serde(skip)] internal9: Raw<12>,
        10 => /** A field the manual reserves (internal): kept as raw bytes so packets re-encode. */ #[serde(skip)] internal10: Raw<28>,
        11 => /** A field the manual reserves (internal): kept as raw bytes so packets re-encode. */ #[serde(skip)] internal11: Raw<24>,
        12 => /** Heave. */ heave: Heave,
        13 => /** deg, 1σ overall attitude. */ att_u: f32,
    }
}

group! {
    /// Group 6, INS.
    Ins {
        0 => /** InsStatus bits (`docs/protocols.md#34-insstatus`). */ ins_status: u16,
        1 => /** lat deg, lon deg, alt m (ellipsoid). */ pos_lla: [f64; 3],
        2 => /** m, ECEF. */ pos_ecef: [f64; 3],
        3 => /** m/s, body FRD. */ vel_body: [f32; 3],
        4 => /** m/s, NED. */ vel_ned: [f32; 3],
        5 => /** m/s, ECEF. */ vel_ecef: [f32; 3],
        6 => /** gauss, ECEF. */ mag_ecef: [f32; 3],
        7 => /** m/s², ECEF, with gravity. */ accel_ecef: [f32; 3],
        8 => /** m/s², ECEF, gravity removed. */ linear_accel_ecef: [f32; 3],
        9 => /** m, 1σ. */ pos_u: f32,
        10 => /** m/s, 1σ. */ vel_u: f32,
        11 => /** A field the manual reserves (internal): kept as raw bytes so packets re-encode. */ #[serde(skip)] internal11: Raw<68>,
        12 => /** A field the manual reserves (internal): kept as raw bytes so packets re-encode. */ #[serde(skip)] internal12: Raw<64>,
    }
}
