//! `trolley sim --fast` as a library: a PacMOD 2 cart decodes through the PacMOD driver's core
//! as PacMOD 2 with the simulated speed and steering; scenarios load from TOML files.

use trolley::cmd::sim::{load_scenario, write_offline_with};
use trolley_fusion::Input;
use trolley_pacmod_proto::Profile;
use trolley_pacmod_proto::vehicle::VehicleConfig;
use trolley_sim::{Scenario, SensorConfig, Sensors, World, WorldConfig};

fn dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("trolley-simoff-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn a_pacmod2_cart_decodes_as_pacmod2() {
    let d = dir("pm2");
    let w = WorldConfig::default();
    write_offline_with(
        &d,
        30.0,
        World::new(w, Scenario::campus_loop()),
        Sensors::new(SensorConfig::harsh(), w, 2),
        Profile::Pacmod2V2_0_1,
    )
    .unwrap();
    let inputs = trolley::cmd::replay::load_inputs(
        None,
        Some(&d.join("pacmod.log")),
        &Default::default(),
        VehicleConfig::default(),
    )
    .unwrap();
    let states: Vec<_> = inputs
        .iter()
        .filter_map(|i| match i {
            Input::Vehicle(v) => Some(*v),
            _ => None,
        })
        .collect();
    assert!(states.len() > 500, "{} states", states.len());
    assert!(states.iter().all(|s| s.protocol == 2));
    // The campus loop drives at 4 m/s (× 1.02 wheel-speed scale) and steers to 4 rad.
    let vmax = states.iter().map(|s| s.speed_mps).fold(0.0, f64::max);
    assert!((4.0..6.0).contains(&vmax), "top speed {vmax}");
    let swmax = states
        .iter()
        .map(|s| s.steering_wheel_manual_rad.abs())
        .fold(0.0, f64::max);
    assert!(swmax > 3.9, "steering {swmax}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn scenarios_load_from_toml_and_bad_ones_are_named() {
    let d = dir("scn");
    let good = d.join("figure8.toml");
    std::fs::write(
        &good,
        "name = \"figure eight\"\n\
         [[segments]]\nseconds = 2.0\nspeed = 0.0\nsteering = 0.0\n\
         [[segments]]\nseconds = 20.0\nspeed = 3.0\nsteering = 5.0\n\
         [[segments]]\nseconds = 20.0\nspeed = 3.0\nsteering = -5.0\ngnss_outage = true\n",
    )
    .unwrap();
    let s = load_scenario(&good).unwrap();
    assert_eq!(s.name, "figure eight");
    assert_eq!(s.segments.len(), 3);
    assert!(s.segments[2].gnss_outage);
    let mut world = World::new(WorldConfig::default(), s);
    for _ in 0..1500 {
        world.step(0.01);
    }
    assert!(world.truth().speed > 2.9 && world.truth().yaw_rate > 0.1);
    let bad = d.join("bad.toml");
    std::fs::write(&bad, "name = \"x\"\nsegments = []\n").unwrap();
    let e = format!("{:#}", load_scenario(&bad).unwrap_err());
    assert!(e.contains("bad.toml") && e.contains("segments"), "{e}");
    std::fs::write(&bad, "name = \"x\"\n[[segments]]\nseconds = 1.0\n").unwrap();
    assert!(format!("{:#}", load_scenario(&bad).unwrap_err()).contains("bad.toml"));
    let _ = std::fs::remove_dir_all(&d);
}
