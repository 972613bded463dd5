//! MCAP files of `trolley`: [`read`] (`replay --mcap`, the summary `export` prints) and
//! [`mod@write`] (`export`, `record --mcap`, the demo's `demo.mcap`).

pub mod read;
pub mod write;
