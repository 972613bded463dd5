//! `trolley pacmod decode FILE`: one JSON object per frame that decodes to a known report
//! (contract: `t`, `id`, `msg`, then the DBC signal names in snake_case with physical values,
//! flags as booleans); malformed frames reported on stderr; a summary line at the end.

use crate::context::{Context, ExitCode, SUCCESS};
use crate::inputs::{finish_decode, open_input, stdout_line};
use serde_json::{Map, Value};
use std::path::PathBuf;
use trolley_bus::process::usage;
use trolley_capture::candump;
use trolley_pacmod_proto::{DecodeError, Detection, Detector, Profile, Protocol, decode};

pub use crate::captures::ProtocolArg;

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
    /// Refuse the log at its first bad line (default: skip and count bad lines).
    #[arg(long)]
    strict: bool,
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

/// Frames held to detect the protocol before decoding starts (beyond: the best guess).
const DETECT_FRAMES: usize = 100_000;

/// Runs the command: streams the log, skipping and counting bad lines.
pub fn run(_: &Context, args: &Args) -> anyhow::Result<ExitCode> {
    let f = open_input("", &args.file)?;
    let mut reader = candump::Reader::new(std::io::BufReader::with_capacity(1 << 16, f));
    let mut strict_error = None;
    let mut next_record = |reader: &mut candump::Reader<_>| -> Option<candump::Record> {
        for item in reader.by_ref() {
            match item {
                Ok((_, r)) => return Some(r),
                Err(e) if args.strict && e.fault != trolley_capture::Fault::Truncated => {
                    strict_error = Some(e);
                    return None;
                }
                Err(_) => {}
            }
        }
        None
    };
    // Hold the head of the log until the protocol is known.
    let mut head = Vec::new();
    let mut detector = Detector::new();
    let mut decided = None;
    if args.protocol != ProtocolArg::Pacmod2 && args.dbc.is_none() {
        while decided.is_none() && head.len() < DETECT_FRAMES {
            let Some(r) = next_record(&mut reader) else {
                break;
            };
            if !r.frame.error
                && !r.frame.extended
                && !r.frame.remote
                && let Detection::Decided(p) =
                    detector.observe(r.t.0, r.frame.id as u16, r.frame.len)
            {
                decided = Some(p);
            }
            head.push(r);
        }
    }
    let profile = match decided {
        Some(p) if args.protocol == ProtocolArg::Auto || p.protocol() == Protocol::Pacmod3 => p,
        _ => choose_profile(&head, args.protocol, args.dbc.as_deref())?,
    };
    eprintln!("protocol {:?} (DBC {})", profile.protocol(), profile.dbc());
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let (mut frames, mut decoded, mut unknown, mut malformed, mut commands, mut errors) =
        (0u64, 0u64, 0u64, 0u64, 0u64, 0u64);
    let mut written = 0u64;
    let mut line = Vec::with_capacity(512);
    let mut records = head.into_iter();
    while let Some(r) = records.next().or_else(|| next_record(&mut reader)) {
        frames += 1;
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
                line.clear();
                serde_json::to_writer(&mut line, &m).expect("values serialise");
                if !stdout_line(&mut out, &line, &mut written)? {
                    return Ok(SUCCESS); // the reader went away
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
    let io_error = reader.take_io_error();
    finish_decode(
        &mut out,
        written,
        &args.file,
        io_error,
        &reader.skipped,
        strict_error,
    )?;
    eprintln!(
        "frames {frames} decoded {decoded} unknown {unknown} malformed {malformed} commands {commands} errors {errors} lines_skipped {}",
        reader.skipped.total()
    );
    if frames == 0 {
        anyhow::bail!("{}: no valid frame", args.file.display());
    }
    Ok(SUCCESS)
}
