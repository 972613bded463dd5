//! The service table: every topic of trolley, its payload type and its iceoryx2 settings.
//!
//! Whoever creates an iceoryx2 service fixes its settings, and every opener must ask for
//! compatible ones, so all processes take them from here and nowhere else.

use std::fmt;
use std::str::FromStr;
use trolley_msgs::{
    EstimatorStatus, GnssFix, Health, ImuSample, InsSolution, Message, Pose, VehicleState,
};

/// The processes that publish health.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ProcessName {
    /// `trolley-vn300`.
    Vn300,
    /// `trolley-pacmod`.
    Pacmod,
    /// `trolley-estimator`.
    Estimator,
    /// `trolley sim`.
    Sim,
    /// `trolley demo`, the supervisor.
    Demo,
    /// `trolley-foxglove`, the live view.
    Foxglove,
}

impl ProcessName {
    /// Every process, in table order.
    pub const ALL: [ProcessName; 6] = [
        ProcessName::Vn300,
        ProcessName::Pacmod,
        ProcessName::Estimator,
        ProcessName::Sim,
        ProcessName::Demo,
        ProcessName::Foxglove,
    ];

    /// The short name used in service names and node names.
    pub fn as_str(self) -> &'static str {
        match self {
            ProcessName::Vn300 => "vn300",
            ProcessName::Pacmod => "pacmod",
            ProcessName::Estimator => "estimator",
            ProcessName::Sim => "sim",
            ProcessName::Demo => "demo",
            ProcessName::Foxglove => "foxglove",
        }
    }
}

/// A trolley topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// `trolley/vn300/imu`: [`ImuSample`].
    Imu,
    /// `trolley/vn300/gnss`: [`GnssFix`] (both receivers; `header.source` tells which).
    Gnss,
    /// `trolley/vn300/ins`: [`InsSolution`].
    Ins,
    /// `trolley/pacmod/vehicle`: [`VehicleState`].
    Vehicle,
    /// `trolley/estimator/pose`: [`Pose`].
    Pose,
    /// `trolley/<process>/health`: [`Health`].
    Health(ProcessName),
    /// `trolley/estimator/status`: [`EstimatorStatus`] — what the estimator did with each input
    /// stream and each kind of update, once a second beside its health.
    Status,
}

/// The iceoryx2 settings of one service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceSettings {
    /// Samples kept for late subscribers (1: a late subscriber gets the last sample at once).
    pub history: usize,
    /// Per-subscriber queue; with safe overflow the oldest sample is dropped when full.
    pub buffer: usize,
    /// Samples a subscriber may hold at once (we copy payloads out, so 2 is plenty).
    pub borrowed: usize,
    /// Publisher ports (4: the publisher and the Zenoh link, which publishes on every service
    /// it bridges, each perhaps beside its dead predecessor until cleanup after a restart).
    pub max_publishers: usize,
    /// Subscriber ports.
    pub max_subscribers: usize,
    /// Nodes that may open the service.
    pub max_nodes: usize,
}

impl ServiceSettings {
    const fn stream(buffer: usize, max_subscribers: usize) -> Self {
        ServiceSettings {
            history: 1,
            buffer,
            borrowed: 2,
            max_publishers: 4,
            max_subscribers,
            max_nodes: max_subscribers + 4,
        }
    }
}

/// The limits of a topic's event service (the "new data" wake-ups beside its samples).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventSettings {
    /// Notifier ports: one per publisher, two spare for a restart's overlap.
    pub max_notifiers: usize,
    /// Listener ports: one per subscriber, two spare (the Zenoh link's wake listener).
    pub max_listeners: usize,
    /// Nodes that may open the event service.
    pub max_nodes: usize,
}

impl ServiceSettings {
    /// The limits of the event service that goes with this publish-subscribe service.
    pub const fn events(&self) -> EventSettings {
        EventSettings {
            max_notifiers: self.max_publishers + 2,
            max_listeners: self.max_subscribers + 2,
            max_nodes: self.max_nodes + 4,
        }
    }
}

/// Safe overflow is always on: a subscriber that stops reading (or died) never blocks a publisher.
pub const SAFE_OVERFLOW: bool = true;

/// Event id of "new data" notifications.
pub const EVENT_DATA: usize = 0;
/// Event id sent when a publisher's notifier is created.
pub const EVENT_PUBLISHER_CREATED: usize = 1;
/// Event id sent when a publisher's notifier is dropped.
pub const EVENT_PUBLISHER_DROPPED: usize = 2;
/// Event id sent when a dead publisher's node is cleaned up.
pub const EVENT_PUBLISHER_DEAD: usize = 3;
/// Largest event id (keep small: the listener's bitset cost grows with it).
pub const EVENT_ID_MAX: usize = 4;

impl Topic {
    /// Every topic, in table order.
    pub fn all() -> Vec<Topic> {
        let mut v = vec![
            Topic::Imu,
            Topic::Gnss,
            Topic::Ins,
            Topic::Vehicle,
            Topic::Pose,
        ];
        v.extend(ProcessName::ALL.iter().map(|p| Topic::Health(*p)));
        v.push(Topic::Status);
        v
    }

