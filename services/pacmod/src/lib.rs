//! The `trolley-pacmod` process: frame sources ([`source`]: SocketCAN, `candump -L` replay,
//! Unix datagrams) and the main loop ([`cli`]). Its settings are the `[can]`, `[pacmod]` and
//! `[vehicle]` sections of `trolley-config`; the core that turns frames into `VehicleState`
//! updates is `trolley_ingest::pacmod`, shared with `trolley replay`.

pub mod cli;
pub mod source;
