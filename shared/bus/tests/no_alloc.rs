//! Allocations of the bus's steady state, counted (a counting global allocator): the wait loop
//! (epoll over the listeners, the tick, the deadlines) and draining subscribers allocate
//! nothing; publishing allocates exactly what iceoryx2 0.10's `loan` does — one small shared
//! state per sample (`ChunkMutSharedState`, an `Arc`), which its public API offers no way
//! around. The assertion is "allocations ≤ samples published", so any allocation of trolley's
//! own on this path fails it.

use std::time::Duration;
use trolley_bus::process::Shutdown;
use trolley_bus::wait::{self, Input};
use trolley_bus::{Bus, BusConfig, Flow, Topic, Wake};
use trolley_msgs::ImuSample;

#[global_allocator]
static GLOBAL: trolley_alloc_count::Counting = trolley_alloc_count::Counting;

#[test]
fn the_wait_loop_and_draining_allocate_nothing_and_publishing_only_iceoryx2s_sample_state() {
    let domain = BusConfig::isolated();
    let bus = Bus::open("no_alloc", &domain).unwrap();
    let mut publisher = bus.publisher::<ImuSample>(Topic::Imu).unwrap();
    let subscriber = bus.subscriber::<ImuSample>(Topic::Imu).unwrap();
    let inputs = [Input {
        listener: subscriber.listener(),
        deadline: Some(Duration::from_millis(3)),
    }];
    let never = Shutdown::new();
    let (mut ticks, mut published, mut received, mut deadlines) = (0u64, 0u64, 0u64, 0u64);
    let (mut from, mut warm_published, mut allocs) = (0, 0, 0);
    const WARM_UP: u64 = 200;
    // 1 kHz tick: publish on most ticks, skip a stretch now and then so deadlines fire too.
    wait::run(&inputs, Some(Duration::from_millis(1)), &never, |wake| {
        match wake {
            Wake::Tick => {
                ticks += 1;
                if ticks % 50 < 40 && publisher.publish_with(|m| m.delta_time_s = 1e-3).is_ok() {
                    published += 1;
                }
            }
            Wake::Data(_) => {
                let _ = subscriber.drain(|_| received += 1);
            }
            Wake::Deadline(_) => deadlines += 1,
            Wake::Idle => {}
        }
        if ticks == WARM_UP {
            // Count from here on (this thread only).
            from = trolley_alloc_count::start();
            warm_published = published;
        }
        if ticks >= WARM_UP + 1500 {
            allocs = trolley_alloc_count::stop(from);
            Flow::Stop
        } else {
            Flow::Continue
        }
    })
    .unwrap();
    let samples = published - warm_published;
    eprintln!(
        "no_alloc: {samples} published, {received} received, {deadlines} deadlines, {allocs} allocations"
    );
    assert!(
        samples > 1000 && received >= published - 1,
        "{samples} / {received}"
    );
    assert!(deadlines > 0, "the deadlines fired");
    assert!(
        allocs <= samples,
        "{allocs} allocations for {samples} samples"
    );
    drop((subscriber, publisher, bus));
    domain.remove_files();
}
