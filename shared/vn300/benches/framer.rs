//! Framing + decoding a realistic VN-300 stream: the golf-cart configuration's three messages
//! (BO1 IMU 104 B at 100 Hz, BO2 INS 136 B at 50 Hz, BO3 GNSS 154 B at 5 Hz), 10 s of data, fed
//! in 4 KiB chunks as a serial port delivers them.
// criterion's `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use trolley_vn300_proto::*;

fn bo1(t: u64) -> Packet {
    Packet {
        common: Some(Common {
            time_startup: Some(t),
            time_gps: Some(t + 1),
            ..Default::default()
        }),
        imu: Some(Imu {
            uncomp_accel: Some([0.1, -0.2, -9.8]),
            uncomp_gyro: Some([0.001, 0.002, -0.003]),
            temp: Some(31.5),
            delta_theta: Some(DeltaTheta {
                dtime: 0.01,
                dtheta: [0.01, 0.02, 0.03],
            }),
            delta_vel: Some([0.001, 0.002, -0.098]),
            accel: Some([0.1, -0.2, -9.8]),
            angular_rate: Some([0.001, 0.002, -0.003]),
            ..Default::default()
        }),
        ..Default::default()
    }
}

fn bo2(t: u64) -> Packet {
    Packet {
        common: Some(Common {
            time_startup: Some(t),
            time_gps: Some(t + 1),
            ..Default::default()
        }),
        attitude: Some(Attitude {
            ypr: Some([12.0, 0.5, -1.0]),
            quaternion: Some([0.0, 0.0, 0.1, 0.995]),
            linear_accel_body: Some([0.0, 0.0, 0.0]),
            ypr_u: Some([0.5, 0.1, 0.1]),
            ..Default::default()
        }),
        ins: Some(Ins {
            ins_status: Some(0x0205),
            pos_lla: Some([40.1, -88.2, 200.0]),
            vel_body: Some([3.0, 0.0, 0.0]),
            vel_ned: Some([2.0, 2.2, 0.0]),
            pos_u: Some(0.5),
            vel_u: Some(0.05),
            ..Default::default()
        }),
        ..Default::default()
    }
}

fn bo3(t: u64) -> Packet {
    let gnss = Gnss {
        tow: Some(t),
        week: Some(2300),
        num_sats: Some(12),
        fix: Some(3),
        pos_lla: Some([40.1, -88.2, 200.0]),
        vel_ned: Some([2.0, 2.2, 0.0]),
        pos_u: Some([1.0, 1.0, 2.0]),
        vel_u: Some(0.1),
        time_info: Some(TimeInfo {
            status: 7,
            leap_seconds: 18,
        }),
        dop: Some(Dop {
            gdop: 1.5,
            pdop: 1.3,
            tdop: 0.8,
            vdop: 1.0,
            hdop: 0.9,
            ndop: 0.6,
            edop: 0.6,
        }),
        ..Default::default()
    };
    let gnss2 = Gnss {
        tow: Some(t),
        num_sats: Some(11),
        fix: Some(3),
        pos_lla: Some([40.1, -88.2, 200.0]),
        ..Default::default()
    };
    Packet {
        common: Some(Common {
            time_startup: Some(t),
            time_gps: Some(t + 1),
            ..Default::default()
        }),
        gnss1: Some(gnss),
        gnss2: Some(gnss2),
        ..Default::default()
    }
}

fn stream(seconds: u64) -> (Vec<u8>, u64) {
    let mut out = Vec::new();
    let mut n = 0;
    for tick in 0..seconds * 100 {
        let t = tick * 10_000_000;
        bo1(t).encode_into(&mut out);
        n += 1;
        if tick.is_multiple_of(2) {
            bo2(t).encode_into(&mut out);
            n += 1;
        }
        if tick.is_multiple_of(20) {
            bo3(t).encode_into(&mut out);
            n += 1;
        }
    }
    (out, n)
}

fn bench(c: &mut Criterion) {
    let (data, packets) = stream(10);
    assert_eq!(bo1(0).encode().len(), 104);
    assert_eq!(bo2(0).encode().len(), 136);
    assert_eq!(bo3(0).encode().len(), 154);
    eprintln!("stream: {} bytes, {packets} packets", data.len());
    let mut g = c.benchmark_group("vn300");
    g.throughput(Throughput::Bytes(data.len() as u64));
    g.bench_function("frame", |b| {
        b.iter(|| {
            let mut f = Framer::new();
            let mut n = 0u64;
            for chunk in data.chunks(4096) {
                f.push(chunk, |fr| n += fr.bytes.len() as u64);
            }
            black_box(n)
        })
    });
    g.bench_function("frame_and_decode", |b| {
        b.iter(|| {
            let mut f = Framer::new();
            let mut n = 0u64;
            for chunk in data.chunks(4096) {
                f.push(chunk, |fr| {
                    if let Some(Ok(p)) = fr.packet().map(|v| v.decode()) {
                        n += p.common.is_some() as u64;
                    }
                });
            }
            assert_eq!(n, packets);
            black_box(n)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
