//! Synthetic trajectories with known truth (the simulator's world and sensor models, without
//! the wire): accuracy against the INS and GNSS alone, standstill, outliers, outages, NaNs,
//! late measurements, NIS consistency.

use trolley_fusion::Dimensions;
use trolley_fusion::config::DatumSection;
use trolley_fusion::{Aid, Estimator, FusionConfig, Input, ModeSetting, Nanos};
use trolley_msgs::Header;
use trolley_sim::sensors::{Event, SensorConfig, Sensors, TICK_S};
use trolley_sim::{Scenario, Segment, World, WorldConfig};

const T0_NS: u64 = 1_000_000_000;

/// Every test runs the planar (2) and the strapdown (3) filter.
const DIMENSIONS: [u8; 2] = [2, 3];

/// The pose against the truth at one 10 Hz instant.
#[derive(Debug, Clone, Copy)]
struct Sample {
    /// Truth east, north of the reference point, m.
    truth: [f64; 2],
    /// The estimate, m.
    est: [f64; 2],
    /// The filter's standstill decision.
    stationary: bool,
    /// The truth's speed, m/s.
    speed: f64,
    /// Horizontal error of the newest INS solution (at the VN-300), m.
    ins_err: f64,
    /// The truth is inside a GNSS outage (under the bridge).
    gnss_outage: bool,
}

impl Sample {
    fn error(&self) -> f64 {
        (self.est[0] - self.truth[0]).hypot(self.est[1] - self.truth[1])
    }

    fn moving(&self) -> bool {
        self.speed.abs() > 0.05
    }

    /// How far the pose stepped from `before` to this instant beyond the truth's step, m.
    fn step_beyond_truth(&self, before: &Sample) -> f64 {
        let d = [0, 1].map(|k| (self.est[k] - before.est[k]) - (self.truth[k] - before.truth[k]));
        d[0].hypot(d[1])
    }
}

/// The largest step of the pose beyond the truth's between consecutive `samples`, m.
fn largest_step(samples: &[Sample]) -> f64 {
    samples
        .windows(2)
        .map(|w| w[1].step_beyond_truth(&w[0]))
        .fold(0.0, f64::max)
}

struct Run {
    /// One per 10 Hz instant.
    samples: Vec<Sample>,
    ins_err: Vec<f64>,
    gnss_err: Vec<f64>,
    est: Estimator,
}

fn stamp(h: &mut Header, t: f64) {
    h.host_mono_ns = T0_NS + (t * 1e9).round() as u64;
    h.host_real_ns = h.host_mono_ns;
}

/// The message a driver would publish for a sensor event at `t` (host times = sim time).
fn input_of(ev: Event, t: f64) -> Input {
    match ev {
        Event::Imu(mut m) => {
            stamp(&mut m.header, t);
            Input::Imu(m)
        }
        Event::Ins(mut m) => {
            stamp(&mut m.header, t);
            Input::Ins(m)
        }
        Event::Gnss(mut m) => {
            stamp(&mut m.header, t);
            Input::Gnss(m)
        }
        Event::Pacmod(p) => {
            // The PacMOD driver stamps receipt; the report describes the wheel 60 ms ago.
            let mut v = p.vehicle_state(21.5);
            stamp(&mut v.header, t);
            Input::Vehicle(v)
        }
    }
}

