//! One process of each kind per domain: a second `trolley-estimator` (or driver) on the same
//! bus would publish beside the first — a consumer's pose `seq` going back and forth, the IMU
//! at twice its rate — so each takes an exclusive lock named for it in the domain's root. The
//! kernel releases the lock when the process ends, however it ends (SIGKILL included): a
//! restart never needs a cleanup, and the next process of the kind finds it free.

use crate::BusConfig;
use std::fs::File;
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;

/// The lock of one process kind on a domain, held while this lives.
#[derive(Debug)]
pub struct Instance {
    _file: File,
}

/// Why a process could not take its kind's lock.
#[derive(Debug)]
pub enum InstanceError {
    /// Another process of the kind runs on the domain: its pid, as it wrote it.
    Running {
        /// The kind (`estimator`, `vn300`, …).
        kind: String,
        /// The running process's id, when it could be read.
        pid: Option<u32>,
        /// The lock file.
        path: std::path::PathBuf,
    },
    /// The lock file could not be made.
    Io(std::path::PathBuf, std::io::Error),
}

impl std::fmt::Display for InstanceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            InstanceError::Running { kind, pid, path } => {
                let who = pid.map_or("another process".to_string(), |p| format!("process {p}"));
                write!(
                    f,
                    "a trolley-{kind} already runs on this bus domain ({who}, lock {}): stop it, or give this one another domain ([bus] prefix or TROLLEY_BUS_PREFIX)",
                    path.display()
                )
            }
            InstanceError::Io(p, e) => write!(f, "{}: {e}", p.display()),
        }
    }
}

impl std::error::Error for InstanceError {}

impl Instance {
    /// Takes the lock of `kind` on `domain` (its root must exist: [`BusConfig::secure_root`]).
    pub fn acquire(domain: &BusConfig, kind: &str) -> Result<Instance, InstanceError> {
        let ns = domain
            .namespace
            .as_deref()
            .map_or(String::new(), |n| format!("{n}."));
        let path = std::path::PathBuf::from(format!(
            "{}{}{ns}{kind}.lock",
            domain.root_path(),
            domain.prefix
        ));
        let io = |e| InstanceError::Io(path.clone(), e);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        // SAFETY: flock(2) on a descriptor we own.
        let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
        if rc != 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                return Err(InstanceError::Running {
                    kind: kind.to_string(),
                    pid: text.trim().parse().ok(),
                    path,
                });
            }
            return Err(io(e));
        }
        let written = file
            .set_len(0)
            .and_then(|_| file.rewind())
            .and_then(|_| writeln!(file, "{}", std::process::id()));
        written.map_err(io)?;
        Ok(Instance { _file: file })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_process_of_a_kind_is_refused_naming_the_first_and_a_released_lock_is_free() {
        let d = BusConfig::isolated();
        d.secure_root().unwrap();
        let first = Instance::acquire(&d, "estimator").unwrap();
        // A lock is per open file description: a second open in this process stands in for
        // a second process.
        let e = Instance::acquire(&d, "estimator").unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("already runs") && text.contains(&std::process::id().to_string()),
            "{text}"
        );
        Instance::acquire(&d, "vn300").expect("another kind is free");
        drop(first);
        Instance::acquire(&d, "estimator").expect("free after the first ended");
        d.remove_files();
    }
}
