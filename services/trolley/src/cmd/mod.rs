//! One module per `trolley` command: its arguments, then `run(&Context, &Args) ->
//! Result<ExitCode>` ([`crate::context`]) — parse, open the files or the bus, call the libraries,
//! print. What commands share lives beside `cmd/`, in modules named for it: [`crate::inputs`],
//! [`crate::outputs`], [`crate::flags`], [`crate::captures`], [`crate::mcap`]. What a command computes lives in the libraries
//! (`trolley-ingest`, `trolley-fusion`, `trolley-calib`, `trolley-sim`); the demo supervisor, the
//! pipeline bench and the simulator runner orchestrate processes and devices, which is the
//! CLI's own job.

pub mod bench;
pub mod calibrate;
pub mod config;
pub mod demo;
pub mod echo;
pub mod export;
pub mod hz;
pub mod link;
pub mod pacmod_decode;
pub mod plot;
pub mod record;
pub mod replay;
pub mod sim;
pub mod topics;
pub mod tune;
pub mod vn300_decode;
