//! An MCAP file being written: a Foxglove context whose one sink is the file, zstd-compressed
//! chunks with message and chunk indexes and a summary section (so a viewer seeks in a large
//! file), in the chosen profile.

use anyhow::Context as _;
use foxglove::{McapCompression, McapWriteOptions, McapWriter, McapWriterHandle};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use trolley_bus::process::usage;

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

/// An MCAP file open for writing.
pub struct McapOut {
    /// The context to build channels in.
    pub ctx: Arc<foxglove::Context>,
    handle: McapWriterHandle<BufWriter<File>>,
    path: PathBuf,
    flag: &'static str,
}

impl McapOut {
    /// Creates the file of `flag` at `path` (replacing one that exists), refusing (bad usage) a
    /// path that is one of `inputs`.
    pub fn create(
        flag: &'static str,
        path: &Path,
        inputs: &[&Path],
        profile: Profile,
    ) -> anyhow::Result<Self> {
        super::files::refuse_input(flag, path, inputs)?;
        let file = File::create(path)
            .with_context(|| format!("{flag} {}", path.display()))
            .map_err(usage)?;
        let options = McapWriteOptions::new()
            .compression(Some(McapCompression::Zstd))
            .chunk_size(Some(CHUNK_BYTES))
            .profile(match profile {
                Profile::Foxglove => "",
                Profile::Ros2 => "ros2",
            });
        let ctx = foxglove::Context::new();
        let handle = McapWriter::with_options(options)
            .context(&ctx)
            .create(BufWriter::new(file))
            .with_context(|| format!("{flag} {}", path.display()))?;
        Ok(McapOut {
            ctx,
            handle,
            path: path.to_path_buf(),
            flag,
        })
    }

    /// Writes the summary and the footer, and syncs the file.
    pub fn finish(self) -> anyhow::Result<()> {
        let what = || format!("{} {}: writing failed", self.flag, self.path.display());
        let w = self.handle.close().with_context(what)?;
        let file = w
            .into_inner()
            .map_err(|e| e.into_error())
            .with_context(what)?;
        file.sync_all().with_context(what)?;
        Ok(())
    }
}
