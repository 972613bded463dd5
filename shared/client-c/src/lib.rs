//! C ABI over [`trolley_client`]: join the bus, subscribe, wait with a timeout, read the latest.
//!
//! The header is `include/trolley/trolley.h` (functions, written by hand and checked against
//! this crate by `tests/headers.rs`) with `include/trolley/messages.h` (every message struct,
//! generated from `trolley_msgs` with `static_assert`s on sizes and offsets). C++ users include
//! `trolley/trolley.hpp`, a header-only RAII wrapper.
//!
//! Conventions: every function that can fail returns a `trolley_status` (0 = ok, > 0 = no data,
//! < 0 = error) and leaves a message for [`trolley_last_error`] on the calling thread. No
//! function panics across the boundary (a panic becomes `TROLLEY_E_INTERNAL`). Handles belong
//! to the thread that opened them (iceoryx2's single-threaded `ipc` service): open one client
//! per thread; handles of different clients may be used on different threads at once.

mod handles;
mod layout;
mod status;
mod util;

pub use handles::*;
pub use layout::*;
pub use status::*;
pub use util::*;
