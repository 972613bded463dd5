//! What every command that reads captures or writes a file needs: inputs opened with the flag
//! named in every error, a directory or a missing file refused as bad usage, an output that is
//! one of the inputs refused, write errors that say how far the command got, and the summary of
//! what a reader skipped.

use anyhow::Context;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::os::unix::fs::MetadataExt;
use std::path::Path;
use trolley_bus::process::usage;
use trolley_capture::{LineError, Skipped};

/// `--flag path`, or the path alone for a positional argument (`flag` empty).
pub fn label(flag: &str, path: &Path) -> String {
    if flag.is_empty() {
        path.display().to_string()
    } else {
        format!("{flag} {}", path.display())
    }
}

/// Opens the input file of `flag` (bad usage when it is missing, unreadable or a directory).
pub fn open_input(flag: &str, path: &Path) -> anyhow::Result<File> {
    let f = File::open(path)
        .with_context(|| label(flag, path))
        .map_err(usage)?;
    let meta = f
        .metadata()
        .with_context(|| label(flag, path))
        .map_err(usage)?;
    if meta.is_dir() {
        return Err(usage(anyhow::anyhow!(
            "{}: a directory, not a file",
            label(flag, path)
        )));
    }
    Ok(f)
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

/// The text of the file of `flag` (bad usage when it cannot be read or is not UTF-8).
pub fn read_text(flag: &str, path: &Path) -> anyhow::Result<String> {
    let mut f = open_input(flag, path)?;
    let mut text = String::new();
    std::io::Read::read_to_string(&mut f, &mut text)
        .with_context(|| label(flag, path))
        .map_err(usage)?;
    Ok(text)
}

/// Writes `bytes` to `path` as a whole or not at all: into a temporary file beside it, synced,
/// then renamed over it (a failure leaves no half-written file and the old one intact).
pub fn write_atomically(flag: &str, path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map_or("out".into(), |n| n.to_string_lossy().into_owned());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let written = (|| -> std::io::Result<()> {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(anyhow::Error::from(e).context(label(flag, path)));
    }
    Ok(())
}

/// A file a command writes: buffered, and its write errors say what had been written.
pub struct Output {
    flag: &'static str,
    path: std::path::PathBuf,
    w: BufWriter<File>,
    /// Lines (rows, records) written so far.
    pub lines: u64,
}

impl Output {
    /// Creates the output of `flag` at `path`, refusing (bad usage) a path that is one of
    /// `inputs`.
    pub fn create(flag: &'static str, path: &Path, inputs: &[&Path]) -> anyhow::Result<Self> {
        refuse_input(flag, path, inputs)?;
        let f = File::create(path)
            .with_context(|| format!("{flag} {}", path.display()))
            .map_err(usage)?;
        Ok(Output {
            flag,
            path: path.to_path_buf(),
            w: BufWriter::new(f),
            lines: 0,
        })
    }

    /// Writes `line` and a newline.
    pub fn line(&mut self, line: &str) -> anyhow::Result<()> {
        self.w
            .write_all(line.as_bytes())
            .and_then(|_| self.w.write_all(b"\n"))
            .with_context(|| self.failed())?;
        self.lines += 1;
        Ok(())
    }

    /// Flushes and syncs what was written; an error (a full disk) says how far it got.
    pub fn finish(mut self) -> anyhow::Result<u64> {
        self.w.flush().with_context(|| self.failed())?;
        self.w.get_ref().sync_all().with_context(|| self.failed())?;
        Ok(self.lines)
    }

    fn failed(&self) -> String {
        format!(
            "{} {}: writing failed after {} lines",
            self.flag,
            self.path.display(),
            self.lines
        )
    }
}

/// Writes `bytes` and a newline to standard output; an error says how many lines got out
/// (`Ok(false)` when the reader went away: a closed pipe ends the output quietly).
pub fn stdout_line(out: &mut impl Write, line: &[u8], written: &mut u64) -> anyhow::Result<bool> {
    match out.write_all(line).and_then(|_| out.write_all(b"\n")) {
        Ok(()) => {
            *written += 1;
            Ok(true)
        }
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(false),
        Err(e) => Err(stdout_failed(e, *written)),
    }
}

fn stdout_failed(e: std::io::Error, written: u64) -> anyhow::Error {
    anyhow::Error::from(e).context(format!("stdout: writing failed after {written} lines"))
}

/// The end of a decode of `path` to stdout: flushes it (a reader that went away is no error),
/// fails on a read error of the file, reports what was skipped, and fails a `--strict` read
/// at the bad line that stopped it.
pub fn finish_decode(
    out: &mut impl Write,
    written: u64,
    path: &Path,
    io_error: Option<std::io::Error>,
    skipped: &Skipped,
    strict_error: Option<LineError>,
) -> anyhow::Result<()> {
    if let Err(e) = out.flush()
        && e.kind() != std::io::ErrorKind::BrokenPipe
    {
        return Err(stdout_failed(e, written));
    }
    if let Some(e) = io_error {
        return Err(anyhow::Error::from(e).context(path.display().to_string()));
    }
    report_skipped("", path, skipped);
    if let Some(e) = strict_error {
        anyhow::bail!("{}: {e} (--strict)", path.display());
    }
    Ok(())
}

/// Prints what a reader of `flag`'s file skipped: the first few lines with their numbers and
/// reasons, then the count by kind. Nothing when nothing was skipped.
pub fn report_skipped(flag: &str, path: &Path, skipped: &Skipped) {
    if skipped.total() == 0 {
        return;
    }
    for e in &skipped.first {
        eprintln!("{}: skipped {e}", label(flag, path));
    }
    eprintln!(
        "{}: {} lines skipped ({})",
        label(flag, path),
        skipped.total(),
        skipped.summary()
    );
}

/// `--strict`: any bad line (but a cut last line) of the file is an error.
pub fn check_strict(flag: &str, path: &Path, skipped: &Skipped) -> anyhow::Result<()> {
    match skipped
        .first
        .iter()
        .find(|e| e.fault != trolley_capture::Fault::Truncated)
    {
        Some(e) if skipped.strict_faults() > 0 => {
            Err(anyhow::anyhow!("{}: {e} (--strict)", label(flag, path)))
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_output_that_is_an_input_is_refused_and_directories_are_not_inputs() {
        let dir = std::env::temp_dir().join(format!("trolley-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let input = dir.join("in.log");
        std::fs::write(&input, "x\n").unwrap();
        let e = Output::create("--out", &dir.join("./in.log"), &[&input])
            .err()
            .unwrap();
        assert_eq!(trolley_bus::process::exit_code(&e), 2);
        assert!(format!("{e:#}").contains("would be overwritten"));
        assert_eq!(std::fs::read_to_string(&input).unwrap(), "x\n", "untouched");
        let e = open_input("--can", &dir).unwrap_err();
        assert!(format!("{e:#}").contains("directory"), "{e:#}");
        assert_eq!(trolley_bus::process::exit_code(&e), 2);
        let _ = std::fs::remove_dir_all(&dir);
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
}
