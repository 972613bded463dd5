//! Where frames come from: a SocketCAN interface, a `candump -L` replay, or a Unix datagram
//! socket carrying 16-byte `struct can_frame` records (the simulator and tests use it on
//! machines without kernel CAN), plus an in-memory source for unit tests.

use std::collections::VecDeque;
use std::io;
use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use trolley_capture::Skipped;
use trolley_capture::candump::{self, CanFrame};
pub use trolley_ingest::pacmod::Received;

/// What a read gave.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Event {
    /// A frame.
    Frame(Received),
    /// Nothing within the read timeout.
    Idle,
    /// The source is exhausted (end of a replay).
    End,
}

/// A source of CAN frames.
pub trait FrameSource {
    /// Waits at most the source's timeout for the next frame. An error means the source is gone
    /// (interface down, socket closed); the caller reopens it.
    fn next(&mut self) -> io::Result<Event>;
    /// Narrows the kernel filter to these standard ids (after protocol detection).
    fn narrow_to(&mut self, _ids: &[u16]) -> io::Result<()> {
        Ok(())
    }
    /// For logs.
    fn describe(&self) -> String;
    /// Lines of a file source that could not be read.
    fn lines_skipped(&self) -> Option<Skipped> {
        None
    }
    /// A file (read to its end, never reopened), not an interface.
    fn is_file(&self) -> bool {
        false
    }
}

/// A read error that only means "nothing arrived in time" becomes [`Event::Idle`].
fn idle_on_timeout(e: io::Error) -> io::Result<Event> {
    match e.kind() {
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted => {
            Ok(Event::Idle)
        }
        _ => Err(e),
    }
}

fn now_us() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as i64)
        .unwrap_or(0)
}

/// A `candump -L` log (a file or a FIFO), as fast as possible or paced by its timestamps. A
/// reader thread streams it (memory bounded for any size; a FIFO may block in `open` or `read`
/// without holding up shutdown); bad lines are skipped and counted ([`CandumpSource::skipped`]),
/// the first few logged with their line numbers.
pub struct CandumpSource {
    path: PathBuf,
    rx: std::sync::mpsc::Receiver<Read>,
    pending: Option<candump::Record>,
    realtime: bool,
    tick: Duration,
    anchor: Option<(Instant, i64)>,
    skipped: std::sync::Arc<std::sync::Mutex<Skipped>>,
}

/// What the reader thread sends.
enum Read {
    Record(candump::Record),
    Failed(io::Error),
    End,
}

impl CandumpSource {
    /// Starts reading `path` (opened on the reader thread: a FIFO waits there for its writer).
    pub fn open(path: PathBuf, realtime: bool, tick: Duration) -> io::Result<Self> {
        let (tx, rx) = std::sync::mpsc::sync_channel(4096);
        let skipped = std::sync::Arc::new(std::sync::Mutex::new(Skipped::default()));
        let (p, shared) = (path.clone(), skipped.clone());
        std::thread::Builder::new()
            .name("candump-reader".into())
            .spawn(move || {
                let file = match std::fs::File::open(&p) {
                    Ok(f) => f,
                    Err(e) => {
                        let _ = tx.send(Read::Failed(e));
                        return;
                    }
                };
                let mut reader = candump::Reader::new(io::BufReader::with_capacity(1 << 16, file));
                while let Some(item) = reader.next() {
                    match item {
                        Ok((_, r)) => {
                            if tx.send(Read::Record(r)).is_err() {
                                return; // the source was dropped
                            }
                        }
                        Err(e) => {
                            if reader.skipped.total() <= Skipped::KEEP as u64 {
                                tracing::warn!(file = %p.display(), "skipped {e}");
                            }
                            if let Ok(mut s) = shared.lock() {
                                s.note(e);
                            }
                        }
                    }
                }
                let _ = tx.send(match reader.take_io_error() {
                    Some(e) => Read::Failed(e),
                    None => Read::End,
                });
            })?;
        Ok(CandumpSource {
            path,
            rx,
            pending: None,
            realtime,
            tick,
            anchor: None,
            skipped,
        })
    }

    /// The lines skipped so far.
    pub fn skipped(&self) -> Skipped {
        self.skipped.lock().map(|s| s.clone()).unwrap_or_default()
    }
}

