//! A diagnostic file a service writes beside its real work — the VN-300's `--capture`, the
//! estimator's `--record` — one line at a time. It must never cost the live pipeline: when a
//! write fails (a full disk, an I/O error) the file stops — logged once, counted, its state in
//! the health — and the service goes on.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// A diagnostic file: writing, stopped after a failure, or none asked for.
#[derive(Debug, Default)]
pub struct DiagnosticFile {
    w: Option<BufWriter<File>>,
    /// The flag that asked for it and the path.
    what: Option<(&'static str, PathBuf)>,
    /// The health metric of the lines lost.
    lost_metric: &'static str,
    /// The failure has been handed to the health.
    told: bool,
    /// Lines written.
    pub lines: u64,
    /// Lines offered after the file stopped (not in it).
    pub lost: u64,
    /// The failure that stopped it.
    pub failed: Option<String>,
}

impl DiagnosticFile {
    /// Creates the file of `flag` at `path`; `lost_metric` names the health metric of the
    /// lines it loses (0 while it writes).
    pub fn create(
        flag: &'static str,
        path: &Path,
        lost_metric: &'static str,
    ) -> std::io::Result<Self> {
        Ok(DiagnosticFile {
            w: Some(BufWriter::new(File::create(path)?)),
            what: Some((flag, path.to_path_buf())),
            lost_metric,
            ..DiagnosticFile::default()
        })
    }

    /// Writes the line `text` makes (called only while the file is writing); a failure stops
    /// the file, never the caller.
    pub fn line(&mut self, text: impl FnOnce() -> String) {
        let Some(w) = self.w.as_mut() else {
            if self.what.is_some() {
                self.lost += 1;
            }
            return;
        };
        match writeln!(w, "{}", text()) {
            Ok(()) => self.lines += 1,
            Err(e) => self.fail(e),
        }
    }

    /// Writes out what is buffered (every health period and at exit).
    pub fn flush(&mut self) {
        if let Some(w) = self.w.as_mut()
            && let Err(e) = w.flush()
        {
            self.fail(e);
        }
    }

    /// Flushes at the end of the service; a file that stopped is reported again, with what
    /// it lost.
    pub fn finish(&mut self) {
        self.flush();
        if let Some(f) = &self.failed {
            tracing::error!(lost = self.lost, written = self.lines, "{f}: incomplete");
        }
    }

    fn fail(&mut self, e: std::io::Error) {
        let (flag, path) = self
            .what
            .as_ref()
            .map_or(("", String::new()), |(f, p)| (*f, p.display().to_string()));
        tracing::error!(file = %path, error = %e, lines = self.lines, "{flag} stopped: the service goes on without it");
        self.failed = Some(format!("{flag} {path}: {e}"));
        self.w = None;
        self.lost += 1;
    }

    /// The failure, once: for the health's error text.
    pub fn take_failure(&mut self) -> Option<String> {
        if self.told {
            return None;
        }
        self.told = self.failed.is_some();
        self.failed.clone()
    }

    /// The health's view: the lines lost (0 while it writes; none when no file was asked
    /// for). The failure itself goes to the health's error text ([`DiagnosticFile::take_failure`]).
    pub fn metric(&self) -> Option<(&'static str, f64)> {
        self.what
            .as_ref()
            .map(|_| (self.lost_metric, self.lost as f64))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_disk_stops_the_file_and_counts_what_is_lost() {
        let Ok(mut c) = DiagnosticFile::create("--capture", Path::new("/dev/full"), "l") else {
            return; // no /dev/full on this system
        };
        for _ in 0..10_000 {
            c.line(|| "x".repeat(64));
        }
        c.flush();
        assert!(
            c.failed
                .as_deref()
                .is_some_and(|e| e.contains("--capture /dev/full")),
            "{c:?}"
        );
        assert_eq!(c.metric(), Some(("l", c.lost as f64)));
        assert!(c.lost > 0);
        assert!(
            c.take_failure().is_some() && c.take_failure().is_none(),
            "told once"
        );
        let mut none = DiagnosticFile::default();
        none.line(|| unreachable!("not formatted without a file"));
        assert_eq!(
            (none.lost, none.lines),
            (0, 0),
            "no file asked: nothing lost"
        );
        assert!(none.metric().is_none());
    }
}
