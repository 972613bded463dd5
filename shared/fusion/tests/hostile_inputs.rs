//! Hostile numbers and times in every input field: NaN, ±∞, huge, denormal; time going
//! backwards, jumping an hour forward, duplicate timestamps. The estimator refuses and counts;
//! its state and every pose stay finite.

use proptest::prelude::*;
use trolley_fusion::Dimensions;
use trolley_fusion::{Arrival, Estimator, FusionConfig, Input, Nanos, Source, Stats};
use trolley_msgs::{
    GnssFix, Header, ImuSample, InsSolution, Signal, VehicleState, gnss_valid, imu_valid,
    ins_flags, ins_valid, vehicle_flags,
};

fn weird() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -50.0f64..50.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e300),
        1 => Just(-1e300),
        1 => Just(5e-324),
        1 => Just(0.0),
    ]
}

fn header(t: u64) -> Header {
    Header {
        host_mono_ns: t,
        host_real_ns: t,
        valid: u32::MAX,
        source: 1,
        ..Header::default()
    }
}

fn input() -> impl Strategy<Value = (u8, [f64; 6], i64)> {
    (
        0u8..4,
        proptest::array::uniform6(weird()),
        prop_oneof![6 => 0i64..30_000_000, 1 => Just(-400_000_000i64), 1 => Just(3_600_000_000_000i64), 1 => Just(0i64), 1 => Just(-5_000_000_000i64)],
    )
}

