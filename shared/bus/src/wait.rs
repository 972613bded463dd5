//! Waiting without busy polling: one WaitSet over the inputs' listeners, with deadlines per input
//! (a producer that goes silent is reported) and an optional periodic tick.

use crate::BusError;
use crate::process::Shutdown;
use crate::timer::GridTimer;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use std::time::Duration;

/// Longest a wait blocks before the shutdown flag is looked at again.
pub const SHUTDOWN_POLL: Duration = Duration::from_millis(100);

/// Why the loop woke.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Input `i` (index into the `inputs` slice) has new events: drain its subscriber.
    Data(usize),
    /// Input `i` produced nothing for longer than its deadline.
    Deadline(usize),
    /// The periodic tick (on a grid of CLOCK_MONOTONIC, which the callback may move with
    /// [`GridTimer::restart_from`]; one per wake even when the loop was late and periods
    /// passed).
    Tick,
    /// Every [`SHUTDOWN_POLL`], whatever else happened (lets callers do housekeeping).
    Idle,
}

/// What the callback wants next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Keep going.
    Continue,
    /// Leave the loop.
    Stop,
}

/// One input of the loop: a listener and, optionally, the longest silence tolerated.
pub struct Input<'a> {
    /// The listener (from [`crate::Subscriber::listener`]).
    pub listener: &'a Listener<ipc::Service>,
    /// Report [`Wake::Deadline`] when nothing arrived within this time.
    pub deadline: Option<Duration>,
}

/// Most inputs one loop waits on.
pub const MAX_INPUTS: usize = 15;