impl FrameSource for CandumpSource {
    fn next(&mut self) -> io::Result<Event> {
        let r = match self.pending.take() {
            Some(r) => r,
            None => match self.rx.recv_timeout(self.tick) {
                Ok(Read::Record(r)) => r,
                Ok(Read::End) => return Ok(Event::End),
                Ok(Read::Failed(e)) => {
                    return Err(io::Error::new(
                        e.kind(),
                        format!("{}: {e}", self.path.display()),
                    ));
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => return Ok(Event::Idle),
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return Ok(Event::End),
            },
        };
        if self.realtime {
            let (t0, log0) = *self.anchor.get_or_insert((Instant::now(), r.t.0));
            let due = t0 + Duration::from_micros((r.t.0 - log0).max(0) as u64);
            let now = Instant::now();
            if due > now {
                std::thread::sleep((due - now).min(self.tick));
                if Instant::now() < due {
                    self.pending = Some(r);
                    return Ok(Event::Idle);
                }
            }
        }
        Ok(Event::Frame(Received {
            t_us: r.t.0,
            mono_ns: 0,
            frame: r.frame,
        }))
    }

    fn describe(&self) -> String {
        format!("candump:{}", self.path.display())
    }

    fn lines_skipped(&self) -> Option<Skipped> {
        Some(self.skipped())
    }

    fn is_file(&self) -> bool {
        true
    }
}

/// A Unix datagram socket bound at `path`; each datagram is one 16-byte `struct can_frame`.
pub struct UnixSource {
    path: PathBuf,
    socket: UnixDatagram,
    /// Datagrams that were not 16 bytes.
    pub bad_datagrams: u64,
}

impl UnixSource {
    /// Binds `path` (a stale socket file from a crashed run is removed first).
    pub fn bind(path: PathBuf, timeout: Duration) -> io::Result<Self> {
        if let Ok(meta) = std::fs::symlink_metadata(&path) {
            use std::os::unix::fs::FileTypeExt;
            if meta.file_type().is_socket() {
                std::fs::remove_file(&path)?;
            }
        }
        let socket = UnixDatagram::bind(&path)?;
        socket.set_read_timeout(Some(timeout))?;
        Ok(UnixSource {
            path,
            socket,
            bad_datagrams: 0,
        })
    }
}

impl Drop for UnixSource {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

impl FrameSource for UnixSource {
    fn next(&mut self) -> io::Result<Event> {
        let mut buf = [0u8; 64];
        match self.socket.recv(&mut buf) {
            Ok(n) => match CanFrame::from_bytes(&buf[..n]) {
                Some(frame) => Ok(Event::Frame(Received {
                    t_us: now_us(),
                    mono_ns: trolley_msgs::now_monotonic_ns(),
                    frame,
                })),
                None => {
                    self.bad_datagrams += 1;
                    Ok(Event::Idle)
                }
            },
            Err(e) => idle_on_timeout(e),
        }
    }

    fn describe(&self) -> String {
        format!("unix:{}", self.path.display())
    }
}

/// A SocketCAN raw socket: exact-id filters, error frames on, kernel receive timestamps,
/// enlarged receive buffer.
pub struct SocketCanSource {
    iface: String,
    socket: socketcan::CanSocket,
}

/// CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG: exact standard id, no extended or remote frames.
const EXACT_STANDARD: u32 = 0xC000_07FF;

impl SocketCanSource {
    /// Opens `iface` accepting every standard data frame (until [`FrameSource::narrow_to`]).
    pub fn open(iface: &str, timeout: Duration, recv_buffer: usize) -> io::Result<Self> {
        use socketcan::{Socket, SocketOptions};
        let socket = socketcan::CanSocket::open(iface)?;
        socket.set_filters(&[socketcan::CanFilter::new(0, 0xC000_0000)])?; // any standard data frame
        socket.set_error_filter_accept_all()?;
        socket.set_recv_timestamp(true)?;
        socket.set_read_timeout(timeout)?;
        if let Err(e) = socket.as_raw_socket().set_recv_buffer_size(recv_buffer) {
            tracing::warn!(error = %e, "cannot enlarge the CAN receive buffer");
        }
        Ok(SocketCanSource {
            iface: iface.to_string(),
            socket,
        })
    }
}

impl FrameSource for SocketCanSource {
    fn next(&mut self) -> io::Result<Event> {
        use socketcan::Socket;
        match self.socket.read_frame_with_timestamp() {
            Ok((frame, ts)) => {
                let raw: &libc::can_frame = frame.as_ref();
                let frame = CanFrame::from_raw(raw.can_id, raw.can_dlc, raw.data);
                let t_us = ts
                    .duration_since(UNIX_EPOCH)
                    .map(|d| d.as_micros() as i64)
                    .unwrap_or_else(|_| now_us());
                Ok(Event::Frame(Received {
                    t_us,
                    mono_ns: trolley_msgs::now_monotonic_ns(),
                    frame,
                }))
            }
            Err(e) => idle_on_timeout(e),
        }
    }

