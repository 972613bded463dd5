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
