//! `trolley vn300 decode FILE`: one JSON object per valid binary packet (contract: JSON Lines,
//! wire units, field names of the spec in snake_case), a summary line on stderr.

use anyhow::Context;
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;
use trolley_capture::serial;
use trolley_vn300_proto::{FrameKind, Framer, Packet};

/// Arguments of `trolley vn300 decode`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A timestamped serial capture (`trolley-vn300 --capture`) or a raw binary file.
    file: PathBuf,
}

#[derive(Serialize)]
struct Line<'a> {
    offset: u64,
    t_host: Option<f64>,
    len: usize,
    #[serde(flatten)]
    packet: &'a Packet,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let data = std::fs::read(&args.file).with_context(|| format!("{}", args.file.display()))?;
    let chunks = serial::read_all(&data).with_context(|| format!("{}", args.file.display()))?;
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut framer = Framer::new();
    let mut undecodable = 0u64;
    let mut write_error = None;
    let mut emit = |t: Option<f64>, frame: trolley_vn300_proto::Frame<'_>| {
        if frame.kind != FrameKind::Binary || write_error.is_some() {
            return;
        }
        match frame.packet().map(|v| v.decode()) {
            Some(Ok(packet)) => {
                let line = Line {
                    offset: frame.offset,
                    t_host: t,
                    len: frame.bytes.len(),
                    packet: &packet,
                };
                if let Err(e) = serde_json::to_writer(&mut out, &line)
                    .map_err(std::io::Error::from)
                    .and_then(|_| writeln!(out))
                {
                    write_error = Some(e);
                }
            }
            _ => undecodable += 1,
        }
    };
    for chunk in &chunks {
        let t = chunk.t.map(|m| m.as_secs_f64());
        framer.push(&chunk.bytes, |f| emit(t, f));
    }
    let last_t = chunks.last().and_then(|c| c.t).map(|m| m.as_secs_f64());
    framer.flush(|f| emit(last_t, f));
    if let Some(e) = write_error
        && e.kind() != std::io::ErrorKind::BrokenPipe
    {
        return Err(anyhow::Error::from(e).context("stdout"));
    }
    let _ = out.flush();
    let s = framer.stats();
    eprintln!(
        "packets {} bytes {} crc_failures {} bytes_skipped {} bad_headers {} ascii_lines {} ascii_bad_checksum {} split_packets {} undecodable {}",
        s.packets,
        s.bytes,
        s.crc_failures,
        s.bytes_skipped,
        s.bad_headers,
        s.ascii_lines,
        s.ascii_bad_checksum,
        s.split_packets,
        undecodable
    );
    Ok(())
}
