//! A recorded drive opened for reading — a VN-300 capture (or raw binary) and/or a candump log —
//! as one stream of inputs in a chosen order, with bounded memory: each file streams through
//! `trolley-ingest`'s readers, and the two are merged by time with a reorder window. Used by
//! `trolley replay`, `trolley calibrate` and the demo.

use crate::inputs::{check_strict, open_input, report_skipped};
use std::io::{BufReader, Chain, Cursor, Read};
use std::path::{Path, PathBuf};
use trolley_bus::process::usage;
use trolley_capture::serial::Format;
use trolley_fusion::{FusionConfig, PerSource, SensorClock};
use trolley_ingest::captures::{CanInputs, CaptureStats, Vn300Inputs};
use trolley_ingest::order::Reorder;
use trolley_msgs::Input;
use trolley_pacmod_proto::vehicle::VehicleConfig;

/// How captures are read (`--format`, `--strict`).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ReadArgs {
    /// The VN-300 file's format: `capture` (timestamped lines), `raw` (the port's bytes) or
    /// `auto` (decided from its content).
    #[arg(long, value_name = "auto|capture|raw")]
    pub format: Option<String>,
    /// Refuse the whole input at its first bad line (default: skip and count bad lines).
    #[arg(long)]
    pub strict: bool,
    /// The CAN log's PacMOD generation (default: `[pacmod] protocol`; `auto` detects it).
    #[arg(long, value_enum)]
    pub protocol: Option<ProtocolArg>,
    /// The CAN log's PacMOD 3 DBC version (3.4 … 14.1; default: `[pacmod] dbc`).
    #[arg(long)]
    pub dbc: Option<String>,
}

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

impl ReadArgs {
    /// `vehicle` with the profile `--protocol` / `--dbc` fix, when given (bad usage for an
    /// unknown DBC version or one of the other generation).
    pub fn vehicle(&self, mut vehicle: VehicleConfig) -> anyhow::Result<VehicleConfig> {
        use trolley_pacmod_proto::{Profile, Protocol};
        let dbc = match &self.dbc {
            Some(v) => Some(Profile::from_dbc(v).ok_or_else(|| {
                usage(anyhow::anyhow!("--dbc {v}: not a known PacMOD DBC version"))
            })?),
            None => None,
        };
        match (self.protocol, dbc) {
            (Some(ProtocolArg::Pacmod2), Some(p)) if p.protocol() != Protocol::Pacmod2 => {
                return Err(usage(anyhow::anyhow!(
                    "--dbc {} is a PacMOD 3 version, but --protocol pacmod2",
                    self.dbc.as_deref().unwrap_or_default()
                )));
            }
            (_, Some(p)) => vehicle.profile = Some(p),
            (Some(ProtocolArg::Pacmod2), None) => vehicle.profile = Some(Profile::Pacmod2V2_0_1),
            // PacMOD 3 is recognised from any of its reports; its DBC version from the frames.
            (Some(ProtocolArg::Pacmod3 | ProtocolArg::Auto), None) => vehicle.profile = None,
            (None, None) => {}
        }
        Ok(vehicle)
    }

    /// The `--format` value (bad usage when it is none of the three).
    pub fn format(&self) -> anyhow::Result<Format> {
        match &self.format {
            None => Ok(Format::Auto),
            Some(f) => Format::parse(f)
                .ok_or_else(|| usage(anyhow::anyhow!("--format {f:?}: auto, capture or raw"))),
        }
    }
}

type Source = Box<dyn Read>;
type VnReader = BufReader<Chain<Cursor<Vec<u8>>, Source>>;

