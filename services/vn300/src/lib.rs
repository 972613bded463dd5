//! The `trolley-vn300` process: the serial link ([`link`]), the configuration dialogue with
//! the sensor ([`configure`]), the main loop ([`cli`]); its settings are the `[serial]`,
//! `[sensor]` and `[health]` sections of `trolley-config`. Decoding is `trolley-vn300-proto`'s, the conversion to messages
//! `trolley-ingest`'s (`trolley_ingest::vn300`), the same code `trolley replay` runs.

pub mod cli;
pub mod configure;
pub mod link;
