//! Process lifecycle: logging, and our own SIGINT/SIGTERM handling (iceoryx2's is disabled).
//!
//! Signal handlers, logging and the exit-code error path need the `process` feature (on by
//! default; the services use it); a consumer library keeps only [`Shutdown`] and
//! [`SystemdNotify`].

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
    #[cfg(feature = "process")]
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
#[cfg(feature = "process")]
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

/// Exit code for bad usage or bad configuration (contract: `docs/interfaces.md#2-exit-codes`).
pub const EXIT_USAGE: i32 = 2;
/// Exit code for a failure at run time.
pub const EXIT_RUNTIME: i32 = 1;

/// Prints `<program>: <message>` on one line to stderr and exits with [`EXIT_USAGE`].
pub fn exit_usage(program: &str, message: impl std::fmt::Display) -> ! {
    eprintln!("{program}: {message}");
    std::process::exit(EXIT_USAGE)
}

#[cfg(feature = "process")]
/// Parses the command line `args` (the program's name first): `--help` and `--version` print as
/// clap renders them (exit 0); a bad flag or value is one line, `<program>: <what clap says>`
/// (the flag named), and exit [`EXIT_USAGE`].
pub fn parse_args<T: clap::Parser>(
    program: &str,
    args: impl IntoIterator<Item = impl Into<std::ffi::OsString> + Clone>,
) -> T {
    match T::try_parse_from(args) {
        Ok(t) => t,
        Err(e) if !e.use_stderr() => e.exit(),
        Err(e) => exit_usage(program, one_line(&e.render().to_string())),
    }
}

#[cfg(feature = "process")]
/// A clap error as one line: its lines up to the usage, trimmed and joined, without the
/// `error: ` prefix.
fn one_line(rendered: &str) -> String {
    let line = rendered
        .lines()
        .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ");
    line.strip_prefix("error: ").unwrap_or(&line).to_string()
}

/// Marks an error as bad usage or bad configuration (the flag, key or file at fault): the
/// process exits with [`EXIT_USAGE`] instead of [`EXIT_RUNTIME`]. Its causes are kept.
#[cfg(feature = "process")]
#[derive(Debug)]
pub struct Usage(pub anyhow::Error);

#[cfg(feature = "process")]
impl std::fmt::Display for Usage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&failure_line(&self.0))
    }
}

#[cfg(feature = "process")]
impl std::error::Error for Usage {}

#[cfg(feature = "process")]
/// `e` as a bad-usage error (exit code 2).
pub fn usage(e: impl Into<anyhow::Error>) -> anyhow::Error {
    anyhow::Error::new(Usage(e.into()))
}

#[cfg(feature = "process")]
/// The exit code of a failed command: [`EXIT_USAGE`] when bad usage caused it, else
/// [`EXIT_RUNTIME`].
pub fn exit_code(e: &anyhow::Error) -> i32 {
    if e.chain().any(|c| c.is::<Usage>()) {
        EXIT_USAGE
    } else {
        EXIT_RUNTIME
    }
}

#[cfg(feature = "process")]
/// The one error path of every binary: prints `<program>: <error>: <cause>: …` on one line to
/// stderr (where the logs go too: once, not again as a log line) and returns the exit code
/// ([`exit_code`]). A cause whose text the line already holds (an error that shows its source
/// in its own message) is not repeated.
pub fn report_failure(program: &str, e: &anyhow::Error) -> i32 {
    let code = exit_code(e);
    eprintln!("{program}: {}", failure_line(e));
    code
}

#[cfg(feature = "process")]
/// The causes of `e` joined by `: `, each once, on one line.
pub fn failure_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string().replace('\n', " ");
        if text.is_empty() || line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

/// systemd notifications (`sd_notify(3)` protocol, without libsystemd): `READY=1` once the
/// process has valid data, `STATUS=` lines, `WATCHDOG=1` pings from the main loop. Does
/// nothing when the process does not run under systemd (`NOTIFY_SOCKET` unset).
#[derive(Debug)]
pub struct SystemdNotify {
    socket: Option<(
        std::os::unix::net::UnixDatagram,
        std::os::unix::net::SocketAddr,
    )>,
    watchdog: Option<std::time::Duration>,
    last_ping: Option<std::time::Instant>,
    ready: bool,
}

impl SystemdNotify {
    /// From `NOTIFY_SOCKET` (a path, or `@name` for the abstract namespace) and `WATCHDOG_USEC`.
    pub fn from_env() -> Self {
        use std::os::linux::net::SocketAddrExt;
        use std::os::unix::net::{SocketAddr, UnixDatagram};
        let socket = std::env::var("NOTIFY_SOCKET").ok().and_then(|p| {
            let addr = match p.strip_prefix('@') {
                Some(name) => SocketAddr::from_abstract_name(name.as_bytes()).ok()?,
                None => SocketAddr::from_pathname(&p).ok()?,
            };
            Some((UnixDatagram::unbound().ok()?, addr))
        });
        let watchdog = std::env::var("WATCHDOG_USEC")
            .ok()
            .and_then(|v| v.parse::<u64>().ok())
            .filter(|_| {
                std::env::var("WATCHDOG_PID").map_or(true, |p| p == std::process::id().to_string())
            })
            .map(std::time::Duration::from_micros);
        SystemdNotify {
            socket,
            watchdog,
            last_ping: None,
            ready: false,
        }
    }

