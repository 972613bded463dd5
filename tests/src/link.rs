//! The Zenoh link in tests: the pinned upstream binary, peer configurations made from the
//! shipped `deploy/link/zenoh-peer.json5`, and `trolley link run` started inside a host.

use crate::netns::Host;
use crate::{Proc, repo, workspace_bin};
use std::path::{Path, PathBuf};
use trolley_bus::BusConfig;

/// The link binary: `$TROLLEY_LINK_BIN`, else the pinned one under `target/tools/bin`, which
/// `.ci/install-link` installs the first time it is missing (a few minutes, then cached).
pub fn link_bin() -> PathBuf {
    if let Some(path) = std::env::var_os("TROLLEY_LINK_BIN") {
        return PathBuf::from(path);
    }
    static INSTALL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _once = INSTALL.lock().unwrap_or_else(|e| e.into_inner());
    let path = repo().join("target/tools/bin/iox2-link-tunnel-zenoh");
    if !path.is_file() {
        eprintln!("installing the pinned Zenoh link (.ci/install-link), once");
        let st = std::process::Command::new("bash")
            .arg(repo().join(".ci/install-link"))
            .status()
            .expect("bash");
        assert!(st.success(), ".ci/install-link failed");
    }
    path
}

/// `deploy/link/zenoh-peer.json5` with its example addresses replaced: listening on `listen`
/// (this host's addresses) and connecting to `connect`, written to `path`.
pub fn peer_config(path: &Path, listen: &[&str], connect: &[&str]) -> PathBuf {
    let template = std::fs::read_to_string(repo().join("deploy/link/zenoh-peer.json5")).unwrap();
    let endpoints = |addrs: &[&str]| {
        addrs
            .iter()
            .map(|a| format!("\"tcp/{a}:7447\""))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let listen_line = "listen: { endpoints: [\"tcp/192.168.50.10:7447\"] },";
    let connect_line = "connect: { endpoints: [\"tcp/192.168.50.20:7447\"] },";
    assert!(template.contains(listen_line) && template.contains(connect_line));
    let text = template
        .replace(
            listen_line,
            &format!("listen: {{ endpoints: [{}] }},", endpoints(listen)),
        )
        .replace(
            connect_line,
            &format!("connect: {{ endpoints: [{}] }},", endpoints(connect)),
        );
    std::fs::write(path, text).unwrap();
    path.to_path_buf()
}

/// `trolley link run` for `domain` inside `host`, its working directory under `dir`, with
/// `extra` flags (`--wake-on-publish`, `--poll-ms N`).
pub fn start_link(
    host: &Host,
    domain: &BusConfig,
    zenoh_config: &Path,
    dir: &Path,
    extra: &[&str],
) -> Proc {
    let workdir = dir.join(format!("link-{}", domain.prefix));
    let trolley = workspace_bin("trolley");
    let (zenoh, bin, work) = (
        zenoh_config.to_str().unwrap(),
        link_bin(),
        workdir.to_str().unwrap().to_string(),
    );
    let mut args = vec![
        "link",
        "run",
        "--zenoh-config",
        zenoh,
        "--bin",
        bin.to_str().unwrap(),
        "--workdir",
        &work,
    ];
    args.extend_from_slice(extra);
    host.spawn(&trolley, &args, domain)
}