/// Runs `scenario` for `seconds`; `tamper` may change or drop inputs (return None to drop).
fn run(
    scenario: Scenario,
    seconds: f64,
    cfg: FusionConfig,
    sensors: SensorConfig,
    mut tamper: impl FnMut(f64, Input) -> Option<Input>,
) -> Run {
    let wcfg = WorldConfig::default();
    let mut world = World::new(wcfg, scenario);
    let mut s = Sensors::new(sensors, wcfg, 7);
    let datum = s.datum();
    let mut est = Estimator::new(FusionConfig {
        datum: DatumSection::at(wcfg.datum),
        ..cfg
    });
    let mut out = Run {
        samples: vec![],
        ins_err: vec![],
        gnss_err: vec![],
        est: Estimator::new(FusionConfig::default()),
    };
    let steps = (seconds / TICK_S) as usize;
    let mut last_ins_err = f64::NAN;
    for k in 0..steps {
        world.step(TICK_S);
        let truth = world.truth();
        let t = truth.t;
        for ev in s.step(&truth) {
            let input = input_of(ev, t);
            let (sn, c) = truth.yaw.sin_cos();
            match &input {
                Input::Ins(m) => {
                    let e = datum.to_enu(m.lat_deg, m.lon_deg, m.alt_m);
                    last_ins_err =
                        (e[0] - (truth.east + c * 1.0)).hypot(e[1] - (truth.north + sn * 1.0));
                    out.ins_err.push(last_ins_err);
                }
                Input::Gnss(m) if m.header.source == 1 => {
                    let e = datum.to_enu(m.lat_deg, m.lon_deg, m.alt_m);
                    out.gnss_err.push(
                        (e[0] - (truth.east + c * 1.0 - sn * 0.5))
                            .hypot(e[1] - (truth.north + sn * 1.0 + c * 0.5)),
                    );
                }
                _ => {}
            }
            if let Some(i) = tamper(t, input) {
                est.push(&i);
            }
        }
        if k % 10 == 9
            && let Some(p) = est.pose_at(Nanos(T0_NS + (t * 1e9).round() as u64))
        {
            out.samples.push(Sample {
                truth: [truth.east, truth.north],
                est: [p.position_enu[0], p.position_enu[1]],
                stationary: est.stationary(),
                speed: truth.speed,
                ins_err: last_ins_err,
                gnss_outage: truth.gnss_outage,
            });
            assert!(
                p.position_enu
                    .iter()
                    .chain(p.ypr.iter())
                    .all(|x| x.is_finite()),
                "finite pose"
            );
        }
    }
    out.est = est;
    out
}

/// Mode `raw` with the filter of `dims` dimensions.
fn raw(dims: u8) -> FusionConfig {
    FusionConfig {
        dimensions: Dimensions::from_number(dims).unwrap(),
        mode: ModeSetting::Raw,
        ..Default::default()
    }
}

/// The default sensors without the random GNSS multipath jumps.
fn without_gnss_jumps() -> SensorConfig {
    SensorConfig {
        gnss_jump_prob: 0.0,
        ..SensorConfig::harsh()
    }
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    (s / n.max(1) as f64).sqrt()
}

fn errors(r: &Run) -> Vec<f64> {
    r.samples.iter().map(Sample::error).collect()
}

#[test]
fn ins_mode_beats_the_ins_on_the_campus_loop() {
    for dims in DIMENSIONS {
        let r = run(
            Scenario::campus_loop(),
            120.0,
            FusionConfig {
                dimensions: Dimensions::from_number(dims).unwrap(),
                mode: ModeSetting::Ins,
                ..Default::default()
            },
            SensorConfig::harsh(),
            |_, i| Some(i),
        );
        let e = errors(&r);
        for (k, chunk) in e.chunks(100).enumerate() {
            eprintln!(
                "  {:3}–{:3} s: fused RMS {:.2}",
                k * 10,
                k * 10 + 10,
                rms(chunk.iter().copied())
            );
        }
        let fused = rms(e.into_iter().skip(50));
        let ins = rms(r.ins_err.iter().copied());
        eprintln!(
            "{dims}D ins mode: fused RMS {fused:.3} m, INS RMS {ins:.3} m, stats {:?}",
            r.est.stats().aids[Aid::InsPosition]
        );
        assert!(fused < ins, "fused {fused} vs INS {ins}");
    }
}

#[test]
fn raw_mode_beats_gnss_alone_on_the_campus_loop() {
    for dims in DIMENSIONS {
        let r = run(
            Scenario::campus_loop(),
            120.0,
            raw(dims),
            SensorConfig::harsh(),
            |_, i| Some(i),
        );
        let fused = rms(errors(&r).into_iter().skip(50));
        let gnss = rms(r.gnss_err.iter().copied());
        eprintln!(
            "{dims}D raw mode: fused RMS {fused:.3} m, GNSS RMS {gnss:.3} m, gnss_pos {:?}",
            r.est.stats().aids[Aid::GnssPosition]
        );
        assert!(fused < gnss, "fused {fused} vs GNSS {gnss}");
    }
}

