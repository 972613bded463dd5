//! `trolley pacmod decode FILE`: one JSON object per frame that decodes to a known report
//! (contract: `t`, `id`, `msg`, then the DBC signal names in snake_case with physical values,
//! flags as booleans); malformed frames reported on stderr; a summary line at the end.

use anyhow::Context;
use serde_json::{Map, Value};
use std::io::Write;
use std::path::PathBuf;
use trolley_bus::process::usage;
use trolley_capture::candump;
use trolley_pacmod_proto::{DecodeError, Detection, Detector, Profile, Protocol, decode};

/// `--protocol`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProtocolArg {
    /// Detect from the ids seen.
    Auto,
    /// PacMOD 2 (DBC 2.0.1).
    Pacmod2,
    /// PacMOD 3 (DBC version detected, or `--dbc`).
    Pacmod3,
}

/// Arguments of `trolley pacmod decode`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A `candump -L` log.
    file: PathBuf,
    /// Protocol generation.
    #[arg(long, value_enum, default_value = "auto")]
    protocol: ProtocolArg,
    /// PacMOD 3 DBC version (3.4 … 14.1); default: detected from the frames.
    #[arg(long)]
    dbc: Option<String>,
}

/// Chooses the profile for a whole log: the configured one, or what the detector concludes.
pub fn choose_profile(
    records: &[candump::Record],
    protocol: ProtocolArg,
    dbc: Option<&str>,
) -> anyhow::Result<Profile> {
    if let Some(v) = dbc {
        let p = Profile::from_dbc(v)
            .ok_or_else(|| usage(anyhow::anyhow!("--dbc {v}: not a known PacMOD DBC version")))?;
        if protocol == ProtocolArg::Pacmod2 && p.protocol() != Protocol::Pacmod2 {
            return Err(usage(anyhow::anyhow!(
                "--dbc {v} is a PacMOD 3 version, but --protocol pacmod2"
            )));
        }
        return Ok(p);
    }
    if protocol == ProtocolArg::Pacmod2 {
        return Ok(Profile::Pacmod2V2_0_1);
    }
    let mut det = Detector::new();
    let mut decided = None;
    for r in records
        .iter()
        .filter(|r| !r.frame.error && !r.frame.extended && !r.frame.remote)
    {
        if let Detection::Decided(p) = det.observe(r.t.0, r.frame.id as u16, r.frame.len) {
            decided = Some(p);
            break;
        }
    }
    let guess = decided.or(det.best_guess());
    match (protocol, guess) {
        (ProtocolArg::Pacmod3, Some(p)) if p.protocol() == Protocol::Pacmod3 => Ok(p),
        (ProtocolArg::Pacmod3, _) => Ok(Profile::Pacmod3V12_3_0),
        (_, Some(p)) => Ok(p),
        (_, None) => Err(anyhow::anyhow!(
            "no PacMOD reports found to detect the protocol (use --protocol)"
        )),
    }
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let text =
        std::fs::read_to_string(&args.file).with_context(|| format!("{}", args.file.display()))?;
    let records = candump::read_all(&text).with_context(|| format!("{}", args.file.display()))?;
    let profile = choose_profile(&records, args.protocol, args.dbc.as_deref())?;
    eprintln!("protocol {:?} (DBC {})", profile.protocol(), profile.dbc());
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let (mut decoded, mut unknown, mut malformed, mut commands, mut errors) =
        (0u64, 0u64, 0u64, 0u64, 0u64);
    for r in &records {
        if r.frame.error || r.frame.remote || r.frame.extended {
            errors += r.frame.error as u64;
            unknown += !r.frame.error as u64;
            continue;
        }
        let id = r.frame.id as u16;
        match decode(profile, id, r.frame.payload()) {
            Ok(rep) => {
                let mut m = Map::new();
                m.insert("t".into(), Value::from(r.t.as_secs_f64()));
                m.insert("id".into(), Value::from(id));
                m.insert("msg".into(), Value::from(rep.def.key));
                for (s, v) in rep.values() {
                    let integral = s.scale.fract() == 0.0 && s.offset.fract() == 0.0;
                    let value = if s.is_flag() {
                        Value::from(v != 0.0)
                    } else if integral {
                        Value::from(v as i64)
                    } else {
                        Value::from(v)
                    };
                    m.insert(s.key.into(), value);
                }
                if serde_json::to_writer(&mut out, &m).is_err() || writeln!(out).is_err() {
                    break; // stdout closed
                }
                decoded += 1;
            }
            Err(DecodeError::TooShort { .. }) => {
                malformed += 1;
                eprintln!(
                    "{}: {} {}",
                    r.t,
                    candump::format_line(r.t, &r.iface, &r.frame),
                    decode(profile, id, r.frame.payload()).unwrap_err()
                );
            }
            Err(DecodeError::Command(_)) => commands += 1,
            Err(DecodeError::UnknownId(_) | DecodeError::NoLayout(_)) => unknown += 1,
        }
    }
    let _ = out.flush();
    eprintln!(
        "frames {} decoded {decoded} unknown {unknown} malformed {malformed} commands {commands} errors {errors}",
        records.len()
    );
    Ok(())
}
