//! Captures → estimator inputs, the way `trolley replay`, `trolley calibrate`, the bench and the
//! tests read a drive: the same framer, conversion and PacMOD core as the live drivers, as
//! streams with bounded memory.
//!
//! Capture timestamps (CLOCK_REALTIME µs of the recording host) serve as both host times of the
//! inputs; a raw binary VN-300 file has none, and its packets are timed by the sensor's own
//! TimeStartup. A bad line is skipped and counted (its reason kept); a stamp far outside its
//! stream's own — alone, in a burst the stream comes back from, or from before the recording
//! host's clock was set — is refused and counted ([`TimeGuard`]); CAN stamps going backwards
//! are kept and counted.

use crate::pacmod::{Core, Received};
use crate::vn300::{HostTime, convert};
use std::collections::VecDeque;
use std::io::{BufRead, Read};
use trolley_capture::serial::{self, Format};
use trolley_capture::{Fault, LineError, Skipped, candump};
use trolley_msgs::Input;
use trolley_pacmod_proto::vehicle::VehicleConfig;
use trolley_vn300_proto::{Frame, Framer, FramerStats, Packet};

/// The PacMOD core's burst gap for captures, µs (the live driver's default).
pub const CAPTURE_BURST_GAP_US: i64 = 5_000;

/// Two stamps farther apart than this disagree, µs: a stamp is an outlier when it disagrees
/// with two neighbours that agree with each other.
pub const OUTLIER_US: i64 = 10_000_000;

/// The longest run of stamps far off that is refused as a burst of faults, items: after it, a
/// stream that has not come back has stepped (a clock step, a gap) and is followed.
pub const BURST_MAX: usize = 4096;

/// Refuses time stamps far outside their stream's own — a stamp of 0, hours ahead, or the
/// integer limit amid a drive, and a burst of them (two lines an hour ahead, a second of CAN
/// frames a day late) — while a real gap or a clock step (after which the stamps agree again)
/// passes. An item is refused when it is farther than [`OUTLIER_US`] from each of its
/// neighbours (the last two accepted before it, the next two) while two of them agree; or when
/// it is far from the last accepted stamp and, within the next [`BURST_MAX`] items, the stream
/// comes back to agree with that stamp (everything far in between was a burst of faults).
/// On a host's clock, stamps before [`CLOCK_SET_US`] while later ones are after it were made
/// before the clock was set (a host booted without NTP): refused too.
/// Decides each item once it has seen the two after it — and, for one far from the stream or
/// from before the clock was set, once the stream came back or [`BURST_MAX`] items passed.
#[derive(Debug)]
pub struct TimeGuard<T> {
    pending: VecDeque<(i64, T)>,
    /// The last two accepted stamps (newest first).
    last: [Option<i64>; 2],
    /// Stamps on a host's clock (not a sensor's time since its start).
    host_clock: bool,
    /// Items refused.
    pub refused: u64,
}

/// A host clock reads at least this once it is set: 2000-01-01, µs since the Unix epoch.
pub const CLOCK_SET_US: i64 = 946_684_800_000_000;

/// An item as the guard decided it: accepted (`Ok`) or refused (`Err`), with its stamp, µs.
pub type Decided<T> = Result<(i64, T), (i64, T)>;

/// A capture line (its number and content) waiting for the guard.
type Numbered<T> = (usize, T);

impl<T> Default for TimeGuard<T> {
    /// A guard of stamps on a host's clock.
    fn default() -> Self {
        TimeGuard {
            pending: VecDeque::new(),
            last: [None; 2],
            host_clock: true,
            refused: 0,
        }
    }
}

/// Two stamps that disagree.
fn far(a: i64, b: i64) -> bool {
    a.abs_diff(b) > OUTLIER_US as u64
}

impl<T> TimeGuard<T> {
    /// A guard of a sensor's time since its start (a raw VN-300 file): small stamps are
    /// normal there.
    pub fn sensor_time() -> Self {
        TimeGuard {
            host_clock: false,
            ..TimeGuard::default()
        }
    }

