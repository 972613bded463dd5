//! In-process checks of the bus layer on real iceoryx2 shared memory, each test in its own domain.

use std::time::{Duration, Instant};
use trolley_bus::process::Shutdown;
use trolley_bus::wait::{self, Input};
use trolley_bus::{Bus, BusConfig, Flow, Topic, Wake};
use trolley_msgs::{ImuSample, Pose};

#[test]
fn publish_reaches_subscriber_with_sequence_numbers() {
    let cfg = BusConfig::isolated();
    let bus = Bus::open("test_pub", &cfg).unwrap();
    let mut publisher = bus.publisher::<ImuSample>(Topic::Imu).unwrap();
    let subscriber = bus.subscriber::<ImuSample>(Topic::Imu).unwrap();
    for i in 0..5 {
        publisher
            .publish_with(|m| m.accel = [i as f64, 0.0, 9.81])
            .unwrap();
    }
    let mut got = Vec::new();
    let d = subscriber
        .drain(|m| got.push((m.header.seq, m.accel[0])))
        .unwrap();
    assert_eq!(d.samples, 5);
    assert_eq!(d.lost, 0);
    assert_eq!(got, vec![(0, 0.0), (1, 1.0), (2, 2.0), (3, 3.0), (4, 4.0)]);
}

#[test]
fn wrong_payload_type_is_refused() {
    let cfg = BusConfig::isolated();
    let bus = Bus::open("test_types", &cfg).unwrap();
    let e = bus.publisher::<Pose>(Topic::Imu).err().expect("must fail");
    assert!(e.to_string().contains("trolley::ImuSample/v1"), "{e}");
}

#[test]
fn late_subscriber_gets_last_sample_at_once() {
    let cfg = BusConfig::isolated();
    let bus = Bus::open("test_late", &cfg).unwrap();
    let mut publisher = bus.publisher::<Pose>(Topic::Pose).unwrap();
    publisher
        .publish_with(|p| p.position_enu = [1.0, 2.0, 3.0])
        .unwrap();
    let late = bus.subscriber::<Pose>(Topic::Pose).unwrap();
    publisher.update_connections();
    let p = late.latest().unwrap().expect("history sample");
    assert_eq!(p.position_enu, [1.0, 2.0, 3.0]);
}

#[test]
fn full_queue_drops_oldest_and_counts_loss_without_blocking() {
    let cfg = BusConfig::isolated();
    let bus = Bus::open("test_overflow", &cfg).unwrap();
    let mut publisher = bus.publisher::<Pose>(Topic::Pose).unwrap();
    let sub = bus.subscriber::<Pose>(Topic::Pose).unwrap();
    publisher.publish(&Pose::default()).unwrap();
    assert_eq!(sub.drain(|_| {}).unwrap().samples, 1); // seq 0 seen
    let n = 10 * Topic::Pose.settings().buffer;
    for _ in 0..n {
        publisher.publish(&Pose::default()).unwrap(); // never blocks although nobody reads
    }
    let mut first = None;
    let d = sub
        .drain(|p| {
            first.get_or_insert(p.header.seq);
        })
        .unwrap();
    assert_eq!(d.samples, Topic::Pose.settings().buffer);
    // The newest samples are kept; the gap after seq 0 is counted as loss.
    assert_eq!(first, Some((n + 1 - d.samples) as u64));
    assert_eq!(d.lost as usize, n - d.samples);
}

#[test]
fn waitset_wakes_on_data_and_reports_deadline() {
    let cfg = BusConfig::isolated();
    let bus = Bus::open("test_wait", &cfg).unwrap();
    let mut publisher = bus.publisher::<ImuSample>(Topic::Imu).unwrap();
    let sub = bus.subscriber::<ImuSample>(Topic::Imu).unwrap();
    publisher.publish(&ImuSample::default()).unwrap();
    let shutdown = Shutdown::new();
    let inputs = [Input {
        listener: sub.listener(),
        deadline: Some(Duration::from_millis(50)),
    }];
    let (mut data, mut deadlines) = (0, 0);
    let start = Instant::now();
    wait::run(&inputs, None, &shutdown, |w| {
        match w {
            Wake::Data(0) => data += sub.drain(|_| {}).unwrap().samples,
            Wake::Deadline(0) => deadlines += 1,
            _ => {}
        }
        if (data > 0 && deadlines > 0) || start.elapsed() > Duration::from_secs(5) {
            Flow::Stop
        } else {
            Flow::Continue
        }
    })
    .unwrap();
    assert_eq!(data, 1);
    assert!(deadlines >= 1);
}

#[test]
fn shutdown_ends_the_loop() {
    let cfg = BusConfig::isolated();
    let bus = Bus::open("test_stop", &cfg).unwrap();
    let sub = bus.subscriber::<ImuSample>(Topic::Imu).unwrap();
    let shutdown = Shutdown::new();
    let trigger = shutdown.clone();
    let t = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(150));
        trigger.request();
        Instant::now()
    });
    let inputs = [Input {
        listener: sub.listener(),
        deadline: None,
    }];
    let mut ticks_before_request = 0;
    wait::run(&inputs, Some(Duration::from_millis(20)), &shutdown, |_| {
        if !shutdown.requested() {
            ticks_before_request += 1;
        }
        Flow::Continue
    })
    .unwrap();
    // The loop (whose callback never stops it) returned because shutdown was requested, and
    // only then: the flag is read here, before the requesting thread is joined.
    let returned = Instant::now();
    assert!(
        shutdown.requested(),
        "the loop ended without a shutdown request"
    );
    let requested = t.join().unwrap();
    assert!(
        ticks_before_request >= 3,
        "20 ms ticks ran while waiting ({ticks_before_request})"
    );
    // Gross sanity bound (the contract: every loop notices within 100 ms, a process ends in 1 s).
    assert!(
        returned.duration_since(requested) < Duration::from_secs(1),
        "ended {:?} after the request",
        returned.duration_since(requested)
    );
}

#[test]
fn topics_are_listed_with_port_counts() {
    let cfg = BusConfig::isolated();
    let bus = Bus::open("test_list", &cfg).unwrap();
    let _p = bus.publisher::<Pose>(Topic::Pose).unwrap();
    let _s = bus.subscriber::<Pose>(Topic::Pose).unwrap();
    let names = bus.list_services().unwrap();
    assert!(
        names.iter().any(|(n, _)| n == "trolley/estimator/pose"),
        "{names:?}"
    );
    assert_eq!(bus.port_counts(Topic::Pose), Some((1, 1)));
    assert_eq!(bus.port_counts(Topic::Imu), None);
}
