//! The `trolley-vn300` process: the serial link ([`link`]), the configuration dialogue with
//! the sensor ([`configure`]), the driver configuration ([`config`]) and the main loop
//! ([`cli`]). Decoding is `trolley-vn300-proto`'s, the conversion to messages
//! `trolley-ingest`'s (`trolley_ingest::vn300`), the same code `trolley replay` runs.

pub mod cli;
pub mod config;
pub mod configure;
pub mod link;
