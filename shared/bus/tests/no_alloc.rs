//! Allocations of the bus's steady state, counted (a counting global allocator): the wait loop
//! (epoll over the listeners, the tick, the deadlines) and draining subscribers allocate
//! nothing; publishing allocates exactly what iceoryx2 0.10's `loan` does — one small shared
//! state per sample (`ChunkMutSharedState`, an `Arc`), which its public API offers no way
//! around. The assertion is "allocations ≤ samples published", so any allocation of trolley's
//! own on this path fails it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use trolley_bus::process::Shutdown;
use trolley_bus::wait::{self, Input};
use trolley_bus::{Bus, BusConfig, Flow, Topic, Wake};
use trolley_msgs::ImuSample;

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    /// Set while this thread's allocations are counted.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn counting() -> bool {
    COUNTING.try_with(Cell::get).unwrap_or(false)
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if counting() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's contract is the system allocator's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if counting() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
    let (mut warm_allocs, mut warm_published) = (0, 0);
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
            COUNTING.with(|c| c.set(true));
            warm_allocs = ALLOCS.load(Ordering::Relaxed);
            warm_published = published;
        }
        if ticks >= WARM_UP + 1500 {
            COUNTING.with(|c| c.set(false));
            Flow::Stop
        } else {
            Flow::Continue
        }
    })
    .unwrap();
    let allocs = ALLOCS.load(Ordering::Relaxed) - warm_allocs;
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
