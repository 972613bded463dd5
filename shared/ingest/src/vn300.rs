//! Decoded VN-300 packets (NED/FRD, degrees, wire units) → trolley messages (ENU/FLU, radians,
//! SI): [`ImuSample`], [`InsSolution`], [`GnssFix`]. The frame maps themselves are
//! [`trolley_geo::frames`]; this module picks the fields, units and validity bits.

use nalgebra::UnitQuaternion;
use trolley_geo::frames::{
    attitude_enu as attitude_of, frd_to_flu, ned_to_enu, r_ned_frd_from_ypr,
};
use trolley_msgs::{
    GnssFix, GnssFixType, Header, ImuSample, InsMode, InsSolution, gnss_valid, imu_valid,
    ins_flags, ins_valid,
};
use trolley_vn300_proto::{Gnss, Packet};

fn widen<const N: usize>(v: [f32; N]) -> [f64; N] {
    v.map(|x| x as f64)
}

/// The VN-300 attitude as yaw/pitch/roll (rad, ENU/FLU) and quaternion `[x, y, z, w]`
/// (FLU → ENU), from the wire quaternion (x, y, z, w; FRD → NED) or, without it, the wire
/// yaw/pitch/roll (deg).
pub fn attitude_enu(
    quat_ned: Option<[f32; 4]>,
    ypr_ned_deg: Option<[f32; 3]>,
) -> Option<([f64; 3], [f64; 4])> {
    let r_ned = match (quat_ned, ypr_ned_deg) {
        (Some(q), _) if q.iter().all(|x| x.is_finite()) && q.iter().any(|x| *x != 0.0) => {
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q[3] as f64,
                q[0] as f64,
                q[1] as f64,
                q[2] as f64,
            ));
            *q.to_rotation_matrix().matrix()
        }
        (_, Some(e)) if e.iter().all(|x| x.is_finite()) => r_ned_frd_from_ypr(
            (e[0] as f64).to_radians(),
            (e[1] as f64).to_radians(),
            (e[2] as f64).to_radians(),
        ),
        _ => return None,
    };
    Some(attitude_of(&r_ned))
}

/// Host receive times of the bytes that completed a packet.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HostTime {
    /// CLOCK_MONOTONIC, ns.
    pub mono_ns: u64,
    /// CLOCK_REALTIME, ns since the epoch.
    pub real_ns: u64,
}

/// Messages from one packet.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Converted {
    /// IMU sample, when the packet has accelerations and rates.
    pub imu: Option<ImuSample>,
    /// INS solution, when the packet has attitude or INS fields.
    pub ins: Option<InsSolution>,
    /// GNSS fixes of receivers 1, 2 and 3 (GnssSolution groups 1–3), in that order; a fixed
    /// array so that converting a packet allocates nothing.
    pub gnss: [Option<GnssFix>; 3],
}

fn header(sensor_time_ns: Option<u64>, t: HostTime) -> Header {
    Header {
        sensor_time_ns: sensor_time_ns.unwrap_or(0),
        host_mono_ns: t.mono_ns,
        host_real_ns: t.real_ns,
        ..Header::default()
    }
}

/// Converts one decoded packet, whatever output configuration produced it.
pub fn convert(p: &Packet, t: HostTime) -> Converted {
    let time_startup = p
        .common
        .as_ref()
        .and_then(|c| c.time_startup)
        .or(p.time.as_ref().and_then(|t| t.time_startup));
    let time_gps = p
        .common
        .as_ref()
        .and_then(|c| c.time_gps)
        .or(p.time.as_ref().and_then(|t| t.time_gps));
    let mut out = Converted {
        imu: convert_imu(p, header(time_startup, t), time_gps),
        ins: convert_ins(p, header(time_startup, t), time_gps),
        gnss: [None; 3],
    };
    for (slot, (source, g)) in
        out.gnss
            .iter_mut()
            .zip([(1u32, &p.gnss1), (2, &p.gnss2), (3, &p.gnss3)])
    {
        *slot = g
            .as_ref()
            .and_then(|g| convert_gnss(g, header(time_startup, t), source));
    }
    out
}

