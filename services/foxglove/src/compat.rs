//! The public listener, in front of the Foxglove SDK's server: it accepts the protocol's
//! original subprotocol name `foxglove.websocket.v1` (Lichtblick, older Foxglove releases, the
//! interface contract) besides the SDK's `foxglove.sdk.v1` — the same messages under a new name.
//!
//! Each connection's opening handshake is read (headers only, at most 16 KiB), the offered
//! subprotocol renamed for the SDK and the answer renamed back; after the handshake the bytes
//! pass through untouched, one thread per direction. A client that stalls only stalls its own
//! connection: the SDK queues at most `client_backlog` messages for it and drops the oldest.

use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// The protocol's original WebSocket subprotocol name.
pub const LEGACY: &str = "foxglove.websocket.v1";
/// The name the SDK negotiates.
pub const SDK: &str = "foxglove.sdk.v1";
const MAX_HEADER: usize = 16 * 1024;

/// Connections refused because their handshake was malformed or too long.
#[derive(Debug, Default)]
pub struct Counters {
    /// Connections accepted.
    pub accepted: AtomicU64,
    /// Handshakes that were not HTTP upgrade requests we could read.
    pub bad_handshakes: AtomicU64,
}

/// Reads up to the end of the HTTP header block (`\r\n\r\n`); returns it and whatever followed.
fn read_header(s: &mut TcpStream) -> io::Result<(Vec<u8>, Vec<u8>)> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    loop {
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let rest = buf.split_off(end + 4);
            return Ok((buf, rest));
        }
        if buf.len() > MAX_HEADER {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "header too long",
            ));
        }
        let n = s.read(&mut chunk)?;
        if n == 0 {
            return Err(io::ErrorKind::UnexpectedEof.into());
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

/// The request with `foxglove.websocket.v1` offered as `foxglove.sdk.v1` (when the client did
/// not offer the SDK's name itself); true when it was renamed.
pub fn rename_request(header: &str) -> (String, bool) {
    let mut renamed = false;
    let lines: Vec<String> = header
        .split("\r\n")
        .map(|line| match line.split_once(':') {
            Some((k, v)) if k.trim().eq_ignore_ascii_case("sec-websocket-protocol") => {
                let offered: Vec<&str> = v.split(',').map(str::trim).collect();
                if offered.contains(&LEGACY) && !offered.contains(&SDK) {
                    renamed = true;
                    let names: Vec<&str> = offered
                        .iter()
                        .map(|p| if *p == LEGACY { SDK } else { p })
                        .collect();
                    format!("{k}: {}", names.join(", "))
                } else {
                    line.to_string()
                }
            }
            _ => line.to_string(),
        })
        .collect();
    (lines.join("\r\n"), renamed)
}

/// The SDK's answer with its subprotocol named as the client asked.
pub fn rename_response(header: &str) -> String {
    header
        .split("\r\n")
        .map(|line| match line.split_once(':') {
            Some((k, v))
                if k.trim().eq_ignore_ascii_case("sec-websocket-protocol") && v.trim() == SDK =>
            {
                format!("{k}: {LEGACY}")
            }
            _ => line.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\r\n")
}

fn serve(mut client: TcpStream, inner: SocketAddr, counters: &Counters) -> io::Result<()> {
    client.set_nodelay(true)?;
    let (request, early) = match read_header(&mut client) {
        Ok(r) => r,
        Err(e) => {
            counters.bad_handshakes.fetch_add(1, Ordering::Relaxed);
            return Err(e);
        }
    };
    let (request, renamed) = rename_request(&String::from_utf8_lossy(&request));
    let mut server = TcpStream::connect(inner)?;
    server.set_nodelay(true)?;
    server.write_all(request.as_bytes())?;
    server.write_all(&early)?;
    let (response, rest) = read_header(&mut server)?;
    let response = String::from_utf8_lossy(&response).to_string();
    let response = if renamed {
        rename_response(&response)
    } else {
        response
    };
    client.write_all(response.as_bytes())?;
    client.write_all(&rest)?;
    // Pass-through, both ways; either side closing ends both.
    let (mut c2, mut s2) = (client.try_clone()?, server.try_clone()?);
    let up = std::thread::spawn(move || {
        let _ = io::copy(&mut c2, &mut s2);
        let _ = s2.shutdown(Shutdown::Both);
        let _ = c2.shutdown(Shutdown::Both);
    });
    let _ = io::copy(&mut server, &mut client);
    let _ = client.shutdown(Shutdown::Both);
    let _ = server.shutdown(Shutdown::Both);
    let _ = up.join();
    Ok(())
}

/// Listens on `public` and forwards every connection to the SDK's server at `inner`.
pub fn spawn(public: SocketAddr, inner: SocketAddr) -> io::Result<(SocketAddr, Arc<Counters>)> {
    let listener = TcpListener::bind(public)?;
    let bound = listener.local_addr()?;
    let counters = Arc::new(Counters::default());
    let c = counters.clone();
    std::thread::Builder::new()
        .name("ws-accept".into())
        .spawn(move || {
            for stream in listener.incoming().flatten() {
                c.accepted.fetch_add(1, Ordering::Relaxed);
                let c = c.clone();
                let _ = std::thread::Builder::new()
                    .name("ws-conn".into())
                    .spawn(move || {
                        if let Err(e) = serve(stream, inner, &c) {
                            tracing::debug!(error = %e, "websocket connection ended");
                        }
                    });
            }
        })?;
    Ok((bound, counters))
}

#[cfg(test)]
mod tests {
    use super::*;

    const REQ: &str = "GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n";

    #[test]
    fn the_legacy_name_is_offered_to_the_sdk_and_answered_back() {
        let (r, renamed) = rename_request(REQ);
        assert!(renamed);
        assert!(
            r.contains("Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n"),
            "{r}"
        );
        let resp =
            "HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n";
        assert!(rename_response(resp).contains("sec-websocket-protocol: foxglove.websocket.v1"));
    }

    #[test]
    fn a_client_offering_the_sdk_name_is_left_alone() {
        let req = REQ.replace(
            "foxglove.websocket.v1",
            "foxglove.websocket.v1, foxglove.sdk.v1",
        );
        let (r, renamed) = rename_request(&req);
        assert!(!renamed);
        assert_eq!(r, req);
    }
}
