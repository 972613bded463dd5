//! Process lifecycle: logging, and our own SIGINT/SIGTERM handling (iceoryx2's is disabled).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A shutdown request: set by SIGINT/SIGTERM (after [`Shutdown::install`]) or by [`Shutdown::request`].
#[derive(Clone, Debug, Default)]
pub struct Shutdown {
    flag: Arc<AtomicBool>,
}

impl Shutdown {
    /// A flag not connected to any signal (tests, threads).
    pub fn new() -> Self {
        Shutdown::default()
    }

    /// Installs handlers for SIGINT and SIGTERM that set the flag. Every loop of the process
    /// checks it at least every 100 ms, so the process ends cleanly (Drop releases the shared
    /// memory) well within the 1 s the contract allows. A second signal while shutting down
    /// ends the process at once (exit code 130).
    pub fn install() -> std::io::Result<Self> {
        let s = Shutdown::new();
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // Order matters: the conditional shutdown fires only when the flag is already set.
            signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(&s.flag))?;
            signal_hook::flag::register(sig, Arc::clone(&s.flag))?;
        }
        Ok(s)
    }

    /// True once shutdown was requested.
    pub fn requested(&self) -> bool {
        self.flag.load(Ordering::Relaxed)
    }

    /// Requests shutdown.
    pub fn request(&self) {
        self.flag.store(true, Ordering::Relaxed);
    }
}

/// Sets up `tracing` to stderr, filtered by `RUST_LOG` (default `info`), and routes iceoryx2's
/// log (through its `tracing` backend) at warning level unless `IOX2_LOG_LEVEL` says otherwise.
pub fn init_logging() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_request_is_seen_by_clones() {
        let s = Shutdown::new();
        let c = s.clone();
        assert!(!c.requested());
        s.request();
        assert!(c.requested());
    }
}
