//! trolley's messages in the shapes Foxglove (and Lichtblick) display with no setup.
//!
//! * [`convert`]: one function per message → Foxglove schema (`foxglove.PoseInFrame`,
//!   `foxglove.LocationFix` with covariance, `foxglove.FrameTransforms`, `foxglove.SceneUpdate`),
//!   pure, unit-tested;
//! * [`Channels`]: the channel table (`docs/interfaces.md#7-foxglove-channels`) in one Foxglove
//!   context, so that a live WebSocket server and an MCAP writer see exactly the same topics and
//!   schemas;
//! * [`raw`]: the raw inputs of a drive (serial chunks, CAN frames, record events) as MCAP
//!   channels that a replay reads back;
//! * [`read`]: MCAP files read back, topic by topic, chunk-damage isolated, the raw topics as
//!   capture text;
//! * [`ros2`]: the same data as ROS 2 messages in CDR, for `--profile ros2` files;
//! * `live` (feature `bus`): the bus subscriptions that feed the channels.
//!
//! Without the default feature `foxglove`, only the raw-input formats and the reader remain
//! (for the fuzz target: no Foxglove SDK to build).
//!
//! Frames: `map` is the estimator's ENU frame (x east, y north, z up, origin the datum);
//! `base_link` the cart's reference point (rear-axle centre), FLU; the sensors' mounts are
//! children of `base_link` at their lever arms.

#[cfg(feature = "foxglove")]
mod channels;
#[cfg(feature = "foxglove")]
pub mod convert;
#[cfg(feature = "bus")]
pub mod live;
pub mod raw;
pub mod read;
#[cfg(feature = "foxglove")]
pub mod ros2;
#[cfg(feature = "foxglove")]
mod sink;

#[cfg(feature = "foxglove")]
pub use channels::{Channels, Mounts, topics};
#[cfg(feature = "foxglove")]
pub use sink::Sink;
