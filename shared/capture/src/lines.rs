//! Lines of a capture or record file, read as a stream with bounded memory: any line end (`\n`,
//! `\r\n`, a bare `\r`), any bytes (a line that is not UTF-8 or holds a NUL is a fault, not an
//! error of the file), lines longer than [`MAX_LINE`] cut off and refused, the last line without
//! its newline marked (a killed recorder leaves one).
//!
//! Readers count what they skip in [`Skipped`]: per [`Fault`], and the first few with their line
//! numbers for the user.

use std::fmt;
use std::io::BufRead;

/// Longest line kept, bytes (a serial capture line of a 4 KiB chunk is ≈ 8.2 KB).
pub const MAX_LINE: usize = 1 << 20;

/// Why a line was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Fault {
    /// Not text: invalid UTF-8 or a NUL byte.
    NotText,
    /// Longer than [`MAX_LINE`].
    TooLong,
    /// Not of the line shape (timestamp, interface, payload) or a bad field.
    Malformed,
    /// A CAN FD frame (`##`): not classic CAN.
    CanFd,
    /// The last line of the file, cut short.
    Truncated,
    /// A time stamp far outside its neighbours' (0, hours ahead, the integer limit).
    TimeOutlier,
}

impl Fault {
    /// Every fault, in the order summaries list them.
    pub const ALL: [Fault; 6] = [
        Fault::Malformed,
        Fault::NotText,
        Fault::TooLong,
        Fault::CanFd,
        Fault::TimeOutlier,
        Fault::Truncated,
    ];

    /// A short name (`malformed`, `not text`, …).
    pub fn name(self) -> &'static str {
        match self {
            Fault::NotText => "not text",
            Fault::TooLong => "too long",
            Fault::Malformed => "malformed",
            Fault::CanFd => "CAN FD",
            Fault::Truncated => "truncated last line",
            Fault::TimeOutlier => "time outlier",
        }
    }

    fn index(self) -> usize {
        Fault::ALL.iter().position(|f| *f == self).unwrap_or(0)
    }
}

/// What is wrong with one line of a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LineError {
    /// 1-based line number (0 when parsing a single line).
    pub line: usize,
    /// The kind of fault.
    pub fault: Fault,
    /// What is wrong, for the user.
    pub reason: String,
}

impl fmt::Display for LineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}: {}", self.line, self.reason)
    }
}

impl std::error::Error for LineError {}

/// The lines a reader skipped: how many of each fault, and the first [`Skipped::KEEP`] of them.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Skipped {
    counts: [u64; 6],
    /// The first few skipped lines (by line number), with their numbers and reasons.
    pub first: Vec<LineError>,
}

impl Skipped {
    /// How many skipped lines are kept with their reasons.
    pub const KEEP: usize = 5;

    /// Counts one skipped line.
    pub fn note(&mut self, e: LineError) {
        self.counts[e.fault.index()] += 1;
        self.keep(e);
    }

    /// Keeps `e` among the first lines if it is one of the [`Skipped::KEEP`] earliest.
    fn keep(&mut self, e: LineError) {
        let at = self.first.partition_point(|f| f.line <= e.line);
        if at < Self::KEEP {
            self.first.insert(at, e);
            self.first.truncate(Self::KEEP);
        }
    }

    /// Lines skipped for `fault`.
    pub fn count(&self, fault: Fault) -> u64 {
        self.counts[fault.index()]
    }

    /// Lines skipped in all.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// Lines skipped for a fault that `--strict` refuses (everything but a truncated last line,
    /// which a killed recorder always leaves).
    pub fn strict_faults(&self) -> u64 {
        self.total() - self.count(Fault::Truncated)
    }

    /// Adds `other`'s counts (and first lines while there is room).
    pub fn merge(&mut self, other: &Skipped) {
        for (a, b) in self.counts.iter_mut().zip(other.counts) {
            *a += b;
        }
        for e in &other.first {
            self.keep(e.clone());
        }
    }

