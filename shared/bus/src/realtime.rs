//! Scheduling as configuration: a process's policy (`other`, `fifo`, `rr`), real-time priority,
//! CPU affinity, locked memory and a pre-faulted stack, applied at start before the first
//! shared-memory loan (`[process.<name>]` in the configuration; see `docs/deploy.md`).
//!
//! The policy and priority are per thread on Linux: [`Realtime::apply`] sets them on the
//! calling (main) thread, and every thread it starts afterwards inherits them; affinity and
//! `mlockall` are the whole process's. A housekeeping thread that must never delay the main
//! loop leaves the inherited policy with [`run_in_background`].

use serde::Deserialize;

/// The scheduling policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Policy {
    /// `SCHED_OTHER`: the default time-sharing scheduler.
    #[default]
    Other,
    /// `SCHED_FIFO`: real-time, runs until it blocks or a higher priority wakes.
    Fifo,
    /// `SCHED_RR`: real-time, round-robin among equal priorities.
    Rr,
}

impl Policy {
    /// The name in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            Policy::Other => "other",
            Policy::Fifo => "fifo",
            Policy::Rr => "rr",
        }
    }

    fn libc(self) -> libc::c_int {
        match self {
            Policy::Other => libc::SCHED_OTHER,
            Policy::Fifo => libc::SCHED_FIFO,
            Policy::Rr => libc::SCHED_RR,
        }
    }
}

