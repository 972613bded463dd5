//! What iceoryx2's Zenoh link (`iox2-link-tunnel-zenoh`) needs to carry a domain's topics to
//! other hosts: the domain's iceoryx2 configuration, the allow list, and the wake services.
//!
//! The link reads its iceoryx2 configuration from a file (`config/iceoryx2.toml` in its working
//! directory first), and on the receiving host it creates every mirrored service with that
//! file's *defaults*. Every trolley process opens services with the settings of
//! [`crate::topics`], and iceoryx2 lets it open an existing service only when the service offers
//! at least what it asks for, so the defaults here are the largest of the table.

use crate::topics::{
    EVENT_ID_MAX, EVENT_PUBLISHER_CREATED, EVENT_PUBLISHER_DEAD, EVENT_PUBLISHER_DROPPED,
    SAFE_OVERFLOW, Topic,
};
use crate::{BusConfig, BusError};
use iceoryx2::config::Config;

/// Which topics the link carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LinkTopics {
    /// The pose and every process's health (the default: what a second computer acts on).
    #[default]
    PoseAndHealth,
    /// Also the raw inputs: IMU, GNSS, INS and the vehicle state (opt-in: ≈ 200 messages/s).
    WithRaw,
}

impl LinkTopics {
    /// The topics carried, health as one entry per process.
    pub fn topics(self) -> Vec<Topic> {
        Topic::all()
            .into_iter()
            .filter(|t| match self {
                LinkTopics::PoseAndHealth => matches!(t, Topic::Pose | Topic::Health(_)),
                LinkTopics::WithRaw => true,
            })
            .collect()
    }

    /// The link's `--allow` patterns: each carried topic under the plain name and under any
    /// vehicle namespace (`*/trolley/estimator/pose`), so that one host can gather a fleet.
    pub fn allow_list(self) -> Vec<String> {
        let mut names: Vec<String> = match self {
            LinkTopics::PoseAndHealth => {
                vec![Topic::Pose.service_name(), "trolley/*/health".to_string()]
            }
            LinkTopics::WithRaw => vec!["trolley/*".to_string()],
        };
        let namespaced: Vec<String> = names.iter().map(|n| format!("*/{n}")).collect();
        names.extend(namespaced);
        names
    }
}

/// The event services of `domain` the link should wake on (`--listener`): those of the carried
/// topics that stream, so that a sample leaves as soon as it is published instead of at the
/// next poll. Every trolley publisher notifies the event service of its topic's own name.
pub fn wake_services(domain: &BusConfig, topics: LinkTopics) -> Vec<String> {
    topics
        .topics()
        .into_iter()
        .filter(|t| !matches!(t, Topic::Health(_) | Topic::Status))
        .map(|t| domain.service_name(t))
        .collect()
}

/// The iceoryx2 configuration of the link in `domain`: the domain's prefix and root, and
/// service defaults every trolley opener accepts (the largest settings of the topic table,
/// safe overflow on, the same event ids).
pub fn link_iceoryx2(domain: &BusConfig) -> Result<Config, BusError> {
    let mut config = domain.iceoryx2()?;
    let all = Topic::all();
    let largest = |f: &dyn Fn(Topic) -> usize| all.iter().map(|t| f(*t)).max().unwrap_or(1);
    let ps = &mut config.defaults.publish_subscribe;
    ps.publisher_history_size = largest(&|t| t.settings().history);
    ps.subscriber_max_buffer_size = largest(&|t| t.settings().buffer);
    ps.subscriber_max_borrowed_samples = largest(&|t| t.settings().borrowed);
    ps.max_publishers = largest(&|t| t.settings().max_publishers);
    ps.max_subscribers = largest(&|t| t.settings().max_subscribers);
    ps.max_nodes = largest(&|t| t.settings().max_nodes);
    ps.enable_safe_overflow = SAFE_OVERFLOW;
    let ev = &mut config.defaults.event;
    ev.max_notifiers = largest(&|t| t.settings().events().max_notifiers);
    ev.max_listeners = largest(&|t| t.settings().events().max_listeners);
    ev.max_nodes = largest(&|t| t.settings().events().max_nodes);
    ev.event_id_max_value = EVENT_ID_MAX;
    ev.notifier_created_event = Some(EVENT_PUBLISHER_CREATED);
    ev.notifier_dropped_event = Some(EVENT_PUBLISHER_DROPPED);
    ev.notifier_dead_event = Some(EVENT_PUBLISHER_DEAD);
    Ok(config)
}

