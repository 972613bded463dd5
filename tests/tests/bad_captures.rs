//! Captures damaged the ways files get damaged — a garbled line, a line of junk, a lost line,
//! a stamp far off, a file cut anywhere, a block written twice — read by the readers `trolley
//! replay` uses. The oracle is the same file with only the damaged lines taken out: the damaged
//! file must give exactly what that one gives (nothing undamaged is lost, nothing damaged gets
//! in), and count every damaged line once, by its fault.
//!
//! Inputs: the vendored PacMOD logs (all five DBC versions), the VN-310's own packets (the
//! INSTINCT captures, chunked into capture lines as a serial port delivers them), and a drive of
//! the simulator, replayed to poses.

use proptest::prelude::*;
use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use trolley::captures::{Captures, Order, ReadArgs};
use trolley::cmd::replay::{replay_record, replay_rows};
use trolley_capture::serial::{self, Format};
use trolley_capture::{Fault, Micros};
use trolley_fusion::FusionConfig;
use trolley_ingest::captures::{CanInputs, CaptureStats, Vn300Inputs};
use trolley_ingest::record::Event;
use trolley_msgs::Input;
use trolley_pacmod_proto::vehicle::VehicleConfig;
use trolley_vn300_proto::Framer;

/// A line no reader accepts, of a kind found in real files.
#[derive(Debug, Clone)]
enum Junk {
    /// Bytes that are not UTF-8 (a serial port's noise written into a log).
    NotText(Vec<u8>),
    /// Text of no known shape.
    Text(String),
    /// A NUL inside an otherwise good line (a file system's zero-filled block).
    Nul,
    /// A CAN FD frame.
    CanFd,
    /// A good line's stamp with a payload that is not hex.
    BadHex,
    /// A line longer than any reader keeps.
    Overlong,
}

impl Junk {
    fn bytes(&self, neighbour: &[u8]) -> Vec<u8> {
        match self {
            Junk::NotText(b) => b.clone(),
            Junk::Text(s) => format!("x{s}").into_bytes(),
            Junk::Nul => {
                let mut b = neighbour.to_vec();
                b.insert(b.len() / 2, 0);
                b
            }
            Junk::CanFd => b"(1700000000.000100) can0 123##00011".to_vec(),
            Junk::BadHex => {
                let end = neighbour.iter().position(|&c| c == b')').unwrap_or(0);
                let mut b = neighbour[..=end].to_vec();
                b.extend_from_slice(b" can0 12G#zz");
                b
            }
            Junk::Overlong => vec![b'7'; trolley_capture::lines::MAX_LINE + 10],
        }
    }

    /// The fault a reader of `format` must count it under.
    fn fault(&self, format: Shape) -> Fault {
        match self {
            Junk::NotText(_) | Junk::Nul => Fault::NotText,
            Junk::CanFd if format == Shape::Candump => Fault::CanFd,
            Junk::CanFd => Fault::Malformed,
            Junk::Overlong => Fault::TooLong,
            Junk::Text(_) | Junk::BadHex => Fault::Malformed,
        }
    }
}

fn junk() -> impl Strategy<Value = Junk> {
    prop_oneof![
        // Not UTF-8: at least one byte that can never appear in it.
        (
            prop::collection::vec(any::<u8>(), 0..40),
            prop::sample::select(vec![0xC0u8, 0xC1, 0xF5, 0xFF])
        )
            .prop_map(|(mut b, bad)| {
                b.retain(|&c| c != b'\n' && c != b'\r');
                let at = b.len() / 2;
                b.insert(at, bad);
                Junk::NotText(b)
            }),
        "[ -~]{0,60}".prop_map(Junk::Text),
        Just(Junk::Nul),
        Just(Junk::CanFd),
        Just(Junk::BadHex),
        Just(Junk::Overlong),
    ]
}

/// A stamp far from the drive's: zero, an hour early, a day late, the year 2100.
fn far_stamp() -> impl Strategy<Value = &'static str> {
    prop::sample::select(vec![
        "0.000000",
        "1699996400.000000",
        "1700086400.000000",
        "4102444800.000000",
    ])
}

/// The shape of a file's lines.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    /// `candump -L`.
    Candump,
    /// A VN-300 serial capture.
    Serial,
    /// The estimator's record.
    Record,
}

/// One thing done to a file's lines, at a position taken modulo their number.
#[derive(Debug, Clone)]
enum Damage {
    /// A line replaced by junk.
    Garble(usize, Junk),
    /// Junk inserted before a line.
    Insert(usize, Junk),
    /// A line lost.
    Delete(usize),
}

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        (any::<usize>(), junk()).prop_map(|(k, j)| Damage::Garble(k, j)),
        (any::<usize>(), junk()).prop_map(|(k, j)| Damage::Insert(k, j)),
        any::<usize>().prop_map(Damage::Delete),
    ]
}

