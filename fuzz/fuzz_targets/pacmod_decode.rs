//! The PacMOD decoder, detector and vehicle view on arbitrary frames: no panic; a decoded
//! report re-encodes to a frame that decodes to the same raw values.
#![no_main]
use libfuzzer_sys::fuzz_target;
use trolley_pacmod_proto::vehicle::{Vehicle, VehicleConfig};
use trolley_pacmod_proto::{Detector, Profile, decode, encode};

fuzz_target!(|data: &[u8]| {
    let mut det = Detector::new();
    let mut vehicle = Vehicle::new(VehicleConfig::default());
    for (i, chunk) in data.chunks(10).enumerate() {
        if chunk.len() < 2 {
            break;
        }
        let id = u16::from_be_bytes([chunk[0], chunk[1]]) & 0x7FF;
        let payload = &chunk[2..];
        det.observe(i as i64 * 1000, id, payload.len() as u8);
        for p in Profile::ALL {
            if let Ok(r) = decode(p, id, payload) {
                vehicle.apply(i as i64 * 1000, p.protocol(), &r);
                if payload.len() >= r.def.dlc as usize {
                    let values: Vec<(&str, f64)> = r.values().map(|(s, v)| (s.name, v)).collect();
                    let again = encode(r.def, &values);
                    let r2 = decode(p, id, &again).expect("re-encoded frame decodes");
                    for k in 0..r.def.signals.len() {
                        assert_eq!(r.raw_at(k), r2.raw_at(k), "{} signal {k}", r.def.name);
                    }
                }
            }
        }
    }
    let _ = vehicle.stale_mask(i64::MAX / 2);
    let _ = det.best_guess();
});
