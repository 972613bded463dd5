//! Arbitrary text as a vehicle file (`--config`): no panic in parsing, in the error message
//! (which points at a line and a dotted key), or in the checks of any process; a file every
//! check accepts gives a vehicle model.
#![no_main]
use libfuzzer_sys::fuzz_target;
use trolley_config::TrolleyConfig;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    match trolley_config::parse::<TrolleyConfig>(text) {
        Err(e) => {
            let _ = e.to_string();
            let _ = e.key();
        }
        Ok(c) => {
            let checks = [c.validate_vn300(), c.validate_pacmod(), c.validate_estimator()];
            for r in &checks {
                if let Err(e) = r {
                    assert!(e.key().is_some(), "a refusal names its key: {e}");
                }
            }
            if checks.iter().all(Result::is_ok) {
                let _ = c.vehicle_config();
            }
        }
    }
});