    /// Takes an item stamped `t_us`; returns the items decided by it (accepted: `Ok`, refused:
    /// `Err`), in order.
    pub fn push(&mut self, t_us: i64, item: T) -> impl Iterator<Item = Decided<T>> {
        self.pending.push_back((t_us, item));
        let mut out = Vec::new();
        while self.ready() {
            out.push(self.decide_front());
        }
        out.into_iter()
    }

    /// The end of the stream: decides what is left.
    pub fn finish(&mut self) -> impl Iterator<Item = Decided<T>> {
        let mut out = Vec::new();
        while !self.pending.is_empty() {
            out.push(self.decide_front());
        }
        out.into_iter()
    }

    /// Whether the front item can be decided: two items after it, and for one far from the
    /// stream, its return or [`BURST_MAX`] items.
    fn ready(&self) -> bool {
        let Some(&(t, _)) = self.pending.front() else {
            return false;
        };
        let waited = self.pending.len() > BURST_MAX;
        if self.before_clock_set(t) {
            return waited || self.clock_set_later();
        }
        self.pending.len() >= 3
            && match self.last[0] {
                Some(l) if far(t, l) => waited || self.returns_to(l).is_some(),
                _ => true,
            }
    }

    /// A stamp from before a host's clock was set.
    fn before_clock_set(&self, t: i64) -> bool {
        self.host_clock && t < CLOCK_SET_US
    }

    /// A pending stamp after the front's on a set clock.
    fn clock_set_later(&self) -> bool {
        self.pending
            .iter()
            .skip(1)
            .take(BURST_MAX)
            .any(|p| p.0 >= CLOCK_SET_US)
    }

    /// The first pending item after the front that agrees with `stamp`.
    fn returns_to(&self, stamp: i64) -> Option<usize> {
        self.pending
            .iter()
            .skip(1)
            .take(BURST_MAX)
            .position(|p| !far(p.0, stamp))
    }

    fn decide_front(&mut self) -> Decided<T> {
        let t = self.pending[0].0;
        let witnesses: Vec<i64> = self
            .last
            .into_iter()
            .flatten()
            .chain(self.pending.iter().skip(1).take(2).map(|p| p.0))
            .collect();
        // Far from every neighbour, while two of them agree with each other.
        let agreeing = witnesses
            .iter()
            .enumerate()
            .any(|(i, &a)| witnesses[i + 1..].iter().any(|&b| !far(a, b)));
        let isolated = agreeing && witnesses.iter().all(|&w| far(t, w));
        // Far from the stream, which comes back: a burst.
        let burst = self.last[0].is_some_and(|l| far(t, l) && self.returns_to(l).is_some());
        let unset = self.before_clock_set(t) && self.clock_set_later();
        let item = self.pending.pop_front().expect("an item to decide");
        if isolated || burst || unset {
            self.refused += 1;
            Err(item)
        } else {
            self.last = [Some(t), self.last[0]];
            Ok(item)
        }
    }
}

/// What reading one capture found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CaptureStats {
    /// Lines that could not be used, by fault (time outliers included).
    pub skipped: Skipped,
    /// Records (capture lines, CAN frames) read.
    pub records: u64,
    /// Inputs produced.
    pub inputs: u64,
    /// Stamps earlier than the one before (kept: the order of replay is by time).
    pub backwards: u64,
    /// Raw binary VN-300 packets refused for their time stamp (no line to count them on).
    pub packets_refused: u64,
    /// First and last accepted stamp, µs (host time of captures, sensor time of raw files).
    pub span_us: Option<(i64, i64)>,
}

impl CaptureStats {
    fn stamp(&mut self, t: i64) {
        self.span_us = Some(match self.span_us {
            None => (t, t),
            Some((a, b)) => (a.min(t), b.max(t)),
        });
    }
}

/// Why a stamp of `t_us` was refused (seconds, as captures write them).
fn outlier_reason(t_us: i64) -> String {
    format!(
        "stamp ({}.{:06}) far from its neighbours'",
        t_us.div_euclid(1_000_000),
        t_us.rem_euclid(1_000_000)
    )
}

