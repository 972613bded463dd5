//! One module per `trolley` command: its arguments, then `run` — parse, open the files or the
//! bus, call the libraries, print. What a command computes lives in the libraries
//! (`trolley-ingest`, `trolley-fusion`, `trolley-calib`, `trolley-sim`); the demo supervisor, the
//! pipeline bench and the simulator runner orchestrate processes and devices, which is the
//! CLI's own job.

pub mod bench;
pub mod calibrate;
pub mod captures;
pub mod checks;
pub mod config;
pub mod demo;
pub mod echo;
pub mod export;
pub mod files;
pub mod hz;
pub mod link;
pub mod mcap_in;
pub mod mcap_out;
pub mod pacmod_decode;
pub mod plot;
pub mod record;
pub mod replay;
pub mod sim;
pub mod topics;
pub mod tune;
pub mod vn300_decode;
