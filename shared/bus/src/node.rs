//! A process's presence on the bus: one iceoryx2 node, and the services it opens.

use crate::error::Permission;
use crate::topics::{
    EVENT_ID_MAX, EVENT_PUBLISHER_CREATED, EVENT_PUBLISHER_DEAD, EVENT_PUBLISHER_DROPPED,
    SAFE_OVERFLOW, Topic, TopicVisitor,
};
use crate::{BusConfig, BusError, Publisher, Subscriber};
use iceoryx2::node::NodeState;
use iceoryx2::port::event_id::EventId;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use std::time::Duration;
use trolley_msgs::Message;

/// How often port creation is retried while a crashed predecessor is still being cleaned up.
const PORT_RETRIES: u32 = 20;
const PORT_RETRY_PAUSE: Duration = Duration::from_millis(25);

/// One process's node on the bus.
///
/// Creating it cleans up the resources of dead nodes (a SIGKILLed driver that is restarted comes
/// back by itself). iceoryx2's own signal handling is disabled: [`crate::process::Shutdown`]
/// owns SIGINT/SIGTERM.
pub struct Bus {
    node: Node<ipc::Service>,
    config: BusConfig,
    iox_config: Config,
}

/// Counts of nodes seen by [`Bus::cleanup_dead_nodes`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NodeCensus {
    /// Nodes alive.
    pub alive: usize,
    /// Dead nodes found.
    pub dead: usize,
    /// Dead nodes whose resources were removed now.
    pub cleaned: u64,
}