    /// `3 malformed, 1 CAN FD` (or `none`).
    pub fn summary(&self) -> String {
        let parts: Vec<String> = Fault::ALL
            .iter()
            .filter(|f| self.count(**f) > 0)
            .map(|f| format!("{} {}", self.count(*f), f.name()))
            .collect();
        if parts.is_empty() {
            "none".into()
        } else {
            parts.join(", ")
        }
    }
}

/// One line as read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Line<'a> {
    /// 1-based line number.
    pub number: usize,
    /// The text without its line end; `Err` when the line is not text or too long.
    pub text: Result<&'a str, Fault>,
    /// False for a last line that ended without a line end.
    pub terminated: bool,
}

/// A stream of lines.
#[derive(Debug)]
pub struct LineReader<R> {
    inner: R,
    buf: Vec<u8>,
    number: usize,
    /// Bytes read so far (for progress and error messages).
    bytes: u64,
    io_error: Option<std::io::Error>,
}

impl<R: BufRead> LineReader<R> {
    /// Lines of `inner`.
    pub fn new(inner: R) -> Self {
        LineReader {
            inner,
            buf: Vec::new(),
            number: 0,
            bytes: 0,
            io_error: None,
        }
    }

    /// Bytes consumed so far.
    pub fn bytes_read(&self) -> u64 {
        self.bytes
    }

    /// The read error that ended the stream early, if one did.
    pub fn take_io_error(&mut self) -> Option<std::io::Error> {
        self.io_error.take()
    }

    /// The next line, or `None` at the end (or after a read error, see
    /// [`LineReader::take_io_error`]).
    pub fn next_line(&mut self) -> Option<Line<'_>> {
        self.buf.clear();
        let mut too_long = false;
        let mut terminated = false;
        let mut any = false;
        loop {
            let chunk = match self.inner.fill_buf() {
                Ok(c) => c,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    self.io_error = Some(e);
                    break;
                }
            };
            if chunk.is_empty() {
                break;
            }
            any = true;
            match chunk.iter().position(|&b| b == b'\n' || b == b'\r') {
                Some(i) => {
                    let end = chunk[i];
                    take(&mut self.buf, &chunk[..i], &mut too_long);
                    self.inner.consume(i + 1);
                    self.bytes += i as u64 + 1;
                    if end == b'\r' {
                        // `\r\n` is one line end.
                        if let Ok(next) = self.inner.fill_buf()
                            && next.first() == Some(&b'\n')
                        {
                            self.inner.consume(1);
                            self.bytes += 1;
                        }
                    }
                    terminated = true;
                    break;
                }
                None => {
                    let n = chunk.len();
                    take(&mut self.buf, chunk, &mut too_long);
                    self.inner.consume(n);
                    self.bytes += n as u64;
                }
            }
        }
        if !any {
            return None;
        }
        self.number += 1;
        let text = if too_long {
            Err(Fault::TooLong)
        } else if self.buf.contains(&0) {
            Err(Fault::NotText)
        } else {
            std::str::from_utf8(&self.buf).map_err(|_| Fault::NotText)
        };
        Some(Line {
            number: self.number,
            text,
            terminated,
        })
    }
}

/// Whether a last line without its line end may still be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CutLastLine {
    /// Used when it parses (a serial capture's bytes are genuine, however few).
    Parse,
    /// Always skipped as [`Fault::Truncated`]: the format ends every line, and what is left
    /// may parse to a different value (a CAN frame that lost data bytes).
    Skip,
}

impl<R: BufRead> LineReader<R> {
    /// The next line that is neither blank nor a `#` comment, parsed by `parse`, with its
    /// number; a bad line comes back as its error (numbered) and is counted in `skipped`, a
    /// last line cut short as [`Fault::Truncated`].
    pub fn next_parsed<T>(
        &mut self,
        cut: CutLastLine,
        skipped: &mut Skipped,
        mut parse: impl FnMut(&str) -> Result<T, LineError>,
    ) -> Option<Result<(usize, T), LineError>> {
        loop {
            let line = self.next_line()?;
            let result = match line.text {
                Ok(t) if crate::is_ignored(t) => continue,
                Ok(_) if !line.terminated && cut == CutLastLine::Skip => Err(LineError {
                    line: 0,
                    fault: Fault::Truncated,
                    reason: "cut before its line end".into(),
                }),
                Ok(t) => parse(t),
                Err(fault) => Err(LineError {
                    line: 0,
                    fault,
                    reason: fault.name().into(),
                }),
            };
            return Some(match result {
                Ok(v) => Ok((line.number, v)),
                Err(e) => {
                    let fault = if line.terminated {
                        e.fault
                    } else {
                        Fault::Truncated
                    };
                    let e = LineError {
                        line: line.number,
                        fault,
                        ..e
                    };
                    skipped.note(e.clone());
                    Err(e)
                }
            });
        }
    }
}

