//! The shipped PacMOD data (`testdata/pacmod`): 92 golden single frames, and the five
//! synthetic logs against their independent cantools decodes (`_expected.csv`), row by row;
//! truncated frames, unknown ids and error frames counted, never decoded.

use std::collections::BTreeMap;
use std::path::PathBuf;
use trolley_capture::candump;
use trolley_pacmod_proto::{DecodeError, Detection, Detector, Profile, decode, decode_message};

fn data_dir() -> PathBuf {
    trolley_testdata::path("pacmod")
}

fn hex(s: &str) -> Vec<u8> {
    let mut v = Vec::new();
    trolley_capture::decode_hex(s, &mut v).unwrap();
    v
}

#[test]
fn golden_vectors_decode_every_signal() {
    let dir = data_dir();
    let mut checked = 0;
    for file in ["vectors.json", "vectors_pacmod2.json"] {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(file)).unwrap()).unwrap();
        for vec in v.as_array().unwrap() {
            let profile = Profile::from_dbc(vec["dbc"].as_str().unwrap()).unwrap();
            assert_eq!(profile.dbc(), vec["dbc"].as_str().unwrap());
            let id = u16::from_str_radix(vec["id"].as_str().unwrap().trim_start_matches("0x"), 16)
                .unwrap();
            let def = profile
                .message(id)
                .unwrap_or_else(|| panic!("{file}: no message {id:#x}"));
            assert_eq!(def.name, vec["msg"].as_str().unwrap());
            let r = decode_message(def, &hex(vec["data"].as_str().unwrap())).unwrap();
            let want = vec["values"].as_object().unwrap();
            assert_eq!(
                r.values().count(),
                want.len(),
                "{file} {}: signal count",
                def.name
            );
            for (name, value) in want {
                let got = r
                    .get(name)
                    .unwrap_or_else(|| panic!("{file} {}: {name} missing", def.name));
                let want = value.as_f64().unwrap();
                assert!(
                    (got - want).abs() < 1e-9,
                    "{file} {} {name}: {got} != {want}",
                    def.name
                );
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 92);
}

/// `SIGNAL=value;…` → map.
fn parse_values(s: &str) -> BTreeMap<String, f64> {
    s.split(';')
        .filter(|x| !x.is_empty())
        .map(|kv| {
            let (k, v) = kv.split_once('=').unwrap();
            (k.to_string(), v.parse().unwrap())
        })
        .collect()
}

struct Counts {
    rows: usize,
    too_short: usize,
    unknown: usize,
    errors: usize,
    commands: usize,
}

fn check_log(stem: &str, dbc: &str) -> Counts {
    let dir = data_dir();
    let log = std::fs::read_to_string(dir.join(format!("logs/{stem}.log"))).unwrap();
    let expected = std::fs::read_to_string(dir.join(format!("logs/{stem}_expected.csv"))).unwrap();
    let want: Vec<(i64, u16, String, BTreeMap<String, f64>)> = expected
        .lines()
        .skip(1)
        .map(|l| {
            let mut c = l.splitn(4, ',');
            let t: i64 = c.next().unwrap().parse().unwrap();
            let id = u16::from_str_radix(c.next().unwrap().trim_start_matches("0x"), 16).unwrap();
            (
                t,
                id,
                c.next().unwrap().to_string(),
                parse_values(c.next().unwrap()),
            )
        })
        .collect();
    let covered: std::collections::BTreeSet<&str> = want.iter().map(|w| w.2.as_str()).collect();
    let records = candump::read_all(&log).unwrap();

    // Auto-detection gives the file's DBC profile.
    let mut det = Detector::new();
    let mut decided = None;
    for r in &records {
        if let Detection::Decided(p) = det.observe(r.t.0, r.frame.id as u16, r.frame.len) {
            decided = Some(p);
            break;
        }
    }
    let profile = Profile::from_dbc(dbc).unwrap();
    assert_eq!(decided, Some(profile), "{stem}: detection");

    let mut c = Counts {
        rows: 0,
        too_short: 0,
        unknown: 0,
        errors: 0,
        commands: 0,
    };
    let mut got = Vec::new();
    for r in &records {
        if r.frame.error {
            c.errors += 1;
            continue;
        }
        match decode(profile, r.frame.id as u16, r.frame.payload()) {
            Ok(rep) if covered.contains(rep.def.name) => got.push((r.t.0, rep)),
            Ok(_) => {}
            Err(DecodeError::TooShort { .. }) => c.too_short += 1,
            Err(DecodeError::Command(_)) => c.commands += 1,
            Err(DecodeError::UnknownId(_) | DecodeError::NoLayout(_)) => c.unknown += 1,
        }
    }
    assert_eq!(got.len(), want.len(), "{stem}: rows");
    for ((t, rep), (wt, wid, wmsg, wvals)) in got.iter().zip(&want) {
        assert_eq!(
            (*t, rep.def.id, rep.def.name),
            (*wt, *wid, wmsg.as_str()),
            "{stem}"
        );
        let mine: BTreeMap<String, f64> =
            rep.values().map(|(s, v)| (s.name.to_string(), v)).collect();
        assert_eq!(
            mine.keys().collect::<Vec<_>>(),
            wvals.keys().collect::<Vec<_>>(),
            "{stem} t={t}: signals"
        );
        for (k, v) in wvals {
            assert!(
                (mine[k] - v).abs() <= 5e-7,
                "{stem} t={t} {wmsg} {k}: {} != {v}",
                mine[k]
            );
        }
        c.rows += 1;
    }
    c
}

#[test]
fn pacmod3_dbc_3_4_1_log() {
    let c = check_log("synthetic_gem_pacmod3_dbc3.4.1", "3.4.1");
    assert_eq!((c.too_short, c.errors), (1, 1));
    assert!(c.commands > 0);
}

#[test]
fn pacmod3_dbc_12_3_0_log() {
    let c = check_log("synthetic_gem_pacmod3_dbc12.3.0", "12.3.0");
    assert_eq!((c.too_short, c.errors), (1, 1));
}

#[test]
fn pacmod3_dbc_14_1_0_log() {
    let c = check_log("synthetic_gem_pacmod3_dbc14.1.0", "14.1.0");
    assert_eq!((c.too_short, c.errors), (1, 1));
}

#[test]
fn pacmod3_full_log_with_wheel_speed_and_yaw_rate() {
    let c = check_log("synthetic_full_pacmod3_dbc12.3.0", "12.3.0");
    assert!(c.rows > 0);
}

#[test]
fn pacmod2_log() {
    let c = check_log("synthetic_gem_pacmod2_dbc2.0.1", "2.0.1");
    assert_eq!(c.rows, 4320);
    assert_eq!((c.too_short, c.unknown, c.errors), (1, 1, 1));
    assert!(c.commands > 0, "GLOBAL_CMD / STEERING_CMD on the bus");
}
