//! Who may touch the bus: every shared-memory segment and socket iceoryx2 creates for a domain
//! is owner-only (`rw-------`), the root path is `rwxr-x---` at most, and nothing is readable
//! or writable by others — except iceoryx2's 16-byte `global_mgmt` marker (`rw-rw-rw-`, no
//! data; iceoryx2 0.10 creates it so).

use std::os::unix::fs::PermissionsExt;
use trolley_bus::{Bus, BusConfig, Topic};
use trolley_msgs::Pose;

#[test]
fn domain_files_are_owner_only() {
    let domain = BusConfig::isolated();
    let bus = Bus::open("perm_check", &domain).unwrap();
    let mut publisher = bus.publisher::<Pose>(Topic::Pose).unwrap();
    let sub = bus.subscriber::<Pose>(Topic::Pose).unwrap();
    publisher.publish(&Pose::default()).unwrap();
    assert_eq!(sub.drain(|_| {}).unwrap().samples, 1);
    let files = domain.resource_files();
    assert!(files.len() > 5, "the domain's files: {files:?}");
    let mut checked = 0;
    for f in &files {
        let mode = std::fs::metadata(f).unwrap().permissions().mode() & 0o777;
        if f.to_string_lossy().ends_with("global_mgmt") {
            assert_eq!(std::fs::metadata(f).unwrap().len(), 16, "{f:?}");
            continue;
        }
        assert_eq!(mode & 0o077, 0, "{} has mode {mode:o}", f.display());
        checked += 1;
    }
    let root = domain.root_path();
    let mode = std::fs::metadata(&root).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode & 0o027, 0, "root {root} has mode {mode:o}");
    for sub in ["nodes", "services"] {
        let p = std::path::Path::new(&root).join(sub);
        if let Ok(m) = std::fs::metadata(&p) {
            let mode = m.permissions().mode() & 0o777;
            assert_eq!(mode & 0o007, 0, "{} has mode {mode:o}", p.display());
        }
    }
    eprintln!("{checked} files owner-only; root {root} mode {mode:o}");
}