/// What a line of a damaged file is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Tag {
    /// An original line, unchanged.
    Kept,
    /// Junk, to be skipped under this fault.
    Junk(Fault),
    /// An original line with a stamp far off, to be refused.
    Far,
}

/// A file as lines (without their ends), each tagged.
#[derive(Debug, Clone)]
struct Damaged {
    shape: Shape,
    lines: Vec<(Tag, Vec<u8>)>,
}

impl Damaged {
    fn new(shape: Shape, lines: &[Vec<u8>]) -> Self {
        Damaged {
            shape,
            lines: lines.iter().map(|l| (Tag::Kept, l.clone())).collect(),
        }
    }

    fn apply(&mut self, d: &Damage) {
        let n = self.lines.len();
        match d {
            Damage::Garble(k, j) => {
                let k = k % n;
                let bytes = j.bytes(&self.lines[k].1);
                self.lines[k] = (Tag::Junk(self.fault_of(j, &bytes)), bytes);
            }
            Damage::Insert(k, j) => {
                let k = k % (n + 1);
                let bytes = j.bytes(&self.lines[k.min(n - 1)].1);
                self.lines
                    .insert(k, (Tag::Junk(self.fault_of(j, &bytes)), bytes));
            }
            Damage::Delete(k) => {
                if n > 1 {
                    self.lines.remove(k % n);
                }
            }
        }
    }

    /// The fault of junk `j` made into `bytes`: junk built from an overlong neighbour (a NUL
    /// put into it) is overlong itself, and length is checked first.
    fn fault_of(&self, j: &Junk, bytes: &[u8]) -> Fault {
        if bytes.len() > trolley_capture::lines::MAX_LINE {
            Fault::TooLong
        } else {
            j.fault(self.shape)
        }
    }

    /// Moves the stamp of an original line (chosen modulo the kept ones) to `stamp`.
    fn stamp_far(&mut self, k: usize, stamp: &str) {
        let kept: Vec<usize> = (0..self.lines.len())
            .filter(|&i| self.lines[i].0 == Tag::Kept)
            .collect();
        let i = kept[k % kept.len()];
        let line = &self.lines[i].1;
        let close = line
            .iter()
            .position(|&c| c == b')')
            .expect("a stamped line");
        let mut moved = format!("({stamp}").into_bytes();
        moved.extend_from_slice(&line[close..]);
        self.lines[i] = (Tag::Far, moved);
    }

    fn file(&self) -> Vec<u8> {
        join(self.lines.iter().map(|l| l.1.as_slice()))
    }

    /// The oracle: the original lines left untouched, and nothing else.
    fn survivors(&self) -> Vec<u8> {
        join(
            self.lines
                .iter()
                .filter(|l| l.0 == Tag::Kept)
                .map(|l| l.1.as_slice()),
        )
    }

    fn count(&self, want: impl Fn(Tag) -> bool) -> u64 {
        self.lines.iter().filter(|l| want(l.0)).count() as u64
    }

    /// Faults a reader must count: each junk line under its fault, each far stamp as an outlier.
    fn expected_faults(&self) -> Vec<(Fault, u64)> {
        Fault::ALL
            .iter()
            .map(|&f| {
                let n = self.count(|t| match t {
                    Tag::Junk(g) => g == f,
                    Tag::Far => f == Fault::TimeOutlier,
                    Tag::Kept => false,
                });
                (f, n)
            })
            .collect()
    }
}

/// The stamp of a capture line `(seconds.micros) …`, s.
fn stamp_s(line: &[u8]) -> f64 {
    let end = line
        .iter()
        .position(|&c| c == b')')
        .expect("a stamped line");
    std::str::from_utf8(&line[1..end]).unwrap().parse().unwrap()
}

fn join<'a>(lines: impl Iterator<Item = &'a [u8]>) -> Vec<u8> {
    let mut out = Vec::new();
    for l in lines {
        out.extend_from_slice(l);
        out.push(b'\n');
    }
    out
}

fn lines_of(bytes: &[u8]) -> Vec<Vec<u8>> {
    bytes
        .split(|&c| c == b'\n')
        .filter(|l| !l.is_empty())
        .map(<[u8]>::to_vec)
        .collect()
}

fn faults(stats: &CaptureStats) -> Vec<(Fault, u64)> {
    Fault::ALL
        .iter()
        .map(|&f| (f, stats.skipped.count(f)))
        .collect()
}

// ---- the inputs ----------------------------------------------------------------------------