#[test]
fn parked_ten_minutes_with_a_wandering_ins_the_pose_moves_less_than_a_centimetre() {
    for dims in DIMENSIONS {
        let scenario = Scenario {
            name: "parked".into(),
            segments: vec![
                Segment {
                    seconds: 10.0,
                    speed: 3.0,
                    steering: 1.0,
                    gnss_outage: false,
                },
                Segment {
                    seconds: 3600.0,
                    speed: 0.0,
                    steering: 0.0,
                    gnss_outage: false,
                },
            ],
        };
        let sensors = SensorConfig {
            ins_rest_walk: 0.06,
            ..SensorConfig::harsh()
        };
        let r = run(
            scenario,
            625.0,
            FusionConfig {
                dimensions: Dimensions::from_number(dims).unwrap(),
                ..Default::default()
            },
            sensors,
            |_, i| Some(i),
        );
        // From 15 s (stopped and settled) to the end.
        let parked: Vec<_> = r.samples.iter().skip(150).collect();
        assert!(
            parked.iter().all(|s| s.stationary),
            "stationary detected throughout"
        );
        let [e0, n0] = parked[0].est;
        let motion = parked
            .iter()
            .map(|s| (s.est[0] - e0).hypot(s.est[1] - n0))
            .fold(0.0, f64::max);
        let ins_span = r.ins_err.iter().skip(750).fold(0.0f64, |m, e| m.max(*e));
        eprintln!(
            "{dims}D parked: pose motion {:.4} m, INS error up to {ins_span:.2} m",
            motion
        );
        assert!(
            ins_span > 0.5,
            "the INS must wander for the test to mean anything"
        );
        assert!(motion < 0.01, "pose moved {motion} m at rest");
    }
}

#[test]
fn a_ten_metre_gnss_outlier_is_rejected() {
    for dims in DIMENSIONS {
        let mut injected = false;
        let r = run(
            Scenario::campus_loop(),
            60.0,
            raw(dims),
            without_gnss_jumps(),
            |t, i| match i {
                Input::Gnss(mut g) if (33.0..33.25).contains(&t) && g.header.source == 1 => {
                    g.lat_deg += 10.0 / 111_000.0;
                    injected = true;
                    Some(Input::Gnss(g))
                }
                i => Some(i),
            },
        );
        assert!(injected);
        assert!(
            r.est.stats().aids[Aid::GnssPosition].rejected >= 1,
            "{:?}",
            r.est.stats().aids[Aid::GnssPosition]
        );
        let worst = errors(&r).into_iter().skip(200).fold(0.0, f64::max);
        assert!(worst < 2.0, "worst error {worst}");
    }
}

#[test]
fn a_lasting_gnss_shift_is_rejected_then_re_anchored() {
    for dims in DIMENSIONS {
        // From 40 s every fix is 15 m north of the truth (as after a datum or antenna fault):
        // rejected at first, then after `reanchor_after_s` (5 s) the filter moves onto it.
        let r = run(
            Scenario::campus_loop(),
            60.0,
            raw(dims),
            without_gnss_jumps(),
            |t, i| match i {
                Input::Gnss(mut g) if t >= 40.0 => {
                    g.lat_deg += 15.0 / 111_000.0;
                    Some(Input::Gnss(g))
                }
                i => Some(i),
            },
        );
        let s = r.est.stats();
        let offset = |from: usize, to: usize| {
            let w = &r.samples[from..to];
            w.iter().map(|s| s.est[1] - s.truth[1]).sum::<f64>() / w.len() as f64
        };
        let (before, held, after) = (offset(380, 400), offset(405, 440), offset(520, 590));
        eprintln!(
            "{dims}D GNSS shifted 15 m: north offset {before:.2} m before, {held:.2} m in the \
             first 4 s, {after:.2} m from 52 s; {} re-anchors, {} fixes rejected",
            s.reanchors,
            s.aids[Aid::GnssPosition].rejected
        );
        assert!(s.reanchors >= 1, "no re-anchor");
        assert!(
            before.abs() < 1.5 && held.abs() < 2.0,
            "followed the shift at once"
        );
        assert!(
            (after - 15.0).abs() < 1.5,
            "not re-anchored onto the fixes: {after}"
        );
    }
}