/// The inputs of a VN-300 serial capture or raw binary file, in stream order.
pub struct Vn300Inputs<R> {
    reader: serial::Reader<R>,
    framer: Framer,
    guard: TimeGuard<Numbered<serial::Chunk>>,
    raw_guard: TimeGuard<Packet>,
    out: VecDeque<Input>,
    last_t: Option<i64>,
    done: bool,
    strict_error: Option<LineError>,
    strict: bool,
    /// What was read.
    pub stats: CaptureStats,
}

impl<R: Read> Vn300Inputs<std::io::BufReader<std::io::Chain<std::io::Cursor<Vec<u8>>, R>>> {
    /// Reads `inner` in `format` (`Auto`: detected from its head). With `strict`, the stream
    /// ends at the first bad line ([`Vn300Inputs::strict_error`]).
    pub fn open(inner: R, format: Format, strict: bool) -> std::io::Result<Self> {
        Ok(Vn300Inputs::new(
            serial::Reader::open(inner, format)?,
            strict,
        ))
    }
}

impl<R: BufRead> Vn300Inputs<R> {
    /// The inputs of `reader`'s chunks.
    pub fn new(reader: serial::Reader<R>, strict: bool) -> Self {
        Vn300Inputs {
            reader,
            framer: Framer::new(),
            guard: TimeGuard::default(),
            raw_guard: TimeGuard::sensor_time(),
            out: VecDeque::new(),
            last_t: None,
            done: false,
            strict_error: None,
            strict,
            stats: CaptureStats::default(),
        }
    }

    /// The format read.
    pub fn format(&self) -> Format {
        self.reader.format
    }

    /// The framer's counters.
    pub fn framer_stats(&self) -> FramerStats {
        self.framer.stats()
    }

    /// The bad line that ended a strict read.
    pub fn strict_error(&self) -> Option<&LineError> {
        self.strict_error.as_ref()
    }

    /// A read error that ended the stream early.
    pub fn take_io_error(&mut self) -> Option<std::io::Error> {
        self.reader.take_io_error()
    }

    fn feed(&mut self, t: Option<i64>, bytes: &[u8]) {
        let Self {
            framer,
            raw_guard,
            out,
            stats,
            ..
        } = self;
        let mut emit =
            |t: Option<i64>, f: Frame<'_>, out: &mut VecDeque<Input>, stats: &mut CaptureStats| {
                let Some(Ok(p)) = f.packet().map(|v| v.decode()) else {
                    return;
                };
                match t {
                    Some(us) => {
                        push_packet(&p, crate::ns_from_us(us), out, stats);
                    }
                    None => {
                        let sensor = sensor_time(&p) as i64;
                        for decided in raw_guard.push(sensor, p) {
                            raw_decided(decided, out, stats);
                        }
                    }
                }
            };
        framer.push(bytes, |f| emit(t, f, out, stats));
    }

    fn finish(&mut self) {
        let last = self.last_t;
        let Self {
            framer,
            raw_guard,
            out,
            stats,
            ..
        } = self;
        let mut flushed = Vec::new();
        framer.flush(|f| {
            if let Some(Ok(p)) = f.packet().map(|v| v.decode()) {
                flushed.push(p);
            }
        });
        for p in flushed {
            match last {
                Some(us) => push_packet(&p, crate::ns_from_us(us), out, stats),
                None => {
                    let sensor = sensor_time(&p) as i64;
                    for decided in raw_guard.push(sensor, p) {
                        raw_decided(decided, out, stats);
                    }
                }
            }
        }
        for decided in raw_guard.finish() {
            raw_decided(decided, out, stats);
        }
    }

    fn accept_chunk(&mut self, t_us: i64, chunk: serial::Chunk) {
        if self.last_t.is_some_and(|l| t_us < l) {
            self.stats.backwards += 1;
        }
        self.last_t = Some(t_us);
        self.stats.stamp(t_us);
        self.feed(Some(t_us), &chunk.bytes);
    }
}

