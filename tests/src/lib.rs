//! Helpers for the multi-process tests: find the workspace binaries, spawn them in an isolated
//! bus domain, read their output with deadlines, send signals.

pub mod fake_vn300;
pub mod link;
pub mod live;
pub mod netns;
pub use trolley::pty;

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};
use trolley_bus::BusConfig;

/// Path of a workspace binary (`trolley`, `trolley-vn300`, …) in the same target directory as
/// the running test. The README's test command builds them first.
pub fn workspace_bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("current exe");
    // target/<profile>/deps/<test> → target/<profile>/<name>
    let dir = exe.parent().and_then(|d| d.parent()).expect("target dir");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} not found: build the workspace binaries first (`cargo build --workspace`)",
        path.display()
    );
    path
}

/// The repository's root.
pub fn repo() -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The Python of a venv `target/test-venvs/<name>` with `packages` installed (made once, pip
/// run once per test process: fast when everything is there already).
pub fn python_venv(name: &str, packages: &[&str]) -> PathBuf {
    let venv = repo().join("target/test-venvs").join(name);
    let py = venv.join("bin/python");
    if !py.exists() {
        let st = Command::new("python3")
            .args(["-m", "venv"])
            .arg(&venv)
            .status()
            .expect("python3");
        assert!(st.success(), "python3 -m venv {}", venv.display());
    }
    let st = Command::new(&py)
        .args(["-m", "pip", "install", "-q", "--disable-pip-version-check"])
        .args(packages)
        .status()
        .expect("pip");
    assert!(st.success(), "pip install {packages:?}");
    py
}

/// A child process whose stdout lines arrive on a channel; killed on drop.
pub struct Proc {
    /// The child.
    pub child: Child,
    lines: Receiver<String>,
}

impl Proc {
    /// Spawns `program args…` in `domain`, stdout captured line by line, stderr inherited.
    pub fn spawn(program: &std::path::Path, args: &[&str], domain: &BusConfig) -> Proc {
        let mut cmd = Command::new(program);
        cmd.args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .stdin(Stdio::null());
        domain.apply_to(&mut cmd);
        let mut child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("spawn {}: {e}", program.display()));
        let stdout = child.stdout.take().expect("stdout");
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Proc { child, lines: rx }
    }

    /// The next stdout line, waiting at most `timeout`.
    pub fn line(&self, timeout: Duration) -> Option<String> {
        self.lines.recv_timeout(timeout).ok()
    }

    /// Reads lines until `pred` holds for one (returned) or `timeout` passes.
    pub fn line_where(
        &self,
        timeout: Duration,
        mut pred: impl FnMut(&str) -> bool,
    ) -> Option<String> {
        let end = Instant::now() + timeout;
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            match self.line(left) {
                Some(l) if pred(&l) => return Some(l),
                Some(_) => continue,
                None => return None,
            }
        }
        None
    }

    /// Sends a signal (`libc::SIGKILL`, `SIGTERM`, `SIGSTOP`, …).
    pub fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on our own child's pid; no memory is involved.
        unsafe { libc::kill(self.child.id() as i32, sig) };
    }

    /// Waits for the process to end, at most `timeout`; returns its exit status.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        None
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait(); // reap: an unreaped child is never seen as a dead node
    }
}

/// Whether this machine lets a process take `SCHED_FIFO` (root or CAP_SYS_NICE, and a
/// real-time budget where the kernel throttles): tried on a throwaway thread, which takes the
/// change with it.
pub fn fifo_permitted() -> bool {
    std::thread::spawn(|| {
        let param = libc::sched_param { sched_priority: 1 };
        // SAFETY: plain system call on this (throwaway) thread with a valid parameter.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
    })
    .join()
    .unwrap_or(false)
}

/// Whether this test may do what only root may (`what`): true as root; otherwise skipped —
/// except under CI (`CI` set), whose machine provides root: there it fails instead.
pub fn root_or_skip(what: &str) -> bool {
    // SAFETY: geteuid(2) cannot fail.
    if unsafe { libc::geteuid() } == 0 {
        return true;
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "{what} needs root, which CI provides: run the suite as root"
    );
    eprintln!("skipped: {what} needs root");
    false
}

/// Parses a JSON line.
pub fn json(line: &str) -> serde_json::Value {
    serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}"))
}

/// Generous upper bound for things that normally take milliseconds (a shared, noisy machine).
pub const PATIENCE: Duration = Duration::from_secs(10);

/// A small deterministic generator for fault injection (xorshift64; the seed must not be 0).
pub struct Rng(pub u64);

impl Rng {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// Uniform in 0..n (0 when n is 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// `n` random bytes, every `sync_every`th one (if > 0) a VN-300 sync byte 0xFA.
    pub fn bytes(&mut self, n: usize, sync_every: usize) -> Vec<u8> {
        (0..n)
            .map(|i| {
                if sync_every > 0 && i % sync_every == 0 {
                    0xFA
                } else {
                    self.next_u64() as u8
                }
            })
            .collect()
    }
}
