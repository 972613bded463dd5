//! Which iceoryx2 "domain" the processes meet in: file prefix and root path.

use crate::{BusError, Topic};
use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, Path, SemanticString};
use std::sync::atomic::{AtomicU32, Ordering};

/// Environment variable that overrides the iceoryx2 file prefix (default `trolley_`).
pub const ENV_PREFIX: &str = "TROLLEY_BUS_PREFIX";
/// Environment variable that overrides the iceoryx2 root path (default: iceoryx2's own,
/// `/tmp/iceoryx2/`). Keep it short: listener socket paths must fit in 108 bytes.
pub const ENV_ROOT: &str = "TROLLEY_BUS_ROOT";

/// Environment variable that sets the vehicle namespace of every service name (default: none).
pub const ENV_NAMESPACE: &str = "TROLLEY_BUS_NAMESPACE";

/// iceoryx2's compiled-in root path.
pub const DEFAULT_ROOT: &str = "/tmp/iceoryx2/";
/// Where [`BusConfig::isolated`] domains keep their root paths, one directory each.
const ISOLATED_ROOTS: &str = "/tmp/trolley-t/";

/// The iceoryx2 domain: processes with the same prefix and root see each other, others do not.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BusConfig {
    /// Prefix of every iceoryx2 file (shared memory and sockets).
    pub prefix: String,
    /// Root path for node, service and socket files; `None` = iceoryx2's default.
    pub root: Option<String>,
    /// Vehicle namespace put before every service name (`cart1` → `cart1/trolley/estimator/pose`),
    /// so that several vehicles bridged into one domain over the Zenoh link never collide;
    /// `None` = the plain names of the contract.
    pub namespace: Option<String>,
}

impl Default for BusConfig {
    fn default() -> Self {
        BusConfig {
            prefix: "trolley_".into(),
            root: None,
            namespace: None,
        }
    }
}

impl BusConfig {
    /// The default domain, overridden by `TROLLEY_BUS_PREFIX` / `TROLLEY_BUS_ROOT` /
    /// `TROLLEY_BUS_NAMESPACE`.
    pub fn from_env() -> Self {
        BusConfig::default().with_env_overrides()
    }

    /// This domain with `TROLLEY_BUS_PREFIX` / `TROLLEY_BUS_ROOT` applied where they are set
    /// (the environment wins over configuration files, so supervisors and tests can steer it).
    pub fn with_env_overrides(mut self) -> Self {
        if let Ok(p) = std::env::var(ENV_PREFIX)
            && !p.is_empty()
        {
            self.prefix = p;
        }
        if let Ok(r) = std::env::var(ENV_ROOT)
            && !r.is_empty()
        {
            self.root = Some(r);
        }
        if let Ok(n) = std::env::var(ENV_NAMESPACE)
            && !n.is_empty()
        {
            self.namespace = Some(n);
        }
        self
    }

    /// A fresh domain for one test: a unique prefix (pid + counter) and a short root path of
    /// its own (`/tmp/trolley-t/<prefix>/`), so tests run in parallel (threads or processes)
    /// without seeing each other. Its own directory because iceoryx2 lists a root's service and
    /// node files for every discovery (the Zenoh link does it every poll, stat-ing each file):
    /// in one shared root, the files of earlier domains (2,209 services and 3,349 nodes after a
    /// day of tests here) took the link to 80 % of a core each and it fell behind.
    pub fn isolated() -> Self {
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let prefix = format!("tt{}_{}_", std::process::id(), n);
        BusConfig {
            root: Some(format!("{ISOLATED_ROOTS}{prefix}/")),
            prefix,
            namespace: None,
        }
    }

    /// Sets the environment of a child process so that it joins this domain.
    pub fn apply_to(&self, cmd: &mut std::process::Command) {
        cmd.env(ENV_PREFIX, &self.prefix);
        match &self.root {
            Some(r) => cmd.env(ENV_ROOT, r),
            None => cmd.env_remove(ENV_ROOT),
        };
        match &self.namespace {
            Some(n) => cmd.env(ENV_NAMESPACE, n),
            None => cmd.env_remove(ENV_NAMESPACE),
        };
    }

