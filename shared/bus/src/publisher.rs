//! Typed publisher: loan, write in place, stamp, send, notify.

use crate::{BusError, Topic};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use trolley_msgs::Message;

/// Publishes `T` on one topic. Sets `header.seq` (0, 1, 2, … per publisher) and notifies every
/// listener after each send, so subscribers wake without polling.
pub struct Publisher<T: Message> {
    topic: Topic,
    port: IoxPublisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    seq: u64,
}

impl<T: Message> Publisher<T> {
    pub(crate) fn new(
        topic: Topic,
        port: IoxPublisher<ipc::Service, T, ()>,
        notifier: Notifier<ipc::Service>,
    ) -> Self {
        Publisher {
            topic,
            port,
            notifier,
            seq: 0,
        }
    }

    /// The topic.
    pub fn topic(&self) -> Topic {
        self.topic
    }

    /// Samples published so far (the next `seq`).
    pub fn published(&self) -> u64 {
        self.seq
    }

    /// Publishes a copy of `msg` (with `header.seq` set); returns the number of subscribers
    /// it reached.
    pub fn publish(&mut self, msg: &T) -> Result<usize, BusError> {
        self.publish_with(|slot| *slot = *msg)
    }

    /// Publishes a sample written in place in shared memory: `fill` gets a default-initialised
    /// payload to write into; `header.seq` is set afterwards.
    pub fn publish_with(&mut self, fill: impl FnOnce(&mut T)) -> Result<usize, BusError> {
        let mut sample = self
            .port
            .loan()
            .map_err(|e| BusError::new(format!("loan on {}", self.topic), e))?;
        let payload = sample.payload_mut();
        fill(payload);
        payload.header_mut().seq = self.seq;
        let delivered = sample
            .send()
            .map_err(|e| BusError::new(format!("send on {}", self.topic), e))?;
        self.seq += 1;
        // A failed notify only delays the wake-up of a subscriber until its next deadline/tick;
        // the sample itself is delivered.
        if let Err(e) = self.notifier.notify() {
            tracing::debug!(topic = %self.topic, error = ?e, "notify failed");
        }
        Ok(delivered)
    }

    /// Connects new subscribers and hands them the history now, without sending. Idle
    /// publishers call this periodically so that late subscribers get the last sample at once.
    pub fn update_connections(&self) {
        let _ = self.port.update_connections();
    }
}