impl Bus {
    /// Joins the domain of `config` as node `name` (e.g. `vn300`, `estimator`), after checking
    /// that the root path is this user's alone ([`BusConfig::secure_root`]).
    pub fn open(name: &str, config: &BusConfig) -> Result<Bus, BusError> {
        config.secure_root()?;
        let iox_config = config.iceoryx2()?;
        let node_name =
            NodeName::new(name).map_err(|e| BusError::new(format!("node name {name:?}"), e))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&iox_config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| BusError::of(format!("create node {name:?}"), e))?;
        Ok(Bus {
            node,
            config: config.clone(),
            iox_config,
        })
    }

    /// The domain this bus lives in.
    pub fn config(&self) -> &BusConfig {
        &self.config
    }

    /// Removes resources of dead nodes now (call about once a second in long-running consumers)
    /// and counts the nodes of the domain.
    pub fn cleanup_dead_nodes(&self) -> NodeCensus {
        let mut census = NodeCensus::default();
        let _ = Node::<ipc::Service>::list(&self.iox_config, |state| {
            match state {
                NodeState::Alive(_) => census.alive += 1,
                NodeState::Dead(_) => census.dead += 1,
                _ => {}
            }
            CallbackProgression::Continue
        });
        if census.dead > 0 {
            census.cleaned = self.node.try_cleanup_dead_nodes().cleanups;
        }
        census
    }

    /// How many nodes of the domain are alive and belong to a process of this executable name
    /// (e.g. `iox2-link-tunnel-zenoh`: is the link attached to this domain?).
    pub fn alive_nodes_of(&self, executable: &str) -> usize {
        use iceoryx2::node::NodeView;
        let mut n = 0;
        let _ = Node::<ipc::Service>::list(&self.iox_config, |state| {
            if let NodeState::Alive(view) = state
                && let Some(details) = view.details()
                && details.executable().as_bytes() == executable.as_bytes()
            {
                n += 1;
            }
            CallbackProgression::Continue
        });
        n
    }

    /// A typed publisher on `topic`; the payload type must be the topic's.
    pub fn publisher<T: Message>(&self, topic: Topic) -> Result<Publisher<T>, BusError> {
        check_type::<T>(topic)?;
        let (data, events) = self.open_service::<T>(topic)?;
        let what = format!("publisher on {topic}");
        let publisher = self.retry(&what, || data.publisher_builder().create())?;
        let notifier = self.retry(&what, || {
            events
                .notifier_builder()
                .default_event_id(EventId::new(crate::topics::EVENT_DATA))
                .create()
        })?;
        Ok(Publisher::new(topic, publisher, notifier))
    }

    /// A typed subscriber on `topic`; the payload type must be the topic's. It receives the last
    /// sample at once when the publisher keeps history (every topic does).
    pub fn subscriber<T: Message>(&self, topic: Topic) -> Result<Subscriber<T>, BusError> {
        check_type::<T>(topic)?;
        let (data, events) = self.open_service::<T>(topic)?;
        let what = format!("subscriber on {topic}");
        let subscriber = self.retry(&what, || data.subscriber_builder().create())?;
        let listener = self.retry(&what, || events.listener_builder().create())?;
        Ok(Subscriber::new(topic, subscriber, listener))
    }

    /// Publisher and subscriber counts of `topic`'s service, when it exists.
    pub fn port_counts(&self, topic: Topic) -> Option<(usize, usize)> {
        struct Counts<'a>(&'a Bus);
        impl TopicVisitor for Counts<'_> {
            type Output = Option<(usize, usize)>;
            fn visit<T: Message>(self, topic: Topic) -> Self::Output {
                let name = ServiceName::new(&self.0.config.service_name(topic)).ok()?;
                let svc = self
                    .0
                    .node
                    .service_builder(&name)
                    .publish_subscribe::<T>()
                    .open()
                    .ok()?;
                let d = svc.dynamic_config();
                Some((d.number_of_publishers(), d.number_of_subscribers()))
            }
        }
        topic.visit(Counts(self))
    }

    /// Names and messaging patterns of every service that exists in the domain.
    pub fn list_services(&self) -> Result<Vec<(String, String)>, BusError> {
        let mut out = Vec::new();
        ipc::Service::list(&self.iox_config, |details| {
            let s = &details.static_details;
            // The pattern's name without its settings ("Event", "PublishSubscribe", …).
            let pattern = format!("{:?}", s.messaging_pattern());
            let pattern = pattern.split('(').next().unwrap_or_default().to_string();
            out.push((s.name().to_string(), pattern));
            CallbackProgression::Continue
        })
        .map_err(|e| BusError::new("list services", e))?;
        out.sort();
        out.dedup();
        Ok(out)
    }

    #[allow(clippy::type_complexity)]
    fn open_service<T: Message>(
        &self,
        topic: Topic,
    ) -> Result<
        (
            publish_subscribe::PortFactory<ipc::Service, T, ()>,
            event::PortFactory<ipc::Service>,
        ),
        BusError,
    > {
        let s = topic.settings();
        let name = ServiceName::new(&self.config.service_name(topic))
            .map_err(|e| BusError::new(format!("service name {topic}"), e))?;
        let data = self.retry(&format!("open service {topic}"), || {
            self.node
                .service_builder(&name)
                .publish_subscribe::<T>()
                .history_size(s.history)
                .subscriber_max_buffer_size(s.buffer)
                .subscriber_max_borrowed_samples(s.borrowed)
                .max_publishers(s.max_publishers)
                .max_subscribers(s.max_subscribers)
                .max_nodes(s.max_nodes)
                .enable_safe_overflow(SAFE_OVERFLOW)
                .open_or_create()
        })?;
        let events = self.retry(&format!("open event service {topic}"), || {
            self.node
                .service_builder(&name)
                .event()
                .max_notifiers(s.events().max_notifiers)
                .max_listeners(s.events().max_listeners)
                .max_nodes(s.events().max_nodes)
                .event_id_max_value(EVENT_ID_MAX)
                .notifier_created_event(EventId::new(EVENT_PUBLISHER_CREATED))
                .notifier_dropped_event(EventId::new(EVENT_PUBLISHER_DROPPED))
                .notifier_dead_event(EventId::new(EVENT_PUBLISHER_DEAD))
                .open_or_create()
        })?;
        Ok((data, events))
    }

    /// Runs `f` until it succeeds, cleaning up dead nodes between tries: right after a crash a
    /// dead port may still hold a slot, or a service may be half-created by a racing process.
    fn retry<R, E: Permission + std::error::Error + Send + Sync + 'static>(
        &self,
        what: &str,
        mut f: impl FnMut() -> Result<R, E>,
    ) -> Result<R, BusError> {
        let mut last = None;
        for attempt in 0..PORT_RETRIES {
            match f() {
                Ok(r) => return Ok(r),
                Err(e) => {
                    tracing::debug!(attempt, error = ?e, "{what} failed, retrying");
                    last = Some(e);
                    self.node.try_cleanup_dead_nodes();
                    std::thread::sleep(PORT_RETRY_PAUSE);
                }
            }
        }
        Err(BusError::of(what, last.expect("at least one attempt")))
    }
}

fn check_type<T: Message>(topic: Topic) -> Result<(), BusError> {
    if T::TYPE_NAME == topic.type_name() {
        Ok(())
    } else {
        Err(BusError::refused(
            format!("topic {topic}"),
            format!("carries {}, not {}", topic.type_name(), T::TYPE_NAME),
        ))
    }
}
