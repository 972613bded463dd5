//! Joining the bus domain and opening readers.

use crate::Reader;
use std::fmt;
use trolley_bus::{Bus, BusConfig, BusError, Topic};
use trolley_msgs::{Message, Pose};

/// What went wrong while joining the bus or reading from it.
///
/// ```no_run
/// match trolley_client::Client::join("controller") {
///     Ok(_) => {}
///     Err(e) if e.is_permission_denied() => eprintln!("run as the services' user: {e}"),
///     Err(e) => eprintln!("{e}"),
/// }
/// ```
#[derive(Debug, Clone)]
pub struct Error {
    inner: BusError,
}

impl Error {
    /// True when the bus belongs to another user: iceoryx2's files are owner-only, so a
    /// consumer must run as the user that runs the services (`trolley` on the vehicle).
    ///
    /// ```no_run
    /// if let Err(e) = trolley_client::Client::join("controller") {
    ///     std::process::exit(if e.is_permission_denied() { 77 } else { 1 });
    /// }
    /// ```
    pub fn is_permission_denied(&self) -> bool {
        self.inner.is_permission_denied()
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.inner.fmt(f)
    }
}

impl std::error::Error for Error {}

impl From<BusError> for Error {
    fn from(inner: BusError) -> Self {
        Error { inner }
    }
}

/// A consumer's presence on the bus: one iceoryx2 node in one domain.
///
/// ```no_run
/// let client = trolley_client::Client::join("pose_logger")?;
/// println!("joined prefix {}", client.domain().prefix);
/// # Ok::<(), trolley_client::Error>(())
/// ```
pub struct Client {
    bus: Bus,
}

impl Client {
    /// Joins the domain given by `TROLLEY_BUS_PREFIX` / `TROLLEY_BUS_ROOT` (default: prefix
    /// `trolley_`, iceoryx2's root `/tmp/iceoryx2/`) as node `name`. Fails at once — no hang —
    /// when the domain belongs to another user ([`Error::is_permission_denied`]).
    pub fn join(name: &str) -> Result<Client, Error> {
        Client::join_domain(name, &BusConfig::from_env())
    }

    /// Joins the given domain as node `name` (letters, digits, `_`, `-`).
    ///
    /// ```no_run
    /// use trolley_client::{BusConfig, Client};
    /// let domain = BusConfig {
    ///     prefix: "bench_".into(),
    ///     root: Some("/tmp/trolley-bench/".into()),
    ///     ..BusConfig::default()
    /// };
    /// let client = Client::join_domain("probe", &domain)?;
    /// # Ok::<(), trolley_client::Error>(())
    /// ```
    pub fn join_domain(name: &str, domain: &BusConfig) -> Result<Client, Error> {
        Ok(Client {
            bus: Bus::open(name, domain)?,
        })
    }

    /// The domain joined.
    ///
    /// ```no_run
    /// # let client = trolley_client::Client::join("x")?;
    /// assert!(!client.domain().prefix.is_empty());
    /// # Ok::<(), trolley_client::Error>(())
    /// ```
    pub fn domain(&self) -> &BusConfig {
        self.bus.config()
    }

    /// A reader of `trolley/estimator/pose`.
    ///
    /// ```no_run
    /// # let client = trolley_client::Client::join("x")?;
    /// let mut poses = client.pose()?;
    /// let newest = poses.latest()?;
    /// # Ok::<(), trolley_client::Error>(())
    /// ```
    pub fn pose(&self) -> Result<Reader<Pose>, Error> {
        self.subscribe(Topic::Pose)
    }

    /// A reader of any topic; `T` must be the topic's payload type.
    ///
    /// ```no_run
    /// use trolley_client::{Client, Topic, VehicleState};
    /// # let client = Client::join("x")?;
    /// let mut vehicle = client.subscribe::<VehicleState>(Topic::Vehicle)?;
    /// let topic: Topic = "trolley/vn300/imu".parse().expect("a topic name");
    /// # Ok::<(), trolley_client::Error>(())
    /// ```
    pub fn subscribe<T: Message>(&self, topic: Topic) -> Result<Reader<T>, Error> {
        Reader::new(self.bus.subscriber::<T>(topic)?)
    }

    /// Removes what crashed processes left in the domain (a restarted service does it too,
    /// and the estimator once a second). It can take a few hundred milliseconds: call it from
    /// a thread of its own (with its own `Client`), never from the loop that reads poses — a
    /// reader blocked in it loses samples when its queue overflows.
    ///
    /// ```no_run
    /// # let client = trolley_client::Client::join("x")?;
    /// client.cleanup_dead_nodes();
    /// # Ok::<(), trolley_client::Error>(())
    /// ```
    pub fn cleanup_dead_nodes(&self) {
        self.bus.cleanup_dead_nodes();
    }
}