const PACMOD_LOGS: [&str; 5] = [
    "pacmod/logs/synthetic_gem_pacmod2_dbc2.0.1.log",
    "pacmod/logs/synthetic_gem_pacmod3_dbc3.4.1.log",
    "pacmod/logs/synthetic_gem_pacmod3_dbc12.3.0.log",
    "pacmod/logs/synthetic_full_pacmod3_dbc12.3.0.log",
    "pacmod/logs/synthetic_gem_pacmod3_dbc14.1.0.log",
];

fn pacmod_log(k: usize) -> &'static [Vec<u8>] {
    static LOGS: OnceLock<Vec<Vec<Vec<u8>>>> = OnceLock::new();
    &LOGS.get_or_init(|| {
        PACMOD_LOGS
            .iter()
            // The first 20 s of each (≈ 8 000 frames): every report kind, many times.
            .map(|p| {
                let mut l = lines_of(&trolley_testdata::read(p));
                l.truncate(8_000);
                l
            })
            .collect()
    })[k]
}

/// The VN-310's packets (INSTINCT's GNSS/INS and IMU captures, rebuilt byte for byte) as a
/// serial capture: chunks of 1–120 bytes, as reads of a port return them, 1 ms apart.
fn vn310_capture(seed: u64) -> Vec<Vec<u8>> {
    let mut bytes = trolley_testdata::read("vn300/instinct_vn310_gnss_ins_rebuilt.bin");
    bytes.extend(trolley_testdata::read(
        "vn300/instinct_vn310_imu_rebuilt.bin",
    ));
    let mut rng = trolley_tests::Rng(seed | 1);
    let mut lines = Vec::new();
    let mut at = 0;
    let mut t = trolley::cmd::sim::OFFLINE_EPOCH_US;
    while at < bytes.len() {
        let n = (1 + rng.below(120)).min(bytes.len() - at);
        lines.push(serial::format_line(Micros(t), "vn300", &bytes[at..at + n]).into_bytes());
        at += n;
        t += 1_000;
    }
    lines
}

/// A simulated drive (default cart and loop) as the two capture files, as lines.
struct Drive {
    vn300: Vec<Vec<u8>>,
    can: Vec<Vec<u8>>,
    poses: Vec<String>,
}

const DRIVE_S: f64 = 40.0;

fn drive() -> &'static Drive {
    static DRIVE: OnceLock<Drive> = OnceLock::new();
    DRIVE.get_or_init(|| {
        let dir = scratch("drive");
        let (world, sensors) =
            trolley::cmd::sim::default_world(7, trolley_sim::sensors::SensorProfile::Harsh);
        trolley::cmd::sim::write_offline(&dir, DRIVE_S, world, sensors).expect("the drive");
        let vn300 = std::fs::read(dir.join("vn300.cap")).unwrap();
        let can = std::fs::read(dir.join("pacmod.log")).unwrap();
        let poses = replay_files(&dir, &vn300, &can).expect("the undamaged drive replays");
        std::fs::remove_dir_all(&dir).ok();
        Drive {
            vn300: lines_of(&vn300),
            can: lines_of(&can),
            poses,
        }
    })
}

