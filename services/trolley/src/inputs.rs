//! What every command that reads captures needs: inputs opened with the flag named in every
//! error, a directory or a missing file refused as bad usage, whole files read within a bound,
//! standard output that may close early, and the summary of what a reader skipped. (What it
//! writes: [`crate::outputs`].)

use anyhow::Context;
use std::fs::File;
use std::io::Write;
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

/// The text of the file of `flag`, read once and at most
/// [`trolley_config::MAX_TEXT_BYTES`] (bad usage when it cannot be read, is larger or is not
/// UTF-8).
pub fn read_text(flag: &str, path: &Path) -> anyhow::Result<String> {
    trolley_config::read_bounded(path, trolley_config::MAX_TEXT_BYTES)
        .with_context(|| label(flag, path))
        .map_err(usage)
}

/// An input a command reads more than once (`export` reads its captures in three passes): a
/// regular file as it is; anything else (a FIFO, a process substitution) copied once into a
/// temporary file, removed when this is dropped.
pub struct Rereadable {
    path: std::path::PathBuf,
    spooled: bool,
}

impl Rereadable {
    /// The input of `flag` at `path`, ready to be read again.
    pub fn open(flag: &str, path: &Path) -> anyhow::Result<Self> {
        let mut f = open_input(flag, path)?;
        if f.metadata().is_ok_and(|m| m.is_file()) {
            return Ok(Rereadable {
                path: path.to_path_buf(),
                spooled: false,
            });
        }
        let name = format!(
            "trolley-{}-{}",
            std::process::id(),
            flag.trim_start_matches('-')
        );
        let spool = std::env::temp_dir().join(name);
        let copied = File::create(&spool).and_then(|mut out| std::io::copy(&mut f, &mut out));
        if let Err(e) = copied {
            let _ = std::fs::remove_file(&spool);
            return Err(anyhow::Error::from(e).context(label(flag, path)));
        }
        Ok(Rereadable {
            path: spool,
            spooled: true,
        })
    }

    /// Where to read it.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for Rereadable {
    fn drop(&mut self) {
        if self.spooled {
            let _ = std::fs::remove_file(&self.path);
        }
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
    fn directories_are_not_inputs() {
        let dir = std::env::temp_dir().join(format!("trolley-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = open_input("--can", &dir).unwrap_err();
        assert!(format!("{e:#}").contains("directory"), "{e:#}");
        assert_eq!(trolley_bus::process::exit_code(&e), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