/// A raw file's packet, decided by the time guard on its sensor time (ns).
fn raw_decided(decided: Decided<Packet>, out: &mut VecDeque<Input>, stats: &mut CaptureStats) {
    match decided {
        Ok((ns, p)) => {
            stats.stamp(ns / 1000);
            push_packet(&p, ns as u64, out, stats);
        }
        Err(_) => stats.packets_refused += 1,
    }
}

/// The sensor's TimeStartup of a packet, ns (0 when it has none).
fn sensor_time(p: &Packet) -> u64 {
    p.common
        .as_ref()
        .and_then(|c| c.time_startup)
        .or(p.time.as_ref().and_then(|t| t.time_startup))
        .unwrap_or(0)
}

fn push_packet(p: &Packet, ns: u64, out: &mut VecDeque<Input>, stats: &mut CaptureStats) {
    let c = convert(
        p,
        HostTime {
            mono_ns: ns,
            real_ns: ns,
        },
    );
    let before = out.len();
    out.extend(c.imu.map(Input::Imu));
    out.extend(c.ins.map(Input::Ins));
    out.extend(c.gnss.into_iter().flatten().map(Input::Gnss));
    stats.inputs += (out.len() - before) as u64;
}

impl<R: BufRead> Iterator for Vn300Inputs<R> {
    type Item = Input;

    fn next(&mut self) -> Option<Input> {
        loop {
            if let Some(i) = self.out.pop_front() {
                return Some(i);
            }
            if self.done {
                return None;
            }
            match self.reader.next() {
                Some(Ok((line, chunk))) => {
                    self.stats.records += 1;
                    match chunk.t {
                        None => self.feed(None, &chunk.bytes),
                        Some(t) => {
                            let decided: Vec<_> = self.guard.push(t.0, (line, chunk)).collect();
                            self.take_decided(decided);
                        }
                    }
                }
                Some(Err(e)) => {
                    if self.strict && e.fault != Fault::Truncated {
                        self.strict_error = Some(e);
                        self.end();
                    }
                }
                None => {
                    let decided: Vec<_> = self.guard.finish().collect();
                    self.take_decided(decided);
                    self.finish();
                    self.end();
                }
            }
        }
    }
}

impl<R: BufRead> Vn300Inputs<R> {
    /// Ends the stream (at its end, or at a bad line with `strict`): the reader's skipped lines
    /// join the stats, once.
    fn end(&mut self) {
        if !self.done {
            self.stats.skipped.merge(&self.reader.skipped);
            self.done = true;
        }
    }

    fn take_decided(&mut self, decided: Vec<Decided<Numbered<serial::Chunk>>>) {
        for d in decided {
            match d {
                Ok((t, (_, chunk))) => self.accept_chunk(t, chunk),
                Err((t, (line, _))) => {
                    let e = LineError {
                        line,
                        fault: Fault::TimeOutlier,
                        reason: outlier_reason(t),
                    };
                    self.stats.skipped.note(e.clone());
                    if self.strict {
                        self.strict_error = Some(e);
                        self.end();
                    }
                }
            }
        }
    }
}

/// The vehicle states of a `candump -L` log, decoded with `vehicle`'s steering map and wheel
/// geometry through the PacMOD driver core; each stamped (host and sensor time) with its burst's
/// log time.
pub struct CanInputs<R> {
    reader: candump::Reader<R>,
    core: Core,
    guard: TimeGuard<Numbered<candump::Record>>,
    states: Vec<trolley_msgs::VehicleState>,
    out: VecDeque<Input>,
    last_t: Option<i64>,
    done: bool,
    strict: bool,
    strict_error: Option<LineError>,
    /// What was read.
    pub stats: CaptureStats,
}

impl<R: BufRead> CanInputs<R> {
    /// The inputs of the log `inner`, decoded with `vehicle.profile` or, without one, the
    /// profile detected from the frames (with `strict`, the stream ends at the first bad line).
    pub fn new(inner: R, vehicle: VehicleConfig, strict: bool) -> Self {
        CanInputs {
            reader: candump::Reader::new(inner),
            core: Core::new(vehicle.profile, vehicle, CAPTURE_BURST_GAP_US),
            guard: TimeGuard::default(),
            states: Vec::new(),
            out: VecDeque::new(),
            last_t: None,
            done: false,
            strict,
            strict_error: None,
            stats: CaptureStats::default(),
        }
    }