/// Appends `bytes` to `buf` up to [`MAX_LINE`]; beyond it only marks the line as too long.
fn take(buf: &mut Vec<u8>, bytes: &[u8], too_long: &mut bool) {
    let room = MAX_LINE.saturating_sub(buf.len());
    if bytes.len() > room {
        *too_long = true;
        buf.extend_from_slice(&bytes[..room]);
    } else {
        buf.extend_from_slice(bytes);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines(data: &[u8]) -> Vec<(usize, Result<String, Fault>, bool)> {
        let mut r = LineReader::new(std::io::BufReader::with_capacity(3, data));
        let mut out = Vec::new();
        while let Some(l) = r.next_line() {
            out.push((l.number, l.text.map(str::to_string), l.terminated));
        }
        out
    }

    #[test]
    fn every_line_end_and_a_last_line_without_one() {
        let got = lines(b"a\nbb\r\ncc\rd");
        assert_eq!(
            got,
            vec![
                (1, Ok("a".into()), true),
                (2, Ok("bb".into()), true),
                (3, Ok("cc".into()), true),
                (4, Ok("d".into()), false),
            ]
        );
        assert_eq!(lines(b""), vec![]);
        assert_eq!(lines(b"\n"), vec![(1, Ok(String::new()), true)]);
    }

    #[test]
    fn binary_and_overlong_lines_are_faults_not_errors() {
        let got = lines(b"ok\n\xff\xfe\nnul\0here\nend\n");
        assert_eq!(got[1].1, Err(Fault::NotText));
        assert_eq!(got[2].1, Err(Fault::NotText));
        assert_eq!(got[3].1, Ok("end".into()));
        let mut long = vec![b'x'; MAX_LINE + 10];
        long.extend_from_slice(b"\nnext\n");
        let got = lines(&long);
        assert_eq!(got[0].1, Err(Fault::TooLong));
        assert_eq!(got[1].1, Ok("next".into()));
    }

    #[test]
    fn skipped_lines_are_counted_by_fault_and_the_first_kept() {
        let mut s = Skipped::default();
        for n in 1..=8 {
            s.note(LineError {
                line: n,
                fault: if n == 8 {
                    Fault::CanFd
                } else {
                    Fault::Malformed
                },
                reason: "x".into(),
            });
        }
        assert_eq!(s.total(), 8);
        assert_eq!(s.first.len(), Skipped::KEEP);
        assert_eq!(s.summary(), "7 malformed, 1 CAN FD");
        assert_eq!(Skipped::default().summary(), "none");
    }

    #[test]
    fn the_first_lines_kept_are_the_earliest_whatever_the_order_they_were_found_in() {
        let at = |lines: &[usize]| {
            let mut s = Skipped::default();
            for &line in lines {
                s.note(LineError {
                    line,
                    fault: Fault::Malformed,
                    reason: String::new(),
                });
            }
            s
        };
        let mut s = at(&[90, 3, 50, 7, 60, 1]);
        assert_eq!(
            s.first.iter().map(|e| e.line).collect::<Vec<_>>(),
            [1, 3, 7, 50, 60]
        );
        // A time outlier found late (its guard decides after the lines around it) merges in.
        s.merge(&at(&[2, 95]));
        assert_eq!(
            s.first.iter().map(|e| e.line).collect::<Vec<_>>(),
            [1, 2, 3, 7, 50]
        );
        assert_eq!(s.total(), 8);
    }
}