    /// The iceoryx2 service name of `topic` in this domain: the contract's name
    /// (`trolley/estimator/pose`), after the vehicle namespace when there is one.
    pub fn service_name(&self, topic: Topic) -> String {
        match &self.namespace {
            Some(ns) => format!("{ns}/{}", topic.service_name()),
            None => topic.service_name(),
        }
    }

    /// The topic a service name of this domain stands for (the inverse of
    /// [`BusConfig::service_name`]); `None` for foreign services and other vehicles' topics.
    pub fn topic_of(&self, service_name: &str) -> Option<Topic> {
        let name = match &self.namespace {
            Some(ns) => service_name.strip_prefix(ns.as_str())?.strip_prefix('/')?,
            None => service_name,
        };
        name.starts_with("trolley/")
            .then(|| name.parse().ok())
            .flatten()
    }

    /// Checks the prefix, the root and the namespace before iceoryx2 sees them: `Err((what,
    /// why))` says which and what to change.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        check_prefix(&self.prefix).map_err(|why| ("bus prefix", why))?;
        check_root(&self.root_path(), &self.prefix).map_err(|why| ("bus root", why))?;
        if let Some(ns) = &self.namespace {
            check_namespace(ns).map_err(|why| ("bus namespace", why))?;
        }
        Ok(())
    }

    /// The iceoryx2 configuration of this domain (built-in defaults plus prefix and root; no
    /// config file is read, so the working directory never changes behaviour).
    pub fn iceoryx2(&self) -> Result<Config, BusError> {
        self.check()
            .map_err(|(what, why)| BusError::refused(what, why))?;
        let mut c = Config::default();
        // Dead nodes are not removed on the way to a new node or service: iceoryx2 does it by
        // default when a node is created and when a service is opened (blocking, in 25 ms
        // waits), which put 75–160 ms of a SIGKILLed predecessor's cleanup on every restart's
        // path to its first sample. A restart has the spare ports it needs
        // ([`crate::ServiceSettings`]); the estimator's janitor removes dead nodes in the
        // background once a second, a port or service that cannot be had for a dead one's
        // slot is retried after a cleanup, and a node's clean exit removes the dead it sees.
        c.global.node.cleanup_dead_nodes_on_creation = false;
        c.global.service.cleanup_dead_nodes_on_open = false;
        c.global.prefix = FileName::new(self.prefix.as_bytes())
            .map_err(|e| BusError::new(format!("bus prefix {:?}", self.prefix), e))?;
        if let Some(root) = &self.root {
            let mut r = root.clone();
            if !r.ends_with('/') {
                r.push('/');
            }
            let path =
                Path::new(r.as_bytes()).map_err(|e| BusError::new(format!("bus root {r:?}"), e))?;
            c.global.set_root_path(&path);
        }
        Ok(c)
    }

    /// The root path in effect (ours or iceoryx2's built-in `/tmp/iceoryx2/`), with a slash.
    pub fn root_path(&self) -> String {
        let mut r = self.root.clone().unwrap_or_else(|| DEFAULT_ROOT.into());
        if !r.ends_with('/') {
            r.push('/');
        }
        r
    }

    /// Makes sure the root path (event sockets, node and service files) belongs to this user and
    /// nobody else can write it: creates it `rwxr-x---` when missing; refuses a directory owned
    /// by another user or writable by group or others (someone could replace the sockets).
    pub fn secure_root(&self) -> Result<(), BusError> {
        use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
        let root = self.root_path();
        let refuse = |why: String| BusError::refused(format!("bus root {root}"), why);
        // Without the trailing slash, so that a symlink is seen as one.
        let dir = match root.trim_end_matches('/') {
            "" => "/",
            d => d,
        };
        match std::fs::symlink_metadata(dir) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => std::fs::DirBuilder::new()
                .recursive(true)
                .mode(0o750)
                .create(dir)
                .map_err(|e| refuse(format!("cannot create it: {e}"))),
            Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => {
                // A directory on the way is closed to this user: name whose it is.
                // SAFETY: geteuid(2) has no arguments and cannot fail.
                let me = unsafe { libc::geteuid() };
                let parent = std::path::Path::new(dir)
                    .ancestors()
                    .skip(1)
                    .find_map(|a| std::fs::symlink_metadata(a).ok().map(|m| (a, m)));
                Err(match parent {
                    Some((a, m)) => BusError::permission(
                        format!("bus root {root}"),
                        format!(
                            "{} on the way is owned by uid {}, mode {:o}, and closed to this process's uid {me}: another user controls it (run as that user, or set another root)",
                            a.display(),
                            m.uid(),
                            m.permissions().mode() & 0o7777
                        ),
                    ),
                    None => refuse(e.to_string()),
                })
            }
            Err(e) => Err(refuse(e.to_string())),
            Ok(m) if !m.is_dir() => Err(refuse("not a directory (a symlink or a file)".into())),
            Ok(m) => {
                // SAFETY: geteuid(2) has no arguments and cannot fail.
                let me = unsafe { libc::geteuid() };
                if m.uid() != me {
                    return Err(BusError::permission(
                        format!("bus root {root}"),
                        format!(
                            "owned by uid {}, not by this process's uid {me}: another user controls it (run as that user, or set another root)",
                            m.uid()
                        ),
                    ));
                }
                let mode = m.permissions().mode() & 0o7777;
                // SAFETY: access(2) with a NUL-terminated path; only checks.
                let writable = std::ffi::CString::new(dir).is_ok_and(
                    |c| unsafe { libc::access(c.as_ptr(), libc::W_OK | libc::X_OK) } == 0,
                );
                if !writable {
                    let why = std::io::Error::last_os_error();
                    return Err(refuse(format!(
                        "this process cannot create files in it ({why}; mode {mode:o}): make it writable (chmod u+wx, a writable mount) or set another root"
                    )));
                }
                if mode & 0o022 != 0 {
                    return Err(refuse(format!(
                        "mode {mode:o} lets group or others write it: chmod go-w, or set another root"
                    )));
                }
                Ok(())
            }
        }
    }

    /// Removes every file of this domain left under /dev/shm and the root path — iceoryx2's
    /// node-name management segment (`…global_mgmt`) stays after every process ended cleanly —
    /// and returns how many. Only for a private domain (demo, bench, tests), by its last
    /// process, once every other has ended.
    pub fn remove_files(&self) -> usize {
        let removed = self
            .resource_files()
            .iter()
            .filter(|p| std::fs::remove_file(p).is_ok())
            .count();
        // An isolated domain's own root goes too, once nothing is left in it.
        if self.root_path() == format!("{ISOLATED_ROOTS}{}/", self.prefix) {
            remove_empty_dirs(std::path::Path::new(&self.root_path()));
        }
        removed
    }

    /// The files of this domain under /dev/shm and the root path (for leak checks in tests).
    pub fn resource_files(&self) -> Vec<std::path::PathBuf> {
        let mut out = Vec::new();
        for dir in ["/dev/shm".to_string(), self.root_path()] {
            collect_prefixed(std::path::Path::new(&dir), &self.prefix, &mut out);
        }
        out.sort();
        out
    }
}