/// Runs until `on_wake` returns [`Flow::Stop`] or `shutdown` is requested (at once on a signal,
/// else within [`SHUTDOWN_POLL`]). `on_wake` is called once per input with new events, missed
/// deadline, tick, and every [`SHUTDOWN_POLL`] ([`Wake::Idle`]).
///
/// One `epoll` set over the listeners' file descriptors and the tick's `timerfd`, with the
/// deadlines kept here: after setup the loop makes no allocation and one `epoll_wait` per
/// wake-up (iceoryx2's WaitSet allocates twice per wake-up and keeps a deadline queue).
pub fn run(
    inputs: &[Input<'_>],
    tick: Option<Duration>,
    shutdown: &Shutdown,
    on_wake: impl FnMut(Wake) -> Flow,
) -> Result<(), BusError> {
    let timer = tick.map(GridTimer::new).transpose()?;
    run_with_timer(inputs, timer.as_ref(), shutdown, on_wake)
}

/// [`run`] with the caller's tick timer, which the callback may move
/// ([`GridTimer::restart_from`]): a tick one period after the loop last acted on its own.
pub fn run_with_timer(
    inputs: &[Input<'_>],
    timer: Option<&GridTimer>,
    shutdown: &Shutdown,
    mut on_wake: impl FnMut(Wake) -> Flow,
) -> Result<(), BusError> {
    if inputs.len() > MAX_INPUTS {
        return Err(BusError::from_cause(
            "wait loop",
            std::io::Error::other(format!("{} inputs, at most {MAX_INPUTS}", inputs.len())),
        ));
    }
    let epoll = Epoll::new()?;
    for (i, input) in inputs.iter().enumerate() {
        epoll.add(fd_of(input.listener), i as u64)?;
    }
    // The tick is a timerfd on a CLOCK_MONOTONIC grid: no drift, no millisecond rounding.
    if let Some(t) = timer {
        epoll.add(fd_of(t), TIMER_KEY)?;
    }
    let now = trolley_msgs::now_monotonic_ns();
    // When each input last woke the loop or was reported late, ns.
    let mut heard = [now; MAX_INPUTS];
    let mut next_idle = now + SHUTDOWN_POLL.as_nanos() as u64;
    let mut events = [libc::epoll_event { events: 0, u64: 0 }; MAX_INPUTS + 1];
    while !shutdown.requested() {
        let now = trolley_msgs::now_monotonic_ns();
        let mut wake_at = next_idle;
        for (i, input) in inputs.iter().enumerate() {
            if let Some(d) = input.deadline {
                wake_at = wake_at.min(heard[i] + d.as_nanos() as u64);
            }
        }
        // epoll counts milliseconds: round up, so that a wake-up is never early.
        let timeout_ms = wake_at
            .saturating_sub(now)
            .div_ceil(1_000_000)
            .min(i32::MAX as u64);
        let ready = epoll.wait(&mut events, timeout_ms as i32)?;
        let now = trolley_msgs::now_monotonic_ns();
        for ev in &events[..ready] {
            let key = ev.u64;
            let wake = if key == TIMER_KEY {
                match timer.map_or(0, GridTimer::expirations) {
                    0 => continue,
                    _ => Wake::Tick,
                }
            } else {
                let i = key as usize;
                heard[i] = now;
                Wake::Data(i)
            };
            if on_wake(wake) == Flow::Stop {
                return Ok(());
            }
        }
        for (i, input) in inputs.iter().enumerate() {
            if let Some(d) = input.deadline
                && now >= heard[i] + d.as_nanos() as u64
            {
                heard[i] = now;
                if on_wake(Wake::Deadline(i)) == Flow::Stop {
                    return Ok(());
                }
            }
        }
        if now >= next_idle {
            next_idle = now + SHUTDOWN_POLL.as_nanos() as u64;
            if on_wake(Wake::Idle) == Flow::Stop {
                return Ok(());
            }
        }
    }
    Ok(())
}

/// The `epoll` key of the tick's timer (inputs use their index).
const TIMER_KEY: u64 = u64::MAX;

fn fd_of(f: &impl FileDescriptorBased) -> i32 {
    // SAFETY: the descriptor outlives the loop (the listener or timer is borrowed for it), and
    // it is only registered with epoll, never closed here.
    unsafe { f.file_descriptor().native_handle() }
}

/// An `epoll` instance, closed on drop.
struct Epoll(i32);

impl Epoll {
    fn new() -> Result<Self, BusError> {
        // SAFETY: no memory preconditions; the result is checked.
        let fd = unsafe { libc::epoll_create1(libc::EPOLL_CLOEXEC) };
        if fd < 0 {
            return Err(BusError::from_cause(
                "epoll_create1",
                std::io::Error::last_os_error(),
            ));
        }
        Ok(Epoll(fd))
    }

    /// Watches `fd` for readability (level-triggered), reported with `key`.
    fn add(&self, fd: i32, key: u64) -> Result<(), BusError> {
        let mut ev = libc::epoll_event {
            events: libc::EPOLLIN as u32,
            u64: key,
        };
        // SAFETY: a valid epoll fd and a valid event pointer.
        if unsafe { libc::epoll_ctl(self.0, libc::EPOLL_CTL_ADD, fd, &mut ev) } != 0 {
            return Err(BusError::from_cause(
                "epoll_ctl",
                std::io::Error::last_os_error(),
            ));
        }
        Ok(())
    }

    /// Waits at most `timeout_ms`; returns how many entries of `events` are filled (0 on a
    /// timeout or a signal).
    fn wait(&self, events: &mut [libc::epoll_event], timeout_ms: i32) -> Result<usize, BusError> {
        // SAFETY: `events` is a valid buffer of `events.len()` entries.
        let n = unsafe {
            libc::epoll_wait(self.0, events.as_mut_ptr(), events.len() as i32, timeout_ms)
        };
        if n >= 0 {
            return Ok(n as usize);
        }
        let e = std::io::Error::last_os_error();
        if e.kind() == std::io::ErrorKind::Interrupted {
            Ok(0)
        } else {
            Err(BusError::from_cause("epoll_wait", e))
        }
    }
}

impl Drop for Epoll {
    fn drop(&mut self) {
        // SAFETY: our own descriptor, closed once.
        unsafe { libc::close(self.0) };
    }
}
