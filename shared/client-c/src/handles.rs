//! The two handles: a client (one node in the bus domain) and a subscriber (one topic).

use crate::status::*;
use std::ffi::{CString, c_char};
use std::time::Duration;
use trolley_client::{Client, Message, Reader, Topic, TopicVisitor};

/// A joined bus domain (opaque).
pub struct TrolleyClient {
    client: Client,
}

/// A reader of one topic (opaque).
pub struct TrolleySubscriber {
    reader: Box<dyn ErasedReader>,
    type_name: CString,
}

/// A [`Reader`] without its payload type: samples are copied out as bytes.
trait ErasedReader {
    fn size(&self) -> usize;
    fn wait(&mut self, timeout: Duration, out: &mut [u8]) -> Result<bool, trolley_client::Error>;
    fn try_next(&mut self, out: &mut [u8]) -> Result<bool, trolley_client::Error>;
    fn latest(&mut self, out: &mut [u8]) -> Result<bool, trolley_client::Error>;
    fn received(&self) -> u64;
    fn lost(&self) -> u64;
}

fn copy_out<T: Message>(sample: Option<T>, out: &mut [u8]) -> bool {
    let Some(sample) = sample else { return false };
    // SAFETY: every message is a `#[repr(C)]` struct of plain numbers without padding (checked
    // by `trolley_msgs::layout`), so its bytes are initialised and may be read as `u8`.
    let bytes =
        unsafe { std::slice::from_raw_parts((&raw const sample).cast::<u8>(), size_of::<T>()) };
    out.copy_from_slice(bytes);
    true
}

impl<T: Message> ErasedReader for Reader<T> {
    fn size(&self) -> usize {
        size_of::<T>()
    }
    fn wait(&mut self, timeout: Duration, out: &mut [u8]) -> Result<bool, trolley_client::Error> {
        Ok(copy_out(Reader::wait(self, timeout)?, out))
    }
    fn try_next(&mut self, out: &mut [u8]) -> Result<bool, trolley_client::Error> {
        Ok(copy_out(Reader::try_next(self)?, out))
    }
    fn latest(&mut self, out: &mut [u8]) -> Result<bool, trolley_client::Error> {
        Ok(copy_out(Reader::latest(self)?, out))
    }
    fn received(&self) -> u64 {
        Reader::received(self)
    }
    fn lost(&self) -> u64 {
        Reader::lost(self)
    }
}

/// Joins the bus domain of `TROLLEY_BUS_PREFIX` / `TROLLEY_BUS_ROOT` (defaults: `trolley_`,
/// `/tmp/iceoryx2/`) as node `node_name` (NULL: `c_client`). On success `*out` is the client;
/// close it with [`trolley_client_close`]. Fails with `TROLLEY_E_PERMISSION` — at once, no
/// hang — when another user owns the domain.
///
/// # Safety
/// `node_name` is NULL or a NUL-terminated string; `out` points to writable storage.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_client_open(
    node_name: *const c_char,
    out: *mut *mut TrolleyClient,
) -> i32 {
    guard(|| {
        if out.is_null() {
            return fail(TROLLEY_E_ARGUMENT, "out is NULL");
        }
        let name = if node_name.is_null() {
            "c_client"
        } else {
            // SAFETY: non-null, NUL-terminated by contract.
            match unsafe { str_arg(node_name, "node_name") } {
                Ok(n) => n,
                Err(status) => return status,
            }
        };
        match Client::join(name) {
            Ok(client) => {
                // SAFETY: `out` is non-null and writable by contract.
                unsafe { *out = Box::into_raw(Box::new(TrolleyClient { client })) };
                TROLLEY_OK
            }
            Err(e) => bus_failure(&e),
        }
    })
}