fn scratch(name: &str) -> PathBuf {
    static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let k = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let d = std::env::temp_dir().join(format!(
        "trolley-bad-captures-{}-{name}-{k}",
        std::process::id()
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `trolley replay --vn300 … --can …` of the two files, in process: the `poses.csv` rows.
fn replay_files(dir: &Path, vn300: &[u8], can: &[u8]) -> anyhow::Result<Vec<String>> {
    let (vp, cp) = (dir.join("vn300.cap"), dir.join("pacmod.log"));
    std::fs::write(&vp, vn300)?;
    std::fs::write(&cp, can)?;
    let cfg = FusionConfig::default();
    let mut caps = Captures::open(
        Some(&vp),
        Some(&cp),
        &ReadArgs::default(),
        VehicleConfig::default(),
    )?;
    let mut rows = Vec::new();
    replay_rows(caps.ordered(Order::Replay(&cfg))?, cfg.clone(), |r| {
        rows.push(r.to_string());
        Ok(())
    })?;
    caps.finish()?;
    Ok(rows)
}

// ---- the readers ---------------------------------------------------------------------------

fn can_inputs(file: &[u8], vehicle: &VehicleConfig) -> (Vec<Input>, CaptureStats) {
    let mut r = CanInputs::new(Cursor::new(file), vehicle.clone(), false);
    let inputs: Vec<Input> = r.by_ref().collect();
    (inputs, r.stats.clone())
}

fn vn300_inputs(file: &[u8]) -> (Vec<Input>, CaptureStats) {
    let mut r = Vn300Inputs::open(Cursor::new(file), Format::Capture, false).unwrap();
    let inputs: Vec<Input> = r.by_ref().collect();
    (inputs, r.stats.clone())
}

/// The packets a framer finds in `bytes`, as (offset, bytes).
fn packets(bytes: &[u8]) -> Vec<(u64, Vec<u8>)> {
    let mut out = Vec::new();
    let mut f = Framer::new();
    f.push(bytes, |fr| {
        if fr.packet().is_some() {
            out.push((fr.offset, fr.bytes.to_vec()));
        }
    });
    f.flush(|fr| {
        if fr.packet().is_some() {
            out.push((fr.offset, fr.bytes.to_vec()));
        }
    });
    out
}

/// The port's bytes a capture holds (its good lines' payloads, in order).
fn payload(file: &[u8]) -> Vec<u8> {
    let mut r = serial::Reader::with_format(Cursor::new(file), Format::Capture);
    r.by_ref()
        .filter_map(Result::ok)
        .flat_map(|(_, c)| c.bytes)
        .collect()
}

// ---- the properties ------------------------------------------------------------------------

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// A PacMOD log with junk in it, lines lost and one stamp far off gives the inputs of the
    /// log without those lines, and counts each under its fault.
    #[test]
    fn a_damaged_can_log_loses_only_its_damaged_lines(
        log in 0..PACMOD_LOGS.len(),
        damages in prop::collection::vec(damage(), 1..6),
        far in prop::option::of((any::<usize>(), far_stamp())),
    ) {
        let mut d = Damaged::new(Shape::Candump, pacmod_log(log));
        for x in &damages {
            d.apply(x);
        }
        if let Some((k, stamp)) = far {
            d.stamp_far(k, stamp);
        }
        let vehicle = VehicleConfig::default();
        let (got, stats) = can_inputs(&d.file(), &vehicle);
        let (want, clean) = can_inputs(&d.survivors(), &vehicle);
        prop_assert_eq!(clean.skipped.total(), 0);
        prop_assert!(!want.is_empty());
        prop_assert_eq!(faults(&stats), d.expected_faults());
        prop_assert_eq!(stats.records, clean.records + d.count(|t| t == Tag::Far));
        prop_assert_eq!(stats.inputs, got.len() as u64);
        prop_assert!(got == want, "inputs differ from the log without its damaged lines");
    }

    /// A PacMOD log cut at any byte gives the inputs of its whole lines before the cut; a cut
    /// line is counted as truncated, never read as a shorter frame.
    #[test]
    fn a_can_log_cut_anywhere_keeps_its_whole_lines(log in 0..PACMOD_LOGS.len(), at in any::<usize>()) {
        let file = join(pacmod_log(log).iter().map(Vec::as_slice));
        let at = at % (file.len() + 1);
        let cut = &file[..at];
        let whole = cut.iter().rposition(|&c| c == b'\n').map_or(0, |p| p + 1);
        let vehicle = VehicleConfig::default();
        let (got, stats) = can_inputs(cut, &vehicle);
        let (want, _) = can_inputs(&cut[..whole], &vehicle);
        prop_assert_eq!(stats.skipped.count(Fault::Truncated), u64::from(whole < at));
        prop_assert_eq!(stats.skipped.total(), u64::from(whole < at));
        prop_assert!(got == want);
    }

    /// A block of a PacMOD log written twice (a logger restarted on the same file) is read in
    /// full, its stamps going back counted, and nothing panics.
    #[test]
    fn a_can_log_with_a_block_written_twice_is_read_in_full(
        log in 0..PACMOD_LOGS.len(),
        from in any::<usize>(),
        len in 2..400usize,
    ) {
        let lines = pacmod_log(log);
        let from = from % (lines.len() - len);
        let mut twice = lines[..from + len].to_vec();
        twice.extend_from_slice(&lines[from..]);
        let (_, stats) = can_inputs(&join(twice.iter().map(Vec::as_slice)), &VehicleConfig::default());
        prop_assert_eq!(stats.records, (lines.len() + len) as u64);
        prop_assert_eq!(stats.skipped.total(), 0);
        prop_assert!(stats.backwards >= 1);
    }

    /// A VN-300 capture of real VN-310 packets with junk lines, lost lines and a stamp far off
    /// gives the inputs of the capture without those lines, and every packet that lay wholly
    /// in lines left untouched is still found.
    #[test]
    fn a_damaged_vn300_capture_loses_only_packets_it_cut(
        seed in any::<u64>(),
        damages in prop::collection::vec(damage(), 1..6),
        far in prop::option::of((any::<usize>(), far_stamp())),
    ) {
        let original = vn310_capture(seed);
        let mut d = Damaged::new(Shape::Serial, &original);
        for x in &damages {
            d.apply(x);
        }
        if let Some((k, stamp)) = far {
            d.stamp_far(k, stamp);
        }
        let (got, stats) = vn300_inputs(&d.file());
        let (want, clean) = vn300_inputs(&d.survivors());
        prop_assert_eq!(clean.skipped.total(), 0);
        prop_assert!(!want.is_empty(), "the damaged capture keeps inputs");
        prop_assert_eq!(faults(&stats), d.expected_faults());
        prop_assert!(got == want, "inputs differ from the capture without its damaged lines");

        // Which original bytes were lost: the payloads of lines no longer kept.
        let survivors = lines_of(&d.survivors());
        let mut lost = Vec::new();
        let mut at = 0u64;
        let mut s = survivors.iter().peekable();
        for line in &original {
            let n = payload(&join(std::iter::once(line.as_slice()))).len() as u64;
            if s.peek() == Some(&line) {
                s.next();
            } else {
                lost.push(at..at + n);
            }
            at += n;
        }
        let all = payload(&join(original.iter().map(Vec::as_slice)));
        let untouched: Vec<Vec<u8>> = packets(&all)
            .into_iter()
            .filter(|(o, b)| !lost.iter().any(|r| r.start < o + b.len() as u64 && *o < r.end))
            .map(|p| p.1)
            .collect();
        let found: Vec<Vec<u8>> = packets(&payload(&d.file())).into_iter().map(|p| p.1).collect();
        let mut rest = found.iter();
        for p in &untouched {
            prop_assert!(rest.any(|f| f == p), "an untouched packet of {} bytes was lost", p.len());
        }
    }

    /// A simulated drive with both files damaged after some instant replays to the same poses
    /// up to a second before it — the damage changes nothing before it happened — and goes on
    /// to the end of what is left.
    #[test]
    fn a_damaged_drive_replays_unchanged_up_to_the_damage(
        at in 0.2..0.9f64,
        vn_damages in prop::collection::vec(damage(), 1..4),
        can_damages in prop::collection::vec(damage(), 1..4),
        far in prop::option::of((any::<usize>(), far_stamp())),
        cut in prop::option::of(0.0..1.0f64),
    ) {
        let drive = drive();
        let t0 = trolley::cmd::sim::OFFLINE_EPOCH_US as f64 * 1e-6;
        let damaged_from = t0 + DRIVE_S * at;
        let damaged_tail = |shape, lines: &[Vec<u8>], damages: &[Damage], far: Option<(usize, &str)>| {
            let first = lines.iter().position(|l| stamp_s(l) >= damaged_from).expect("lines after the instant");
            let mut tail = Damaged::new(shape, &lines[first..]);
            for x in damages {
                tail.apply(x);
            }
            if let Some((k, stamp)) = far {
                tail.stamp_far(k, stamp);
            }
            let mut file = join(lines[..first].iter().map(Vec::as_slice));
            let mut rest = tail.file();
            if let Some(c) = cut {
                rest.truncate((rest.len() as f64 * c) as usize);
            }
            file.extend(rest);
            file
        };
        let vn300 = damaged_tail(Shape::Serial, &drive.vn300, &vn_damages, far);
        let can = damaged_tail(Shape::Candump, &drive.can, &can_damages, None);
        let dir = scratch("replay");
        let rows = replay_files(&dir, &vn300, &can);
        std::fs::remove_dir_all(&dir).ok();
        let rows = rows.map_err(|e| TestCaseError::fail(format!("{e:#}")))?;
        let before = damaged_from - 1.0;
        let unchanged = |r: &String| r.split(',').next().and_then(|t| t.parse::<f64>().ok()).is_some_and(|t| t < before);
        let want: Vec<&String> = drive.poses.iter().skip(1).take_while(|r| unchanged(r)).collect();
        let got: Vec<&String> = rows.iter().skip(1).take_while(|r| unchanged(r)).collect();
        prop_assert!(want.len() > 50);
        prop_assert_eq!(got, want);
        // And it goes on past the damage to the end of the drive (or near the cut).
        let last = rows.last().and_then(|r| r.split(',').next()?.parse::<f64>().ok()).unwrap_or(0.0);
        if cut.is_none() {
            prop_assert!(last > t0 + DRIVE_S - 0.5, "the replay ended at {:.1} s", last - t0);
        } else {
            prop_assert!(last > before, "the replay ended at {:.1} s", last - t0);
        }
    }

    /// A record of a live run with junk in it and lines lost replays to the poses of the record
    /// without those lines.
    #[test]
    fn a_damaged_record_replays_like_the_record_without_its_damaged_lines(
        damages in prop::collection::vec(damage(), 1..6),
        cut in prop::option::of(any::<usize>()),
    ) {
        let mut d = Damaged::new(Shape::Record, record());
        for x in &damages {
            d.apply(x);
        }
        let mut file = d.file();
        if let Some(c) = cut {
            // Cut within its last line (a killed estimator's record): that line is lost.
            let last = d.lines.last_mut().expect("lines");
            file.truncate(file.len() - 1 - c % last.1.len());
            last.0 = Tag::Junk(Fault::Truncated);
        }
        let survivors = d.survivors();
        let cfg = FusionConfig::default();
        let got = replay_record(&String::from_utf8_lossy(&file), cfg.clone()).unwrap();
        let want = replay_record(&String::from_utf8_lossy(&survivors), cfg).unwrap();
        // Poses, not only the header.
        prop_assert!(want.lines().count() > 100, "{} rows", want.lines().count());
        prop_assert!(got == want, "poses differ from the record without its damaged lines");
    }
}

/// A record of the simulated drive, as `trolley-estimator --record` writes one: the inputs in
/// replay order and a publication every 10 ms (its first 10 s).
fn record() -> &'static [Vec<u8>] {
    static RECORD: OnceLock<Vec<Vec<u8>>> = OnceLock::new();
    RECORD.get_or_init(|| {
        let drive = drive();
        let cfg = FusionConfig::default();
        let vehicle = VehicleConfig::default();
        let (mut inputs, _) = can_inputs(&join(drive.can.iter().map(Vec::as_slice)), &vehicle);
        inputs.extend(vn300_inputs(&join(drive.vn300.iter().map(Vec::as_slice))).0);
        let end = inputs
            .iter()
            .map(|i| i.header().host_mono_ns)
            .min()
            .unwrap()
            + 10_000_000_000;
        inputs.retain(|i| i.header().host_mono_ns < end);
        trolley_ingest::captures::order_by_time(&mut inputs);
        let est = trolley_fusion::Estimator::new(cfg);
        let mut lines = vec![trolley_ingest::record::RECORD_MAGIC.as_bytes().to_vec()];
        let mut next_publish = None;
        for i in est.replay_order(&inputs) {
            let t = i.header().host_mono_ns;
            let p = next_publish.get_or_insert(t);
            while *p < t {
                let ev = Event::Publish {
                    mono_ns: *p,
                    real_ns: *p,
                };
                lines.push(ev.to_line().into_bytes());
                *p += 10_000_000;
            }
            lines.push(Event::input(&i).to_line().into_bytes());
        }
        lines
    })
}

/// What a user sees: `trolley replay` and the decode commands name the first skipped lines in
/// file order with their reasons and count them by kind, exit 0, and produce the output of the
/// good lines; with `--strict` they fail (exit 1) naming the first bad line.
#[test]
fn the_commands_report_skipped_lines_and_strict_refuses_them() {
    let drive = drive();
    let dir = scratch("cli");
    let mut can = drive.can[..3_000].to_vec();
    can[100] = b"(1700000000.500000) can0 12G#zz".to_vec();
    can.insert(2_000, b"\xff\xfe noise".to_vec());
    let far = stamp_s(&can[2_500]);
    can[2_500] = String::from_utf8(can[2_500].clone())
        .unwrap()
        .replacen(&format!("({far:.6})"), "(0.000100)", 1)
        .into_bytes();
    let mut can = join(can.iter().map(Vec::as_slice));
    can.truncate(can.len() - 5); // a cut last line
    let can_path = dir.join("bad.log");
    std::fs::write(&can_path, &can).unwrap();
    let vn_path = dir.join("vn300.cap");
    std::fs::write(
        &vn_path,
        join(drive.vn300[..4_000].iter().map(Vec::as_slice)),
    )
    .unwrap();
    let trolley = trolley_tests::workspace_bin("trolley");
    let run = |args: &[&str]| {
        let out = std::process::Command::new(&trolley)
            .args(args)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (can_s, vn_s) = (can_path.to_str().unwrap(), vn_path.to_str().unwrap());
    let out = dir.join("poses.csv");
    let out_s = out.to_str().unwrap();

    let (code, err) = run(&["replay", "--vn300", vn_s, "--can", can_s, "--out", out_s]);
    assert_eq!(code, Some(0), "{err}");
    let skipped: Vec<&str> = err
        .lines()
        .filter(|l| l.contains(": skipped line"))
        .collect();
    assert_eq!(skipped.len(), 4, "{err}");
    for (l, want) in skipped.iter().zip([
        "101: bad CAN id",
        "2001: not text",
        "2501: stamp (0.000100)",
        "3001: cut before",
    ]) {
        assert!(
            l.contains(&format!("skipped line {want}")),
            "{l} (wanted {want})"
        );
    }
    assert!(
        err.contains(
            "4 lines skipped (1 malformed, 1 not text, 1 time outlier, 1 truncated last line)"
        ),
        "{err}"
    );
    let rows = std::fs::read_to_string(&out).unwrap().lines().count();
    assert!(rows > 500, "{rows} rows");

    let (code, err) = run(&[
        "replay", "--vn300", vn_s, "--can", can_s, "--out", out_s, "--strict",
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("line 101: bad CAN id") && err.contains("--strict"),
        "{err}"
    );

    let (code, err) = run(&["pacmod", "decode", can_s]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("skipped line 101"), "{err}");
    let (code, err) = run(&["pacmod", "decode", can_s, "--strict"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("line 101"), "{err}");

    let mut vn = std::fs::read(&vn_path).unwrap();
    vn.splice(200..200, b"junk line\n".iter().copied());
    std::fs::write(&vn_path, &vn).unwrap();
    let (code, err) = run(&["vn300", "decode", vn_s, "--strict"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("--strict"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The drive's lines repeated `times` times, each repetition stamped `DRIVE_S` after the one
/// before (a drive `times` as long).
fn repeated(lines: &[Vec<u8>], times: usize) -> Vec<u8> {
    let mut out = Vec::new();
    for k in 0..times {
        let shift = (k as f64 * DRIVE_S * 1e6).round() as i64;
        for l in lines {
            let close = l.iter().position(|&c| c == b')').expect("a stamped line");
            let t = trolley_capture::parse_timestamp(std::str::from_utf8(&l[1..close]).unwrap())
                .unwrap();
            out.extend_from_slice(format!("({})", Micros(t.0 + shift)).as_bytes());
            out.extend_from_slice(&l[close + 1..]);
            out.push(b'\n');
        }
    }
    out
}

/// Peak resident memory of `trolley args…`, KiB: its `VmHWM`, read until it exits (the
/// kernel's rusage of a child would count the test process's own peak, inherited at the spawn).
fn peak_rss_kib(args: &[&str]) -> u64 {
    let mut child = std::process::Command::new(trolley_tests::workspace_bin("trolley"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let status_file = format!("/proc/{}/status", child.id());
    let mut peak = 0;
    let status = loop {
        if let Some(hwm) = std::fs::read_to_string(&status_file).ok().and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        }) {
            peak = peak.max(hwm);
        }
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    };
    assert!(status.success(), "trolley {args:?}: {status}");
    assert!(
        peak > 0,
        "trolley {args:?} ended before its memory was read"
    );
    peak
}

/// Memory does not grow with the file: the decoders and the replay over a drive eight times as
/// long (with a stamp at 0 in it, which once made the replay's output loop run from 1970) peak
/// within a few MiB of the short one.
#[test]
fn memory_is_bounded_whatever_the_length_of_the_file() {
    let drive = drive();
    let dir = scratch("memory");
    let mut peaks = Vec::new();
    for times in [1, 8] {
        let vn = dir.join(format!("vn300-{times}.cap"));
        let can = dir.join(format!("pacmod-{times}.log"));
        let mut vn_bytes = repeated(&drive.vn300, times);
        // One line stamped 0 in the middle.
        let mid = vn_bytes.len() / 2;
        let at = mid + vn_bytes[mid..].iter().position(|&c| c == b'\n').unwrap() + 1;
        vn_bytes.splice(at..at, b"(0.000000) vn300 FA\n".iter().copied());
        std::fs::write(&vn, vn_bytes).unwrap();
        std::fs::write(&can, repeated(&drive.can, times)).unwrap();
        let out = dir.join(format!("poses-{times}.csv"));
        let (vn, can, out) = (
            vn.to_str().unwrap(),
            can.to_str().unwrap(),
            out.to_str().unwrap(),
        );
        peaks.push([
            peak_rss_kib(&["vn300", "decode", vn]),
            peak_rss_kib(&["pacmod", "decode", can]),
            peak_rss_kib(&["replay", "--vn300", vn, "--can", can, "--out", out]),
        ]);
        let rows = std::fs::read_to_string(out).unwrap().lines().count();
        // One row per 10 ms of the drive, not one from 1970 on.
        let want = (times as f64 * DRIVE_S * 100.0) as usize;
        assert!(rows.abs_diff(want) < 200, "{rows} rows for {want}");
    }
    eprintln!(
        "peak RSS, KiB (vn300 decode, pacmod decode, replay): 1× {:?}, 8× {:?}",
        peaks[0], peaks[1]
    );
    for (short, long) in peaks[0].iter().zip(&peaks[1]) {
        assert!(*long < short + 8 * 1024, "{short} KiB → {long} KiB");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `trolley` run with `args`: (exit code, stderr).
fn trolley_run(args: &[&str]) -> (Option<i32>, String) {
    let out = std::process::Command::new(trolley_tests::workspace_bin("trolley"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A PacMOD 2 log without GLOBAL_RPT (the reports a real cart's log may hold alone): `auto`
/// cannot tell its generation, so a replay of it is an error naming the setting to change (it
/// was a silent replay without the vehicle); with the protocol set — `[pacmod] protocol` or
/// `--protocol` — every report is decoded, and the summary counts the vehicle inputs.
#[test]
fn a_pacmod2_log_without_global_rpt_is_decoded_when_the_protocol_is_set() {
    let dir = scratch("no-global");
    let log = trolley_testdata::read_to_string("pacmod/logs/synthetic_gem_pacmod2_dbc2.0.1.log");
    let without: String = log
        .lines()
        .filter(|l| !l.contains(" 06A#"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert!(
        without.lines().count() > 4_000,
        "the log's other reports are kept"
    );
    let can = dir.join("no_global.log");
    std::fs::write(&can, &without).unwrap();
    let cfg = dir.join("pacmod2.toml");
    std::fs::write(&cfg, "[pacmod]\nprotocol = \"pacmod2\"\n").unwrap();
    let (can, cfg) = (can.to_str().unwrap(), cfg.to_str().unwrap());
    let out = dir.join("poses.csv");
    let out = out.to_str().unwrap();

    let (code, err) = trolley_run(&["replay", "--can", can, "--out", out]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("no vehicle input") && err.contains("[pacmod] protocol"),
        "names the setting: {err}"
    );
    let whole = trolley_testdata::path("pacmod/logs/synthetic_gem_pacmod2_dbc2.0.1.log");
    let (code, err) = trolley_run(&["replay", "--can", whole.to_str().unwrap(), "--out", out]);
    assert_eq!(code, Some(0), "{err}");
    let reference = err.clone();
    assert!(reference.contains("vehicle 600)"), "{reference}");
    for args in [
        vec![
            "replay",
            "--can",
            can,
            "--out",
            out,
            "--protocol",
            "pacmod2",
        ],
        vec!["--config", cfg, "replay", "--can", can, "--out", out],
        vec!["replay", "--can", can, "--out", out, "--dbc", "2.0.1"],
    ] {
        let (code, err) = trolley_run(&args);
        assert_eq!(code, Some(0), "{args:?}: {err}");
        assert!(
            err.contains("vehicle 600)"),
            "{args:?}: every report: {err}"
        );
    }
    let (code, err) = trolley_run(&[
        "replay",
        "--can",
        can,
        "--out",
        out,
        "--protocol",
        "pacmod2",
        "--dbc",
        "12.3",
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--dbc 12.3"), "{err}");
}

/// A VN-300 file that yields nothing is an error naming it, even when the CAN log yields
/// something (it was a replay of the vehicle alone, exit 0, "0 poses"): an empty file, 16 KiB
/// of binary junk before the first line (the file is read as raw bytes, which hold no packet),
/// /dev/null.
#[test]
fn a_vn300_file_that_yields_nothing_is_an_error_whatever_the_can_log_gives() {
    let drive = drive();
    let dir = scratch("empty-vn300");
    let can = dir.join("pacmod.log");
    std::fs::write(&can, join(drive.can[..2_000].iter().map(Vec::as_slice))).unwrap();
    let empty = dir.join("empty.cap");
    std::fs::write(&empty, b"").unwrap();
    let junk = dir.join("junk.cap");
    let mut bytes: Vec<u8> = (0..16 * 1024).map(|k| (k * 131 % 251) as u8).collect();
    bytes.extend(join(drive.vn300[..500].iter().map(Vec::as_slice)));
    std::fs::write(&junk, &bytes).unwrap();
    let out = dir.join("poses.csv");
    for vn300 in [empty.as_path(), junk.as_path(), Path::new("/dev/null")] {
        let (code, err) = trolley_run(&[
            "replay",
            "--vn300",
            vn300.to_str().unwrap(),
            "--can",
            can.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, Some(1), "{}: {err}", vn300.display());
        assert!(
            err.contains(&format!("--vn300 {}", vn300.display()))
                && err.contains("no VN-300 message"),
            "{}: {err}",
            vn300.display()
        );
    }
}
