//! When a pose goes out (`[output] timing`, `rate_hz`, `publish_on_input`): the logic alone —
//! no clock, no timer. The loop tells it what happened and when (CLOCK_MONOTONIC ns) and it
//! says whether to publish and where the output timer's next expiry belongs (after quinn's
//! `poll_timeout`/`handle_timeout`: the I/O glue asks the logic when it next needs to run).
//!
//! * Fixed timing: a pose on each of the grid's ticks, nothing else — the steady period a
//!   fixed-rate control loop expects.
//! * Event timing: a pose after each batch of fused inputs (with `publish_on_input`), and one
//!   whenever a period passed without one — so that with an input missing (a driver
//!   restarting) a pose still goes out one period after the previous one. A tick that comes
//!   earlier than that (poses went out on input since) moves the timer to one period after the
//!   last pose instead.

use trolley_config::{OutputSection, OutputTiming};

/// What the loop should do on a wake-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Publish a pose now.
    Publish,
    /// Nothing is due.
    Wait,
    /// Nothing is due; the timer's next expiry belongs one period after this instant (the last
    /// pose), ns.
    MoveTimer(u64),
}

/// The output schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Schedule {
    timing: OutputTiming,
    on_input: bool,
    /// Output period, ns.
    period_ns: u64,
    /// When the last pose went out, ns.
    last_publish: u64,
}

impl Schedule {
    /// The schedule of `[output]`, started at `now` (ns) as if a pose had just gone out.
    pub fn new(output: &OutputSection, now: u64) -> Self {
        Schedule {
            timing: output.timing,
            on_input: output.publishes_on_input(),
            period_ns: (1e9 / output.rate_hz).round() as u64,
            last_publish: now,
        }
    }

    /// The output period, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// A batch of inputs was fused: publish after it?
    pub fn on_input(&self) -> Action {
        if self.on_input {
            Action::Publish
        } else {
            Action::Wait
        }
    }

    /// The loop woke at `now` (ns): by the output timer's tick (`tick`), or idle.
    pub fn on_wake(&self, now: u64, tick: bool) -> Action {
        match self.timing {
            OutputTiming::Fixed if tick => Action::Publish,
            OutputTiming::Fixed => Action::Wait,
            OutputTiming::Event if now.saturating_sub(self.last_publish) >= self.period_ns => {
                Action::Publish
            }
            // Early: the last pose is less than a period old, so the new expiry is ahead (one in
            // the past would fire at once, again and again).
            OutputTiming::Event if tick => Action::MoveTimer(self.last_publish),
            OutputTiming::Event => Action::Wait,
        }
    }

    /// A pose went out at `now` (ns). (Nothing to publish yet — initialising — is not a pose:
    /// the schedule stays.)
    pub fn published(&mut self, now: u64) {
        self.last_publish = now;
    }

    /// When the next pose is due at the latest in event timing: one period after the last, ns
    /// (fixed timing follows the timer's grid).
    pub fn due_by(&self) -> u64 {
        self.last_publish + self.period_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn output(timing: OutputTiming, on_input: bool) -> OutputSection {
        OutputSection {
            timing,
            publish_on_input: on_input,
            rate_hz: 100.0,
        }
    }

    /// Runs `s` over simulated time: inputs fused at `inputs` (ms), the timer's grid every
    /// period from 0 (moved when told); returns the publish instants (ms).
    fn simulate(mut s: Schedule, inputs: &[u64], until_ms: u64) -> Vec<u64> {
        let mut out = Vec::new();
        let mut next_tick = s.period_ns();
        let mut inputs = inputs.iter().map(|t| t * MS).peekable();
        let mut t = 0;
        while t <= until_ms * MS {
            let tick = t == next_tick;
            if tick {
                next_tick += s.period_ns();
            }
            if inputs.peek() == Some(&t) {
                inputs.next();
                if s.on_input() == Action::Publish {
                    s.published(t);
                    out.push(t / MS);
                }
            }
            match s.on_wake(t, tick) {
                Action::Publish => {
                    s.published(t);
                    out.push(t / MS);
                }
                Action::MoveTimer(from) => next_tick = from + s.period_ns(),
                _ => {}
            }
            t += MS;
        }
        out
    }

    #[test]
    fn fixed_timing_publishes_on_the_grid_only() {
        let s = Schedule::new(&output(OutputTiming::Fixed, true), 0);
        assert_eq!(s.on_input(), Action::Wait, "fixed never publishes on input");
        let out = simulate(s, &[3, 4, 15, 27], 50);
        assert_eq!(out, [10, 20, 30, 40, 50]);
    }

    #[test]
    fn event_timing_publishes_on_input_and_one_period_after_the_last_pose() {
        let s = Schedule::new(&output(OutputTiming::Event, true), 0);
        // Inputs every 4 ms until 20, then a silent driver until 45, then inputs again.
        let out = simulate(s, &[4, 8, 12, 16, 20, 45, 49], 70);
        // On each input; then 30 and 40 ms (one period after the last pose each), then the
        // inputs, then a period after the last.
        assert_eq!(out, [4, 8, 12, 16, 20, 30, 40, 45, 49, 59, 69]);
        let gaps: Vec<u64> = out.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(
            gaps.iter().all(|g| *g <= 10),
            "never more than a period: {gaps:?}"
        );
    }

    #[test]
    fn an_early_tick_moves_the_timer_to_a_period_after_the_last_pose() {
        let mut s = Schedule::new(&output(OutputTiming::Event, true), 0);
        s.published(7 * MS);
        assert_eq!(s.on_wake(10 * MS, true), Action::MoveTimer(7 * MS));
        assert_eq!(s.on_wake(10 * MS, false), Action::Wait);
        assert_eq!(s.on_wake(17 * MS, false), Action::Publish);
        assert_eq!(s.due_by(), 17 * MS);
        // Without publish_on_input, event timing is the grid with the same one-shot rule.
        let s = Schedule::new(&output(OutputTiming::Event, false), 0);
        assert_eq!(s.on_input(), Action::Wait);
        assert_eq!(simulate(s, &[3, 5], 30), [10, 20, 30]);
    }
}