/// The drive's files, opened: each stream with the flag and path that name it in messages.
pub struct Captures {
    vn300: Option<(&'static str, PathBuf, Vn300Inputs<VnReader>)>,
    can: Option<(&'static str, PathBuf, CanInputs<BufReader<Source>>)>,
    strict: bool,
}

/// The order inputs come out in.
#[derive(Debug, Clone, Copy)]
pub enum Order<'a> {
    /// As an offline replay applies them: vehicle reports split into their speed and steering
    /// parts, by (time of validity, source priority), so the filter never rolls back — the
    /// live order's result.
    Replay(&'a FusionConfig),
    /// By (host receive time, source priority), as they arrived.
    Arrival,
}

/// How far behind the slowest stream an input is held to be ordered, ns (more than any
/// latency or disorder of a capture: the order equals a global sort of the whole drive).
const WINDOW_NS: u64 = 2_000_000_000;

/// Two streams whose first stamps are farther apart than this run on different clocks, ns.
const SAME_CLOCK_NS: u64 = 3_600_000_000_000;

/// The sort key: (time, source priority, host time, stream, sequence in the stream, part).
type Key = (u64, u8, u64, u8, u64, u8);

impl Captures {
    /// Opens the files (bad usage when one cannot be read).
    pub fn open(
        vn300: Option<&Path>,
        can: Option<&Path>,
        read: &ReadArgs,
        vehicle: VehicleConfig,
    ) -> anyhow::Result<Self> {
        let format = read.format()?;
        let vehicle = read.vehicle(vehicle)?;
        let vn300 = match vn300 {
            Some(p) => Some(("--vn300", p, Box::new(open_input("--vn300", p)?) as Source)),
            None => None,
        };
        let can = match can {
            Some(p) => Some(("--can", p, Box::new(open_input("--can", p)?) as Source)),
            None => None,
        };
        Self::of_sources(vn300, can, format, read.strict, vehicle)
    }

    /// Opens the capture lines of an MCAP recording written by `trolley export` (its raw
    /// VN-300 and CAN topics): the same inputs as the capture files it was made from.
    pub fn open_mcap(path: &Path, read: &ReadArgs, vehicle: VehicleConfig) -> anyhow::Result<Self> {
        use crate::mcap::read::{self as mcap, Contents};
        let vehicle = read.vehicle(vehicle)?;
        let Contents::Captures { vn300, can } = mcap::contents("--mcap", path)? else {
            return Err(usage(anyhow::anyhow!(
                "--mcap {}: a record of the live bus, not captures",
                path.display()
            )));
        };
        let raw = vn300 && mcap::vn300_is_raw("--mcap", path)?;
        let vn300: Option<Source> = match (vn300, raw) {
            (false, _) => None,
            (true, false) => Some(Box::new(mcap::vn300_text("--mcap", path)?)),
            (true, true) => Some(Box::new(mcap::vn300_bytes("--mcap", path)?)),
        };
        let can: Option<Source> = match can {
            true => Some(Box::new(mcap::can_text("--mcap", path)?)),
            false => None,
        };
        let format = if raw { Format::Raw } else { Format::Capture };
        Self::of_sources(
            vn300.map(|s| ("--mcap", path, s)),
            can.map(|s| ("--mcap", path, s)),
            format,
            read.strict,
            vehicle,
        )
    }

    fn of_sources(
        vn300: Option<(&'static str, &Path, Source)>,
        can: Option<(&'static str, &Path, Source)>,
        format: Format,
        strict: bool,
        vehicle: VehicleConfig,
    ) -> anyhow::Result<Self> {
        let vn300 = match vn300 {
            Some((flag, p, f)) => {
                let s = Vn300Inputs::open(f, format, strict).map_err(|e| {
                    usage(anyhow::Error::from(e).context(format!("{flag} {}", p.display())))
                })?;
                Some((flag, p.to_path_buf(), s))
            }
            None => None,
        };
        let can = can.map(|(flag, p, f)| {
            let inputs = CanInputs::new(BufReader::with_capacity(1 << 16, f), vehicle, strict);
            (flag, p.to_path_buf(), inputs)
        });
        Ok(Captures { vn300, can, strict })
    }

    /// The input files' paths.
    pub fn paths(&self) -> Vec<&Path> {
        let vn = self.vn300.as_ref().map(|v| v.1.as_path());
        let can = self.can.as_ref().map(|c| c.1.as_path());
        let mut paths: Vec<&Path> = vn.into_iter().chain(can).collect();
        paths.dedup();
        paths
    }

    /// The inputs of both files in `order`. Refuses (bad usage) two files whose clocks cannot
    /// be aligned — a raw binary VN-300 file (the sensor's clock since its start) beside a
    /// candump log (the host's clock), naming both.
    pub fn ordered<'a>(&'a mut self, order: Order<'a>) -> anyhow::Result<Ordered<'a>> {
        let mut streams: Vec<Stream<'a>> = Vec::new();
        if let Some((flag, p, s)) = self.vn300.as_mut() {
            let clock = match s.format() {
                Format::Raw => "the sensor's clock (raw binary)",
                _ => "the host's clock",
            };
            streams.push(Stream::new(s, flag, p.clone(), clock));
        }
        if let Some((flag, p, s)) = self.can.as_mut() {
            streams.push(Stream::new(s, flag, p.clone(), "the host's clock"));
        }
        let mut o = Ordered {
            streams,
            order,
            reorder: Reorder::default(),
            pulled: PerSource::default(),
            clock: SensorClock::default(),
        };
        for k in 0..o.streams.len() {
            o.pull(k);
        }
        let firsts: Vec<(usize, u64)> = o
            .streams
            .iter()
            .enumerate()
            .filter_map(|(k, s)| s.first.map(|f| (k, f)))
            .collect();
        if let [(a, ta), (b, tb)] = firsts[..]
            && ta.abs_diff(tb) > SAME_CLOCK_NS
        {
            let (sa, sb) = (&o.streams[a], &o.streams[b]);
            return Err(usage(anyhow::anyhow!(
                "the clocks of the inputs cannot be aligned: {} {} starts at {:.3} s ({}), {} {} at {:.3} s ({})",
                sa.flag,
                sa.path.display(),
                ta as f64 * 1e-9,
                sa.clock,
                sb.flag,
                sb.path.display(),
                tb as f64 * 1e-9,
                sb.clock
            )));
        }
        Ok(o)
    }

    /// After the inputs were read: reports what each file skipped on stderr; an error when a
    /// file could not be read to its end, when `--strict` meets a bad line, or when nothing
    /// valid was read at all.
    pub fn finish(&mut self) -> anyhow::Result<Summary> {
        self.finish_reporting(true)
    }

    /// [`Captures::finish`] for a second read of the same files: the same errors, nothing
    /// reported twice on stderr.
    pub fn finish_quietly(&mut self) -> anyhow::Result<Summary> {
        self.finish_reporting(false)
    }

    fn finish_reporting(&mut self, report: bool) -> anyhow::Result<Summary> {
        let mut summary = Summary::default();
        if let Some((flag, p, s)) = self.vn300.as_mut() {
            if let Some(e) = s.take_io_error() {
                return Err(anyhow::Error::from(e).context(format!("{flag} {}", p.display())));
            }
            if report {
                report_skipped(flag, p, &s.stats.skipped);
            }
            if report && s.stats.packets_refused > 0 {
                eprintln!(
                    "{flag} {}: {} packets refused for their time stamps",
                    p.display(),
                    s.stats.packets_refused
                );
            }
            if self.strict {
                check_strict(flag, p, &s.stats.skipped)?;
            }
            summary.vn300 = Some(s.stats.clone());
        }
        if let Some((flag, p, s)) = self.can.as_mut() {
            if let Some(e) = s.take_io_error() {
                return Err(anyhow::Error::from(e).context(format!("{flag} {}", p.display())));
            }
            if report {
                report_skipped(flag, p, &s.stats.skipped);
            }
            if report && s.stats.backwards > 0 {
                eprintln!(
                    "{flag} {}: warning: {} frames stamped earlier than the one before (kept, ordered by time)",
                    p.display(),
                    s.stats.backwards
                );
            }
            if self.strict {
                check_strict(flag, p, &s.stats.skipped)?;
            }
            summary.can = Some(s.stats.clone());
        }
        // A file given for a drive that yields nothing is a mistake, whatever the other gave.
        if let (Some((flag, p, _)), Some(s)) = (&self.vn300, &summary.vn300)
            && s.inputs == 0
        {
            return Err(anyhow::anyhow!(
                "{flag} {}: no VN-300 message was read from it (not a capture or raw VN-300 output; see --format)",
                p.display()
            ));
        }
        if let (Some((flag, p, c)), Some(s)) = (&self.can, &summary.can)
            && s.inputs == 0
        {
            let core = c.core();
            let why = match core.profile() {
                None => format!(
                    "the PacMOD protocol was not detected ({} frames dropped undecided: PacMOD 2 is recognised by its GLOBAL_RPT): set [pacmod] protocol = \"pacmod2\" or \"pacmod3\", or --protocol",
                    core.counters().dropped_undecided
                ),
                Some(profile) => format!(
                    "no vehicle report decoded with {profile:?} ([pacmod] protocol / dbc, or --protocol / --dbc)"
                ),
            };
            return Err(anyhow::anyhow!(
                "{flag} {}: no vehicle input: {why}",
                p.display()
            ));
        }
        let inputs: u64 = [&summary.vn300, &summary.can]
            .iter()
            .filter_map(|s| s.as_ref().map(|s| s.inputs))
            .sum();
        if inputs == 0 {
            return Err(anyhow::anyhow!(
                "nothing valid was read from {}",
                self.paths()
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(" and ")
            ));
        }
        Ok(summary)
    }
}

/// What the files gave.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// The VN-300 file's counts.
    pub vn300: Option<CaptureStats>,
    /// The CAN log's counts.
    pub can: Option<CaptureStats>,
}

struct Stream<'a> {
    inputs: &'a mut dyn Iterator<Item = Input>,
    flag: &'static str,
    path: PathBuf,
    clock: &'static str,
    /// Host time of the newest input pulled, ns.
    watermark: u64,
    first: Option<u64>,
    seq: u64,
    done: bool,
}

impl<'a> Stream<'a> {
    fn new(
        inputs: &'a mut dyn Iterator<Item = Input>,
        flag: &'static str,
        path: PathBuf,
        clock: &'static str,
    ) -> Self {
        Stream {
            inputs,
            flag,
            path,
            clock,
            watermark: 0,
            first: None,
            seq: 0,
            done: false,
        }
    }
}

/// The merged inputs of a drive.
pub struct Ordered<'a> {
    streams: Vec<Stream<'a>>,
    order: Order<'a>,
    reorder: Reorder<Key, Input>,
    pulled: PerSource<u64>,
    /// The VN-300's clock, over its messages in receipt order.
    clock: SensorClock,
}

impl Ordered<'_> {
    /// Inputs read from the files so far (before vehicle reports are split).
    pub fn pulled(&self) -> u64 {
        self.pulled.total()
    }

