//! `trolley vn300 decode FILE`: one JSON object per valid binary packet (contract: JSON Lines,
//! wire units, VectorNav's field names in snake_case: `docs/interfaces.md#43-decoder-output`), a summary line on stderr.

use crate::captures::ReadArgs;
use crate::context::{Context, ExitCode, SUCCESS};
use crate::inputs::{finish_decode, open_input, stdout_line};
use anyhow::Context as _;
use serde::Serialize;
use std::path::PathBuf;
use trolley_capture::serial;
use trolley_vn300_proto::{FrameKind, Framer, Packet};

/// Arguments of `trolley vn300 decode`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A timestamped serial capture (`trolley-vn300 --capture`) or a raw binary file.
    file: PathBuf,
    /// How the file is read.
    #[command(flatten)]
    read: ReadArgs,
}

#[derive(Serialize)]
struct Line<'a> {
    offset: u64,
    t_host: Option<f64>,
    len: usize,
    #[serde(flatten)]
    packet: &'a Packet,
}

/// Runs the command: streams the file (memory bounded for any size), skips and counts bad
/// capture lines.
pub fn run(_: &Context, args: &Args) -> anyhow::Result<ExitCode> {
    let f = open_input("", &args.file)?;
    let reader = serial::Reader::open(f, args.read.format()?)
        .with_context(|| args.file.display().to_string())?;
    let mut reader = reader;
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut framer = Framer::new();
    let (mut undecodable, mut written) = (0u64, 0u64);
    let mut failure: Option<anyhow::Error> = None;
    let open = std::cell::Cell::new(true);
    let mut line = Vec::with_capacity(1024);
    let mut emit = |t: Option<f64>, frame: trolley_vn300_proto::Frame<'_>| {
        if frame.kind != FrameKind::Binary || !open.get() {
            return;
        }
        match frame.packet().map(|v| v.decode()) {
            Some(Ok(packet)) => {
                line.clear();
                let l = Line {
                    offset: frame.offset,
                    t_host: t,
                    len: frame.bytes.len(),
                    packet: &packet,
                };
                serde_json::to_writer(&mut line, &l).expect("packets serialise");
                match stdout_line(&mut out, &line, &mut written) {
                    Ok(more) => open.set(more),
                    Err(e) => {
                        failure = Some(e);
                        open.set(false);
                    }
                }
            }
            _ => undecodable += 1,
        }
    };
    let mut last_t = None;
    let mut strict_error = None;
    for item in reader.by_ref() {
        match item {
            Ok((_, chunk)) => {
                let t = chunk.t.map(|m| m.as_secs_f64());
                last_t = t;
                framer.push(&chunk.bytes, |f| emit(t, f));
            }
            Err(e) if args.read.strict && e.fault != trolley_capture::Fault::Truncated => {
                strict_error = Some(e);
                break;
            }
            Err(_) => {}
        }
        if !open.get() {
            break;
        }
    }
    framer.flush(|f| emit(last_t, f));
    if let Some(e) = failure {
        return Err(e);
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
    let s = framer.stats();
    eprintln!(
        "packets {} bytes {} crc_failures {} bytes_skipped {} bad_headers {} ascii_lines {} ascii_bad_checksum {} split_packets {} undecodable {} lines_skipped {}",
        s.packets,
        s.bytes,
        s.crc_failures,
        s.bytes_skipped,
        s.bad_headers,
        s.ascii_lines,
        s.ascii_bad_checksum,
        s.split_packets,
        undecodable,
        reader.skipped.total()
    );
    if s.packets == 0 && s.bytes > 0 {
        anyhow::bail!(
            "{}: no valid packet in {} bytes",
            args.file.display(),
            s.bytes
        );
    }
    Ok(SUCCESS)
}