fn convert_imu(p: &Packet, mut h: Header, time_gps: Option<u64>) -> Option<ImuSample> {
    let imu = p.imu.as_ref();
    let common = p.common.as_ref();
    // Uncompensated (factory calibration only) first: the estimator estimates biases itself.
    let uncomp = imu
        .and_then(|i| i.uncomp_accel.zip(i.uncomp_gyro))
        .or(common
            .and_then(|c| c.imu)
            .map(|pair| (pair.uncomp_accel, pair.uncomp_gyro)));
    let comp = imu
        .and_then(|i| i.accel.zip(i.angular_rate))
        .or(common.and_then(|c| c.accel.zip(c.angular_rate)));
    let (accel, gyro, compensated) = match (uncomp, comp) {
        (Some((a, g)), _) => (a, g, false),
        (None, Some((a, g))) => (a, g, true),
        (None, None) => return None,
    };
    let mut s = ImuSample {
        accel: frd_to_flu(widen(accel)),
        gyro: frd_to_flu(widen(gyro)),
        ..ImuSample::default()
    };
    h.valid = imu_valid::ACCEL | imu_valid::GYRO;
    if compensated {
        h.valid |= imu_valid::COMPENSATED;
    }
    let deltas = imu
        .and_then(|i| i.delta_theta.zip(i.delta_vel))
        .map(|(dt, dv)| (dt.dtime, dt.dtheta, dv))
        .or(common
            .and_then(|c| c.delta_theta)
            .map(|d| (d.dtime, d.dtheta, d.dvel)));
    if let Some((dtime, dtheta, dvel)) = deltas {
        s.delta_time_s = dtime as f64;
        s.delta_theta = frd_to_flu(widen(dtheta).map(f64::to_radians));
        s.delta_velocity = frd_to_flu(widen(dvel));
        h.valid |= imu_valid::DELTAS;
    }
    if let Some(temp) = imu
        .and_then(|i| i.temp)
        .or(common.and_then(|c| c.mag_pres).map(|m| m.temp))
    {
        s.temperature_c = temp as f64;
        h.valid |= imu_valid::TEMPERATURE;
    }
    if let Some(pres) = imu
        .and_then(|i| i.pres)
        .or(common.and_then(|c| c.mag_pres).map(|m| m.pres))
    {
        s.pressure_pa = pres as f64 * 1000.0;
        h.valid |= imu_valid::PRESSURE;
    }
    if let Some(tg) = time_gps.filter(|t| *t != 0) {
        s.time_gps_ns = tg;
        h.valid |= imu_valid::TIME_GPS;
    }
    s.header = h;
    Some(s)
}

/// Decodes InsStatus into (mode, flags).
pub fn decode_ins_status(raw: u16) -> (InsMode, u8) {
    let mut f = 0u8;
    let bit = |b: u16| raw & (1 << b) != 0;
    if bit(2) {
        f |= ins_flags::GNSS_FIX;
    }
    if bit(4) {
        f |= ins_flags::IMU_ERROR;
    }
    if bit(5) {
        f |= ins_flags::MAG_PRES_ERROR;
    }
    if bit(6) {
        f |= ins_flags::GNSS_ERROR;
    }
    if bit(8) {
        f |= ins_flags::GNSS_HEADING_INS;
    }
    if bit(9) {
        f |= ins_flags::GNSS_COMPASS;
    }
    (InsMode::from_status(raw), f)
}

