//! Errors of the bus layer.

use std::fmt;

/// An iceoryx2 operation failed; carries the topic and iceoryx2's own error text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BusError {
    /// What we were doing ("open service trolley/vn300/imu", "send", …).
    pub context: String,
    /// iceoryx2's error, formatted.
    pub cause: String,
}

impl BusError {
    pub(crate) fn new(context: impl Into<String>, cause: impl fmt::Debug) -> Self {
        BusError {
            context: context.into(),
            cause: format!("{cause:?}"),
        }
    }
}

impl fmt::Display for BusError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.context, self.cause)
    }
}

impl std::error::Error for BusError {}