/// [`link_iceoryx2`] as the TOML file the link reads (`config/iceoryx2.toml`).
#[cfg(feature = "process")]
pub fn link_iceoryx2_toml(domain: &BusConfig) -> Result<String, BusError> {
    let config = link_iceoryx2(domain)?;
    let text = toml::to_string(&config)
        .map_err(|e| BusError::new("write the link's iceoryx2 configuration", e))?;
    Ok(format!(
        "# iceoryx2 configuration of the Zenoh link for the trolley domain {:?}, written by\n\
         # `trolley link config`: the domain's prefix and root, and defaults that every trolley\n\
         # service accepts (the link creates the services it mirrors with these).\n{text}",
        domain.prefix
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::prelude::{FilePath, SemanticString};

    fn admits(patterns: &[String], name: &str) -> bool {
        // The link's rule: '*' matches any run of characters, '?' one.
        fn glob(p: &[u8], s: &[u8]) -> bool {
            match (p.first(), s.first()) {
                (None, None) => true,
                (Some(b'*'), _) => glob(&p[1..], s) || (!s.is_empty() && glob(p, &s[1..])),
                (Some(b'?'), Some(_)) => glob(&p[1..], &s[1..]),
                (Some(a), Some(b)) if a == b => glob(&p[1..], &s[1..]),
                _ => false,
            }
        }
        patterns.iter().any(|p| glob(p.as_bytes(), name.as_bytes()))
    }

    #[test]
    fn the_allow_list_carries_pose_and_health_of_any_vehicle_and_raw_only_when_asked() {
        let plain = BusConfig::default();
        let cart = BusConfig {
            namespace: Some("cart2".into()),
            ..BusConfig::default()
        };
        for domain in [&plain, &cart] {
            for t in Topic::all() {
                let name = domain.service_name(t);
                let wanted = matches!(t, Topic::Pose | Topic::Health(_));
                assert_eq!(
                    admits(&LinkTopics::PoseAndHealth.allow_list(), &name),
                    wanted,
                    "{name}"
                );
                assert!(admits(&LinkTopics::WithRaw.allow_list(), &name), "{name}");
            }
        }
        assert!(!admits(&LinkTopics::WithRaw.allow_list(), "other/thing"));
        assert_eq!(
            wake_services(&cart, LinkTopics::PoseAndHealth),
            vec!["cart2/trolley/estimator/pose"]
        );
    }

    #[cfg(feature = "process")]
    #[test]
    fn the_link_file_reads_back_as_the_same_configuration() {
        let domain = BusConfig {
            prefix: "cart_".into(),
            root: Some("/run/trolley/".into()),
            namespace: None,
        };
        let text = link_iceoryx2_toml(&domain).unwrap();
        let dir = std::env::temp_dir().join(format!("trolley-link-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("iceoryx2.toml");
        std::fs::write(&file, &text).unwrap();
        let path = FilePath::new(file.to_str().unwrap().as_bytes()).unwrap();
        let read = Config::from_file(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(read, link_iceoryx2(&domain).unwrap());
        assert_eq!(read.global.prefix.as_bytes(), b"cart_");
        for t in Topic::all() {
            let s = t.settings();
            let ps = &read.defaults.publish_subscribe;
            assert!(ps.publisher_history_size >= s.history, "{t}");
            assert!(ps.subscriber_max_buffer_size >= s.buffer, "{t}");
            assert!(ps.max_subscribers >= s.max_subscribers, "{t}");
            assert!(
                read.defaults.event.max_listeners >= s.events().max_listeners,
                "{t}"
            );
        }
    }
}
