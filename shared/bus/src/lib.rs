//! The one place in trolley that knows iceoryx2.
//!
//! * [`topics`]: every service with its payload type and settings, in one table;
//! * [`Bus`]: a process's node (named per process, dead nodes cleaned on start, iceoryx2's own
//!   signal handling off);
//! * [`Publisher`] / [`Subscriber`]: typed ports that stamp sequence numbers and notify listeners;
//! * [`wait`]: a WaitSet loop with per-input deadlines and a periodic tick on a fixed grid
//!   ([`timer`]), no busy polling;
//! * [`process`]: logging setup and our own SIGINT/SIGTERM handling;
//! * [`BusConfig`]: the iceoryx2 domain (prefix, root path, vehicle namespace), with per-test
//!   isolation;
//! * [`trace`]: per-sample stage instants for the bench's latency breakdown;
//! * [`link`]: what iceoryx2's Zenoh link needs to carry a domain's topics to other hosts;
//! * [`instance`]: one process of each kind per domain;
//! * [`diagnostic`]: a service's diagnostic file (capture, record) that stops, never the service.

mod config;
pub mod diagnostic;
mod error;
pub mod health;
pub mod instance;
pub mod link;
mod node;
pub mod process;
mod publisher;
pub mod realtime;
mod subscriber;
pub mod timer;
pub mod topics;
pub mod trace;
pub mod wait;

pub use config::{BusConfig, BusSection, ENV_NAMESPACE, ENV_PREFIX, ENV_ROOT, check_namespace};
pub use error::BusError;
pub use node::Bus;
pub use publisher::Publisher;
pub use subscriber::{Drained, Subscriber};
pub use topics::{EventSettings, ProcessName, ServiceSettings, Topic, TopicVisitor};
pub use wait::{Flow, Wake};