/// The longest bus prefix, characters.
pub const MAX_PREFIX: usize = 48;
/// The longest unix socket path, bytes (`sun_path`, its NUL excluded).
const MAX_SOCKET_PATH: usize = 107;
/// What iceoryx2 adds to the root and the prefix for an event socket: up to 39 digits and
/// `.event`.
const SOCKET_NAME_TAIL: usize = 45;

/// Checks a bus prefix: 1 to [`MAX_PREFIX`] ASCII letters, digits, `_`, `-` or `.` (it
/// begins every file name of the domain; iceoryx2 fails deep inside on longer ones).
pub fn check_prefix(prefix: &str) -> Result<(), String> {
    let ok = !prefix.is_empty()
        && prefix.len() <= MAX_PREFIX
        && prefix
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{prefix:?} is not a bus prefix: 1 to {MAX_PREFIX} ASCII letters, digits, '_', '-' or '.'"
        ))
    }
}

/// Checks a bus root with `prefix`: absolute (a relative root would make the domain depend on
/// the working directory), ASCII without control characters, and short enough that the
/// domain's event sockets fit a unix socket path (108 bytes).
pub fn check_root(root: &str, prefix: &str) -> Result<(), String> {
    if !root.starts_with('/') {
        return Err(format!(
            "{root:?} is not an absolute path (the domain would depend on the working directory)"
        ));
    }
    if !root.bytes().all(|b| b.is_ascii_graphic()) {
        return Err(format!(
            "{root:?}: only printable ASCII without spaces is accepted"
        ));
    }
    let dir = root.len() + usize::from(!root.ends_with('/'));
    let longest = dir + prefix.len() + SOCKET_NAME_TAIL;
    if longest > MAX_SOCKET_PATH {
        return Err(format!(
            "{root:?} is too long: with the prefix {prefix:?} an event socket's path would be {longest} bytes, over the {MAX_SOCKET_PATH} a unix socket allows (keep root and prefix within {} bytes together)",
            MAX_SOCKET_PATH - SOCKET_NAME_TAIL
        ));
    }
    Ok(())
}

