//! Hosts for the cross-host tests: network namespaces joined by veth pairs, each with
//! addresses only inside them. Shared memory (/dev/shm) and the monotonic clock stay common,
//! so each host also gets its own iceoryx2 domain, and latencies compare across hosts.

use crate::Proc;
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};
use trolley_bus::BusConfig;

/// A network namespace; deleted (with its veth ends) on drop.
pub struct Host {
    /// The namespace's name (`ip netns exec NAME …`).
    pub name: String,
}

/// One end of a veth pair: its interface name and address, inside a [`Host`].
#[derive(Debug, Clone)]
pub struct Port {
    /// Interface name (≤ 15 characters).
    pub interface: String,
    /// IPv4 address without the prefix length.
    pub address: String,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip: {e}"))?;
    match out.status.success() {
        true => Ok(()),
        false => Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        )),
    }
}

static COUNTER: AtomicU32 = AtomicU32::new(0);

fn unique(tag: &str) -> String {
    format!(
        "t{}{}{}",
        std::process::id() % 100_000,
        tag,
        COUNTER.fetch_add(1, Ordering::Relaxed)
    )
}

impl Host {
    /// A new namespace with its loopback up; `Err` says why (not root, no `ip`, …).
    pub fn create() -> Result<Host, String> {
        let name = unique("h");
        ip(&["netns", "add", &name])?;
        let host = Host { name };
        ip(&["-n", &host.name, "link", "set", "lo", "up"])?;
        Ok(host)
    }

    /// Joins `a` and `b` with a veth pair on the /24 `10.<n>.<m>.0`; returns both ends.
    pub fn connect(a: &Host, b: &Host) -> Result<(Port, Port), String> {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let subnet = format!("10.{}.{}", 100 + n % 100, std::process::id() % 250);
        let ends = [
            Port {
                interface: unique("a"),
                address: format!("{subnet}.1"),
            },
            Port {
                interface: unique("b"),
                address: format!("{subnet}.2"),
            },
        ];
        ip(&[
            "link",
            "add",
            &ends[0].interface,
            "type",
            "veth",
            "peer",
            "name",
            &ends[1].interface,
        ])?;
        for (end, host) in ends.iter().zip([a, b]) {
            ip(&["link", "set", &end.interface, "netns", &host.name])?;
            let cidr = format!("{}/24", end.address);
            ip(&[
                "-n",
                &host.name,
                "addr",
                "add",
                &cidr,
                "dev",
                &end.interface,
            ])?;
            ip(&["-n", &host.name, "link", "set", &end.interface, "up"])?;
        }
        let [pa, pb] = ends;
        Ok((pa, pb))
    }

    /// Takes an interface of this host down (`up = false`) or up again.
    pub fn set_link(&self, port: &Port, up: bool) {
        let state = if up { "up" } else { "down" };
        ip(&["-n", &self.name, "link", "set", &port.interface, state]).unwrap();
    }

    /// Spawns `program args…` inside this namespace, in `domain` (see [`Proc::spawn`]).
    pub fn spawn(&self, program: &std::path::Path, args: &[&str], domain: &BusConfig) -> Proc {
        let program = program.to_str().expect("utf-8 path");
        let mut all = vec!["netns", "exec", &self.name, program];
        all.extend_from_slice(args);
        Proc::spawn(std::path::Path::new("ip"), &all, domain)
    }
}

impl Drop for Host {
    fn drop(&mut self) {
        let _ = ip(&["netns", "del", &self.name]);
    }
}

/// Whether this machine lets us make network namespaces; in CI it must (a test that skips
/// there would hide a broken path), elsewhere the test may skip, saying why.
pub fn namespaces_permitted() -> Result<(), String> {
    let probe = Host::create();
    match probe {
        Ok(_) => Ok(()),
        Err(why) if std::env::var_os("CI").is_some() => {
            panic!("network namespaces are required in CI: {why}")
        }
        Err(why) => Err(why),
    }
}