    /// Inputs read from the files so far, per input stream.
    pub fn pulled_by_source(&self) -> PerSource<u64> {
        self.pulled
    }

    fn pull(&mut self, k: usize) {
        let s = &mut self.streams[k];
        let Some(input) = s.inputs.next() else {
            s.done = true;
            return;
        };
        self.pulled[input.source()] += 1;
        let host = input.header().host_mono_ns;
        s.first.get_or_insert(host);
        s.watermark = s.watermark.max(host);
        let seq = s.seq;
        s.seq += 1;
        let prio = input.priority();
        match self.order {
            Order::Arrival => self
                .reorder
                .push((host, prio, host, k as u8, seq, 0), input),
            Order::Replay(cfg) => {
                // Ordered by the sensor instant (the estimator places the VN-300's messages
                // there when it takes them, with the same clock over the same messages).
                let placed = self.clock.place(cfg.timing.sensor_clock, &input);
                let (a, b) = cfg.split(&input);
                let (pa, pb) = cfg.split(&placed);
                let parts = std::iter::once((a, pa)).chain(b.zip(pb));
                for (part, (i, p)) in parts.enumerate() {
                    let key = (
                        cfg.validity_time(&p).ns(),
                        prio,
                        host,
                        k as u8,
                        seq,
                        part as u8,
                    );
                    self.reorder.push(key, i);
                }
            }
        }
    }
}

impl Iterator for Ordered<'_> {
    type Item = Input;

    fn next(&mut self) -> Option<Input> {
        loop {
            let live = self.streams.iter().filter(|s| !s.done);
            let Some(slowest) = live.min_by_key(|s| s.watermark).map(|s| s.watermark) else {
                // Every file is read: what is held goes out in order.
                return self.reorder.pop_if(|_| true).map(|(_, i)| i);
            };
            if let Some((_, i)) = self
                .reorder
                .pop_if(|k| k.0.saturating_add(WINDOW_NS) <= slowest)
            {
                return Some(i);
            }
            let k = self
                .streams
                .iter()
                .enumerate()
                .filter(|(_, s)| !s.done)
                .min_by_key(|(_, s)| s.watermark)
                .map(|(k, _)| k)
                .expect("a live stream");
            self.pull(k);
        }
    }
}
