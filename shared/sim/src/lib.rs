//! A simulated golf cart for tests and `trolley demo`: a kinematic-bicycle world driven by a
//! scenario, sensor models with the noise figures of `docs/simulator.md`, and encoders to the real wire formats
//! (VN-300 binary packets, PacMOD 3 frames). Deterministic for a given seed; no I/O, no clock.

pub mod responder;
pub mod rng;
pub mod scenario;
pub mod sensors;
pub mod wire;
pub mod world;

pub use scenario::{Scenario, Segment};
pub use sensors::{Event, SensorConfig, Sensors};
pub use world::{Truth, World, WorldConfig};
