//! The `trolley` CLI: the user's front door. [`cmd`] holds one module per command (the
//! configuration file is `trolley-config`'s, the same as every process's); [`report`] the demo's
//! summary against the truth; [`figures`] its pictures (SVG with text, PNG); [`pty`] the
//! pseudo-terminal the simulator's VN-300 talks through; [`outputs`] the files a command writes,
//! whole or not at all; [`children`] the processes `demo` and `bench` start.

pub mod captures;
pub mod children;
pub mod cli;
pub mod cmd;
pub mod context;
pub mod figures;
pub mod flags;
pub mod inputs;
pub mod mcap;
pub mod outputs;
pub mod pty;
pub mod report;
