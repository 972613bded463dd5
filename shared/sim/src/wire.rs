//! The sensors' own wire formats: VN-300 binary packets in the golf-cart configuration (BO1 IMU,
//! BO2 attitude + INS, BO3 both receivers) and PacMOD 3 (DBC 12.3) report frames. The ENU/FLU →
//! NED/FRD maps are `trolley_geo::frames`', the same as the driver's.

use crate::sensors::PacmodSample;
use trolley_geo::frames;
use trolley_msgs::{GnssFix, ImuSample, InsSolution};
use trolley_pacmod_proto::{Profile, encode_frame};
use trolley_vn300_proto::{Attitude, Common, Gnss, Imu, Ins, Packet, TimeInfo};

fn ned(v: [f64; 3]) -> [f32; 3] {
    frames::enu_to_ned(v).map(|x| x as f32)
}

fn frd(v: [f64; 3]) -> [f32; 3] {
    frames::flu_to_frd(v).map(|x| x as f32)
}

fn common(sensor_time_ns: u64) -> Common {
    Common {
        time_startup: Some(sensor_time_ns),
        time_gps: Some(1_400_000_000_000_000_000 + sensor_time_ns),
        ..Common::default()
    }
}

/// BO1: an IMU sample as the VN-300 sends it (uncompensated and compensated fields).
pub fn imu_packet(m: &ImuSample) -> Vec<u8> {
    Packet {
        common: Some(common(m.header.sensor_time_ns)),
        imu: Some(Imu {
            uncomp_accel: Some(frd(m.accel)),
            uncomp_gyro: Some(frd(m.gyro)),
            temp: Some(m.temperature_c as f32),
            accel: Some(frd(m.accel)),
            angular_rate: Some(frd(m.gyro)),
            ..Imu::default()
        }),
        ..Packet::default()
    }
    .encode()
}

/// BO2: the INS solution (yaw back to NED degrees).
pub fn ins_packet(m: &InsSolution) -> Vec<u8> {
    let yaw_ned = frames::yaw_enu_to_ned(m.ypr[0]).to_degrees();
    let ypr = [
        yaw_ned as f32,
        (-m.ypr[1]).to_degrees() as f32,
        m.ypr[2].to_degrees() as f32,
    ];
    let su = m.attitude_std_rpy;
    Packet {
        common: Some(common(m.header.sensor_time_ns)),
        attitude: Some(Attitude {
            ypr: Some(ypr),
            linear_accel_body: Some([0.0; 3]),
            ypr_u: Some([
                su[2].to_degrees() as f32,
                su[1].to_degrees() as f32,
                su[0].to_degrees() as f32,
            ]),
            ..Attitude::default()
        }),
        ins: Some(Ins {
            ins_status: Some(m.status_raw),
            pos_lla: Some([m.lat_deg, m.lon_deg, m.alt_m]),
            vel_body: Some(frd(m.velocity_body)),
            vel_ned: Some(ned(m.velocity_enu)),
            pos_u: Some(m.position_std as f32),
            vel_u: Some(m.velocity_std as f32),
            ..Ins::default()
        }),
        ..Packet::default()
    }
    .encode()
}

fn gnss_group(f: &GnssFix, full: bool) -> Gnss {
    let s = f.position_std_enu;
    let mut g = Gnss {
        tow: Some(f.tow_ns),
        num_sats: Some(f.num_sats),
        fix: Some(f.fix_type),
        pos_lla: Some([f.lat_deg, f.lon_deg, f.alt_m]),
        ..Gnss::default()
    };
    if full {
        g.week = Some(f.week);
        g.vel_ned = Some(ned(f.velocity_enu));
        g.pos_u = Some([s[1] as f32, s[0] as f32, s[2] as f32]);
        g.vel_u = Some(f.velocity_std as f32);
        g.time_info = Some(TimeInfo {
            status: f.time_status,
            leap_seconds: f.leap_seconds,
        });
        let d = f.dop.map(|x| x as f32);
        g.dop = Some(trolley_vn300_proto::Dop {
            gdop: d[0],
            pdop: d[1],
            tdop: d[2],
            vdop: d[3],
            hdop: d[4],
            ndop: d[5],
            edop: d[6],
        });
    }
    g
}

/// BO3: receiver A (full) and receiver B (tow, sats, fix, position).
pub fn gnss_packet(a: &GnssFix, b: Option<&GnssFix>) -> Vec<u8> {
    Packet {
        common: Some(common(a.header.sensor_time_ns)),
        gnss1: Some(gnss_group(a, true)),
        gnss2: b.map(|b| gnss_group(b, false)),
        ..Packet::default()
    }
    .encode()
}

/// The PacMOD 3 (DBC 12.3) reports of one 30 Hz cycle, in bus order.
pub fn pacmod_frames(p: &PacmodSample) -> Vec<(u16, Vec<u8>)> {
    pacmod_frames_for(Profile::Pacmod3V12_3_0, p)
}

/// The reports of one 30 Hz cycle in the DBC of `profile` (PacMOD 2 names its steering report
/// STEERING_RPT_1 and its status PACMOD_STATUS), in bus order.
pub fn pacmod_frames_for(profile: Profile, p: &PacmodSample) -> Vec<(u16, Vec<u8>)> {
    let pacmod2 = profile == Profile::Pacmod2V2_0_1;
    let mut out = Vec::with_capacity(6);
    let mut push = |name: &str, values: &[(&str, f64)]| {
        if let Some(f) = encode_frame(profile, name, values) {
            out.push(f);
        }
    };
    if pacmod2 {
        push("GLOBAL_RPT", &[("PACMOD_STATUS", 0.0)]);
    } else {
        push("GLOBAL_RPT", &[("PACMOD_SYSTEM_ENABLED", 0.0)]);
    }
    push("ACCEL_RPT", &[("MANUAL_INPUT", 0.2), ("OUTPUT_VALUE", 0.2)]);
    push("BRAKE_RPT", &[]);
    if p.shift_report {
        push(
            "SHIFT_RPT",
            &[
                ("MANUAL_INPUT", p.gear as f64),
                ("OUTPUT_VALUE", p.gear as f64),
            ],
        );
    }
    push(
        if pacmod2 {
            "STEERING_RPT_1"
        } else {
            "STEERING_RPT"
        },
        &[
            ("MANUAL_INPUT", p.steering_wheel),
            ("OUTPUT_VALUE", p.steering_wheel),
        ],
    );
    push(
        "VEHICLE_SPEED_RPT",
        &[("VEHICLE_SPEED", p.speed), ("VEHICLE_SPEED_VALID", 1.0)],
    );
    out
}
