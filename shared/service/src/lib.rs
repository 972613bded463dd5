//! The supervisor every trolley driver shares ([`supervise`]): open the device with back-off,
//! log an open failure once, read until the device is lost, report health on connect, on loss
//! and once a second, tell systemd (READY after the first output, WATCHDOG every turn,
//! STATUS), and stop cleanly when asked. What a driver does with its device — configure it,
//! frame and publish what it reads, its health metrics — is its [`Device`] implementation; the
//! supervisor is the same for the VN-300 on a serial port and the PacMOD on CAN.

use std::time::{Duration, Instant};
use trolley_bus::health::HealthReporter;
use trolley_bus::process::SystemdNotify;

/// Why opening or reading failed, and whether trying again makes sense.
#[derive(Debug)]
pub struct Failure {
    /// What failed.
    pub error: anyhow::Error,
    /// Not worth retrying (a file that cannot be opened or read): the supervisor returns it.
    pub fatal: bool,
}

impl Failure {
    /// A failure worth retrying (a device unplugged, an interface down).
    pub fn retry(error: impl Into<anyhow::Error>) -> Self {
        Failure {
            error: error.into(),
            fatal: false,
        }
    }

    /// A failure that ends the process.
    pub fn fatal(error: impl Into<anyhow::Error>) -> Self {
        Failure {
            error: error.into(),
            fatal: true,
        }
    }
}

/// What one read did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Something was read (and handled).
    Data,
    /// Nothing arrived within the read's time-out.
    Idle,
    /// The source ended (a replayed file): the supervisor returns.
    End,
}

/// A driver's device, as the supervisor drives it.
pub trait Device {
    /// The open device.
    type Port;
    /// What the port is, for logs (`serial port /dev/vectornav`).
    fn describe(&self) -> String;
    /// Opens the port.
    fn open(&mut self) -> Result<Self::Port, Failure>;
    /// The port just opened: configure it (a failure here is reported, not fatal).
    fn opened(&mut self, port: &mut Self::Port, health: &mut HealthReporter);
    /// One read of the port, and what the driver did with it.
    fn read(&mut self, port: &mut Self::Port) -> Result<Step, Failure>;
    /// The port was lost (what it held half-read is handled here).
    fn lost(&mut self);
    /// Publishes the health now (`connected`: a port is open).
    fn report(&mut self, health: &mut HealthReporter, connected: bool);
    /// The systemd status line.
    fn status(&mut self, connected: bool) -> String;
    /// The device has produced its first output (systemd READY).
    fn producing(&self) -> bool;
    /// Once a health period, before the report (flush a capture, read a file's counters, …);
    /// `port` when one is open.
    fn periodic(&mut self, _port: Option<&mut Self::Port>, _health: &mut HealthReporter) {}
}

/// How long to wait before reopening: from `min`, doubling up to `max` while opening fails,
/// back to `min` once it succeeds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    min: Duration,
    max: Duration,
    next: Duration,
}

impl Backoff {
    /// From `min` to `max` (equal: a fixed delay).
    pub fn new(min: Duration, max: Duration) -> Self {
        Backoff {
            min,
            max: max.max(min),
            next: min,
        }
    }

    /// An attempt failed: the delay to wait now, and the next one doubled.
    pub fn failed(&mut self) -> Duration {
        let wait = self.next;
        self.next = (self.next * 2).min(self.max);
        wait
    }

    /// An attempt succeeded.
    pub fn reset(&mut self) {
        self.next = self.min;
    }

    /// The first delay (after a lost port).
    pub fn min(&self) -> Duration {
        self.min
    }
}

