//! Errors of the bus layer.

use std::fmt;
use std::sync::Arc;

/// An iceoryx2 operation failed: what we were doing (the topic, the node) and iceoryx2's own
/// error, kept as the cause.
#[derive(Debug, Clone)]
pub struct BusError {
    /// What we were doing ("open service trolley/vn300/imu", "send on …", …).
    pub context: String,
    cause: Arc<dyn std::error::Error + Send + Sync + 'static>,
}

/// A cause that is only a sentence (our own checks).
#[derive(Debug)]
struct Reason(String);

impl fmt::Display for Reason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Reason {}

impl BusError {
    /// `context` failed because of `cause` (an iceoryx2 error).
    pub(crate) fn new(
        context: impl Into<String>,
        cause: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        BusError {
            context: context.into(),
            cause: Arc::new(cause),
        }
    }

    /// `context` failed for `reason` (one of our own checks).
    pub(crate) fn refused(context: impl Into<String>, reason: impl Into<String>) -> Self {
        BusError::new(context, Reason(reason.into()))
    }

    /// The underlying error (iceoryx2's, or our reason).
    pub fn cause(&self) -> &(dyn std::error::Error + Send + Sync + 'static) {
        self.cause.as_ref()
    }
}

impl fmt::Display for BusError {
    /// `context: cause` on one line (the cause is part of the message, so it is not repeated
    /// as a `source`).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.context, self.cause)
    }
}

impl std::error::Error for BusError {}
