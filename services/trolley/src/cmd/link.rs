//! `trolley link`: iceoryx2's Zenoh link (`iox2-link-tunnel-zenoh`) set up for this domain.
//!
//! `trolley link config` prints the iceoryx2 configuration the link needs (the domain's prefix
//! and root, service defaults every trolley process accepts); `trolley link run` writes it into
//! a working directory and runs the link with the allow list and the wake sources of
//! [`trolley_bus::link`], as its child, watching it: the link has no health protocol of its
//! own, so `trolley link run` is its health probe — `READY=1` once the link's node is on the
//! bus, `WATCHDOG=1` only while it stays there, `STATUS=` with the pose service's ports — and
//! ends with the link (SIGTERM is passed on; the link dies with it, `PR_SET_PDEATHSIG`).
//!
//! Wake sources: `--reactive` (samples from peers are published here at once) and a poll every
//! `[link] poll_ms` (discovery, and this host's samples out); `[link] wake_on_publish` adds
//! `--listener` on the event service of every carried stream — the one each trolley publisher
//! notifies, named like its topic.

use crate::context::{Context, ExitCode, SUCCESS};
use anyhow::Context as _;
use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};
use trolley_bus::BusConfig;
use trolley_bus::link::{LinkTopics, link_iceoryx2_toml, wake_services};
use trolley_bus::process::usage;
use trolley_bus::process::{Shutdown, SystemdNotify};
use trolley_bus::{Bus, Topic};

/// The upstream binary's name (crate `iceoryx2-integrations-zenoh-link-tunnel-cli` 0.10.0).
pub const LINK_BIN: &str = "iox2-link-tunnel-zenoh";
/// Environment variable naming the link binary (instead of `--bin`).
pub const ENV_LINK_BIN: &str = "TROLLEY_LINK_BIN";

/// Arguments of `trolley link config`.
#[derive(clap::Args, Debug)]
pub struct ConfigArgs {
    /// Write the file here instead of printing it.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

/// Arguments of `trolley link run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// Zenoh configuration (JSON5): deploy/link/zenoh-*.json5 (default: `[link]
    /// zenoh_config`). Required: Zenoh's built-in default scouts the network by multicast.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// Also carry the raw inputs (IMU, GNSS, INS, vehicle state), not only pose and health
    /// (default: `[link] raw`).
    #[arg(long)]
    raw: bool,
    /// The link binary (default: `[link] bin`, $TROLLEY_LINK_BIN, beside `trolley`, $PATH).
    #[arg(long, value_name = "PATH")]
    bin: Option<PathBuf>,
    /// Also wake the link on every sample published here (default: `[link] wake_on_publish`).
    #[arg(long)]
    wake_on_publish: bool,
    /// How often the link polls, ms (default: `[link] poll_ms`, 10).
    #[arg(long, value_name = "MS")]
    poll_ms: Option<u64>,
    /// Where the link's `config/iceoryx2.toml` is written (default: `$RUNTIME_DIRECTORY`, else
    /// `/tmp/trolley-link-<prefix>`).
    #[arg(long, value_name = "DIR")]
    workdir: Option<PathBuf>,
    /// Print the command line instead of running it.
    #[arg(long)]
    dry_run: bool,
}

/// Runs `trolley link config`.
pub fn config(ctx: &Context, args: &ConfigArgs) -> anyhow::Result<ExitCode> {
    let config = &ctx.config;

    let text = link_iceoryx2_toml(&config.bus.domain())?;
    match &args.out {
        Some(path) => {
            std::fs::write(path, text).with_context(|| format!("write {}", path.display()))?
        }
        None => print!("{text}"),
    }
    Ok(SUCCESS)
}

/// Runs `trolley link run`: until the link ends or SIGINT/SIGTERM (or after `--dry-run`).
pub fn run(ctx: &Context, args: &RunArgs) -> anyhow::Result<ExitCode> {
    let config = &ctx.config;

    let domain = config.bus.domain();
    let mut section = config.link.clone();
    if let Some(ms) = args.poll_ms {
        section.poll_ms = ms;
    }
    section.validate().map_err(|e| {
        // A value the flag gave is named as the flag too.
        let from_flag = args.poll_ms.is_some() && e.key() == Some("link.poll_ms");
        let e = anyhow::Error::from(e);
        usage(if from_flag { e.context("--poll-ms") } else { e })
    })?;
    let (zenoh_config, key) = match &args.zenoh_config {
        Some(path) => (path.clone(), "--zenoh-config"),
        None if !section.zenoh_config.is_empty() => {
            (PathBuf::from(&section.zenoh_config), "link.zenoh_config")
        }
        None => {
            return Err(usage(anyhow::anyhow!(
                "give --zenoh-config or [link] zenoh_config (deploy/link/zenoh-*.json5)"
            )));
        }
    };
    if !zenoh_config.is_file() {
        return Err(usage(anyhow::anyhow!(
            "{key} {}: no such file (see deploy/link/)",
            zenoh_config.display()
        )));
    }
    let bin = match (&args.bin, section.bin.as_str()) {
        (Some(path), _) => link_binary(Some((path, "--bin")))?,
        (None, "") => link_binary(None)?,
        (None, path) => link_binary(Some((Path::new(path), "link.bin")))?,
    };
    let workdir = args
        .workdir
        .clone()
        .unwrap_or_else(|| default_workdir(&domain));
    let topics = if args.raw || section.raw {
        LinkTopics::WithRaw
    } else {
        LinkTopics::PoseAndHealth
    };
    let mut cmd = std::process::Command::new(&bin);
    cmd.current_dir(&workdir)
        .arg("--zenoh-config")
        .arg(std::path::absolute(&zenoh_config)?)
        .args(["--poll", &section.poll_ms.to_string(), "--reactive"]);
    for pattern in topics.allow_list() {
        cmd.args(["--allow", &pattern]);
    }
    if args.wake_on_publish || section.wake_on_publish {
        for service in wake_services(&domain, topics) {
            cmd.args(["--listener", &service]);
        }
    }
    if args.dry_run {
        println!("cd {} && {cmd:?}", workdir.display());
        return Ok(SUCCESS);
    }
    let file = workdir.join("config/iceoryx2.toml");
    std::fs::create_dir_all(workdir.join("config"))
        .with_context(|| format!("create {}", workdir.display()))?;
    std::fs::write(&file, link_iceoryx2_toml(&domain)?)
        .with_context(|| format!("write {}", file.display()))?;
    let shutdown = Shutdown::install()?;
    let bus = Bus::open("link_probe", &domain)?;
    tracing::info!(bin = %bin.display(), workdir = %workdir.display(), ?topics, "starting the Zenoh link");
    // The link gets SIGKILL if this process dies.
    crate::children::dies_with_parent(&mut cmd, libc::SIGKILL);
    let child = cmd
        .spawn()
        .with_context(|| format!("start {}", bin.display()))?;
    watch(child, &bus, &shutdown)?;
    Ok(SUCCESS)
}

