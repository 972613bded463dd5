//! Under systemd (`NOTIFY_SOCKET`, `WATCHDOG_USEC` set), a driver says READY=1 after its first
//! valid output, sends STATUS= lines, pings the watchdog from its main loop and says STOPPING=1.

use std::os::unix::net::UnixDatagram;
use std::time::Duration;
use trolley_bus::BusConfig;
use trolley_tests::workspace_bin;

#[test]
fn pacmod_driver_speaks_sd_notify() {
    let log = trolley_testdata::path("pacmod/logs/synthetic_gem_pacmod2_dbc2.0.1.log");
    let dir = std::env::temp_dir().join(format!("trolley-sd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let sock = dir.join("notify");
    let rx = UnixDatagram::bind(&sock).unwrap();
    rx.set_read_timeout(Some(Duration::from_millis(500)))
        .unwrap();
    let domain = BusConfig::isolated();
    let mut cmd = std::process::Command::new(workspace_bin("trolley-pacmod"));
    cmd.args(["--can", &format!("candump:{}", log.display())])
        .env("NOTIFY_SOCKET", &sock)
        .env("WATCHDOG_USEC", "200000");
    domain.apply_to(&mut cmd);
    assert!(cmd.status().unwrap().success());
    let mut got = Vec::new();
    let mut buf = [0u8; 512];
    while let Ok(n) = rx.recv(&mut buf) {
        got.push(String::from_utf8_lossy(&buf[..n]).to_string());
    }
    assert!(got.iter().any(|m| m == "READY=1"), "{got:?}");
    assert!(got.iter().any(|m| m.starts_with("STATUS=")), "{got:?}");
    assert!(got.iter().any(|m| m == "WATCHDOG=1"), "{got:?}");
    assert_eq!(
        got.last().map(String::as_str),
        Some("STOPPING=1"),
        "{got:?}"
    );
    let ready = got.iter().position(|m| m == "READY=1").unwrap();
    assert!(got[..ready].iter().all(|m| m != "STOPPING=1"));
    let _ = std::fs::remove_dir_all(&dir);
}
