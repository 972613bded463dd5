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
    permission: bool,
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
        // iceoryx2 reports file-permission failures as `…InsufficientPermissions` variants.
        let permission = format!("{cause:?}").contains("InsufficientPermissions");
        BusError {
            context: context.into(),
            cause: Arc::new(cause),
            permission,
        }
    }

    /// `context` failed because of `cause`: for layers above the bus (the client library) that
    /// drive iceoryx2 objects of their own.
    pub fn from_cause(
        context: impl Into<String>,
        cause: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        BusError::new(context, cause)
    }

    /// `context` failed for `reason` (one of our own checks).
    pub(crate) fn refused(context: impl Into<String>, reason: impl Into<String>) -> Self {
        BusError::new(context, Reason(reason.into()))
    }

    /// `context` is not this user's to use (another user owns the domain's files).
    pub(crate) fn permission(context: impl Into<String>, reason: impl Into<String>) -> Self {
        BusError {
            permission: true,
            ..BusError::refused(context, reason)
        }
    }

    /// True when the cause is file ownership or permissions: the domain belongs to another user
    /// (iceoryx2's files are owner-only; run as the user that runs the services).
    pub fn is_permission_denied(&self) -> bool {
        self.permission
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
