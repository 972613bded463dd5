//! The `trolley-estimator` process: subscribes to the drivers' topics, runs `trolley-fusion`
//! and publishes the pose ([`cli`]) when the output [`schedule`] says; dead drivers' nodes are
//! removed off the publish path ([`janitor`]). Its settings are the `[estimator]` and `[output]` sections of
//! `trolley-config`; its record format (`--record`) is `trolley_ingest::record`.

pub mod cli;
pub mod janitor;
pub mod schedule;