    /// The PacMOD core (its counters and the detected profile).
    pub fn core(&self) -> &Core {
        &self.core
    }

    /// The bad line that ended a strict read.
    pub fn strict_error(&self) -> Option<&LineError> {
        self.strict_error.as_ref()
    }

    /// A read error that ended the stream early.
    pub fn take_io_error(&mut self) -> Option<std::io::Error> {
        self.reader.take_io_error()
    }

    /// Ends the stream (see [`Vn300Inputs`]'s): the reader's skipped lines join the stats,
    /// once.
    fn end(&mut self) {
        if !self.done {
            self.stats.skipped.merge(&self.reader.skipped);
            self.done = true;
        }
    }

    fn take_decided(&mut self, decided: Vec<Decided<Numbered<candump::Record>>>) {
        for d in decided {
            match d {
                Ok((t, (_, r))) => {
                    if self.last_t.is_some_and(|l| t < l) {
                        self.stats.backwards += 1;
                    }
                    self.last_t = Some(t);
                    self.stats.stamp(t);
                    self.core.on_frame(
                        Received {
                            t_us: t,
                            mono_ns: 0,
                            frame: r.frame,
                        },
                        &mut self.states,
                    );
                }
                Err((t, (line, _))) => {
                    let e = LineError {
                        line,
                        fault: Fault::TimeOutlier,
                        reason: outlier_reason(t),
                    };
                    self.stats.skipped.note(e.clone());
                    if self.strict {
                        self.strict_error = Some(e);
                        self.end();
                    }
                }
            }
        }
        for mut s in self.states.drain(..) {
            s.header.host_mono_ns = s.header.sensor_time_ns;
            self.out.push_back(Input::Vehicle(s));
            self.stats.inputs += 1;
        }
    }
}

impl<R: BufRead> Iterator for CanInputs<R> {
    type Item = Input;

    fn next(&mut self) -> Option<Input> {
        loop {
            if let Some(i) = self.out.pop_front() {
                return Some(i);
            }
            if self.done {
                return None;
            }
            match self.reader.next() {
                Some(Ok((line, r))) => {
                    self.stats.records += 1;
                    let decided: Vec<_> = self.guard.push(r.t.0, (line, r)).collect();
                    self.take_decided(decided);
                }
                Some(Err(e)) => {
                    if self.strict && e.fault != Fault::Truncated {
                        self.strict_error = Some(e);
                        self.end();
                    }
                }
                None => {
                    let decided: Vec<_> = self.guard.finish().collect();
                    self.take_decided(decided);
                    self.core.flush(&mut self.states);
                    self.take_decided(Vec::new());
                    self.end();
                }
            }
        }
    }
}

/// The inputs of a VN-300 capture or raw binary file held in memory, in stream order
/// (convenience for tests and tools; the commands stream).
pub fn vn300_inputs(data: &[u8]) -> Vec<Input> {
    Vn300Inputs::open(data, Format::Auto, false)
        .map(|s| s.collect())
        .unwrap_or_default()
}

/// The vehicle states of a `candump -L` log held in memory (convenience, as [`vn300_inputs`]).
pub fn can_inputs(text: &str, vehicle: VehicleConfig) -> Vec<Input> {
    CanInputs::new(text.as_bytes(), vehicle, false).collect()
}