/// One process's scheduling (`[process.<name>]`). Every key optional; the defaults change
/// nothing.
#[derive(Debug, Clone, PartialEq, Eq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Realtime {
    /// `other` (default), `fifo` or `rr`.
    pub scheduling: Policy,
    /// Real-time priority, 1–99, with `fifo`/`rr` (0 with `other`).
    pub priority: u8,
    /// CPUs to run on (indices); empty: any.
    pub cpus: Vec<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` and a pre-faulted stack: no page fault on the hot
    /// path (needs `LimitMEMLOCK=infinity` or CAP_IPC_LOCK).
    pub lock_memory: bool,
}

/// How much stack is touched at start when memory is locked, bytes.
const PREFAULT_STACK: usize = 256 * 1024;

/// A setting that cannot be applied: the key at fault and what to change.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RealtimeError {
    /// The configuration key (`process.estimator.scheduling`).
    pub key: String,
    /// What happened and what to change.
    pub message: String,
}

impl std::fmt::Display for RealtimeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.key, self.message)
    }
}

impl std::error::Error for RealtimeError {}

impl Realtime {
    /// Checks the values alone (no system call); `section` is `process.<name>`.
    pub fn validate(&self, section: &str) -> Result<(), RealtimeError> {
        let err = |key: &str, message: String| RealtimeError {
            key: format!("{section}.{key}"),
            message,
        };
        match (self.scheduling, self.priority) {
            (Policy::Other, 0) => {}
            (Policy::Other, p) => {
                return Err(err(
                    "priority",
                    format!("{p} with scheduling = \"other\": a priority needs \"fifo\" or \"rr\""),
                ));
            }
            (_, 1..=99) => {}
            (s, p) => {
                return Err(err(
                    "priority",
                    format!("{p} with scheduling = \"{}\": within 1 … 99", s.name()),
                ));
            }
        }
        let n = online_cpus();
        if let Some(c) = self.cpus.iter().find(|c| **c >= n.max(1)) {
            return Err(err(
                "cpus",
                format!("CPU {c}: this machine has CPUs 0 … {}", n.saturating_sub(1)),
            ));
        }
        Ok(())
    }

    /// Applies the settings to this process (see the module's note on threads); `section`
    /// names them in errors. Call before the first shared-memory loan and before starting
    /// threads.
    pub fn apply(&self, section: &str) -> Result<(), RealtimeError> {
        self.validate(section)?;
        let err = |key: &str, message: String| RealtimeError {
            key: format!("{section}.{key}"),
            message,
        };
        if !self.cpus.is_empty() {
            // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET stays within it
            // (indices were checked against the online CPUs, far below CPU_SETSIZE).
            let rc = unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                for c in &self.cpus {
                    libc::CPU_SET(*c, &mut set);
                }
                libc::sched_setaffinity(0, size_of::<libc::cpu_set_t>(), &set)
            };
            if rc != 0 {
                return Err(err(
                    "cpus",
                    format!(
                        "{:?}: sched_setaffinity failed: {} (a cpuset or CPUAffinity= may exclude them)",
                        self.cpus,
                        std::io::Error::last_os_error()
                    ),
                ));
            }
        }
        if self.scheduling != Policy::Other {
            let param = libc::sched_param {
                sched_priority: i32::from(self.priority),
            };
            // SAFETY: plain system call on this thread with a valid parameter.
            let rc = unsafe { libc::sched_setscheduler(0, self.scheduling.libc(), &param) };
            if rc != 0 {
                let e = std::io::Error::last_os_error();
                return Err(err(
                    "scheduling",
                    format!(
                        "\"{}\" priority {} not permitted ({e}): run as root or give the process CAP_SYS_NICE (systemd: CPUSchedulingPolicy={} with CPUSchedulingPriority={}), or raise RLIMIT_RTPRIO (LimitRTPRIO={}){}",
                        self.scheduling.name(),
                        self.priority,
                        self.scheduling.name(),
                        self.priority,
                        self.priority,
                        rt_budget_note()
                    ),
                ));
            }
        }
        if self.lock_memory {
            // SAFETY: plain system call.
            let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
            if rc != 0 {
                return Err(err(
                    "lock_memory",
                    format!(
                        "mlockall failed ({}): raise RLIMIT_MEMLOCK (systemd: LimitMEMLOCK=infinity) or give CAP_IPC_LOCK",
                        std::io::Error::last_os_error()
                    ),
                ));
            }
            prefault_stack();
        }
        if self != &Realtime::default() {
            tracing::info!(
                scheduling = self.scheduling.name(),
                priority = self.priority,
                cpus = ?self.cpus,
                lock_memory = self.lock_memory,
                "{section} applied"
            );
        }
        Ok(())
    }
}

/// Touches [`PREFAULT_STACK`] bytes of this thread's stack, so that locked memory holds it.
#[inline(never)]
fn prefault_stack() {
    let mut buf = [0u8; PREFAULT_STACK];
    for i in (0..buf.len()).step_by(4096) {
        buf[i] = 1;
    }
    std::hint::black_box(&buf);
}

fn online_cpus() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// When the kernel throttles real-time tasks (`sched_rt_runtime_us` ≠ −1) and the process sits
/// in a cgroup without a real-time budget, `sched_setscheduler` fails with EPERM even as root.
fn rt_budget_note() -> String {
    match std::fs::read_to_string("/proc/sys/kernel/sched_rt_runtime_us") {
        Ok(v) if v.trim() != "-1" => format!(
            "; real-time throttling is on (kernel.sched_rt_runtime_us = {}): in a cgroup without a real-time budget (cpu.rt_runtime_us) EPERM comes even as root",
            v.trim()
        ),
        _ => String::new(),
    }
}

/// The nice value of a background thread ([`run_in_background`]): the lowest weight.
pub const BACKGROUND_NICE: i32 = 19;

/// Moves the calling thread to the background of its process. In a time-shared process:
/// `SCHED_BATCH` at nice [`BACKGROUND_NICE`], which never preempts another thread on waking and
/// gets ≈ 1.5 % of a core against a busy nice-0 one, so housekeeping (the estimator's dead-node
/// cleanup, ≈ 0.15 s of a core per dead node in a debug build) no longer delays the main loop's
/// wake-up. In a real-time process (`fifo`, `rr`): `SCHED_FIFO` at priority 1, below every
/// configured thread but above all time-shared load — at nice 19 a busy machine starved it
/// while it held what the loop needed next (with the estimator at FIFO 40 and two busy
/// threads: pose gaps up to 90 ms, 8 above 20 ms in 100 kills). Unlike `SCHED_IDLE` it is
/// never starved outright, which held up the process's exit by over a second. Lowering a
/// thread's policy and priority needs no privilege.
pub fn run_in_background() -> std::io::Result<()> {
    // SAFETY: plain system calls on this thread with valid parameters; on Linux the nice value
    // of PRIO_PROCESS with a thread id is that thread's.
    unsafe {
        let policy = libc::sched_getscheduler(0);
        if policy == libc::SCHED_FIFO || policy == libc::SCHED_RR {
            let param = libc::sched_param { sched_priority: 1 };
            if libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            return Ok(());
        }
        let param = libc::sched_param { sched_priority: 0 };
        if libc::sched_setscheduler(0, libc::SCHED_BATCH, &param) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        let tid = libc::gettid() as libc::id_t;
        if libc::setpriority(libc::PRIO_PROCESS, tid, BACKGROUND_NICE) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// Whether the calling thread runs as [`run_in_background`] left it.
pub fn in_background() -> bool {
    // SAFETY: plain system calls on this thread.
    unsafe {
        let tid = libc::gettid() as libc::id_t;
        let mut param = libc::sched_param { sched_priority: 0 };
        libc::sched_getparam(0, &mut param);
        match libc::sched_getscheduler(0) {
            libc::SCHED_FIFO => param.sched_priority == 1,
            libc::SCHED_BATCH => libc::getpriority(libc::PRIO_PROCESS, tid) == BACKGROUND_NICE,
            _ => false,
        }
    }
}

/// What the calling thread runs with: (policy, real-time priority).
pub fn current() -> (Policy, u8) {
    // SAFETY: plain system calls on this thread.
    let (policy, prio) = unsafe {
        let mut param = libc::sched_param { sched_priority: 0 };
        let p = libc::sched_getscheduler(0);
        libc::sched_getparam(0, &mut param);
        (p, param.sched_priority)
    };
    let policy = match policy {
        libc::SCHED_FIFO => Policy::Fifo,
        libc::SCHED_RR => Policy::Rr,
        _ => Policy::Other,
    };
    (policy, u8::try_from(prio).unwrap_or(0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_background_thread_leaves_the_inherited_policy() {
        let main_policy = current();
        let (before, after) = std::thread::spawn(|| {
            let before = in_background();
            run_in_background().expect("lowering a thread's policy is always permitted");
            (before, in_background())
        })
        .join()
        .unwrap();
        assert!(!before && after);
        // Per thread: the spawning thread keeps its own.
        assert!(!in_background());
        assert_eq!(current(), main_policy);
    }

    #[test]
    fn the_defaults_change_nothing() {
        let r = Realtime::default();
        r.validate("process.x").unwrap();
        let before = current();
        r.apply("process.x").unwrap();
        assert_eq!(current(), before);
    }

    #[test]
    fn bad_values_name_their_key() {
        let e = Realtime {
            scheduling: Policy::Fifo,
            priority: 0,
            ..Realtime::default()
        }
        .validate("process.estimator")
        .unwrap_err();
        assert_eq!(e.key, "process.estimator.priority");
        let e = Realtime {
            priority: 10,
            ..Realtime::default()
        }
        .validate("process.estimator")
        .unwrap_err();
        assert_eq!(e.key, "process.estimator.priority");
        let e = Realtime {
            cpus: vec![100_000],
            ..Realtime::default()
        }
        .validate("process.vn300")
        .unwrap_err();
        assert_eq!(e.key, "process.vn300.cpus");
    }

    #[test]
    fn parses_from_toml() {
        let r: Realtime = toml::from_str(
            "scheduling = \"fifo\"\npriority = 40\ncpus = [0]\nlock_memory = true\n",
        )
        .unwrap();
        assert_eq!(r.scheduling, Policy::Fifo);
        assert_eq!(
            (r.priority, r.cpus.as_slice(), r.lock_memory),
            (40, &[0][..], true)
        );
        assert!(toml::from_str::<Realtime>("scheduling = \"deadline\"").is_err());
    }
}
