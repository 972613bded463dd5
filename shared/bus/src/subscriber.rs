//! Typed subscriber: drain copies of the payloads, learn about publishers coming and going.

use crate::{BusError, Topic};
use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::*;
use std::cell::{Cell, RefCell};
use trolley_msgs::Message;

/// Most distinct publishers a subscriber tells apart between two [`Subscriber::publishers`]
/// (room reserved up front: the receive path never allocates).
const MAX_ORIGINS: usize = 8;

/// What one [`Subscriber::drain`] found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Drained {
    /// Samples handed to the callback.
    pub samples: usize,
    /// Samples lost to queue overflow, from gaps in `header.seq` of one publisher.
    pub lost: u64,
    /// A publisher appeared (created) since the last drain.
    pub publisher_created: bool,
    /// A publisher went away cleanly, or a dead one was cleaned up.
    pub publisher_gone: bool,
}

/// Receives `T` on one topic. All methods take `&self`, so a subscriber can stay attached to a
/// WaitSet (see [`crate::wait`]) while its callback drains it.
pub struct Subscriber<T: Message> {
    topic: Topic,
    port: IoxSubscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    received: Cell<u64>,
    lost: Cell<u64>,
    last_seq: Cell<Option<u64>>,
    /// The publishers samples came from since [`Subscriber::publishers`] was last asked.
    origins: RefCell<Vec<UniquePublisherId>>,
}

impl<T: Message> Subscriber<T> {
    pub(crate) fn new(
        topic: Topic,
        port: IoxSubscriber<ipc::Service, T, ()>,
        listener: Listener<ipc::Service>,
    ) -> Self {
        Subscriber {
            topic,
            port,
            listener,
            received: Cell::new(0),
            lost: Cell::new(0),
            last_seq: Cell::new(None),
            origins: RefCell::new(Vec::with_capacity(MAX_ORIGINS)),
        }
    }

    /// The distinct publishers samples came from since the last call (at most
    /// 8): more than one on a driver's topic is a second driver, a replay or a
    /// test publishing beside it.
    pub fn publishers(&self) -> usize {
        let mut o = self.origins.borrow_mut();
        let n = o.len();
        o.clear();
        n
    }

    /// The topic.
    pub fn topic(&self) -> Topic {
        self.topic
    }

    /// The event listener (attach it to a WaitSet).
    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }

    /// Samples received so far.
    pub fn received(&self) -> u64 {
        self.received.get()
    }

    /// Samples lost so far (sequence gaps; a restarted publisher starts a new sequence).
    pub fn lost(&self) -> u64 {
        self.lost.get()
    }

    /// Consumes pending notifications and hands every waiting sample, oldest first, to `f`.
    /// Never blocks.
    pub fn drain(&self, f: impl FnMut(&T)) -> Result<Drained, BusError> {
        let events = self.consume_notifications();
        let samples = self.drain_samples(f)?;
        Ok(Drained {
            publisher_created: events.publisher_created,
            publisher_gone: events.publisher_gone,
            ..samples
        })
    }

    /// Consumes the pending notifications only (one system call), reporting publishers that
    /// came or went.
    pub fn consume_notifications(&self) -> Drained {
        let mut out = Drained::default();
        let _ = self.listener.try_wait(|ev| match ev.id.as_value() {
            crate::topics::EVENT_PUBLISHER_CREATED => out.publisher_created = true,
            crate::topics::EVENT_PUBLISHER_DROPPED | crate::topics::EVENT_PUBLISHER_DEAD => {
                out.publisher_gone = true
            }
            _ => {}
        });
        if out.publisher_created || out.publisher_gone {
            // A new publisher numbers from 0 again: do not count that as loss.
            self.last_seq.set(None);
        }
        out
    }

    /// Hands every waiting sample, oldest first, to `f`, leaving the notifications pending
    /// (shared memory only, no system call). Never blocks.
    pub fn drain_samples(&self, mut f: impl FnMut(&T)) -> Result<Drained, BusError> {
        let mut out = Drained::default();
        loop {
            let sample = self
                .port
                .receive()
                .map_err(|e| BusError::new(format!("receive on {}", self.topic), e))?;
            let Some(sample) = sample else { break };
            let origin = sample.origin();
            {
                let mut o = self.origins.borrow_mut();
                if o.len() < MAX_ORIGINS && !o.contains(&origin) {
                    o.push(origin);
                }
            }
            let msg: &T = sample.payload();
            let seq = msg.header().seq;
            match self.last_seq.get() {
                Some(prev) if seq > prev + 1 => out.lost += seq - prev - 1,
                _ => {}
            }
            self.last_seq.set(Some(seq));
            f(msg);
            out.samples += 1;
        }
        self.received.set(self.received.get() + out.samples as u64);
        self.lost.set(self.lost.get() + out.lost);
        Ok(out)
    }

    /// Drains and returns only the newest sample, if any arrived.
    pub fn latest(&self) -> Result<Option<T>, BusError> {
        let mut last = None;
        self.drain(|m| last = Some(*m))?;
        Ok(last)
    }
}
