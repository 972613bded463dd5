//! Errors of the bus layer.

use iceoryx2::node::NodeCreationFailure;
use iceoryx2::port::listener::ListenerCreateError;
use iceoryx2::port::notifier::NotifierCreateError;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::service::builder::event::{EventCreateError, EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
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
    /// `context` failed because of `cause` (an error that says nothing of permissions).
    pub(crate) fn new(
        context: impl Into<String>,
        cause: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        BusError {
            context: context.into(),
            cause: Arc::new(cause),
            permission: false,
        }
    }

    /// `context` failed because of the iceoryx2 error `cause`, whose variant says whether the
    /// files were another user's ([`Permission`]).
    pub(crate) fn of<E: Permission + std::error::Error + Send + Sync + 'static>(
        context: impl Into<String>,
        cause: E,
    ) -> Self {
        BusError {
            permission: cause.denied(),
            ..BusError::new(context, cause)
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

/// What an iceoryx2 error says about permissions, read from its variant: iceoryx2's files are
/// owner-only, and a domain another user made is refused with `InsufficientPermissions`.
pub(crate) trait Permission {
    /// The process may not use the domain's files.
    fn denied(&self) -> bool {
        false
    }
}

impl Permission for NodeCreationFailure {
    fn denied(&self) -> bool {
        matches!(self, NodeCreationFailure::InsufficientPermissions)
    }
}

impl Permission for PublishSubscribeOpenOrCreateError {
    fn denied(&self) -> bool {
        matches!(
            self,
            PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                PublishSubscribeOpenError::InsufficientPermissions
            ) | PublishSubscribeOpenOrCreateError::PublishSubscribeCreateError(
                PublishSubscribeCreateError::InsufficientPermissions
            )
        )
    }
}

impl Permission for EventOpenOrCreateError {
    fn denied(&self) -> bool {
        matches!(
            self,
            EventOpenOrCreateError::EventOpenError(EventOpenError::InsufficientPermissions)
                | EventOpenOrCreateError::EventCreateError(
                    EventCreateError::InsufficientPermissions
                )
        )
    }
}

/// Port creation fails for want of slots or memory, not permissions (those are the service's).
impl Permission for PublisherCreateError {}
impl Permission for SubscriberCreateError {}
impl Permission for ListenerCreateError {}
impl Permission for NotifierCreateError {}

impl fmt::Display for BusError {
    /// `context: cause` on one line (the cause is part of the message, so it is not repeated
    /// as a `source`).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.context, self.cause)
    }
}

impl std::error::Error for BusError {}

#[cfg(test)]
mod permission_tests {
    use super::*;

    #[test]
    fn permission_is_read_from_the_variant_not_the_text() {
        let denied = BusError::of("create node", NodeCreationFailure::InsufficientPermissions);
        assert!(denied.is_permission_denied());
        let other = BusError::of("create node", NodeCreationFailure::InternalError);
        assert!(!other.is_permission_denied());
        let nested = PublishSubscribeOpenOrCreateError::PublishSubscribeCreateError(
            PublishSubscribeCreateError::InsufficientPermissions,
        );
        assert!(BusError::of("open service", nested).is_permission_denied());
        let event = EventOpenOrCreateError::EventOpenError(EventOpenError::DoesNotExist);
        assert!(!BusError::of("open event service", event).is_permission_denied());
    }
}
