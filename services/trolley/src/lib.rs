//! The `trolley` CLI: the user's front door. [`cmd`] holds one module per command; [`config`]
//! the configuration file of the `trolley` binary; [`report`] the demo's summary against the
//! truth; [`pty`] the pseudo-terminal the simulator's VN-300 talks through.

pub mod cmd;
pub mod config;
pub mod pty;
pub mod report;