    fn send(&self, msg: &str) {
        if let Some((sock, addr)) = &self.socket {
            let _ = sock.send_to_addr(msg.as_bytes(), addr);
        }
    }

    /// Says `READY=1` (once).
    pub fn ready(&mut self) {
        if !self.ready {
            self.ready = true;
            self.send("READY=1");
        }
    }

    /// A one-line status (`systemctl status` shows it).
    pub fn status(&self, text: &str) {
        self.send(&format!("STATUS={}", text.replace('\n', " ")));
    }

    /// Pings the watchdog at most every half watchdog period; call it from the main loop.
    pub fn watchdog(&mut self) {
        let Some(period) = self.watchdog else { return };
        let now = std::time::Instant::now();
        if self.last_ping.is_none_or(|t| now - t >= period / 2) {
            self.last_ping = Some(now);
            self.send("WATCHDOG=1");
        }
    }

    /// Says `STOPPING=1`.
    pub fn stopping(&self) {
        self.send("STOPPING=1");
    }
}

#[cfg(test)]
mod notify_tests {
    use super::*;

    #[test]
    fn messages_reach_the_notify_socket() {
        let dir = std::env::temp_dir().join(format!("trolley-notify-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("notify.sock");
        let rx = std::os::unix::net::UnixDatagram::bind(&path).unwrap();
        rx.set_read_timeout(Some(std::time::Duration::from_secs(2)))
            .unwrap();
        let tx = std::os::unix::net::UnixDatagram::unbound().unwrap();
        let addr = std::os::unix::net::SocketAddr::from_pathname(&path).unwrap();
        let mut n = SystemdNotify {
            socket: Some((tx, addr)),
            watchdog: Some(std::time::Duration::from_millis(100)),
            last_ping: None,
            ready: false,
        };
        n.ready();
        n.ready();
        n.status("imu 100 Hz\\nok");
        n.watchdog();
        n.watchdog(); // within half a period: not sent
        let mut got = Vec::new();
        let mut buf = [0u8; 256];
        for _ in 0..3 {
            let k = rx.recv(&mut buf).unwrap();
            got.push(String::from_utf8_lossy(&buf[..k]).to_string());
        }
        assert_eq!(got, ["READY=1", "STATUS=imu 100 Hz\\nok", "WATCHDOG=1"]);
        rx.set_nonblocking(true).unwrap();
        assert!(
            rx.recv(&mut buf).is_err(),
            "READY once, one watchdog ping per half period"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[cfg(feature = "process")]
#[cfg(test)]
mod error_path_tests {
    use super::*;
    use anyhow::Context;

    #[test]
    fn usage_anywhere_in_the_chain_exits_2_and_the_causes_are_kept() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = usage(anyhow::Error::from(io).context("--config /x.toml"));
        assert_eq!(exit_code(&e), EXIT_USAGE);
        let wrapped = Err::<(), _>(e).context("starting").unwrap_err();
        assert_eq!(exit_code(&wrapped), EXIT_USAGE);
        assert_eq!(
            format!("{wrapped:#}"),
            "starting: --config /x.toml: no such file"
        );
        let runtime = anyhow::anyhow!("bus gone").context("publish");
        assert_eq!(exit_code(&runtime), EXIT_RUNTIME);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(feature = "process")]
    #[test]
    fn a_clap_error_is_one_line_naming_the_flag() {
        let missing = "error: the following required arguments were not provided:\n  --out <DIR>\n\nUsage: trolley record --out <DIR>\n\nFor more information, try '--help'.\n";
        assert_eq!(
            one_line(missing),
            "the following required arguments were not provided: --out <DIR>"
        );
        let invalid = "error: invalid value 'nan' for '--count <COUNT>': invalid digit found in string\n\nFor more information, try '--help'.\n";
        assert_eq!(
            one_line(invalid),
            "invalid value 'nan' for '--count <COUNT>': invalid digit found in string"
        );
    }

    #[test]
    fn manual_request_is_seen_by_clones() {
        let s = Shutdown::new();
        let c = s.clone();
        assert!(!c.requested());
        s.request();
        assert!(c.requested());
    }

    #[cfg(feature = "process")]
    #[test]
    fn a_cause_already_in_the_message_is_not_repeated() {
        #[derive(Debug)]
        struct Shows(std::io::Error);
        impl std::fmt::Display for Shows {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "x.toml: {}", self.0)
            }
        }
        impl std::error::Error for Shows {
            fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
                Some(&self.0)
            }
        }
        let e = anyhow::Error::new(Shows(std::io::Error::other("gone"))).context("--config");
        assert_eq!(failure_line(&e), "--config: x.toml: gone");
        let e = anyhow::anyhow!("inner").context("outer");
        assert_eq!(failure_line(&e), "outer: inner");
    }
}
