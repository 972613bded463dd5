//! The `trolley-pacmod` process: configuration ([`config`]), frame sources ([`source`]:
//! SocketCAN, `candump -L` replay, Unix datagrams) and the main loop ([`cli`]). The core that
//! turns frames into `VehicleState` updates is `trolley_ingest::pacmod`, shared with
//! `trolley replay`.

pub mod cli;
pub mod config;
pub mod source;