/// Leaves the bus. NULL is ignored. Subscribers opened from it stay valid until closed.
///
/// # Safety
/// `client` is NULL or a pointer from [`trolley_client_open`], not closed before.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_client_close(client: *mut TrolleyClient) {
    if !client.is_null() {
        // SAFETY: from Box::into_raw in trolley_client_open, closed once by contract.
        drop(unsafe { Box::from_raw(client) });
    }
}

/// Subscribes to `topic` (`"trolley/estimator/pose"`, or without the `trolley/` prefix). A new
/// subscriber first receives the publisher's last sample (which may be old: check its age).
///
/// # Safety
/// `client` is a live client; `topic` a NUL-terminated string; `out` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_subscribe(
    client: *mut TrolleyClient,
    topic: *const c_char,
    out: *mut *mut TrolleySubscriber,
) -> i32 {
    guard(|| {
        if client.is_null() || out.is_null() {
            return fail(TROLLEY_E_ARGUMENT, "client or out is NULL");
        }
        // SAFETY: NUL-terminated by contract.
        let name = match unsafe { str_arg(topic, "topic") } {
            Ok(n) => n,
            Err(status) => return status,
        };
        let topic: Topic = match name.parse() {
            Ok(t) => t,
            Err(e) => return fail(TROLLEY_E_ARGUMENT, e),
        };
        // SAFETY: a live client by contract; only read.
        let client = unsafe { &(*client).client };
        let reader = match open(client, topic) {
            Ok(r) => r,
            Err(e) => return bus_failure(&e),
        };
        let type_name = CString::new(topic.type_name()).unwrap_or_default();
        // SAFETY: non-null and writable by contract.
        unsafe { *out = Box::into_raw(Box::new(TrolleySubscriber { reader, type_name })) };
        TROLLEY_OK
    })
}

/// A reader of `topic`'s payload type, erased.
fn open(client: &Client, topic: Topic) -> Result<Box<dyn ErasedReader>, trolley_client::Error> {
    struct Open<'a>(&'a Client);
    impl TopicVisitor for Open<'_> {
        type Output = Result<Box<dyn ErasedReader>, trolley_client::Error>;
        fn visit<T: Message>(self, topic: Topic) -> Self::Output {
            Ok(Box::new(self.0.subscribe::<T>(topic)?))
        }
    }
    topic.visit(Open(client))
}

/// Unsubscribes. NULL is ignored.
///
/// # Safety
/// `sub` is NULL or a pointer from [`trolley_subscribe`], not closed before.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_subscriber_close(sub: *mut TrolleySubscriber) {
    if !sub.is_null() {
        // SAFETY: from Box::into_raw in trolley_subscribe, closed once by contract.
        drop(unsafe { Box::from_raw(sub) });
    }
}

/// Which read.
enum Read {
    Wait(Duration),
    TryNext,
    Latest,
}

/// # Safety
/// `sub` live, `out` valid for `size` writable bytes.
unsafe fn read(sub: *mut TrolleySubscriber, out: *mut u8, size: usize, how: Read) -> i32 {
    guard(|| {
        if sub.is_null() || out.is_null() {
            return fail(TROLLEY_E_ARGUMENT, "subscriber or out is NULL");
        }
        // SAFETY: a live subscriber by contract, used by one thread at a time.
        let sub = unsafe { &mut *sub };
        let want = sub.reader.size();
        if size != want {
            return fail(
                TROLLEY_E_ARGUMENT,
                format!(
                    "buffer of {size} bytes for {} ({want} bytes): a header of another version?",
                    sub.type_name.to_string_lossy()
                ),
            );
        }
        // SAFETY: `out` is valid for `size` bytes by contract.
        let buf = unsafe { std::slice::from_raw_parts_mut(out, size) };
        let (got, empty) = match how {
            Read::Wait(t) => (sub.reader.wait(t, buf), TROLLEY_TIMEOUT),
            Read::TryNext => (sub.reader.try_next(buf), TROLLEY_NO_DATA),
            Read::Latest => (sub.reader.latest(buf), TROLLEY_NO_DATA),
        };
        match got {
            Ok(true) => TROLLEY_OK,
            Ok(false) => empty,
            Err(e) => bus_failure(&e),
        }
    })
}