#[test]
fn gnss_outage_of_30_s_dead_reckons_and_recovers() {
    for dims in DIMENSIONS {
        let mut dropped = 0;
        let r = run(
            Scenario::campus_loop(),
            110.0,
            raw(dims),
            without_gnss_jumps(),
            |t, i| match i {
                Input::Gnss(_) | Input::Ins(_) if (40.0..70.0).contains(&t) => {
                    dropped += 1;
                    None
                }
                i => Some(i),
            },
        );
        assert!(dropped > 100);
        let e = errors(&r);
        let during = e[680..700].iter().copied().fold(0.0, f64::max);
        let after = rms(e[900..1050].iter().copied());
        eprintln!("{dims}D outage: error at its end {during:.2} m, RMS 20–35 s after {after:.2} m");
        // Measured: 0.74 m (2D) / 0.60 m (3D) at the end of the outage, 1.03 / 1.05 m after;
        // bounds with a margin of 2× and 1.45×.
        assert!(during < 1.5, "dead reckoning over 30 s drifted {during} m");
        assert!(after < 1.5, "did not recover: {after} m");
    }
}

#[test]
fn non_finite_inputs_are_refused_and_the_state_stays_finite() {
    for dims in DIMENSIONS {
        let mut n = 0u32;
        let r = run(
            Scenario::campus_loop(),
            30.0,
            FusionConfig {
                dimensions: Dimensions::from_number(dims).unwrap(),
                ..Default::default()
            },
            SensorConfig::harsh(),
            |_, i| {
                n += 1;
                Some(match (n % 50, i) {
                    (0, Input::Imu(mut m)) => {
                        m.gyro[2] = f64::NAN;
                        Input::Imu(m)
                    }
                    (1, Input::Vehicle(mut m)) => {
                        m.speed_mps = f64::INFINITY;
                        Input::Vehicle(m)
                    }
                    (2, Input::Ins(mut m)) => {
                        m.lat_deg = f64::NAN;
                        Input::Ins(m)
                    }
                    (3, Input::Gnss(mut m)) => {
                        m.position_std_enu[0] = -1.0;
                        Input::Gnss(m)
                    }
                    (_, i) => i,
                })
            },
        );
        let s = r.est.stats();
        let invalid: u64 = s.inputs.values().map(|i| i.invalid).sum();
        assert!(invalid > 10, "{:?}", s.inputs);
        assert!(
            r.est.filter().is_some_and(|f| f.is_finite())
                || r.est.strapdown().is_some_and(|f| f.is_finite())
        );
    }
}

#[test]
fn late_measurements_within_the_window_are_merged_by_rolling_back() {
    for dims in DIMENSIONS {
        // Late on the receipt clock, exactly: without the sensor clock, whose window would
        // see the late fixes in another order (a nanosecond of rounding apart).
        let mut cfg = raw(dims);
        cfg.timing.sensor_clock = false;
        let sensors = without_gnss_jumps();
        let in_order = run(
            Scenario::campus_loop(),
            60.0,
            cfg.clone(),
            sensors,
            |_, i| Some(i),
        );
        // The same drive with every GNSS fix held back by 0.2 s (its timestamp stays the time
        // of validity): a fresh estimator fed in arrival order.
        let mut est = Estimator::new(FusionConfig {
            datum: DatumSection::at([30.6187, -96.3365, 100.0]),
            ..cfg
        });
        let mut held = 0;
        let wcfg = WorldConfig::default();
        let mut world = World::new(wcfg, Scenario::campus_loop());
        let mut s = Sensors::new(sensors, wcfg, 7);
        let mut queue: std::collections::VecDeque<(f64, Input)> = Default::default();
        let mut last = None;
        for _ in 0..6000 {
            world.step(TICK_S);
            let truth = world.truth();
            let t = truth.t;
            for ev in s.step(&truth) {
                let i = input_of(ev, t);
                if let Input::Gnss(_) = i {
                    queue.push_back((t + 0.2, i));
                    held += 1;
                    continue;
                }
                est.push(&i);
            }
            while queue.front().is_some_and(|(due, _)| *due <= t) {
                est.push(&queue.pop_front().unwrap().1);
            }
            last = est.pose_at(Nanos(T0_NS + (t * 1e9).round() as u64));
        }
        // Deliver what is still held back, so both runs saw the same inputs.
        while let Some((_, i)) = queue.pop_front() {
            est.push(&i);
            last = est.pose_at(Nanos(T0_NS + 60_000_000_000));
        }
        let (p, q) = (
            last.unwrap(),
            in_order.est.pose_at(Nanos(T0_NS + 60_000_000_000)).unwrap(),
        );
        let d =
            (p.position_enu[0] - q.position_enu[0]).hypot(p.position_enu[1] - q.position_enu[1]);
        assert!(held > 500, "{held} fixes held back");
        assert!(est.stats().rolled_back > 200, "{}", est.stats().rolled_back);
        assert!(
            d < 1e-6,
            "late GNSS merged by roll-back gives the in-order result: {d} m apart"
        );
    }
}

