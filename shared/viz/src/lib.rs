//! trolley's messages in the shapes Foxglove (and Lichtblick) display with no setup.
//!
//! * [`convert`]: one function per message → Foxglove schema (`foxglove.PoseInFrame`,
//!   `foxglove.LocationFix` with covariance, `foxglove.FrameTransforms`, `foxglove.SceneUpdate`),
//!   pure, unit-tested;
//! * [`Channels`]: the channel table of `interfaces.md` ("Foxglove") in one Foxglove context, so
//!   that a live WebSocket server and an MCAP writer see exactly the same topics and schemas.
//!
//! Frames: `map` is the estimator's ENU frame (x east, y north, z up, origin the datum);
//! `base_link` the cart's reference point (rear-axle centre), FLU; the sensors' mounts are
//! children of `base_link` at their lever arms.

mod channels;
pub mod convert;

pub use channels::{Channels, Mounts, topics};