fn convert_ins(p: &Packet, mut h: Header, time_gps: Option<u64>) -> Option<InsSolution> {
    let att = p.attitude.as_ref();
    let ins = p.ins.as_ref();
    let common = p.common.as_ref();
    let quat = att
        .and_then(|a| a.quaternion)
        .or(common.and_then(|c| c.quaternion));
    let ypr = att.and_then(|a| a.ypr).or(common.and_then(|c| c.ypr));
    let status = ins
        .and_then(|i| i.ins_status)
        .or(common.and_then(|c| c.ins_status));
    let lla = ins
        .and_then(|i| i.pos_lla)
        .or(common.and_then(|c| c.position));
    let vel_ned = ins
        .and_then(|i| i.vel_ned)
        .or(common.and_then(|c| c.velocity));
    // A packet with only IMU data (or only GNSS) carries no INS solution.
    if ins.is_none()
        && att.is_none()
        && status.is_none()
        && lla.is_none()
        && quat.is_none()
        && ypr.is_none()
    {
        return None;
    }
    let mut s = InsSolution::default();
    if let Some(raw) = status {
        let (mode, flags) = decode_ins_status(raw);
        s.status_raw = raw;
        s.mode = mode as u8;
        s.status_flags = flags;
        h.valid |= ins_valid::STATUS;
    }
    if let Some((ypr_enu, q)) = attitude_enu(quat, ypr) {
        s.ypr = ypr_enu;
        s.orientation = q;
        h.valid |= ins_valid::ATTITUDE;
    }
    if let Some(l) = lla.filter(|l| l.iter().all(|x| x.is_finite())) {
        (s.lat_deg, s.lon_deg, s.alt_m) = (l[0], l[1], l[2]);
        h.valid |= ins_valid::POSITION;
    }
    if let Some(v) = vel_ned {
        s.velocity_enu = ned_to_enu(widen(v));
        h.valid |= ins_valid::VELOCITY;
    }
    if let Some(v) = ins.and_then(|i| i.vel_body) {
        s.velocity_body = frd_to_flu(widen(v));
        h.valid |= ins_valid::VELOCITY_BODY;
    }
    if let Some(u) = ins.and_then(|i| i.pos_u) {
        s.position_std = u as f64;
        h.valid |= ins_valid::POSITION_STD;
    }
    if let Some(u) = ins.and_then(|i| i.vel_u) {
        s.velocity_std = u as f64;
        h.valid |= ins_valid::VELOCITY_STD;
    }
    if let Some(u) = att.and_then(|a| a.ypr_u) {
        // (yaw, pitch, roll) σ deg → (roll, pitch, yaw) σ rad; sign flips keep variances.
        s.attitude_std_rpy = [u[2], u[1], u[0]].map(|x| (x as f64).to_radians());
        h.valid |= ins_valid::ATTITUDE_STD;
    }
    if let Some(a) = att.and_then(|a| a.linear_accel_body) {
        s.linear_accel_body = frd_to_flu(widen(a));
        h.valid |= ins_valid::LINEAR_ACCEL;
    }
    if let Some(tg) = time_gps.filter(|t| *t != 0) {
        s.time_gps_ns = tg;
        h.valid |= ins_valid::TIME_GPS;
    }
    s.header = h;
    Some(s)
}

