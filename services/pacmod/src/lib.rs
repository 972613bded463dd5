//! The PacMOD driver's logic without the process: configuration, frame sources, and the core
//! that turns frames into `VehicleState` updates and health counters.

pub mod cli;
pub mod config;
pub mod core;
pub mod source;