fn build(kind: u8, v: [f64; 6], t: u64) -> Input {
    match kind {
        0 => {
            let mut m = ImuSample {
                accel: [v[0], v[1], 9.81 + v[2]],
                gyro: [v[3], v[4], v[5]],
                ..ImuSample::default()
            };
            m.header = header(t);
            m.header.valid = imu_valid::ACCEL | imu_valid::GYRO;
            Input::Imu(m)
        }
        1 => {
            let mut m = VehicleState {
                speed_mps: v[0],
                road_wheel_angle_rad: v[1] * 0.01,
                flags: vehicle_flags::SPEED_VALID,
                ..VehicleState::default()
            };
            m.header = header(t);
            m.header.valid = Signal::set(&[Signal::Steering, Signal::Speed]);
            Input::Vehicle(m)
        }
        2 => {
            let mut m = GnssFix {
                lat_deg: 30.6 + v[0] * 1e-5,
                lon_deg: -96.3 + v[1] * 1e-5,
                alt_m: v[2],
                fix_type: 3,
                velocity_enu: [v[3], v[4], 0.0],
                position_std_enu: [v[5].abs(), v[5].abs(), 1.0],
                velocity_std: 0.1,
                ..GnssFix::default()
            };
            m.header = header(t);
            m.header.valid = gnss_valid::FIX
                | gnss_valid::POSITION
                | gnss_valid::VELOCITY
                | gnss_valid::POSITION_STD
                | gnss_valid::VELOCITY_STD;
            Input::Gnss(m)
        }
        _ => {
            let mut m = InsSolution {
                status_raw: 0x0206,
                mode: 2,
                status_flags: ins_flags::GNSS_FIX | ins_flags::GNSS_COMPASS,
                lat_deg: 30.6 + v[0] * 1e-5,
                lon_deg: -96.3 + v[1] * 1e-5,
                alt_m: v[2],
                ypr: [v[3], v[4], v[5]],
                position_std: v[5].abs(),
                attitude_std_rpy: [0.01, 0.01, v[4].abs()],
                ..InsSolution::default()
            };
            m.header = header(t);
            m.header.valid = ins_valid::STATUS
                | ins_valid::ATTITUDE
                | ins_valid::POSITION
                | ins_valid::POSITION_STD
                | ins_valid::ATTITUDE_STD;
            Input::Ins(m)
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn state_stays_finite_whatever_comes_in(
        seq in proptest::collection::vec(input(), 1..400),
        dimensions in 2u8..=3,
    ) {
        let mut est = Estimator::new(FusionConfig { dimensions: Dimensions::from_number(dimensions).unwrap(), ..FusionConfig::default() });
        // A clean start first, so that the hostile inputs meet a running filter.
        let mut t: i64 = 10_000_000_000;
        for _ in 0..50 {
            t += 20_000_000;
            est.push(&build(3, [0.5; 6], t as u64));
        }
        prop_assert!(est.initialized(), "the clean start initialises the filter");
        let mut checked = 0;
        for (kind, v, dt) in seq {
            t = (t + dt).max(1);
            est.push(&build(kind, v, t as u64));
            if let Some(f) = est.filter() {
                prop_assert!(f.is_finite(), "state or covariance not finite");
            }
            if let Some(f) = est.strapdown() {
                prop_assert!(f.is_finite(), "3D state or covariance not finite");
            }
            // Uninitialised only after a reset (a non-finite state is dropped, never published).
            if let Some(p) = est.pose_at(Nanos(t as u64 + 5_000_000)) {
                checked += 1;
                prop_assert!(p.position_enu.iter().chain(&p.ypr).chain(&p.velocity_enu).all(|x| x.is_finite()), "pose not finite");
                prop_assert!(p.pose_covariance.iter().flatten().all(|x| x.is_finite()));
                prop_assert!(p.velocity_covariance.iter().flatten().all(|x| x.is_finite()));
                prop_assert!(p.orientation.iter().chain(&p.angular_rate_body).all(|x| x.is_finite()));
                prop_assert!(p.lat_deg.is_finite() && p.lon_deg.is_finite());
            }
        }
        prop_assert!(checked > 0, "poses were checked while it ran");
        // And it recovers: clean inputs after the storm give a finite pose again (the stream
        // may have jumped ahead, so they continue from the newest time it accepted).
        let mut t = est.time().ns().max(t as u64);
        for _ in 0..200 {
            t += 20_000_000;
            est.push(&build(3, [0.5; 6], t));
        }
        let p = est.pose_at(Nanos(t));
        prop_assert!(p.is_some_and(|p| p.position_enu.iter().all(|x| x.is_finite())), "recovered after the hostile inputs");
    }
}

#[test]
fn refusals_are_counted() {
    let mut est = Estimator::new(FusionConfig::default());
    est.push(&build(0, [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0], 1_000));
    est.push(&build(1, [f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0], 2_000));
    est.push(&build(2, [f64::NAN, 0.0, 0.0, 0.0, 0.0, 1.0], 3_000));
    est.push(&build(3, [0.0, 0.0, 0.0, f64::NAN, 0.0, 0.5], 4_000));
    let invalid = |s: &Stats| Source::ALL.map(|src| s.inputs[src].invalid);
    assert_eq!(invalid(&est.stats()), [1, 1, 1, 1]);
    assert_eq!(
        est.stats().inputs[Source::Ins].last.map(|l| l.1),
        Some(Arrival::Invalid),
        "the last INS input's verdict"
    );
    // Time far behind the newest input is refused once the filter runs.
    for k in 0..50u64 {
        est.push(&build(
            3,
            [0.0; 6].map(|_| 0.5),
            10_000_000_000 + k * 20_000_000,
        ));
    }
    assert!(est.initialized());
    est.push(&build(0, [0.0; 6], 1_000_000));
    assert_eq!(est.stats().inputs[Source::Imu].too_old, 1);
    assert_eq!(
        est.stats().inputs[Source::Imu].last.map(|l| l.1),
        Some(Arrival::TooOld)
    );
}

#[test]
fn a_stamp_an_hour_ahead_is_refused_but_a_whole_stream_ahead_is_followed() {
    let mut est = Estimator::new(FusionConfig::default());
    let t0 = 10_000_000_000u64;
    for k in 0..100u64 {
        est.push(&build(3, [0.5; 6], t0 + k * 20_000_000));
    }
    assert!(est.initialized());
    let hour = 3_600_000_000_000u64;
    // One input an hour ahead: refused, and the filter goes on at its own time.
    assert!(!est.push(&build(3, [0.5; 6], t0 + 2_000_000_000 + hour)));
    let from_future = |s: &Stats| s.inputs.values().map(|i| i.from_future).sum::<u64>();
    assert_eq!(from_future(&est.stats()), 1);
    assert!(est.push(&build(3, [0.5; 6], t0 + 2_020_000_000)));
    // Every input 10 s ahead from now on (all sensors were away): refused for 0.5 s of their
    // timeline, then followed.
    let ahead = t0 + 12_000_000_000;
    let accepted: Vec<bool> = (0..40u64)
        .map(|k| est.push(&build(3, [0.5; 6], ahead + k * 20_000_000)))
        .collect();
    let first = accepted.iter().position(|a| *a).expect("followed");
    assert_eq!(first, 25, "after 0.5 s of inputs ahead: {accepted:?}");
    assert!(accepted[first..].iter().all(|a| *a));
    assert_eq!(est.stats().time_jumps, 1);
}

#[test]
fn arrival_counters_survive_a_roll_back() {
    // A roll-back restores the snapshot's update statistics; what arrived (and was refused)
    // since must still be counted.
    let mut est = Estimator::new(FusionConfig::default());
    let t0 = 10_000_000_000u64;
    for k in 0..100u64 {
        est.push(&build(3, [0.5; 6], t0 + k * 20_000_000));
    }
    let newest = t0 + 99 * 20_000_000;
    assert!(!est.push(&build(3, [0.5; 6], newest + 3_600_000_000_000)));
    assert!(!est.push(&build(0, [f64::NAN; 6], newest)));
    let before = est.stats();
    // A late IMU sample 100 ms back: merged by rolling back.
    assert!(est.push(&build(0, [0.0; 6], newest - 100_000_000)));
    let after = est.stats();
    assert_eq!(after.rolled_back, before.rolled_back + 1);
    let imu = Source::Imu;
    for src in Source::ALL {
        assert_eq!(
            after.inputs[src].from_future,
            before.inputs[src].from_future
        );
        assert_eq!(after.inputs[src].invalid, before.inputs[src].invalid);
    }
    assert_eq!(after.inputs[Source::Ins].from_future, 1);
    assert_eq!(after.inputs[imu].received, before.inputs[imu].received + 1);
    assert_eq!(after.inputs[imu].last.map(|l| l.1), Some(Arrival::Accepted));
}