fn convert_gnss(g: &Gnss, mut h: Header, source: u32) -> Option<GnssFix> {
    if g.pos_lla.is_none() && g.fix.is_none() && g.vel_ned.is_none() {
        return None;
    }
    let mut f = GnssFix::default();
    h.source = source;
    if let Some(fix) = g.fix {
        f.fix_type = fix;
        f.num_sats = g.num_sats.unwrap_or(0);
        h.valid |= gnss_valid::FIX;
    }
    if let Some(l) = g.pos_lla {
        (f.lat_deg, f.lon_deg, f.alt_m) = (l[0], l[1], l[2]);
        let usable = g.fix.is_none_or(GnssFixType::has_position);
        if usable && l.iter().all(|x| x.is_finite()) {
            h.valid |= gnss_valid::POSITION;
        }
    }
    if let Some(v) = g.vel_ned {
        f.velocity_enu = ned_to_enu(widen(v));
        h.valid |= gnss_valid::VELOCITY;
    }
    if let Some(u) = g.pos_u {
        // σ (N, E, D) → σ (E, N, U)
        f.position_std_enu = [u[1] as f64, u[0] as f64, u[2] as f64];
        h.valid |= gnss_valid::POSITION_STD;
    }
    if let Some(u) = g.vel_u {
        f.velocity_std = u as f64;
        h.valid |= gnss_valid::VELOCITY_STD;
    }
    if let Some(d) = g.dop {
        f.dop = [d.gdop, d.pdop, d.tdop, d.vdop, d.hdop, d.ndop, d.edop].map(|x| x as f64);
        h.valid |= gnss_valid::DOP;
    }
    if let Some(ti) = g.time_info {
        f.time_status = ti.status;
        f.leap_seconds = ti.leap_seconds;
    }
    f.tow_ns = g.tow.unwrap_or(0);
    f.week = g.week.unwrap_or(0);
    let time_ok = g.time_info.is_none_or(|ti| ti.status & 0b11 == 0b11);
    if g.tow.is_some() && time_ok {
        h.valid |= gnss_valid::TIME;
    }
    f.header = h;
    Some(f)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use proptest::prelude::*;
    use std::f64::consts::FRAC_PI_2;

    fn close(a: f64, b: f64) -> bool {
        trolley_geo::wrap(a - b).abs() < 1e-9
    }

    #[test]
    fn level_cart_facing_north_points_up_the_y_axis() {
        // ψ = 0 (north) → yaw_ENU = +90°; a level unit at rest reads −g on FRD z → +g on FLU z.
        let (ypr, q) = attitude_enu(None, Some([0.0, 0.0, 0.0])).unwrap();
        assert!(close(ypr[0], FRAC_PI_2) && ypr[1].abs() < 1e-12 && ypr[2].abs() < 1e-12);
        let r = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
        let fwd = r * Vector3::x();
        assert!(
            (fwd - Vector3::y()).norm() < 1e-12,
            "forward points north: {fwd}"
        );
        assert_eq!(frd_to_flu([0.0, 0.0, -9.81]), [0.0, 0.0, 9.81]);
        assert_eq!(ned_to_enu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
    }

    #[test]
    fn quaternion_and_euler_paths_agree_on_real_vn310_attitude() {
        // Attitude of the first INSTINCT VN-310 packet (testdata/vn300): both wire forms.
        let ypr = [-145.661_51_f32, 86.864_49, -19.587_507];
        let q = [-0.610_821_6_f32, -0.318_009_3, 0.649_194_5, -0.322_976_35];
        let (a, qa) = attitude_enu(Some(q), None).unwrap();
        let (b, qb) = attitude_enu(None, Some(ypr)).unwrap();
        let qa =
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qa[3], qa[0], qa[1], qa[2]));
        let qb =
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qb[3], qb[0], qb[1], qb[2]));
        assert!(qa.angle_to(&qb) < 1e-5, "{a:?} vs {b:?}");
    }

    proptest! {
        #[test]
        fn euler_relations_match_the_matrix_form(yaw in -179.0f64..179.0, pitch in -85.0f64..85.0, roll in -179.0f64..179.0) {
            let (ypr, _) = attitude_enu(None, Some([yaw as f32, pitch as f32, roll as f32])).unwrap();
            let (y, p, r) = ((yaw as f32 as f64).to_radians(), (pitch as f32 as f64).to_radians(), (roll as f32 as f64).to_radians());
            prop_assert!(close(ypr[0], FRAC_PI_2 - y), "yaw {} vs {}", ypr[0], FRAC_PI_2 - y);
            prop_assert!((ypr[1] + p).abs() < 1e-9, "pitch");
            prop_assert!(close(ypr[2], r), "roll");
        }
    }

    #[test]
    fn imu_prefers_uncompensated_and_marks_compensated_fallback() {
        use trolley_vn300_proto::{Common, Imu};
        let mut p = Packet {
            common: Some(Common {
                time_startup: Some(5),
                ..Default::default()
            }),
            imu: Some(Imu {
                uncomp_accel: Some([1.0, 2.0, -9.0]),
                uncomp_gyro: Some([0.1, 0.2, 0.3]),
                accel: Some([7.0, 7.0, 7.0]),
                angular_rate: Some([7.0, 7.0, 7.0]),
                ..Default::default()
            }),
            ..Default::default()
        };
        let s = convert(&p, HostTime::default()).imu.unwrap();
        assert_eq!(s.accel, [1.0, -2.0, 9.0]);
        assert!((s.gyro[1] + 0.2).abs() < 1e-7);
        assert!(!s.header.has(imu_valid::COMPENSATED));
        assert_eq!(s.header.sensor_time_ns, 5);
        let imu = p.imu.as_mut().unwrap();
        imu.uncomp_accel = None;
        let s = convert(&p, HostTime::default()).imu.unwrap();
        assert!(s.header.has(imu_valid::COMPENSATED));
        assert_eq!(s.accel, [7.0, -7.0, -7.0]);
    }
}