#[test]
fn normalised_innovations_are_consistent_with_white_gnss_noise() {
    for dims in DIMENSIONS {
        let sensors = SensorConfig {
            gnss_wander: 0.0,
            gnss_sigma: 1.2,
            ..without_gnss_jumps()
        };
        let mut cfg = raw(dims);
        cfg.gnss.pos_sigma_floor = 0.5;
        let r = run(Scenario::campus_loop(), 120.0, cfg, sensors, |_, i| Some(i));
        let nis = r.est.stats().aids[Aid::GnssPosition].nis_mean();
        eprintln!(
            "{dims}D GNSS position NIS mean {nis:.2} (dim {})",
            r.est.stats().aids[Aid::GnssPosition].dim
        );
        assert!((1.0..3.5).contains(&nis), "NIS {nis}");
    }
}

/// Scores of one run: RMS while driving (fused, the INS at the same instants), the pose's
/// motion while parked, and the largest jump when the cart drives off, m.
#[derive(Debug, Clone, Copy)]
struct Scores {
    fused_moving: f64,
    ins_moving: f64,
    fused_rest_motion: f64,
    ins_rest_motion: f64,
    /// Within 2 s of leaving a stop, the largest step of the pose beyond the truth's step
    /// between two 10 Hz instants.
    departure_jump: f64,
}

/// From 10 s on: RMS of the errors while moving; at rest, how far the pose (and the INS's
/// error) moves within each stop, at most; the jumps when driving off.
fn scores(r: &Run) -> Scores {
    let s: Vec<&Sample> = r.samples.iter().skip(100).collect();
    let moving = || s.iter().filter(|x| x.moving());
    let mut rest = (0.0f64, 0.0f64);
    let mut stop: Option<&Sample> = None;
    for x in &s {
        if x.moving() || !x.stationary {
            stop = None;
            continue;
        }
        let first = *stop.get_or_insert(x);
        rest.0 = rest
            .0
            .max((x.est[0] - first.est[0]).hypot(x.est[1] - first.est[1]));
        rest.1 = rest.1.max((x.ins_err - first.ins_err).abs());
    }
    let mut departure_jump = 0.0f64;
    let mut since_stop = usize::MAX;
    for w in s.windows(2) {
        since_stop = if w[0].stationary {
            0
        } else {
            since_stop.saturating_add(1)
        };
        if since_stop < 20 {
            departure_jump = departure_jump.max(w[1].step_beyond_truth(w[0]));
        }
    }
    Scores {
        fused_moving: rms(moving().map(|x| x.error())),
        ins_moving: rms(moving().map(|x| x.ins_err)),
        fused_rest_motion: rest.0,
        ins_rest_motion: rest.1,
        departure_jump,
    }
}

/// The campus loop without its underpass: the sky open all the way.
fn open_sky() -> Scenario {
    let mut s = Scenario::campus_loop();
    for g in &mut s.segments {
        g.gnss_outage = false;
    }
    s.name = "open_sky".into();
    s
}