/// Checks a vehicle namespace: 1 to 32 ASCII letters, digits, `_` or `-` (one segment of a
/// service name, and a word an allow list can match), and not `trolley` itself.
pub fn check_namespace(namespace: &str) -> Result<(), String> {
    let segment = !namespace.is_empty()
        && namespace.len() <= 32
        && namespace
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if !segment {
        Err(format!(
            "{namespace:?} is not a namespace: 1 to 32 letters, digits, '_' or '-'"
        ))
    } else if namespace == "trolley" {
        Err("\"trolley\" is the topics' own first segment: choose the vehicle's name".into())
    } else {
        Ok(())
    }
}

/// Removes `dir` and the directories under it that hold no file (bottom up; a directory with
/// a file in it, and its parents, stay).
fn remove_empty_dirs(dir: &std::path::Path) {
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            if e.path().is_dir() {
                remove_empty_dirs(&e.path());
            }
        }
    }
    let _ = std::fs::remove_dir(dir);
}

fn collect_prefixed(dir: &std::path::Path, prefix: &str, out: &mut Vec<std::path::PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        if path.is_dir() {
            collect_prefixed(&path, prefix, out);
        } else if e.file_name().to_string_lossy().starts_with(prefix) {
            out.push(path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn root_is_created_private_and_foreign_or_open_roots_are_refused() {
        use std::os::unix::fs::PermissionsExt;
        let base = std::env::temp_dir().join(format!("trolley-root-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        let cfg = |p: &std::path::Path| BusConfig {
            prefix: "x_".into(),
            root: Some(p.display().to_string()),
            namespace: None,
        };
        let fresh = base.join("fresh");
        cfg(&fresh).secure_root().unwrap();
        let mode = std::fs::metadata(&fresh).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o750);
        cfg(&fresh).secure_root().unwrap();
        std::fs::set_permissions(&fresh, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = cfg(&fresh).secure_root().unwrap_err().to_string();
        assert!(e.contains("group or others write"), "{e}");
        let file = base.join("file");
        std::fs::write(&file, b"").unwrap();
        assert!(
            cfg(&file)
                .secure_root()
                .unwrap_err()
                .to_string()
                .contains("not a directory")
        );
        let _ = std::fs::remove_dir_all(&base);
    }

    #[test]
    fn isolated_configs_differ_and_build() {
        let a = BusConfig::isolated();
        let b = BusConfig::isolated();
        assert_ne!(a.prefix, b.prefix);
        assert_ne!(a.root_path(), b.root_path(), "a root of its own each");
        assert!(a.root_path().ends_with(&format!("/{}/", a.prefix)));
        let c = a.iceoryx2().unwrap();
        assert_eq!(c.global.prefix.as_bytes(), a.prefix.as_bytes());
    }

    #[test]
    fn bad_prefix_is_an_error_naming_it() {
        let cfg = BusConfig {
            prefix: "has/slash".into(),
            ..BusConfig::default()
        };
        let e = cfg.iceoryx2().unwrap_err();
        assert!(
            e.to_string().contains("has/slash") && e.context == "bus prefix",
            "{e}"
        );
        // Long, non-ASCII, relative, or too long for a socket with the prefix: refused before
        // iceoryx2 sees them.
        assert!(check_prefix(&"p".repeat(MAX_PREFIX)).is_ok());
        assert!(check_prefix(&"p".repeat(MAX_PREFIX + 1)).is_err());
        assert!(check_prefix("ü_").is_err() && check_prefix("").is_err());
        assert!(
            check_root("rel/", "trolley_")
                .unwrap_err()
                .contains("absolute")
        );
        let root = format!("/{}/", "r".repeat(107 - 45 - 8 - 2));
        assert!(check_root(&root, "trolley_").is_ok(), "{root}");
        let longer = format!("/{}/", "r".repeat(107 - 45 - 8 - 1));
        assert!(
            check_root(&longer, "trolley_")
                .unwrap_err()
                .contains("unix socket")
        );
    }

    #[test]
    fn a_namespace_prefixes_every_name_and_parses_back() {
        let plain = BusConfig::default();
        let cart = BusConfig {
            namespace: Some("cart1".into()),
            ..BusConfig::default()
        };
        for t in Topic::all() {
            assert_eq!(plain.service_name(t), t.service_name());
            let name = cart.service_name(t);
            assert_eq!(name, format!("cart1/{}", t.service_name()));
            assert_eq!(cart.topic_of(&name), Some(t));
            assert_eq!(plain.topic_of(&name), None, "{name} is another vehicle's");
            assert_eq!(cart.topic_of(&t.service_name()), None);
        }
        assert_eq!(cart.topic_of("cart10/trolley/estimator/pose"), None);
        assert_eq!(
            plain.topic_of("estimator/pose"),
            None,
            "short forms are not services"
        );
    }

    #[test]
    fn bad_namespaces_are_refused_naming_why() {
        for bad in ["", "a/b", "trolley", "has space", &"x".repeat(33), "*"] {
            assert!(check_namespace(bad).is_err(), "{bad:?}");
            let cfg = BusConfig {
                namespace: Some(bad.into()),
                ..BusConfig::default()
            };
            let e = cfg.iceoryx2().unwrap_err().to_string();
            assert!(e.contains("namespace"), "{e}");
        }
        for good in ["cart1", "gem-e6_02", "A"] {
            check_namespace(good).unwrap();
        }
    }
}

/// The `[bus]` section of every process's configuration file: which iceoryx2 domain to join.
/// Unset keys keep the defaults; `TROLLEY_BUS_PREFIX` / `TROLLEY_BUS_ROOT` override both.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusSection {
    /// iceoryx2 file prefix (default `trolley_`).
    pub prefix: Option<String>,
    /// iceoryx2 root path (default: iceoryx2's own). Keep it short (socket paths ≤ 108 bytes).
    pub root: Option<String>,
    /// Vehicle namespace of every service name (default: none); see [`BusConfig::namespace`].
    #[serde(deserialize_with = "namespace_key")]
    pub namespace: Option<String>,
}

fn namespace_key<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<String>, D::Error> {
    let namespace = <String as serde::Deserialize>::deserialize(d)?;
    check_namespace(&namespace).map_err(serde::de::Error::custom)?;
    Ok(Some(namespace))
}

impl BusSection {
    /// The domain: file settings over the defaults, then the environment.
    pub fn domain(&self) -> BusConfig {
        let mut b = BusConfig::default();
        if let Some(p) = &self.prefix {
            b.prefix = p.clone();
        }
        if let Some(r) = &self.root {
            b.root = Some(r.clone());
        }
        b.namespace.clone_from(&self.namespace);
        b.with_env_overrides()
    }
}