/// Runs `device` until `stop()` says so or the source ends: returns `Ok` then, or the first
/// fatal failure. `idle` bounds the wait while the port is closed (so that a stop request is
/// seen within it).
pub fn supervise<D: Device>(
    device: &mut D,
    mut backoff: Backoff,
    idle: Duration,
    health: &mut HealthReporter,
    stop: &dyn Fn() -> bool,
) -> anyhow::Result<()> {
    let mut sd = SystemdNotify::from_env();
    let mut port: Option<D::Port> = None;
    let mut next_attempt = Instant::now();
    let mut open_failed_logged = false;
    let what = device.describe();
    while !stop() {
        sd.watchdog();
        if device.producing() {
            sd.ready();
        }
        if port.is_none() && Instant::now() >= next_attempt {
            match device.open() {
                Ok(mut p) => {
                    tracing::info!("{what} open");
                    sd.status(&format!("{what} open"));
                    open_failed_logged = false;
                    backoff.reset();
                    device.opened(&mut p, health);
                    port = Some(p);
                    device.report(health, true);
                }
                Err(f) if f.fatal => return Err(f.error.context(what)),
                Err(f) => {
                    if !open_failed_logged {
                        tracing::warn!(error = %format!("{:#}", f.error), "cannot open the {what}; retrying");
                        open_failed_logged = true;
                    }
                    health.error(format!("open {what}: {:#}", f.error));
                    next_attempt = Instant::now() + backoff.failed();
                }
            }
        }
        match port.as_mut() {
            Some(p) => match device.read(p) {
                Ok(Step::Data | Step::Idle) => {}
                Ok(Step::End) => {
                    device.report(health, true);
                    break;
                }
                Err(f) if f.fatal => return Err(f.error.context(what)),
                Err(f) => {
                    tracing::warn!(error = %format!("{:#}", f.error), "{what} lost; reopening");
                    sd.status(&format!("{what} lost: {:#}; reopening", f.error));
                    health.error(format!("read {what}: {:#}", f.error));
                    port = None;
                    device.lost();
                    next_attempt = Instant::now() + backoff.min();
                    device.report(health, false);
                }
            },
            None => {
                std::thread::sleep(idle.min(next_attempt.saturating_duration_since(Instant::now())))
            }
        }
        if health.due() {
            let connected = port.is_some();
            sd.status(&device.status(connected));
            device.periodic(port.as_mut(), health);
            device.report(health, connected);
        }
    }
    sd.stopping();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use trolley_bus::{Bus, BusConfig, ProcessName};

    /// A device that fails to open `fail_opens` times, then reads `reads` steps (an `Err`
    /// for a lost port), then ends.
    struct Fake {
        fail_opens: usize,
        reads: Vec<Result<Step, bool>>,
        log: Vec<String>,
    }

    impl Device for Fake {
        type Port = ();
        fn describe(&self) -> String {
            "fake".into()
        }
        fn open(&mut self) -> Result<(), Failure> {
            if self.fail_opens > 0 {
                self.fail_opens -= 1;
                self.log.push("open failed".into());
                return Err(Failure::retry(anyhow::anyhow!("not there")));
            }
            self.log.push("open".into());
            Ok(())
        }
        fn opened(&mut self, _: &mut (), _: &mut HealthReporter) {
            self.log.push("opened".into());
        }
        fn read(&mut self, _: &mut ()) -> Result<Step, Failure> {
            match self.reads.remove(0) {
                Ok(s) => Ok(s),
                Err(fatal) => Err(Failure {
                    error: anyhow::anyhow!("gone"),
                    fatal,
                }),
            }
        }
        fn lost(&mut self) {
            self.log.push("lost".into());
        }
        fn report(&mut self, health: &mut HealthReporter, connected: bool) {
            health.publish(|_| {}).unwrap();
            self.log.push(format!("report {connected}"));
        }
        fn status(&mut self, _: bool) -> String {
            String::new()
        }
        fn producing(&self) -> bool {
            false
        }
    }

    fn run(f: &mut Fake) -> anyhow::Result<()> {
        let domain = BusConfig::isolated();
        let bus = Bus::open("supervise_test", &domain).unwrap();
        let mut health = HealthReporter::new(&bus, ProcessName::Pacmod).unwrap();
        let backoff = Backoff::new(Duration::from_millis(1), Duration::from_millis(4));
        let r = supervise(f, backoff, Duration::from_millis(1), &mut health, &|| false);
        domain.remove_files();
        r
    }

    #[test]
    fn a_device_is_opened_until_it_opens_reopened_when_lost_and_done_at_its_end() {
        let mut f = Fake {
            fail_opens: 2,
            reads: vec![Ok(Step::Data), Err(false), Ok(Step::Idle), Ok(Step::End)],
            log: Vec::new(),
        };
        run(&mut f).unwrap();
        assert_eq!(
            f.log,
            [
                "open failed",
                "report false", // the first health period
                "open failed",
                "open",
                "opened",
                "report true",
                "lost",
                "report false",
                "open",
                "opened",
                "report true",
                "report true",
            ]
        );
    }

    #[test]
    fn a_fatal_failure_ends_the_supervisor_naming_the_device() {
        let mut f = Fake {
            fail_opens: 0,
            reads: vec![Ok(Step::Data), Err(true)],
            log: Vec::new(),
        };
        let e = run(&mut f).unwrap_err();
        assert_eq!(format!("{e:#}"), "fake: gone");
    }

    #[test]
    fn the_back_off_doubles_to_its_bound_and_resets() {
        let ms = Duration::from_millis;
        let mut b = Backoff::new(ms(100), ms(350));
        assert_eq!(
            [b.failed(), b.failed(), b.failed(), b.failed()],
            [ms(100), ms(200), ms(350), ms(350)]
        );
        b.reset();
        assert_eq!(b.failed(), ms(100));
        let mut fixed = Backoff::new(ms(500), ms(500));
        assert_eq!([fixed.failed(), fixed.failed()], [ms(500), ms(500)]);
    }
}