/// Mode `ins` on the profile that looks like a real VN-300 on a cart in open sky: while
/// driving the fused pose is never worse than the INS it consumes, and at rest it is still.
#[test]
fn realistic_profile_the_fused_pose_is_never_worse_than_the_ins() {
    for dims in DIMENSIONS {
        let r = run(
            open_sky(),
            240.0,
            FusionConfig {
                dimensions: Dimensions::from_number(dims).unwrap(),
                mode: ModeSetting::Ins,
                ..Default::default()
            },
            SensorConfig::realistic(),
            |_, i| Some(i),
        );
        let sc = scores(&r);
        eprintln!(
            "realistic ins {dims}D: moving fused {:.3} m, INS {:.3} m; motion at rest fused {:.4} m, INS {:.4} m; driving off {:.4} m",
            sc.fused_moving,
            sc.ins_moving,
            sc.fused_rest_motion,
            sc.ins_rest_motion,
            sc.departure_jump
        );
        // docs/estimator.md's figures: 0.201 (2D) / 0.224 (3D) m against the INS's 0.241 m;
        // 0.0 mm at rest against 0.106 m; 9 / 10 mm driving off.
        assert!(sc.fused_moving <= sc.ins_moving, "{sc:?}");
        assert!(sc.fused_rest_motion < 0.01, "{sc:?}");
        assert!(
            sc.departure_jump < 0.03,
            "the step when driving off: {sc:?}"
        );
        assert!(
            sc.ins_rest_motion > 0.05,
            "the INS does move at rest: {sc:?}"
        );
    }
}

/// Mode `raw` on the realistic profile beats its GNSS (whose error wanders, correlated).
#[test]
fn realistic_profile_raw_mode_beats_gnss_alone() {
    for dims in DIMENSIONS {
        let r = run(
            open_sky(),
            240.0,
            raw(dims),
            SensorConfig::realistic(),
            |_, i| Some(i),
        );
        let sc = scores(&r);
        let gnss = rms(r.gnss_err.iter().copied());
        eprintln!(
            "realistic raw {dims}D: moving fused {:.3} m, GNSS {gnss:.3} m; at rest {:.4} m",
            sc.fused_moving, sc.fused_rest_motion
        );
        assert!(sc.fused_moving < gnss, "{sc:?} vs GNSS {gnss}");
        assert!(sc.fused_rest_motion < 0.01, "{sc:?}");
    }
}

/// The campus loop's underpass (GNSS lost, the INS drifting on its IMU): the fused pose on
/// either profile is better than the INS inside it.
#[test]
fn in_the_underpass_the_fused_pose_is_better_than_the_ins() {
    use trolley_sim::sensors::SensorProfile;
    for profile in SensorProfile::ALL {
        for dims in DIMENSIONS {
            let r = run(
                Scenario::campus_loop(),
                240.0,
                FusionConfig {
                    dimensions: Dimensions::from_number(dims).unwrap(),
                    mode: ModeSetting::Ins,
                    ..Default::default()
                },
                profile.config(),
                |_, i| Some(i),
            );
            let inside: Vec<&Sample> = r.samples.iter().filter(|x| x.gnss_outage).collect();
            assert!(inside.len() > 50, "the loop has an underpass");
            let fused = rms(inside.iter().map(|x| x.error()));
            let ins = rms(inside.iter().map(|x| x.ins_err));
            let sc = scores(&r);
            // The largest step of the pose beyond the truth's (10 Hz) after the start-up.
            let jump = largest_step(&r.samples[100..]);
            eprintln!(
                "{profile} ins {dims}D in the underpass: fused {fused:.3} m, INS {ins:.3} m; whole loop {:.3} m; largest jump {jump:.3} m, driving off {:.3} m",
                sc.fused_moving, sc.departure_jump
            );
            assert!(fused < ins, "{profile} {dims}D: fused {fused} vs INS {ins}");
            if profile == SensorProfile::Realistic {
                // The INS comes back 2.4 m off and pulls back (τ 5 s); its PosU says so.
                assert!(jump < 0.1, "{profile} {dims}D: a {jump} m jump");
            }
        }
    }
}