/// How often the link is looked at.
const PROBE_PERIOD: Duration = Duration::from_millis(200);
/// How long the link may take to stop after SIGTERM before it is killed.
const STOP_GRACE: Duration = Duration::from_secs(5);

/// Watches the link until it ends (its failure is ours) or we are asked to stop (then the link
/// is asked too). Feeds systemd only while the link's node is alive on the bus.
fn watch(mut child: Child, bus: &Bus, shutdown: &Shutdown) -> anyhow::Result<()> {
    let mut notify = SystemdNotify::from_env();
    let started = Instant::now();
    let mut last_status = None::<Instant>;
    loop {
        if let Some(status) = child.try_wait()? {
            notify.stopping();
            return match status.success() {
                true => Ok(()),
                false => Err(anyhow::anyhow!("the link ended: {status}")),
            };
        }
        if shutdown.requested() {
            notify.stopping();
            return stop(child);
        }
        if last_status.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
            last_status = Some(Instant::now());
            let attached = bus.alive_nodes_of(LINK_BIN) > 0;
            let pose = bus
                .port_counts(Topic::Pose)
                .map_or("none here yet".into(), |(p, s)| {
                    format!("{p} publishers, {s} subscribers")
                });
            if attached {
                notify.ready();
                notify.watchdog();
            }
            notify.status(&format!(
                "link pid {} {} for {:.0} s; pose service: {pose}",
                child.id(),
                if attached {
                    "on the bus"
                } else {
                    "not on the bus yet"
                },
                started.elapsed().as_secs_f64()
            ));
        }
        std::thread::sleep(PROBE_PERIOD);
    }
}

/// SIGTERM to the link, SIGKILL after [`STOP_GRACE`].
fn stop(mut child: Child) -> anyhow::Result<()> {
    // SAFETY: kill(2) on our own child's pid; no memory is involved.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let end = Instant::now() + STOP_GRACE;
    while Instant::now() < end {
        if child.try_wait()?.is_some() {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    tracing::warn!("the link did not stop within {STOP_GRACE:?}: killed");
    child.kill()?;
    child.wait()?;
    Ok(())
}

/// systemd's `$RUNTIME_DIRECTORY` (its last entry when the unit has several), else a
/// directory of this domain under /tmp.
fn default_workdir(domain: &BusConfig) -> PathBuf {
    let runtime = std::env::var("RUNTIME_DIRECTORY").unwrap_or_default();
    match runtime.rsplit(':').next().filter(|d| !d.is_empty()) {
        Some(dir) => PathBuf::from(dir),
        None => std::env::temp_dir().join(format!("trolley-link-{}", domain.prefix)),
    }
}

/// The link binary: the one given (with the flag or key that gave it), else
/// `$TROLLEY_LINK_BIN`, beside this executable, or on `$PATH`.
fn link_binary(given: Option<(&Path, &str)>) -> anyhow::Result<PathBuf> {
    let missing = |what: String| -> anyhow::Error {
        usage(anyhow::anyhow!(
            "{what}: the Zenoh link is not installed (deploy/install.sh --with-link, or \
             cargo install --locked iceoryx2-integrations-zenoh-link-tunnel-cli@=0.10.0)"
        ))
    };
    // A binary that was named (flag, key or environment) must be there: no fallback.
    let named = match given {
        Some((path, key)) => Some((path.to_path_buf(), format!("{key} {}", path.display()))),
        None => std::env::var_os(ENV_LINK_BIN)
            .filter(|p| !p.is_empty())
            .map(PathBuf::from)
            .map(|p| {
                let shown = format!("{ENV_LINK_BIN}={}", p.display());
                (p, shown)
            }),
    };
    if let Some((path, shown)) = named {
        return match path.is_file() {
            true => Ok(path),
            false => Err(missing(shown)),
        };
    }
    let beside = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(|d| d.join(LINK_BIN)));
    let on_path = std::env::var_os("PATH")
        .map(|p| {
            std::env::split_paths(&p)
                .map(|d| d.join(LINK_BIN))
                .collect::<Vec<_>>()
        })
        .unwrap_or_default();
    beside
        .into_iter()
        .chain(on_path)
        .find(|p| p.is_file())
        .ok_or_else(|| missing(format!("{LINK_BIN} not found beside trolley or on $PATH")))
}