    /// The iceoryx2 service name (contract: `docs/interfaces.md#5-bus-topics`).
    pub fn service_name(self) -> String {
        match self {
            Topic::Imu => "trolley/vn300/imu".into(),
            Topic::Gnss => "trolley/vn300/gnss".into(),
            Topic::Ins => "trolley/vn300/ins".into(),
            Topic::Vehicle => "trolley/pacmod/vehicle".into(),
            Topic::Pose => "trolley/estimator/pose".into(),
            Topic::Health(p) => format!("trolley/{}/health", p.as_str()),
            Topic::Status => "trolley/estimator/status".into(),
        }
    }

    /// The payload's versioned type name.
    pub fn type_name(self) -> &'static str {
        match self {
            Topic::Imu => ImuSample::TYPE_NAME,
            Topic::Gnss => GnssFix::TYPE_NAME,
            Topic::Ins => InsSolution::TYPE_NAME,
            Topic::Vehicle => VehicleState::TYPE_NAME,
            Topic::Pose => Pose::TYPE_NAME,
            Topic::Health(_) => Health::TYPE_NAME,
            Topic::Status => EstimatorStatus::TYPE_NAME,
        }
    }

    /// Nominal publish rate, Hz (used for deadlines and staleness); health is 1 Hz.
    pub fn nominal_rate_hz(self) -> f64 {
        match self {
            Topic::Imu => 100.0,
            Topic::Gnss => 10.0, // 5 Hz per receiver, two receivers
            Topic::Ins => 50.0,
            Topic::Vehicle => 30.0,
            Topic::Pose => 100.0,
            Topic::Health(_) | Topic::Status => 1.0,
        }
    }

    /// The service's settings: the table.
    pub fn settings(self) -> ServiceSettings {
        match self {
            // IMU can run at up to 800 Hz; 64 slots cover 80 ms of a stalled estimator at 800 Hz.
            Topic::Imu => ServiceSettings::stream(64, 8),
            Topic::Gnss => ServiceSettings::stream(16, 8),
            Topic::Ins => ServiceSettings::stream(32, 8),
            Topic::Vehicle => ServiceSettings::stream(32, 8),
            // The pose has many readers (controller, recorder, CLI tools); each wants the newest.
            Topic::Pose => ServiceSettings::stream(16, 16),
            Topic::Health(_) | Topic::Status => ServiceSettings::stream(4, 8),
        }
    }
}

impl fmt::Display for Topic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.service_name())
    }
}

/// A name that is not in the service table.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownTopic(pub String);

impl fmt::Display for UnknownTopic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let known: Vec<String> = Topic::all().iter().map(|t| t.service_name()).collect();
        write!(
            f,
            "unknown topic {:?} (known: {})",
            self.0,
            known.join(", ")
        )
    }
}

impl std::error::Error for UnknownTopic {}

impl FromStr for Topic {
    type Err = UnknownTopic;

    /// Accepts the full service name (`trolley/vn300/imu`) or its short form without the
    /// `trolley/` prefix (`vn300/imu`).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let full = if s.starts_with("trolley/") {
            s.to_string()
        } else {
            format!("trolley/{s}")
        };
        Topic::all()
            .into_iter()
            .find(|t| t.service_name() == full)
            .ok_or_else(|| UnknownTopic(s.to_string()))
    }
}

/// Generic code over a topic's payload type: `topic.visit(v)` calls `v.visit::<T>()` with the
/// topic's type `T` (used by `trolley echo`, `hz`, `record`).
pub trait TopicVisitor {
    /// What the visit returns.
    type Output;
    /// Called with the topic's payload type.
    fn visit<T: Message>(self, topic: Topic) -> Self::Output;
}

impl Topic {
    /// Calls `v` with this topic's payload type.
    pub fn visit<V: TopicVisitor>(self, v: V) -> V::Output {
        match self {
            Topic::Imu => v.visit::<ImuSample>(self),
            Topic::Gnss => v.visit::<GnssFix>(self),
            Topic::Ins => v.visit::<InsSolution>(self),
            Topic::Vehicle => v.visit::<VehicleState>(self),
            Topic::Pose => v.visit::<Pose>(self),
            Topic::Health(_) => v.visit::<Health>(self),
            Topic::Status => v.visit::<EstimatorStatus>(self),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_match_the_contract() {
        let names: Vec<String> = Topic::all().iter().map(|t| t.service_name()).collect();
        for n in [
            "trolley/vn300/imu",
            "trolley/vn300/gnss",
            "trolley/vn300/ins",
            "trolley/pacmod/vehicle",
            "trolley/estimator/pose",
            "trolley/vn300/health",
            "trolley/pacmod/health",
            "trolley/estimator/health",
            "trolley/estimator/status",
        ] {
            assert!(names.iter().any(|x| x == n), "{n} missing");
        }
    }

    #[test]
    fn parse_round_trips_and_rejects_unknown() {
        for t in Topic::all() {
            assert_eq!(t.service_name().parse::<Topic>().unwrap(), t);
        }
        assert_eq!("estimator/pose".parse::<Topic>().unwrap(), Topic::Pose);
        let e = "trolley/nope".parse::<Topic>().unwrap_err();
        assert!(e.to_string().contains("trolley/nope"));
    }

    #[test]
    fn every_topic_keeps_history_and_safe_overflow() {
        for t in Topic::all() {
            let s = t.settings();
            assert!(
                s.history >= 1,
                "{t}: a late subscriber must get the last sample"
            );
            assert!(s.buffer >= s.history);
        }
        // That a stalled subscriber never blocks a publisher (`SAFE_OVERFLOW`) is shown by
        // `tests/tests/bus_processes.rs`, with a SIGSTOPped subscriber.
    }
}
