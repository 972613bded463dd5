//! The shipped `deploy/config/*.toml` files parse and equal the built-in defaults
//! (`interfaces.md`: every key optional, defaults that match the shipped files).

use std::path::PathBuf;

fn file(name: &str) -> String {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/config")
        .join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn vn300_defaults() {
    let c: trolley_vn300::config::Vn300Config =
        trolley_bus::process::parse_toml(&file("trolley-vn300.toml")).unwrap();
    assert_eq!(c, Default::default());
}

#[test]
fn pacmod_defaults() {
    let c: trolley_pacmod::config::PacmodConfig =
        trolley_bus::process::parse_toml(&file("trolley-pacmod.toml")).unwrap();
    assert_eq!(c, Default::default());
}

#[test]
fn estimator_defaults() {
    let c: trolley_estimator::EstimatorConfig =
        trolley_bus::process::parse_toml(&file("trolley-estimator.toml")).unwrap();
    assert_eq!(c, Default::default());
}

/// `gem-e6.toml` is one file for every process: each parses it, validates its own sections and
/// takes the GEM's values; the file has every key of the three defaults files.
#[test]
fn gem_e6_serves_every_process() {
    let text = file("gem-e6.toml");
    let vn: trolley_vn300::config::Vn300Config = trolley_bus::process::parse_toml(&text).unwrap();
    vn.validate().unwrap();
    assert!(vn.sensor.configure);
    assert_eq!(vn.serial.port, "/dev/vectornav");
    let pm: trolley_pacmod::config::PacmodConfig = trolley_bus::process::parse_toml(&text).unwrap();
    pm.validate().unwrap();
    assert!(matches!(
        pm.vehicle_config().steering,
        trolley_pacmod_proto::vehicle::SteeringMap::Quadratic { .. }
    ));
    let est: trolley_estimator::EstimatorConfig = trolley_bus::process::parse_toml(&text).unwrap();
    est.validate().unwrap();
    assert_eq!(est.estimator, trolley_fusion::FusionConfig::default());
    let cli: trolley::config::CliConfig = trolley_bus::process::parse_toml(&text).unwrap();
    cli.vehicle_config().unwrap();
    // Every key of the per-process defaults appears in the vehicle file.
    let keys = |t: &str| -> Vec<String> {
        let v: toml::Value = toml::from_str(t).unwrap();
        let mut out = Vec::new();
        for (section, table) in v.as_table().unwrap() {
            for key in table.as_table().unwrap().keys() {
                out.push(format!("{section}.{key}"));
            }
        }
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
    // A typo in any section is still refused by the process that owns it.
    let bad = text.replace("steering_ratio =", "steering_rate =");
    assert!(
        trolley_bus::process::parse_toml::<trolley_pacmod::config::PacmodConfig>(&bad).is_err()
    );
}
