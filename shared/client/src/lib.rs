//! Attach a controller to trolley's bus.
//!
//! trolley's processes publish on iceoryx2 shared memory; this crate is what a consumer — a
//! path follower, a logger, a safety monitor — links to read them, without the services'
//! configuration loading, logging setup or command line.
//!
//! * [`Client`] joins the bus domain (the same `TROLLEY_BUS_PREFIX` / `TROLLEY_BUS_ROOT` rules as
//!   every trolley binary) and opens [`Reader`]s;
//! * a [`Reader`] blocks on a WaitSet until the next sample or a timeout ([`Reader::wait`]),
//!   or hands over the newest one without blocking ([`Reader::latest`]);
//! * [`age`] and [`PoseCheck`] say whether a pose may be acted on (fresh, initialised, inputs
//!   alive).
//!
//! Every message is the `#[repr(C)]` struct of [`trolley_msgs`], re-exported here: SI units,
//! ENU world frame, FLU body frame (REP-103).
//!
//! ```no_run
//! use std::time::Duration;
//! use trolley_client::{Client, PoseCheck};
//!
//! let client = Client::join("my_controller")?;
//! let mut poses = client.pose()?;
//! let check = PoseCheck::default();
//! while let Some(pose) = poses.wait(Duration::from_millis(50))? {
//!     match check.verdict(&pose) {
//!         Ok(()) => println!("east {:.2} m north {:.2} m", pose.position_enu[0], pose.position_enu[1]),
//!         Err(why) => println!("not usable: {why}"),
//!     }
//! }
//! # Ok::<(), trolley_client::Error>(())
//! ```
//!
//! Threads: a [`Client`] and its [`Reader`]s use iceoryx2's single-threaded `ipc` service; keep
//! each on the thread that made it (open one client per thread that reads).

mod client;
mod reader;
mod usable;

pub use client::{Client, Error};
pub use reader::Reader;
pub use trolley_bus::{BusConfig, ProcessName, Topic, TopicVisitor};
pub use trolley_msgs::{
    self as msgs, GnssFix, Header, Health, ImuSample, InsSolution, Message, Pose, PoseMode,
    VehicleState, now_monotonic_ns, now_realtime_ns, pose_flags,
};
pub use usable::{PoseCheck, Unusable, age};