/// A USB serial adapter on a loaded computer: the VN-300's packets arrive 1–30 ms late, in
/// order (FIFO, so in bursts), and the sensor reboots at 60 s (its time starts again). Placed
/// at their sensor instants, the pose is as good as with no delay and does not jump at the
/// reboot; placed at their receipt (`sensor_clock = false`) it is worse.
#[test]
fn transport_jitter_and_a_sensor_reboot_leave_the_pose_alone() {
    let jitter = || {
        let (mut k, mut last) = (0u64, 0u64);
        move |t: f64, mut i: Input| {
            if matches!(i, Input::Imu(_) | Input::Ins(_) | Input::Gnss(_)) {
                k += 1;
                let h = i.header_mut();
                // 1–30 ms (splitmix64 of the message's number).
                let mut x = k.wrapping_add(0x9E37_79B9_7F4A_7C15);
                x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                let delay = 1_000_000 + (x ^ (x >> 31)) % 29_000_000;
                let receipt = (h.host_mono_ns + delay).max(last);
                last = receipt;
                h.host_real_ns += receipt - h.host_mono_ns;
                h.host_mono_ns = receipt;
                if t >= 60.0 {
                    h.sensor_time_ns -= 55_000_000_000;
                }
            }
            Some(i)
        }
    };
    for dims in DIMENSIONS {
        let cfg = |sensor_clock| {
            let mut c = FusionConfig {
                dimensions: Dimensions::from_number(dims).unwrap(),
                mode: ModeSetting::Ins,
                ..Default::default()
            };
            c.timing.sensor_clock = sensor_clock;
            c
        };
        let realistic = SensorConfig::realistic;
        let clean_run = run(open_sky(), 120.0, cfg(true), realistic(), |_, i| Some(i));
        let r = run(open_sky(), 120.0, cfg(true), realistic(), jitter());
        let late_run = run(open_sky(), 120.0, cfg(false), realistic(), jitter());
        let (clean, jittered) = (scores(&clean_run), scores(&r));
        // How far a run's poses are from the undelayed run's, RMS over the 10 Hz instants, m.
        let apart = |x: &Run| {
            rms(x
                .samples
                .iter()
                .zip(&clean_run.samples)
                .map(|(a, b)| (a.est[0] - b.est[0]).hypot(a.est[1] - b.est[1])))
        };
        let (on_clock, at_receipt) = (apart(&r), apart(&late_run));
        let jump = largest_step(&r.samples[590..620]);
        let (offset, relocks) = (
            r.est.sensor_clock().offset_ns(),
            r.est.sensor_clock().relocks,
        );
        eprintln!(
            "{dims}D: moving RMS {:.3} m without delay, {:.3} m with 1–30 ms on the sensor clock; poses {on_clock:.4} m from the undelayed run's on the sensor clock, {at_receipt:.4} m at receipt; largest step around the reboot {jump:.3} m; {relocks} re-lock, offset {offset:?} ns",
            clean.fused_moving, jittered.fused_moving
        );
        assert!(
            jittered.fused_moving < clean.fused_moving * 1.05 + 0.005,
            "{jittered:?} vs {clean:?}"
        );
        assert!(on_clock * 3.0 < at_receipt, "{on_clock} vs {at_receipt} m");
        assert_eq!(relocks, 1, "the reboot re-locks once");
        assert!(jump < 0.03, "a {jump} m step at the reboot");
    }
}

/// Backing out of a parking spot and driving off, INS and GNSS cut for 8 s in each: once while
/// reversing, once while driving forward at the same speed on the mirrored arc.
fn parking_drive(sensors: SensorConfig, dims: u8, cut: (f64, f64), seconds: f64) -> (Run, f64) {
    use trolley_sim::Segment;
    let seg = |seconds, speed, steering| Segment {
        seconds,
        speed,
        steering,
        gnss_outage: false,
    };
    let scenario = Scenario {
        name: "parking".into(),
        segments: vec![
            seg(5.0, 0.0, 0.0),
            seg(14.0, -1.5, -3.0),
            seg(3.0, 0.0, 0.0),
            seg(14.0, 1.5, 3.0),
            seg(5.0, 0.0, 0.0),
        ],
    };
    let cfg = FusionConfig {
        dimensions: Dimensions::from_number(dims).unwrap(),
        mode: ModeSetting::Ins,
        ..Default::default()
    };
    let r = run(scenario, seconds, cfg, sensors, |t, i| match i {
        Input::Ins(_) | Input::Gnss(_) if (cut.0..cut.1).contains(&t) => None,
        i => Some(i),
    });
    // The error the cut added: at its end, against its start (10 Hz samples).
    let at = |t: f64| r.samples[((t * 10.0).round() as usize).min(r.samples.len()) - 1].error();
    let grown = at(cut.1) - at(cut.0);
    (r, grown)
}