/// Waits for the next sample (oldest first) and copies it to `out` (`size` must be the
/// payload's, e.g. `sizeof(trolley_Pose)`). Returns at once when one is waiting; else blocks
/// (no polling) for at most `timeout_ns` (negative: without limit): `TROLLEY_OK` or
/// `TROLLEY_TIMEOUT`.
///
/// # Safety
/// `sub` is a live subscriber; `out` is valid for `size` writable bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_subscriber_wait(
    sub: *mut TrolleySubscriber,
    out: *mut core::ffi::c_void,
    size: usize,
    timeout_ns: i64,
) -> i32 {
    let timeout = u64::try_from(timeout_ns).map_or(Duration::MAX, Duration::from_nanos);
    // SAFETY: forwarded contract.
    unsafe { read(sub, out.cast(), size, Read::Wait(timeout)) }
}

/// The next sample if one is waiting (`TROLLEY_OK`), else `TROLLEY_NO_DATA`; never blocks.
///
/// # Safety
/// As [`trolley_subscriber_wait`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_subscriber_try_next(
    sub: *mut TrolleySubscriber,
    out: *mut core::ffi::c_void,
    size: usize,
) -> i32 {
    // SAFETY: forwarded contract.
    unsafe { read(sub, out.cast(), size, Read::TryNext) }
}

/// The newest sample received so far (what a controller acts on), skipping older unread ones;
/// `TROLLEY_NO_DATA` before the first. Never blocks.
///
/// # Safety
/// As [`trolley_subscriber_wait`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_subscriber_latest(
    sub: *mut TrolleySubscriber,
    out: *mut core::ffi::c_void,
    size: usize,
) -> i32 {
    // SAFETY: forwarded contract.
    unsafe { read(sub, out.cast(), size, Read::Latest) }
}

/// Samples received since the subscriber opened (0 for NULL).
///
/// # Safety
/// `sub` is NULL or a live subscriber.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_subscriber_received(sub: *const TrolleySubscriber) -> u64 {
    // SAFETY: NULL or live by contract.
    unsafe { sub.as_ref() }.map_or(0, |s| s.reader.received())
}

/// Samples lost while this subscriber was behind (0 for NULL).
///
/// # Safety
/// `sub` is NULL or a live subscriber.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_subscriber_lost(sub: *const TrolleySubscriber) -> u64 {
    // SAFETY: NULL or live by contract.
    unsafe { sub.as_ref() }.map_or(0, |s| s.reader.lost())
}

/// The payload's versioned type name (`"trolley::Pose/v1"`); `""` for NULL. Never NULL.
///
/// # Safety
/// `sub` is NULL or a live subscriber; the string lives as long as it.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_subscriber_type_name(
    sub: *const TrolleySubscriber,
) -> *const c_char {
    // SAFETY: NULL or live by contract.
    unsafe { sub.as_ref() }.map_or(c"".as_ptr(), |s| s.type_name.as_ptr())
}

/// The payload's size in bytes (0 for NULL).
///
/// # Safety
/// `sub` is NULL or a live subscriber.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_subscriber_payload_size(sub: *const TrolleySubscriber) -> usize {
    // SAFETY: NULL or live by contract.
    unsafe { sub.as_ref() }.map_or(0, |s| s.reader.size())
}

/// Removes what crashed processes left in the client's domain (about once a second while a
/// publisher is silent lets its restarted successor be seen at once). NULL is ignored.
///
/// # Safety
/// `client` is NULL or a live client.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn trolley_client_cleanup_dead_nodes(client: *mut TrolleyClient) {
    // SAFETY: NULL or live by contract.
    if let Some(c) = unsafe { client.as_ref() } {
        c.client.cleanup_dead_nodes();
    }
}
