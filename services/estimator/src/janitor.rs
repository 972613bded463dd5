//! Dead-node cleanup off the publish path: a thread with its own bus node lists the domain's
//! nodes once a period and removes the resources of dead ones (a SIGKILLed driver's). The
//! cleanup takes up to ≈ 20 ms when there is something to remove; on the estimator's own loop
//! that delayed the next pose by as much. On its own thread it still competed with the loop for
//! the CPU: a pass is CPU work (≈ 0.15 s of a core per dead node in a debug build, 2 s of CPU
//! in 30 s of `pipeline_faults` against the loop's 0.8 s), and at the loop's own scheduling it
//! held a core while a restarting driver held the other, so the loop's tick woke late (CI: a
//! 29 ms pose gap on a 2-core machine). The thread therefore runs in the background once its
//! node exists ([`trolley_bus::realtime::run_in_background`]: `SCHED_BATCH` at nice 19, or
//! `SCHED_FIFO` 1 when the estimator runs real-time).

use anyhow::Context;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, Sender};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use trolley_bus::{Bus, BusConfig};

/// The cleanup thread; stopped and joined on drop.
pub struct Janitor {
    dead: Arc<AtomicUsize>,
    slowest_us: Arc<AtomicUsize>,
    background: Arc<AtomicBool>,
    /// Dropping it wakes the thread and ends it.
    stop: Option<Sender<()>>,
    thread: Option<JoinHandle<()>>,
}

impl Janitor {
    /// Starts the thread on `domain`, cleaning every `period`; fails when its node cannot be
    /// created.
    pub fn spawn(domain: &BusConfig, period: Duration) -> anyhow::Result<Janitor> {
        let (dead, slowest_us) = (Arc::new(AtomicUsize::new(0)), Arc::new(AtomicUsize::new(0)));
        let background = Arc::new(AtomicBool::new(false));
        let (stop, stopped) = mpsc::channel::<()>();
        let (ready_tx, ready_rx) = mpsc::channel();
        let thread = {
            let (dead, slowest_us) = (dead.clone(), slowest_us.clone());
            let background = background.clone();
            let domain = domain.clone();
            std::thread::Builder::new()
                .name("janitor".into())
                .spawn(move || {
                    // The node lives on this thread. It is created at the process's own
                    // scheduling: the estimator waits for it, and in the background on a
                    // loaded machine its creation took seconds.
                    let bus = match Bus::open("estimator_janitor", &domain) {
                        Ok(b) => {
                            if let Err(e) = trolley_bus::realtime::run_in_background() {
                                tracing::warn!(error = %e, "janitor keeps the process's scheduling");
                            }
                            background
                                .store(trolley_bus::realtime::in_background(), Ordering::Relaxed);
                            let _ = ready_tx.send(Ok(()));
                            b
                        }
                        Err(e) => {
                            let _ = ready_tx.send(Err(e));
                            return;
                        }
                    };
                    loop {
                        let started = Instant::now();
                        let census = bus.cleanup_dead_nodes();
                        let took = started.elapsed();
                        dead.store(census.dead, Ordering::Relaxed);
                        slowest_us.fetch_max(took.as_micros() as usize, Ordering::Relaxed);
                        if census.cleaned > 0 {
                            tracing::info!(cleaned = census.cleaned, ?took, "dead nodes removed");
                        }
                        // Asleep until the next pass, or until the Janitor is dropped.
                        if stopped.recv_timeout(period) != Err(RecvTimeoutError::Timeout) {
                            break;
                        }
                    }
                })
                .context("janitor thread")?
        };
        ready_rx
            .recv()
            .context("janitor thread ended before its node was created")?
            .context("janitor node")?;
        Ok(Janitor {
            dead,
            slowest_us,
            background,
            stop: Some(stop),
            thread: Some(thread),
        })
    }

    /// Dead nodes found by the last pass.
    pub fn dead(&self) -> usize {
        self.dead.load(Ordering::Relaxed)
    }

    /// Whether the thread runs in the background (it moves there once its node exists).
    pub fn in_background(&self) -> bool {
        self.background.load(Ordering::Relaxed)
    }

    /// The slowest pass so far, ms.
    pub fn slowest_ms(&self) -> f64 {
        self.slowest_us.load(Ordering::Relaxed) as f64 * 1e-3
    }
}

impl Drop for Janitor {
    fn drop(&mut self) {
        drop(self.stop.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Removal itself needs a dead process (`tests/tests/pipeline_faults.rs` and
    /// `restart_cycles.rs` SIGKILL drivers and count the files left); here: it runs a pass and
    /// stops promptly.
    #[test]
    fn runs_passes_and_stops_on_drop() {
        let domain = BusConfig::isolated();
        let janitor = Janitor::spawn(&domain, Duration::from_secs(10)).unwrap();
        let end = Instant::now() + Duration::from_secs(5);
        while janitor.slowest_ms() == 0.0 && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(janitor.slowest_ms() > 0.0, "a pass ran");
        assert!(
            janitor.in_background(),
            "the janitor runs in the background"
        );
        assert_eq!(janitor.dead(), 0);
        // Drop wakes the thread: it does not wait for the 10 s period.
        let started = Instant::now();
        drop(janitor);
        assert!(
            started.elapsed() < Duration::from_secs(2),
            "joined promptly"
        );
    }
}
