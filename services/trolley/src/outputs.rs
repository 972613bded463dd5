//! What every command that writes a file shares: the file is written whole or not at all.
//!
//! [`OutFile`] writes a regular file (or a new path) under a temporary name beside it and
//! renames it over the path when the command succeeds; a command that fails or returns early
//! drops it uncommitted, which removes the temporary file and leaves any old file as it was. A
//! device or a pipe (`/dev/null`, `/dev/stdout`, a FIFO) is written in place and not synced
//! (they cannot be, and there is nothing to keep). An output that is one of the command's
//! inputs (also through a link) is refused as bad usage before anything is written.
//! A recording of the live bus is the exception ([`Placement::InPlace`]): written at its path
//! and flushed as it goes, so that what was recorded before a kill or a full disk is kept.
//! [`Output`] is a line-oriented [`OutFile`] whose errors say how far it got; [`Latched`] keeps
//! a writer's first error and swallows the rest, so that a full disk is reported once.

use anyhow::Context;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use trolley_bus::process::usage;

/// `flag path`, or the path alone for a positional argument (`flag` empty).
fn label(flag: &str, path: &Path) -> String {
    crate::inputs::label(flag, path)
}

/// The same file (device and inode) as `b`.
fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

/// Refuses (bad usage) an output `path` of `flag` that is one of `inputs`.
pub fn refuse_input(flag: &str, path: &Path, inputs: &[&Path]) -> anyhow::Result<()> {
    match inputs.iter().find(|i| same_file(path, i)) {
        Some(i) => Err(usage(anyhow::anyhow!(
            "{flag} {}: is the input {} (it would be overwritten)",
            path.display(),
            i.display()
        ))),
        None => Ok(()),
    }
}

/// Where a file is written while it is made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    /// Under a temporary name, renamed to the path on success (a command's result).
    Whole,
    /// At the path itself, kept whatever happens (a recording of the live bus).
    InPlace,
}

/// A file being written whole or not at all (see the module's doc).
#[derive(Debug)]
pub struct OutFile {
    flag: &'static str,
    /// The path as given.
    path: PathBuf,
    /// Where the file is written: the temporary file, or the path itself for a device or pipe.
    writing: PathBuf,
    /// The path the temporary file is renamed to (the link's target for a symbolic link);
    /// `None` for a device or pipe, written in place.
    target: Option<PathBuf>,
    committed: bool,
}

impl OutFile {
    /// Opens the output of `flag` at `path`, refusing (bad usage) one of `inputs`, a
    /// directory, or a path whose directory is missing: the guard, and the file to write.
    pub fn create(
        flag: &'static str,
        path: &Path,
        inputs: &[&Path],
    ) -> anyhow::Result<(OutFile, File)> {
        Self::create_as(flag, path, inputs, Placement::Whole)
    }