    fn narrow_to(&mut self, ids: &[u16]) -> io::Result<()> {
        use socketcan::SocketOptions;
        let filters: Vec<socketcan::CanFilter> = ids
            .iter()
            .map(|id| socketcan::CanFilter::new(*id as u32, EXACT_STANDARD))
            .collect();
        self.socket.set_filters(&filters)
    }

    fn describe(&self) -> String {
        self.iface.clone()
    }
}

/// Frames from memory (tests).
#[derive(Debug, Default)]
pub struct MemorySource {
    /// Events still to deliver.
    pub events: VecDeque<io::Result<Event>>,
}

impl FrameSource for MemorySource {
    fn next(&mut self) -> io::Result<Event> {
        self.events.pop_front().unwrap_or(Ok(Event::End))
    }
    fn describe(&self) -> String {
        "memory".into()
    }
}

/// What `--can` names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SourceSpec {
    /// A SocketCAN interface.
    Interface(String),
    /// A candump log.
    Candump(PathBuf),
    /// A Unix datagram socket path.
    Unix(PathBuf),
}

impl std::fmt::Display for SourceSpec {
    /// As the flag writes it: `can0`, `candump:FILE`, `unix:PATH`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SourceSpec::Interface(i) => f.write_str(i),
            SourceSpec::Candump(p) => write!(f, "candump:{}", p.display()),
            SourceSpec::Unix(p) => write!(f, "unix:{}", p.display()),
        }
    }
}

/// The longest unix socket path, bytes (`sun_path`, its NUL excluded).
const MAX_SOCKET_PATH: usize = 107;

impl SourceSpec {
    /// Parses `can0`, `candump:FILE`, `unix:PATH`.
    pub fn parse(s: &str) -> Result<Self, String> {
        if let Some(p) = s.strip_prefix("candump:") {
            return if p.is_empty() {
                Err("candump: needs a file".into())
            } else {
                Ok(SourceSpec::Candump(p.into()))
            };
        }
        if let Some(p) = s.strip_prefix("unix:") {
            return if p.is_empty() {
                Err("unix: needs a socket path".into())
            } else if p.len() > MAX_SOCKET_PATH {
                Err(format!(
                    "unix:{p}: {} bytes, over the {MAX_SOCKET_PATH} a unix socket path allows (choose a shorter path)",
                    p.len()
                ))
            } else {
                Ok(SourceSpec::Unix(p.into()))
            };
        }
        if s.is_empty() || s.len() > 15 || s.contains(['/', ' ', ':']) {
            return Err(format!(
                "{s:?} is not an interface name, candump:FILE or unix:PATH"
            ));
        }
        Ok(SourceSpec::Interface(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn source_specs() {
        assert_eq!(
            SourceSpec::parse("can0").unwrap(),
            SourceSpec::Interface("can0".into())
        );
        assert_eq!(
            SourceSpec::parse("candump:/tmp/x.log").unwrap(),
            SourceSpec::Candump("/tmp/x.log".into())
        );
        assert_eq!(
            SourceSpec::parse("unix:/run/trolley/can.sock").unwrap(),
            SourceSpec::Unix("/run/trolley/can.sock".into())
        );
        assert!(SourceSpec::parse("unix:").is_err());
        let long = format!("unix:/tmp/{}", "s".repeat(110));
        assert!(
            SourceSpec::parse(&long)
                .unwrap_err()
                .contains("unix socket path")
        );
        assert!(SourceSpec::parse("a/b").is_err());
    }

    #[test]
    fn unix_source_receives_can_frames_and_counts_bad_datagrams() {
        let dir = std::env::temp_dir().join(format!("trolley-unix-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("can.sock");
        let mut src = UnixSource::bind(path.clone(), Duration::from_millis(20)).unwrap();
        let tx = UnixDatagram::unbound().unwrap();
        let f = CanFrame::new(0x22C, &[1, 2, 3, 4, 5, 6, 7, 8]);
        tx.send_to(&f.to_bytes(), &path).unwrap();
        tx.send_to(&[1, 2, 3], &path).unwrap();
        match src.next().unwrap() {
            Event::Frame(r) => assert_eq!(r.frame, f),
            e => panic!("{e:?}"),
        }
        assert_eq!(src.next().unwrap(), Event::Idle);
        assert_eq!(src.bad_datagrams, 1);
        assert_eq!(src.next().unwrap(), Event::Idle, "timeout");
        drop(src);
        assert!(!path.exists(), "socket file removed");
        // A stale socket file from a crash does not block the next bind.
        let stale = UnixDatagram::bind(&path).unwrap();
        drop(stale);
        UnixSource::bind(path, Duration::from_millis(20)).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
    }
}
