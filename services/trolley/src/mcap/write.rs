//! An MCAP file being written: a Foxglove context whose one sink is the file, zstd-compressed
//! chunks with message and chunk indexes and a summary section (so a viewer seeks in a large
//! file), in the chosen profile.

use crate::outputs::{FLUSH_EVERY, Latched, LatchedError, OutFile, Placement};
use anyhow::Context as _;
use foxglove::{McapCompression, McapWriteOptions, McapWriter, McapWriterHandle};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// What the file holds (`--profile`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Profile {
    /// Foxglove's well-known schemas (protobuf) and JSON, plus the raw inputs.
    #[default]
    Foxglove,
    /// ROS 2 messages in CDR (`nav_msgs/Odometry`, `sensor_msgs/NavSatFix`, `sensor_msgs/Imu`,
    /// `tf2_msgs/TFMessage`) for `ros2 bag play`, plus the raw inputs.
    Ros2,
}

/// Uncompressed bytes per chunk: small enough that a viewer seeking loads little, large
/// enough that zstd compresses well.
const CHUNK_BYTES: u64 = 1 << 20;

/// The writer under the MCAP file: its first error kept, the rest swallowed.
type Sink = Latched<BufWriter<File>>;

/// An MCAP file open for writing, whole or not at all ([`OutFile`]).
pub struct McapOut {
    /// The context to build channels in.
    pub ctx: Arc<foxglove::Context>,
    handle: McapWriterHandle<Sink>,
    out: OutFile,
    failed: LatchedError,
    last_flush: Instant,
}

impl McapOut {
    /// Creates the file of `flag` at `path` (replacing one that exists when it succeeds),
    /// refusing (bad usage) a path that is one of `inputs`.
    pub fn create(
        flag: &'static str,
        path: &Path,
        inputs: &[&Path],
        profile: Profile,
    ) -> anyhow::Result<Self> {
        Self::create_as(flag, path, inputs, profile, Placement::Whole)
    }

    /// [`McapOut::create`] with the placement `how` (a recording: in place).
    pub fn create_as(
        flag: &'static str,
        path: &Path,
        inputs: &[&Path],
        profile: Profile,
        how: Placement,
    ) -> anyhow::Result<Self> {
        let (out, file) = OutFile::create_as(flag, path, inputs, how)?;
        // A device or a pipe cannot seek back to a chunk's header: chunks are then made in
        // memory and written whole.
        let seekable = file.metadata().is_ok_and(|m| m.is_file());
        let options = McapWriteOptions::new()
            .compression(Some(McapCompression::Zstd))
            .chunk_size(Some(CHUNK_BYTES))
            .disable_seeking(!seekable)
            .profile(match profile {
                Profile::Foxglove => "",
                Profile::Ros2 => "ros2",
            });
        let ctx = foxglove::Context::new();
        let (sink, failed) = Latched::new(BufWriter::new(file));
        let handle = McapWriter::with_options(options)
            .context(&ctx)
            .create(sink)
            .with_context(|| out.label())?;
        Ok(McapOut {
            ctx,
            handle,
            out,
            failed,
            last_flush: Instant::now(),
        })
    }

    /// The first write error (a full disk), naming the file: the command stops on it.
    pub fn check(&self) -> anyhow::Result<()> {
        match self.failed.failure() {
            Some(e) => Err(anyhow::anyhow!("{}: writing failed: {e}", self.out.label())),
            None => Ok(()),
        }
    }

    /// Finishes the current chunk when the last was finished [`FLUSH_EVERY`] ago (a recording:
    /// a kill then loses at most the last second); then [`McapOut::check`].
    pub fn flush_due(&mut self) -> anyhow::Result<()> {
        if self.last_flush.elapsed() >= FLUSH_EVERY {
            self.last_flush = Instant::now();
            self.handle.flush().with_context(|| self.out.label())?;
        }
        self.check()
    }

    /// Writes the summary and the footer, syncs the file and puts it at its path.
    pub fn finish(self) -> anyhow::Result<()> {
        let what = format!("{}: writing failed", self.out.label());
        let sink = self.handle.close().context(what.clone())?;
        if let Some(e) = self.failed.failure() {
            anyhow::bail!("{what}: {e}");
        }
        let file = sink
            .into_inner()
            .into_inner()
            .map_err(|e| e.into_error())
            .context(what.clone())?;
        self.out.commit(Some(&file))
    }
}
