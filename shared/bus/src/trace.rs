//! Per-sample stage timing for `trolley bench pipeline`'s latency breakdown.
//!
//! With `TROLLEY_STAGE_TRACE=DIR` set, a process keeps one row of CLOCK_MONOTONIC instants (ns)
//! per sample in a ring allocated and touched at start (`TROLLEY_STAGE_TRACE_ROWS` rows, default
//! 65,536; the newest are kept), so the hot path only stores four numbers. The rows are written
//! to `DIR/<name>.csv` when the process ends cleanly; the bench joins the files by sequence
//! number. Without the variable a trace is empty and [`StageTrace::record`] does nothing.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Directory the traces go to; unset = no tracing.
pub const ENV_STAGE_TRACE: &str = "TROLLEY_STAGE_TRACE";
/// Rows kept per trace.
pub const ENV_STAGE_TRACE_ROWS: &str = "TROLLEY_STAGE_TRACE_ROWS";
/// Rows kept when [`ENV_STAGE_TRACE_ROWS`] is unset.
pub const DEFAULT_ROWS: usize = 1 << 16;
/// Most rows a trace may ask for (32 MiB).
const MAX_ROWS: usize = 1 << 20;

/// One row: a sequence number and up to three instants, ns (the meaning is the trace's
/// `columns`).
pub type Row = [u64; 4];

/// A ring of rows, written as CSV on [`StageTrace::finish`].
pub struct StageTrace {
    path: Option<PathBuf>,
    columns: &'static str,
    rows: Vec<Row>,
    next: usize,
    full: bool,
}

impl StageTrace {
    /// A trace named `name` (the file `DIR/<name>.csv`) with a CSV header of four `columns`,
    /// enabled when [`ENV_STAGE_TRACE`] is set.
    pub fn from_env(name: &str, columns: &'static str) -> Self {
        let dir = std::env::var_os(ENV_STAGE_TRACE).filter(|d| !d.is_empty());
        let rows = std::env::var(ENV_STAGE_TRACE_ROWS)
            .ok()
            .and_then(|r| r.parse::<usize>().ok())
            .unwrap_or(DEFAULT_ROWS);
        match dir {
            Some(dir) => Self::to_file(&Path::new(&dir).join(format!("{name}.csv")), columns, rows),
            None => Self::disabled(columns),
        }
    }

    /// A trace that records nothing.
    pub fn disabled(columns: &'static str) -> Self {
        StageTrace {
            path: None,
            columns,
            rows: Vec::new(),
            next: 0,
            full: false,
        }
    }

    /// A trace of `rows` rows (1 … 2²⁰) written to `path`; the memory is touched now.
    pub fn to_file(path: &Path, columns: &'static str, rows: usize) -> Self {
        StageTrace {
            path: Some(path.to_path_buf()),
            columns,
            rows: vec![[u64::MAX; 4]; rows.clamp(1, MAX_ROWS)],
            next: 0,
            full: false,
        }
    }

    /// True when rows are kept.
    pub fn enabled(&self) -> bool {
        self.path.is_some()
    }

    /// CLOCK_MONOTONIC now, ns, when enabled; 0 (no clock read) when not.
    #[inline]
    pub fn now(&self) -> u64 {
        if self.enabled() {
            trolley_msgs::now_monotonic_ns()
        } else {
            0
        }
    }

    /// Keeps one row (overwriting the oldest when the ring is full). No allocation.
    #[inline]
    pub fn record(&mut self, row: Row) {
        if self.rows.is_empty() {
            return;
        }
        self.rows[self.next] = row;
        self.next += 1;
        if self.next == self.rows.len() {
            self.next = 0;
            self.full = true;
        }
    }

    /// The kept rows, oldest first.
    pub fn rows(&self) -> impl Iterator<Item = &Row> {
        let (before, after) = self.rows.split_at(self.next);
        // Once wrapped, the oldest rows are those after `next`; before, the first `next` rows.
        let (first, then) = if self.full {
            (after, before)
        } else {
            (before, &after[..0])
        };
        first.iter().chain(then)
    }

    /// Writes the rows (a header line, then one line per row); nothing when disabled.
    pub fn finish(&self) -> std::io::Result<()> {
        let Some(path) = &self.path else {
            return Ok(());
        };
        let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(w, "{}", self.columns)?;
        for r in self.rows() {
            writeln!(w, "{},{},{},{}", r[0], r[1], r[2], r[3])?;
        }
        w.flush()
    }
}

/// Reads a trace written by [`StageTrace::finish`]: its rows, oldest first.
pub fn read(path: &Path) -> std::io::Result<Vec<Row>> {
    let text = std::fs::read_to_string(path)?;
    let bad = |l: &str| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("{}: bad row {l:?}", path.display()),
        )
    };
    text.lines()
        .skip(1)
        .map(|l| {
            let mut row = [0u64; 4];
            let mut fields = l.split(',');
            for v in &mut row {
                *v = fields
                    .next()
                    .and_then(|f| f.parse().ok())
                    .ok_or_else(|| bad(l))?;
            }
            Ok(row)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_newest_rows_in_order_and_reads_back() {
        let dir = std::env::temp_dir().join(format!("trolley-trace-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.csv");
        let mut t = StageTrace::to_file(&path, "seq,a,b,c", 3);
        t.record([0, 1, 2, 3]);
        t.record([1, 1, 2, 3]);
        assert_eq!(t.rows().map(|r| r[0]).collect::<Vec<_>>(), [0, 1]);
        for k in 2..5 {
            t.record([k, 10, 20, 30]);
        }
        assert_eq!(t.rows().map(|r| r[0]).collect::<Vec<_>>(), [2, 3, 4]);
        t.finish().unwrap();
        let back = read(&path).unwrap();
        assert_eq!(
            back,
            vec![[2, 10, 20, 30], [3, 10, 20, 30], [4, 10, 20, 30]]
        );
        assert!(
            std::fs::read_to_string(&path)
                .unwrap()
                .starts_with("seq,a,b,c\n")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_disabled_trace_records_and_writes_nothing() {
        let mut t = StageTrace::disabled("seq,a,b,c");
        t.record([1, 2, 3, 4]);
        assert!(!t.enabled());
        assert_eq!(t.rows().count(), 0);
        t.finish().unwrap();
    }
}
