//! The `trolley` CLI's library half: the simulator runtime, the demo supervisor, replay, and
//! the pseudo-terminal helper (shared with the multi-process tests).

pub mod bench;
pub mod calibrate;
pub mod cli_config;
pub mod demo;
pub mod demo_report;
pub mod pty;
pub mod record;
pub mod replay;
pub mod sim_run;
