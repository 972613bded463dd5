//! The child processes of `trolley demo`, `bench` and `link run`, and the private run
//! directory they share: no exit path of the parent — an error, a panic, a SIGKILL — leaves a
//! child running or a run directory behind for long (a killed parent's children get a signal at
//! once; its directory and domain files go at the next run of the same kind).

use anyhow::Context;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use trolley_bus::BusConfig;

/// A child process of the demo or the benchmark. Dropping it stops it (SIGTERM, then SIGKILL
/// after 3 s), so no exit path — an error, a panic — leaves a child running.
pub(crate) struct Proc {
    pub(crate) name: &'static str,
    pub(crate) child: Child,
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            stop(self);
        }
    }
}

/// The private run directory of the demo or the benchmark (bus root, pty, sockets) and its
/// private bus domains, removed when dropped — after the children, which are declared after
/// it: the directory, and what the domains leave in /dev/shm.
pub(crate) struct RunDir(pub(crate) PathBuf, Vec<BusConfig>);

impl RunDir {
    /// Creates `/tmp/t<kind><pid>`, after removing what runs of the same kind that were
    /// killed (SIGKILL leaves no chance to clean up) left: their directories and their
    /// domains' files.
    pub(crate) fn create(kind: &str) -> anyhow::Result<Self> {
        sweep_dead_runs(Path::new(RUNS_IN), kind);
        let path = Path::new(RUNS_IN).join(format!("t{kind}{}", std::process::id()));
        std::fs::create_dir_all(&path).with_context(|| path.display().to_string())?;
        Ok(RunDir(path, Vec::new()))
    }

    /// A private domain rooted here, prefix `<name><pid>_`, removed with the directory (its
    /// prefix is noted in the directory, for the sweep after a kill).
    pub(crate) fn domain(&mut self, name: &str) -> BusConfig {
        let d = BusConfig {
            prefix: format!("{name}{}_", std::process::id()),
            root: Some(format!("{}/", self.0.display())),
            namespace: None,
        };
        self.1.push(d.clone());
        let prefixes: Vec<&str> = self.1.iter().map(|d| d.prefix.as_str()).collect();
        let _ = std::fs::write(self.0.join(DOMAINS_FILE), prefixes.join("\n"));
        d
    }
}

/// Where the run directories are.
const RUNS_IN: &str = "/tmp";
/// The run directory's list of its domains' prefixes.
const DOMAINS_FILE: &str = "domains";

/// Removes the run directories `t<kind><pid>` in `dir` whose process is gone, with their
/// domains' files in /dev/shm.
fn sweep_dead_runs(dir: &Path, kind: &str) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let tag = format!("t{kind}");
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = name.strip_prefix(&tag).and_then(|p| p.parse::<i32>().ok()) else {
            continue;
        };
        if alive(pid) {
            continue;
        }
        let run = e.path();
        let prefixes = std::fs::read_to_string(run.join(DOMAINS_FILE)).unwrap_or_default();
        for prefix in prefixes.lines().filter(|p| !p.is_empty()) {
            let domain = BusConfig {
                prefix: prefix.to_string(),
                root: Some(format!("{}/", run.display())),
                namespace: None,
            };
            domain.remove_files();
        }
        let _ = std::fs::remove_dir_all(&run);
    }
}

/// Whether process `pid` exists.
fn alive(pid: i32) -> bool {
    // SAFETY: kill(2) with signal 0 only checks.
    pid > 0
        && (unsafe { libc::kill(pid, 0) } == 0
            || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM))
}

/// Makes the child `cmd` starts receive `signal` when this process dies, however it dies
/// (SIGKILL included): no child outlives the demo, the benchmark or the link.
pub(crate) fn dies_with_parent(cmd: &mut Command, signal: i32) {
    use std::os::unix::process::CommandExt;
    // SAFETY: prctl(2) in the child between fork and exec only sets a flag of the calling
    // process (no allocation, no lock).
    unsafe {
        cmd.pre_exec(move || {
            libc::prctl(libc::PR_SET_PDEATHSIG, signal);
            Ok(())
        });
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        for d in &self.1 {
            d.remove_files();
        }
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Spawns this binary with `args` in `domain`, stderr to `logs/<name>.log`.
pub(crate) fn spawn(
    name: &'static str,
    args: &[String],
    domain: &BusConfig,
    logs: &Path,
) -> anyhow::Result<Proc> {
    spawn_with_env(name, args, domain, logs, &[])
}

/// [`spawn`] with extra environment variables.
pub(crate) fn spawn_with_env(
    name: &'static str,
    args: &[String],
    domain: &BusConfig,
    logs: &Path,
    env: &[(String, String)],
) -> anyhow::Result<Proc> {
    let exe = std::env::current_exe()?;
    let log = std::fs::File::create(logs.join(format!("{name}.log")))?;
    let mut cmd = Command::new(exe);
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .envs(env.iter().map(|(k, v)| (k, v)));
    domain.apply_to(&mut cmd);
    // SIGTERM: a service ends cleanly and removes its files.
    dies_with_parent(&mut cmd, libc::SIGTERM);
    let child = cmd.spawn().with_context(|| format!("spawn {name}"))?;
    Ok(Proc { name, child })
}

/// SIGTERM, then SIGKILL after 3 s.
pub(crate) fn stop(p: &mut Proc) {
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(p.child.id() as i32, libc::SIGTERM) };
    let end = Instant::now() + Duration::from_secs(3);
    while Instant::now() < end {
        if let Ok(Some(_)) = p.child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    eprintln!("demo: {} did not stop on SIGTERM; killing it", p.name);
    let _ = p.child.kill();
    let _ = p.child.wait();
}