/// A PacMOD that reports its speed unsigned (the GEM's PacMOD 2). With the shift report, dead
/// reckoning through an outage that covers the whole reverse runs backwards and ends within
/// the error of the same outage driving forward (the bug: dead reckoning forward, 27.8 m off
/// after 14 m on the cart). Without it, the INS velocity before the outage signs the speed
/// through an outage that starts while reversing. An outage over the whole reverse without the
/// gear leaves the planar filter nothing to tell the direction by (it dead reckons forward, as
/// on the cart); the 3D filter's accelerometer still tells it.
#[test]
fn an_outage_while_reversing_ends_within_the_error_of_one_driving_forward() {
    for dims in DIMENSIONS {
        let unsigned = |shift_report| SensorConfig {
            speed_unsigned: true,
            shift_report,
            ..SensorConfig::realistic()
        };
        // The reverse runs 5–19 s (21 m), the forward arc 22–36 s.
        let (_, forward) = parking_drive(unsigned(true), dims, (22.0, 36.0), 41.0);
        let (_, whole) = parking_drive(unsigned(true), dims, (5.0, 19.0), 41.0);
        let (_, in_reverse) = parking_drive(unsigned(false), dims, (8.0, 16.0), 41.0);
        let (_, blind) = parking_drive(unsigned(false), dims, (5.0, 19.0), 41.0);
        eprintln!(
            "{dims}D: a 14 s outage added {forward:.3} m driving forward, {whole:.3} m reversing with the gear, \
             {blind:.2} m reversing without it; an 8 s one from 3 s into the reverse without the gear {in_reverse:.3} m"
        );
        assert!(
            whole < 1.5 * forward.max(0.1) + 0.2,
            "{dims}D: {whole:.3} m reversing vs {forward:.3} m forward"
        );
        assert!(in_reverse < 0.3, "{dims}D: {in_reverse:.3} m");
        if dims == 2 {
            assert!(
                blind > 10.0,
                "{dims}D: without the gear or a reference: {blind:.2} m"
            );
        } else {
            assert!(
                blind < 1.0,
                "{dims}D: the accelerometer tells the direction: {blind:.2} m"
            );
        }
        for (shift_report, want) in [
            (true, trolley_msgs::SpeedSign::Gear),
            (false, trolley_msgs::SpeedSign::Velocity),
        ] {
            // Inside the 8 s cut while reversing: the sign from the gear, or held from the INS.
            let (r, _) = parking_drive(unsigned(shift_report), dims, (8.0, 16.0), 12.0);
            let status = r.est.status(Nanos(0));
            let sign = trolley_msgs::SpeedSign::from_code(status.speed_sign);
            assert_eq!((sign, status.reversing), (Some(want), 1), "{dims}D");
        }
    }
}

/// With `estimator.geometry.online` the health carries the VN-300's mounting and its σ, and
/// two minutes of the campus loop determine it where the simulated cart has it (mounted as
/// configured).
#[test]
fn the_online_geometry_is_in_the_health_and_finds_the_configured_mounting() {
    for dims in DIMENSIONS {
        let mut cfg = FusionConfig {
            dimensions: Dimensions::from_number(dims).unwrap(),
            mode: ModeSetting::Ins,
            ..Default::default()
        };
        cfg.geometry.online = true;
        let configured = trolley_fusion::Mounting::configured(&cfg.vehicle.mounts);
        let r = run(
            Scenario::campus_loop(),
            120.0,
            cfg,
            SensorConfig::realistic(),
            |_, i| Some(i),
        );
        let status = r.est.status(Nanos(0));
        let records: Vec<(String, f64, f64)> = status
            .calibration()
            .filter(|(name, _)| name.starts_with("mount_"))
            .map(|(name, c)| (name.to_string(), c.value, c.sigma))
            .collect();
        eprintln!("{dims}D: {records:?}");
        let names: Vec<&str> = records.iter().map(|r| r.0.as_str()).collect();
        assert_eq!(
            names,
            [
                "mount_imu_x",
                "mount_imu_y",
                "mount_yaw",
                "mount_position_offset_x",
                "mount_position_offset_y"
            ],
            "{dims}D"
        );
        let yaw = &records[2];
        assert!(
            yaw.2 < 0.005 && yaw.1.abs() < 3.0 * yaw.2 + 1e-4,
            "{dims}D: {yaw:?}"
        );
        let x = &records[0];
        assert!(
            x.2 < 0.1 && (x.1 - configured.imu_m[0]).abs() < 0.05,
            "{dims}D: {x:?}"
        );
    }
}
