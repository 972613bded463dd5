//! The shipped `deploy/config/*.toml` files parse and equal the built-in defaults
//! (`docs/interfaces.md#3-configuration-file`: every key optional, defaults that match the
//! shipped files).

use std::path::PathBuf;
use trolley_config::{TrolleyConfig, parse};

fn file(name: &str) -> String {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/config")
        .join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The sections a per-process file lists, as TOML keys.
fn sections(text: &str) -> Vec<String> {
    let v: toml::Value = toml::from_str(text).unwrap();
    v.as_table().unwrap().keys().cloned().collect()
}

#[test]
fn per_process_files_are_exactly_the_defaults_of_their_sections() {
    for (name, want) in [
        (
            "trolley-vn300.toml",
            &["bus", "health", "process", "sensor", "serial"][..],
        ),
        (
            "trolley-pacmod.toml",
            &["bus", "can", "pacmod", "process", "vehicle"][..],
        ),
        (
            "trolley-estimator.toml",
            &["bus", "estimator", "output", "process", "vehicle"][..],
        ),
        (
            "trolley-foxglove.toml",
            &["bus", "foxglove", "process", "vehicle"][..],
        ),
    ] {
        let text = file(name);
        let c: TrolleyConfig = parse(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(
            c,
            TrolleyConfig::default(),
            "{name} differs from the defaults"
        );
        assert!(
            c.renamed().is_empty(),
            "{name} uses flat keys of before the sub-tables"
        );
        let mut got = sections(&text);
        got.sort();
        assert_eq!(got, want, "{name}: the sections of its process");
    }
}

/// `trolley-link.toml` lists the `[link]` defaults, and the one key without a default (the
/// Zenoh configuration) points at a file install.sh --with-link installs.
#[test]
fn the_link_file_is_the_defaults_and_names_an_installed_zenoh_configuration() {
    let text = file("trolley-link.toml");
    let mut c: TrolleyConfig = parse(&text).unwrap();
    c.link.validate().unwrap();
    let zenoh = std::mem::take(&mut c.link.zenoh_config);
    assert_eq!(c, TrolleyConfig::default());
    let name = zenoh
        .strip_prefix("/etc/trolley/zenoh/")
        .expect("installed path");
    let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/link")
        .join(name);
    assert!(shipped.is_file(), "{} is not shipped", shipped.display());
    let mut got = sections(&text);
    got.sort();
    assert_eq!(got, ["bus", "link"]);
}

/// `gem-e6.toml` is one file for every process: each validates its own sections and takes the
/// GEM's values; the file has every key of the three per-process files.
#[test]
fn gem_e6_serves_every_process() {
    let text = file("gem-e6.toml");
    let c: TrolleyConfig = parse(&text).unwrap();
    c.validate_vn300().unwrap();
    c.validate_pacmod().unwrap();
    c.validate_estimator().unwrap();
    assert!(c.sensor.configure);
    assert_eq!(c.serial.port, "/dev/vectornav");
    assert!(matches!(
        c.vehicle_config().steering,
        trolley_pacmod_proto::vehicle::SteeringMap::Quadratic { .. }
    ));
    let mut estimator = c.estimator.clone();
    estimator.vehicle = Default::default();
    // The GEM's one estimator setting: its mounts are guessed until the cart is calibrated, so
    // the estimator corrects them while it drives.
    assert!(estimator.geometry.online);
    estimator.geometry.online = false;
    assert_eq!(estimator, trolley_fusion::FusionConfig::default());
    assert!(c.renamed().is_empty());
    // Every key of the per-process defaults appears in the vehicle file.
    fn walk(prefix: &str, table: &toml::Table, out: &mut Vec<String>) {
        for (key, v) in table {
            match v.as_table() {
                Some(t) => walk(&format!("{prefix}{key}."), t, out),
                None => out.push(format!("{prefix}{key}")),
            }
        }
    }
    let keys = |t: &str| -> Vec<String> {
        let v: toml::Table = toml::from_str(t).unwrap();
        let mut out = Vec::new();
        walk("", &v, &mut out);
        out
    };
    let all = keys(&text);
    for f in [
        "trolley-vn300.toml",
        "trolley-pacmod.toml",
        "trolley-estimator.toml",
    ] {
        for k in keys(&file(f)) {
            assert!(all.contains(&k), "gem-e6.toml lacks {k} (of {f})");
        }
    }
    // A typo in any section is refused, naming it.
    let bad = text.replace("steering_ratio =", "steering_rate =");
    let e = parse::<TrolleyConfig>(&bad).unwrap_err();
    assert!(e.to_string().contains("steering_rate"), "{e}");
}