    /// [`OutFile::create`] with the placement `how`.
    pub fn create_as(
        flag: &'static str,
        path: &Path,
        inputs: &[&Path],
        how: Placement,
    ) -> anyhow::Result<(OutFile, File)> {
        refuse_input(flag, path, inputs)?;
        let bad = |e: std::io::Error| usage(anyhow::Error::from(e).context(label(flag, path)));
        let meta = std::fs::metadata(path).ok();
        if meta.as_ref().is_some_and(|m| m.is_dir()) {
            return Err(usage(anyhow::anyhow!(
                "{}: a directory, not a file",
                label(flag, path)
            )));
        }
        // A device or a pipe (or a recording): in place — created and emptied only when it is
        // (or will be) a regular file.
        let special = meta.is_some_and(|m| !m.is_file());
        if special || how == Placement::InPlace {
            let file = std::fs::OpenOptions::new()
                .write(true)
                .create(!special)
                .truncate(!special)
                .open(path)
                .map_err(bad)?;
            return Ok((OutFile::in_place(flag, path), file));
        }
        // A link is replaced through: the file goes where it points.
        let target = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        let dir = target
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let name = target
            .file_name()
            .map_or("out".into(), |n| n.to_string_lossy().into_owned());
        // Hidden, and ending as the path does (a writer may choose its format by it).
        let writing = dir.join(format!(".tmp.{}.{name}", std::process::id()));
        let _ = std::fs::remove_file(&writing);
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&writing)
            .map_err(bad)?;
        let guard = OutFile {
            flag,
            path: path.to_path_buf(),
            writing,
            target: Some(target),
            committed: false,
        };
        Ok((guard, file))
    }

    /// The guard of a file written at its path.
    fn in_place(flag: &'static str, path: &Path) -> OutFile {
        OutFile {
            flag,
            path: path.to_path_buf(),
            writing: path.to_path_buf(),
            target: None,
            committed: false,
        }
    }

    /// The path being written (the temporary file), for writers that open it by name.
    pub fn writing_path(&self) -> &Path {
        &self.writing
    }

    /// `flag path`: how errors name the output.
    pub fn label(&self) -> String {
        label(self.flag, &self.path)
    }

    /// Syncs the written `file` (when a regular file; `None`: reopen it) and puts it at its
    /// path.
    pub fn commit(mut self, file: Option<&File>) -> anyhow::Result<()> {
        if self.target.is_none()
            && let Some(f) = file
            && f.metadata().is_ok_and(|m| m.is_file())
        {
            f.sync_all()
                .with_context(|| format!("{}: writing failed", self.label()))?;
        }
        if let Some(target) = &self.target {
            let synced = match file {
                Some(f) => f.sync_all(),
                None => File::open(&self.writing).and_then(|f| f.sync_all()),
            };
            synced
                .and_then(|_| std::fs::rename(&self.writing, target))
                .with_context(|| format!("{}: writing failed", self.label()))?;
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for OutFile {
    /// Uncommitted: the temporary file goes, the path keeps what it had.
    fn drop(&mut self) {
        if !self.committed && self.target.is_some() {
            let _ = std::fs::remove_file(&self.writing);
        }
    }
}

/// Writes `bytes` to `path` (of `flag`) as a whole or not at all.
pub fn write_atomically(flag: &'static str, path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let (out, mut file) = OutFile::create(flag, path, &[])?;
    file.write_all(bytes)
        .with_context(|| format!("{}: writing failed", out.label()))?;
    out.commit(Some(&file))
}

/// A line-oriented file a command writes, whole or not at all: buffered, and its write errors
/// say how far it got.
pub struct Output {
    out: OutFile,
    w: BufWriter<File>,
    /// Lines (rows, records) written so far.
    pub lines: u64,
    last_flush: std::time::Instant,
}

/// How often a recording flushes what it has, so that a kill loses at most this much.
pub const FLUSH_EVERY: std::time::Duration = std::time::Duration::from_secs(1);

impl Output {
    /// Creates the output of `flag` at `path` ([`OutFile::create`]).
    pub fn create(flag: &'static str, path: &Path, inputs: &[&Path]) -> anyhow::Result<Self> {
        Self::create_as(flag, path, inputs, Placement::Whole)
    }

    /// [`Output::create`] with the placement `how`.
    pub fn create_as(
        flag: &'static str,
        path: &Path,
        inputs: &[&Path],
        how: Placement,
    ) -> anyhow::Result<Self> {
        let (out, file) = OutFile::create_as(flag, path, inputs, how)?;
        Ok(Output {
            out,
            w: BufWriter::new(file),
            lines: 0,
            last_flush: std::time::Instant::now(),
        })
    }

    /// Writes `line` and a newline.
    pub fn line(&mut self, line: &str) -> anyhow::Result<()> {
        if let Err(e) = self
            .w
            .write_all(line.as_bytes())
            .and_then(|_| self.w.write_all(b"\n"))
        {
            return Err(anyhow::Error::from(e).context(self.failed()));
        }
        self.lines += 1;
        Ok(())
    }

    /// Flushes what was written so far (a recording that may be cut short).
    pub fn flush(&mut self) -> anyhow::Result<()> {
        if let Err(e) = self.w.flush() {
            return Err(anyhow::Error::from(e).context(self.failed()));
        }
        Ok(())
    }

    /// Flushes when the last flush was [`FLUSH_EVERY`] ago (a recording).
    pub fn flush_due(&mut self) -> anyhow::Result<()> {
        if self.last_flush.elapsed() >= FLUSH_EVERY {
            self.last_flush = std::time::Instant::now();
            self.flush()?;
        }
        Ok(())
    }

    /// Flushes, syncs and puts the file at its path; an error (a full disk) says how far it
    /// got, and leaves nothing.
    pub fn finish(mut self) -> anyhow::Result<u64> {
        self.flush()?;
        let failed = self.failed();
        let file = self
            .w
            .into_inner()
            .map_err(|e| anyhow::Error::from(e.into_error()).context(failed.clone()))?;
        self.out.commit(Some(&file)).context(failed)?;
        Ok(self.lines)
    }

    fn failed(&self) -> String {
        format!(
            "{}: writing failed after {} lines",
            self.out.label(),
            self.lines
        )
    }
}

/// A writer that keeps its first error and swallows what follows (reporting `Ok`), so that a
/// library writing through it (the MCAP writer) does not warn once per message on a full disk:
/// the command asks [`LatchedError::failure`] and stops.
pub struct Latched<W> {
    inner: W,
    failed: Arc<Mutex<Option<String>>>,
    /// The stream position as the writer above sees it (written bytes count even when they
    /// were swallowed).
    pos: u64,
}

impl<W> Latched<W> {
    /// `inner`, and the handle through which the first error is read.
    pub fn new(inner: W) -> (Self, LatchedError) {
        let failed = Arc::new(Mutex::new(None));
        (
            Latched {
                inner,
                failed: failed.clone(),
                pos: 0,
            },
            LatchedError(failed),
        )
    }

    /// The wrapped writer.
    pub fn into_inner(self) -> W {
        self.inner
    }

    fn latch(&self, e: &std::io::Error) {
        let mut f = self.failed.lock().unwrap_or_else(|p| p.into_inner());
        f.get_or_insert_with(|| e.to_string());
    }

    fn is_failed(&self) -> bool {
        self.failed
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .is_some()
    }
}

/// The first error of a [`Latched`] writer.
#[derive(Clone, Debug)]
pub struct LatchedError(Arc<Mutex<Option<String>>>);

impl LatchedError {
    /// The first write error, if any.
    pub fn failure(&self) -> Option<String> {
        self.0.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}

impl<W: Write> Write for Latched<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.pos += buf.len() as u64;
        if !self.is_failed()
            && let Err(e) = self.inner.write_all(buf)
        {
            self.latch(&e);
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if self.is_failed() {
            return Ok(());
        }
        if let Err(e) = self.inner.flush() {
            self.latch(&e);
        }
        Ok(())
    }
}

impl<W: std::io::Seek> std::io::Seek for Latched<W> {
    /// The position is kept here (asking a buffered writer for it would flush it, and report
    /// a full disk to the library above); a seek elsewhere goes to the writer unless it failed.
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        use std::io::SeekFrom;
        let target = match to {
            SeekFrom::Current(0) => return Ok(self.pos),
            SeekFrom::Start(p) => p,
            SeekFrom::Current(d) => self.pos.saturating_add_signed(d),
            SeekFrom::End(_) => {
                if self.is_failed() {
                    return Ok(self.pos);
                }
                match self.inner.seek(to) {
                    Ok(p) => {
                        self.pos = p;
                        return Ok(p);
                    }
                    Err(e) => {
                        self.latch(&e);
                        return Ok(self.pos);
                    }
                }
            }
        };
        if !self.is_failed()
            && let Err(e) = self.inner.seek(SeekFrom::Start(target))
        {
            self.latch(&e);
        }
        self.pos = target;
        Ok(target)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("trolley-outputs-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn entries(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn an_output_that_is_an_input_is_refused() {
        let d = dir("input");
        let input = d.join("in.log");
        std::fs::write(&input, "x\n").unwrap();
        let e = Output::create("--out", &d.join("./in.log"), &[&input])
            .err()
            .unwrap();
        assert_eq!(trolley_bus::process::exit_code(&e), 2);
        assert!(format!("{e:#}").contains("would be overwritten"));
        assert_eq!(std::fs::read_to_string(&input).unwrap(), "x\n", "untouched");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_dropped_output_leaves_the_old_file_and_nothing_else() {
        let d = dir("drop");
        let path = d.join("poses.csv");
        std::fs::write(&path, "old\n").unwrap();
        let mut out = Output::create("--out", &path, &[]).unwrap();
        out.line("new").unwrap();
        out.flush().unwrap();
        drop(out);
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old\n");
        assert_eq!(entries(&d), ["poses.csv"]);
        let mut out = Output::create("--out", &path, &[]).unwrap();
        out.line("new").unwrap();
        assert_eq!(out.finish().unwrap(), 1);
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new\n");
        assert_eq!(entries(&d), ["poses.csv"]);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_link_is_written_through_and_devices_in_place() {
        let d = dir("link");
        let real = d.join("real.csv");
        std::fs::write(&real, "old\n").unwrap();
        let link = d.join("link.csv");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        write_atomically("--out", &link, b"new\n").unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(std::fs::read_to_string(&real).unwrap(), "new\n");
        assert_eq!(entries(&d), ["link.csv", "real.csv"]);
        // /dev/null takes everything and cannot be synced: no error.
        let mut out = Output::create("--out", Path::new("/dev/null"), &[]).unwrap();
        out.line("x").unwrap();
        assert_eq!(out.finish().unwrap(), 1);
        let e = Output::create("--out", &d, &[]).err().unwrap();
        assert!(format!("{e:#}").contains("directory"), "{e:#}");
        let e = Output::create("--out", &d.join("missing/x.csv"), &[])
            .err()
            .unwrap();
        assert_eq!(trolley_bus::process::exit_code(&e), 2, "{e:#}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_full_disk_says_how_far_it_got() {
        let Ok(mut out) = Output::create("--out", Path::new("/dev/full"), &[]) else {
            return; // no /dev/full on this system
        };
        for _ in 0..100_000 {
            if out.line("0123456789").is_err() {
                break;
            }
        }
        let e = match out.line("x") {
            Err(e) => e,
            Ok(()) => out.finish().unwrap_err(),
        };
        assert!(format!("{e:#}").contains("writing failed after"), "{e:#}");
    }

    #[test]
    fn a_latched_writer_reports_its_first_error_once() {
        let f = File::options().write(true).open("/dev/full");
        let Ok(f) = f else { return };
        let (mut w, err) = Latched::new(f);
        for _ in 0..1000 {
            assert!(w.write_all(&[0u8; 4096]).is_ok());
        }
        assert!(
            err.failure().is_some_and(|e| e.contains("space")),
            "{err:?}"
        );
    }
}