/// Orders inputs by (host time, source priority); equal keys keep their capture order.
pub fn order_by_time(inputs: &mut [Input]) {
    inputs.sort_by_key(|i| (i.header().host_mono_ns, i.priority()));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn guard(stamps: &[i64]) -> (Vec<usize>, u64) {
        let mut g = TimeGuard::default();
        let mut kept = Vec::new();
        for (i, &t) in stamps.iter().enumerate() {
            kept.extend(g.push(t, i).filter_map(Result::ok).map(|(_, i)| i));
        }
        kept.extend(g.finish().filter_map(Result::ok).map(|(_, i)| i));
        (kept, g.refused)
    }

    #[test]
    fn isolated_stamps_far_off_are_refused_gaps_and_steps_are_not() {
        let s = 1_000_000i64;
        let base = 1_700_000_000 * s;
        let drive: Vec<i64> = (0..10).map(|k| base + k * 10_000).collect();
        // 0, an hour ahead, the integer limit: refused, wherever they are.
        for (at, bad) in [(0, 0), (4, base + 3_600 * s), (9, i64::MAX), (5, 0)] {
            let mut st = drive.clone();
            st[at] = bad;
            let (kept, refused) = guard(&st);
            assert_eq!(refused, 1, "{at} {bad}");
            assert!(!kept.contains(&at));
            assert_eq!(kept.len(), 9);
        }
        // A real gap (the recorder paused 60 s) and a step back: every stamp kept.
        let mut gap = drive.clone();
        for t in gap.iter_mut().skip(5) {
            *t += 60 * s;
        }
        assert_eq!(guard(&gap), ((0..10).collect(), 0));
        // Too little evidence to call either wrong: two lines, an hour apart.
        assert_eq!(guard(&[base, base + 3_600 * s]).1, 0);
    }

    #[test]
    fn a_burst_of_far_stamps_is_refused_and_the_rest_of_the_drive_kept() {
        let s = 1_000_000i64;
        let base = 1_700_000_000 * s;
        let drive: Vec<i64> = (0..2000).map(|k| base + k * 10_000).collect();
        // Two lines an hour ahead; a second of lines a day late; 1970 amid the drive.
        for (from, n, off) in [
            (500, 2, 3_600 * s),
            (700, 100, 86_400 * s),
            (1000, 50, -base),
        ] {
            let mut st = drive.clone();
            for t in &mut st[from..from + n] {
                *t += off;
            }
            let (kept, refused) = guard(&st);
            assert_eq!(refused, n as u64, "{from} {n}");
            assert_eq!(kept.len(), 2000 - n);
            assert!(kept.iter().all(|k| !(from..from + n).contains(k)));
        }
        // A stream that steps and stays (a clock step): followed, every stamp kept.
        let mut step = drive.clone();
        for t in step.iter_mut().skip(1000) {
            *t += 3_600 * s;
        }
        assert_eq!(guard(&step).1, 0);
        // A step longer than a burst can be: followed too, even if the old time comes back.
        let mut long: Vec<i64> = drive.clone();
        long.extend((0..BURST_MAX as i64 + 10).map(|k| base + 3_600 * s + k * 10_000));
        long.push(base + 20 * s);
        assert_eq!(guard(&long).1, 1, "only the stray stamp at the end");
        // A host booted without NTP: its first 300 lines stamped 1970, then set.
        let mut boot = drive.clone();
        for (k, t) in boot.iter_mut().take(300).enumerate() {
            *t = 5 * s + k as i64 * 10_000;
        }
        let (kept, refused) = guard(&boot);
        assert_eq!((refused, kept.first()), (300, Some(&300)));
        // A host whose clock was never set: all of it kept.
        let never: Vec<i64> = (0..2000).map(|k| 5 * s + k * 10_000).collect();
        assert_eq!(guard(&never).1, 0);
    }

    #[test]
    fn a_bad_line_costs_that_line_only() {
        let log = "(1700000000.000000) can0 06E#00C8000000C80000\n(1700000000.010000) can0 zz\n(1700000000.020000) can0 06E#00C8000000C80000\n";
        let mut c = CanInputs::new(log.as_bytes(), VehicleConfig::default(), false);
        let _: Vec<Input> = c.by_ref().collect();
        assert_eq!(c.stats.records, 2);
        assert_eq!(c.stats.skipped.count(Fault::Malformed), 1);
        let mut strict = CanInputs::new(log.as_bytes(), VehicleConfig::default(), true);
        let _: Vec<Input> = strict.by_ref().collect();
        assert_eq!(strict.strict_error().map(|e| e.line), Some(2));
        // The stats say why it stopped, as without --strict.
        assert_eq!(strict.stats.skipped.first.first().map(|e| e.line), Some(2));
    }
}
