//! A counting global allocator for the no-allocation tests: it forwards to the system allocator
//! and counts the allocations (and reallocations) a thread makes while it measures.
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: trolley_alloc_count::Counting = trolley_alloc_count::Counting;
//!
//! let n = trolley_alloc_count::allocations(|| hot_path());
//! assert_eq!(n, 0);
//! ```
//!
//! Counting is per thread (tests run on several), so other tests' allocations never count.
//! [`largest_allocation`] gives the largest block asked for instead (runaway reservations).
//! `ALLOC_TRACE=1` prints a backtrace of every 997th counted allocation, to find one.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// The allocator: install it with `#[global_allocator]` in the test binary.
pub struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);
static TRACE: AtomicBool = AtomicBool::new(false);

thread_local! {
    /// Set while this thread's allocations are counted.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    /// The largest block this thread asked for while counting, bytes.
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

fn counting() -> bool {
    COUNTING.try_with(Cell::get).unwrap_or(false)
}

fn count(layout: Layout, size: usize) {
    let _ = LARGEST.try_with(|l| l.set(l.get().max(size)));
    let n = ALLOCS.fetch_add(1, Ordering::Relaxed);
    if TRACE.load(Ordering::Relaxed) && n % 997 == 3 {
        // Not counted: printing allocates.
        set_counting(false);
        eprintln!(
            "ALLOC {} bytes:\n{}",
            layout.size(),
            std::backtrace::Backtrace::force_capture()
        );
        set_counting(true);
    }
}

fn set_counting(on: bool) {
    let _ = COUNTING.try_with(|c| c.set(on));
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if counting() {
            count(layout, layout.size());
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
            count(layout, new_size);
        }
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Starts counting this thread's allocations (for loops whose measured part is inside a
/// callback); returns the count so far, to subtract.
pub fn start() -> u64 {
    TRACE.store(std::env::var_os("ALLOC_TRACE").is_some(), Ordering::Relaxed);
    let n = ALLOCS.load(Ordering::Relaxed);
    set_counting(true);
    n
}

/// Stops counting; returns the allocations since `start` returned `from`.
pub fn stop(from: u64) -> u64 {
    set_counting(false);
    ALLOCS.load(Ordering::Relaxed) - from
}

/// The allocations `f` makes on this thread.
pub fn allocations(f: impl FnOnce()) -> u64 {
    let from = start();
    f();
    stop(from)
}

/// The largest single block (allocation or reallocation's new size) `f` asks for on this
/// thread, bytes: a reader that reserves what a damaged length field claims shows here.
pub fn largest_allocation(f: impl FnOnce()) -> usize {
    let _ = LARGEST.try_with(|l| l.set(0));
    let from = start();
    f();
    stop(from);
    LARGEST.try_with(Cell::get).unwrap_or(0)
}
