//! A periodic timer on a fixed grid of CLOCK_MONOTONIC (Linux `timerfd`, absolute expiries):
//! the kernel wakes the WaitSet at `start + k·period` exactly, without the drift of re-armed
//! intervals nor the millisecond rounding of poll timeouts.

use crate::BusError;
use iceoryx2_bb_posix::file_descriptor::{FileDescriptor, FileDescriptorBased};
use iceoryx2_bb_posix::file_descriptor_set::SynchronousMultiplexing;
use std::time::Duration;

/// A periodic `timerfd`; attach it to a WaitSet and call [`GridTimer::expirations`] when it fires.
#[derive(Debug)]
pub struct GridTimer {
    fd: FileDescriptor,
    period: Duration,
}

fn timespec(d: Duration) -> libc::timespec {
    libc::timespec {
        tv_sec: d.as_secs() as libc::time_t,
        tv_nsec: d.subsec_nanos() as libc::c_long,
    }
}

impl GridTimer {
    /// A timer firing every `period` (≥ 1 µs), first one period from now.
    pub fn new(period: Duration) -> Result<Self, BusError> {
        let period = period.max(Duration::from_micros(1));
        // SAFETY: timerfd_create has no memory preconditions; the result is checked.
        let raw = unsafe {
            libc::timerfd_create(
                libc::CLOCK_MONOTONIC,
                libc::TFD_NONBLOCK | libc::TFD_CLOEXEC,
            )
        };
        let fd = FileDescriptor::new(raw).ok_or_else(|| {
            BusError::from_cause("timerfd_create", std::io::Error::last_os_error())
        })?;
        let timer = GridTimer { fd, period };
        timer
            .restart_from(trolley_msgs::now_monotonic_ns())
            .map_err(|e| BusError::from_cause("timerfd_settime", e))?;
        Ok(timer)
    }

    /// Moves the grid: the next expiry is one period after `mono_ns` (CLOCK_MONOTONIC ns), then
    /// every period. Expirations not yet consumed are dropped. A loop that acts on its own
    /// (a pose published on input) calls this to be woken exactly one period after it last
    /// acted, whatever the phase of the old grid.
    pub fn restart_from(&self, mono_ns: u64) -> std::io::Result<()> {
        let spec = libc::itimerspec {
            it_interval: timespec(self.period),
            it_value: timespec(Duration::from_nanos(mono_ns) + self.period),
        };
        // SAFETY: our own timerfd and valid itimerspec pointers; the old value is not wanted.
        let rc = unsafe {
            libc::timerfd_settime(
                self.fd.native_handle(),
                libc::TFD_TIMER_ABSTIME,
                &spec,
                std::ptr::null_mut(),
            )
        };
        if rc == 0 {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error())
        }
    }

    /// The period.
    pub fn period(&self) -> Duration {
        self.period
    }

    /// Consumes the expirations since the last call (1 = on time; more = periods were missed
    /// because the loop was late); 0 when the timer has not fired.
    pub fn expirations(&self) -> u64 {
        let mut n = 0u64;
        // SAFETY: reading 8 bytes into a u64 from our own non-blocking timerfd.
        let got = unsafe {
            libc::read(
                self.fd.native_handle(),
                (&raw mut n).cast(),
                size_of::<u64>(),
            )
        };
        if got == size_of::<u64>() as isize {
            n
        } else {
            0
        }
    }
}

impl FileDescriptorBased for GridTimer {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.fd
    }
}

impl SynchronousMultiplexing for GridTimer {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fires_on_the_grid_and_counts_missed_periods() {
        let t = GridTimer::new(Duration::from_millis(5)).unwrap();
        assert_eq!(t.expirations(), 0, "not before the first period");
        std::thread::sleep(Duration::from_millis(23));
        let n = t.expirations();
        assert!(
            (3..=5).contains(&n),
            "{n} expirations in 23 ms of 5 ms periods"
        );
        assert_eq!(t.expirations(), 0, "consumed");
    }

    #[test]
    fn a_restart_moves_the_next_expiry_one_period_past_the_given_instant() {
        let t = GridTimer::new(Duration::from_millis(20)).unwrap();
        // Restarted every 5 ms for 60 ms, it never fires (each restart pushes it 20 ms on).
        for _ in 0..12 {
            std::thread::sleep(Duration::from_millis(5));
            t.restart_from(trolley_msgs::now_monotonic_ns()).unwrap();
        }
        assert_eq!(t.expirations(), 0, "a restarted timer waits a full period");
        std::thread::sleep(Duration::from_millis(30));
        assert_eq!(t.expirations(), 1, "then fires once");
    }
}
