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
    /// The periodic tick (on a fixed grid of CLOCK_MONOTONIC; one per wake even when the loop
    /// was late and periods passed).
    Tick,
    /// Nothing happened for [`SHUTDOWN_POLL`] (lets callers do housekeeping).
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

/// Runs until `on_wake` returns [`Flow::Stop`] or `shutdown` is requested (then within
/// [`SHUTDOWN_POLL`]). `on_wake` is called once per event, deadline, tick or idle period.
pub fn run(
    inputs: &[Input<'_>],
    tick: Option<Duration>,
    shutdown: &Shutdown,
    mut on_wake: impl FnMut(Wake) -> Flow,
) -> Result<(), BusError> {
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| BusError::new("create waitset", e))?;
    let mut guards = Vec::with_capacity(inputs.len());
    for input in inputs {
        let guard = match input.deadline {
            Some(d) => waitset.attach_deadline(input.listener, d),
            None => waitset.attach_notification(input.listener),
        }
        .map_err(|e| BusError::new("attach listener to waitset", e))?;
        guards.push(guard);
    }
    // The tick is a timerfd on a fixed CLOCK_MONOTONIC grid: no drift, no millisecond rounding.
    let timer = tick.map(GridTimer::new).transpose()?;
    let tick_guard = match &timer {
        Some(t) => Some(
            waitset
                .attach_notification(t)
                .map_err(|e| BusError::new("attach timer to waitset", e))?,
        ),
        None => None,
    };
    // An always-present short interval keeps the loop responsive to shutdown and gives
    // callers an idle hook, without spinning.
    let idle_guard = waitset
        .attach_interval(SHUTDOWN_POLL)
        .map_err(|e| BusError::new("attach interval to waitset", e))?;

    let mut stop = false;
    while !stop && !shutdown.requested() {
        let result = waitset.wait_and_process_once(|id| {
            let wake = if let Some(i) = guards.iter().position(|g| id.has_event_from(g)) {
                Wake::Data(i)
            } else if let Some(i) = guards.iter().position(|g| id.has_missed_deadline(g)) {
                Wake::Deadline(i)
            } else if tick_guard.as_ref().is_some_and(|g| id.has_event_from(g)) {
                if timer.as_ref().is_some_and(|t| t.expirations() == 0) {
                    return CallbackProgression::Continue; // already consumed
                }
                Wake::Tick
            } else if id.has_event_from(&idle_guard) {
                Wake::Idle
            } else {
                return CallbackProgression::Continue;
            };
            if on_wake(wake) == Flow::Stop {
                stop = true;
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        if let Err(e) = result {
            return Err(BusError::new("waitset wait", e));
        }
    }
    Ok(())
}
