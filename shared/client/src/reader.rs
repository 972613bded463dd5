//! A typed reader of one topic: the next sample (blocking, with a timeout), or the newest.

use crate::Error;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use std::collections::VecDeque;
use std::time::{Duration, Instant};
use trolley_bus::{BusError, Subscriber, Topic};
use trolley_msgs::Message;

/// Reads one topic. Samples are copied out of shared memory, oldest first; a reader that falls
/// behind loses the oldest samples (the publisher never waits for it) and counts them in
/// [`Reader::lost`].
///
/// ```no_run
/// use std::time::Duration;
/// # let client = trolley_client::Client::join("x")?;
/// let mut poses = client.pose()?;
/// match poses.wait(Duration::from_millis(30))? {
///     Some(pose) => println!("seq {}", pose.header.seq),
///     None => println!("no pose for 30 ms: the estimator is late or gone"),
/// }
/// # Ok::<(), trolley_client::Error>(())
/// ```
pub struct Reader<T: Message> {
    subscriber: Subscriber<T>,
    waitset: WaitSet<ipc::Service>,
    pending: VecDeque<T>,
    newest: Option<T>,
}

impl<T: Message> Reader<T> {
    pub(crate) fn new(subscriber: Subscriber<T>) -> Result<Self, Error> {
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| BusError::from_cause("create waitset", e))?;
        Ok(Reader {
            subscriber,
            waitset,
            pending: VecDeque::new(),
            newest: None,
        })
    }

    /// The topic read.
    ///
    /// ```no_run
    /// # let client = trolley_client::Client::join("x")?;
    /// assert_eq!(client.pose()?.topic().service_name(), "trolley/estimator/pose");
    /// # Ok::<(), trolley_client::Error>(())
    /// ```
    pub fn topic(&self) -> Topic {
        self.subscriber.topic()
    }

    /// The next sample, oldest first: returns at once when one is waiting, else blocks on a
    /// WaitSet (no polling) until one arrives or `timeout` passes (`Ok(None)`). A new
    /// subscriber first gets the publisher's last sample (history of one), which may be old:
    /// look at its [`crate::age`].
    ///
    /// ```no_run
    /// use std::time::Duration;
    /// # let client = trolley_client::Client::join("x")?;
    /// let mut poses = client.pose()?;
    /// while let Some(p) = poses.wait(Duration::from_secs(1))? {
    ///     println!("{} {}", p.lat_deg, p.lon_deg);
    /// }
    /// # Ok::<(), trolley_client::Error>(())
    /// ```
    pub fn wait(&mut self, timeout: Duration) -> Result<Option<T>, Error> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(sample) = self.try_next()? {
                return Ok(Some(sample));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            self.block(left)?;
        }
    }

    /// The next sample if one is waiting, without blocking.
    ///
    /// ```no_run
    /// # let client = trolley_client::Client::join("x")?;
    /// # let mut poses = client.pose()?;
    /// while let Some(p) = poses.try_next()? { /* every pose, in order */ }
    /// # Ok::<(), trolley_client::Error>(())
    /// ```
    pub fn try_next(&mut self) -> Result<Option<T>, Error> {
        if self.pending.is_empty() {
            self.fetch()?;
        }
        Ok(self.pending.pop_front())
    }

    /// The newest sample received so far — the one a controller acts on — without blocking;
    /// samples older than it that were not read yet are skipped. `None` until the first one.
    ///
    /// ```no_run
    /// # let client = trolley_client::Client::join("x")?;
    /// # let mut poses = client.pose()?;
    /// if let Some(p) = poses.latest()? {
    ///     println!("yaw {:.3} rad, {:.1} ms old", p.ypr[0], trolley_client::age(&p.header).as_secs_f64() * 1e3);
    /// }
    /// # Ok::<(), trolley_client::Error>(())
    /// ```
    pub fn latest(&mut self) -> Result<Option<T>, Error> {
        self.fetch()?;
        self.pending.clear();
        Ok(self.newest)
    }

    /// Samples received since the reader opened.
    ///
    /// ```no_run
    /// # let client = trolley_client::Client::join("x")?;
    /// # let poses = client.pose()?;
    /// println!("{} received, {} lost", poses.received(), poses.lost());
    /// # Ok::<(), trolley_client::Error>(())
    /// ```
    pub fn received(&self) -> u64 {
        self.subscriber.received()
    }

    /// Samples lost: dropped by the bus while this reader was behind (sequence gaps).
    ///
    /// ```no_run
    /// # let client = trolley_client::Client::join("x")?;
    /// # let poses = client.pose()?;
    /// assert_eq!(poses.lost(), 0);
    /// # Ok::<(), trolley_client::Error>(())
    /// ```
    pub fn lost(&self) -> u64 {
        self.subscriber.lost()
    }

    /// The iceoryx2 listener that wakes on new samples, to attach to a WaitSet of your own
    /// that also waits for other things (then call [`Reader::try_next`] when it fires).
    ///
    /// ```no_run
    /// # let client = trolley_client::Client::join("x")?;
    /// # let poses = client.pose()?;
    /// let listener = poses.listener();
    /// # Ok::<(), trolley_client::Error>(())
    /// ```
    pub fn listener(&self) -> &Listener<ipc::Service> {
        self.subscriber.listener()
    }

    fn fetch(&mut self) -> Result<(), Error> {
        let newest = &mut self.newest;
        let pending = &mut self.pending;
        self.subscriber.drain(|m| {
            pending.push_back(*m);
            *newest = Some(*m);
        })?;
        Ok(())
    }

    fn block(&self, timeout: Duration) -> Result<(), Error> {
        let guard = self
            .waitset
            .attach_notification(self.subscriber.listener())
            .map_err(|e| BusError::from_cause("attach listener to waitset", e))?;
        let woke = self
            .waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Stop, timeout);
        drop(guard);
        woke.map_err(|e| BusError::from_cause("waitset wait", e))?;
        Ok(())
    }
}
