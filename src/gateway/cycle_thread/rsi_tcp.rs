//! RSI over TCP (KR C2 `PROTOCOL TCP`) as one task on the cycle thread's
//! current-thread runtime: the robot connects to us, the stream is framed by
//! complete `<Rob>…</Rob>` documents, Nagle is off.
//!
//! One task owns the endpoint, the listener and every connection (each with
//! its own framer): it waits for whichever is ready, offers a readable
//! connection's documents, answers and writes the reply on that connection
//! before it looks at anything else — no other connection can offer or
//! answer while a reply is on its way. Which connection is the controller's is the endpoint's
//! decision (the same admission rules as UDP, a connection being the peer): a
//! connection that has not produced a confirmed session does not block the
//! controller's; a connection whose telegrams the endpoint calls strangers is
//! closed, and so is one that has sent [`GARBAGE_LIMIT`] bytes that were not
//! a valid telegram over its lifetime (bytes outside documents, documents
//! that are not telegrams: a controller's TCP stream has none, and junk
//! would otherwise keep the cycle thread busy for nothing);
//! at most [`MAX_CONNECTIONS`] are open, the oldest one that is not the
//! session's making room for a new one.

use std::io;
use std::net::SocketAddr;
use std::task::Poll;
use std::time::Duration;

use tokio::io::AsyncWriteExt;
use tokio::net::{TcpListener, TcpStream};

use crate::cycle::endpoint::Offered;
use crate::gateway::cycle_thread::cycle_io::CycleSide;
use crate::gateway::cycle_thread::stop::heartbeat;
use crate::platform::clock;
use crate::platform::shutdown::Shutdown;
use crate::rsi::framing::Framer;

/// Connections kept open at once (the controller's and a few candidates).
pub const MAX_CONNECTIONS: usize = 4;

/// Bytes that are not a valid telegram a connection may send over its
/// lifetime before it is closed (a KR C2 telegram is under 2 KiB: this is
/// dozens of them; valid telegrams in between do not reset it).
pub const GARBAGE_LIMIT: u64 = 64 * 1024;

/// How long a reply may wait for room in the socket before the connection is dropped.
const WRITE_TIMEOUT: Duration = Duration::from_millis(20);

/// Binds the RSI TCP listener (non-blocking).
pub fn bind(addr: SocketAddr) -> io::Result<std::net::TcpListener> {
    let domain = socket2::Domain::for_address(addr);
    let s = socket2::Socket::new(domain, socket2::Type::STREAM, Some(socket2::Protocol::TCP))?;
    if addr.is_ipv6() {
        let _ = s.set_only_v6(false);
    }
    // Listening sockets may reuse TIME_WAIT addresses so a restart can rebind.
    s.set_reuse_address(true)?;
    s.bind(&addr.into())?;
    s.listen(8)?;
    s.set_nonblocking(true)?;
    Ok(s.into())
}

/// Connection counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct TcpStats {
    /// Connections accepted.
    pub connections: u64,
    /// Connections refused at accept, or closed because their telegrams came
    /// from a stranger.
    pub refused: u64,
    /// Connections that ended (EOF, reset, replaced, evicted).
    pub disconnects: u64,
}

/// One open connection.
struct Conn {
    stream: TcpStream,
    peer: SocketAddr,
    framer: Framer,
    /// Bytes that were not a valid telegram, over the connection's lifetime.
    garbage: u64,
    /// The framer's discarded count already added to `garbage`.
    discarded: u64,
}

/// What woke the task.
enum Wake {
    Accepted(io::Result<(TcpStream, SocketAddr)>),
    Readable(usize),
    Beat,
}

/// The first connection from `start` on (round robin) that is readable (or
/// failed: the read says which).
async fn readable(conns: &[Conn], start: usize) -> usize {
    std::future::poll_fn(|cx| {
        for i in (0..conns.len()).map(|j| (start + j) % conns.len()) {
            if conns
                .get(i)
                .is_some_and(|c| c.stream.poll_read_ready(cx).is_ready())
            {
                return Poll::Ready(i);
            }
        }
        Poll::Pending
    })
    .await
}

/// Serves the robot's connections until `stop`.
pub async fn serve(
    listener: TcpListener,
    side: &mut CycleSide,
    stop: Shutdown,
    stats: &mut TcpStats,
) -> io::Result<()> {
    let mut conns: Vec<Conn> = Vec::with_capacity(MAX_CONNECTIONS + 1);
    let mut rx = vec![0u8; 16 * 1024];
    let mut doc = Vec::with_capacity(64 * 1024);
    let mut beat = heartbeat();
    let mut next = 0;
    loop {
        let wake = tokio::select! {
            biased;
            () = stop.stopped() => break,
            a = listener.accept() => Wake::Accepted(a),
            i = readable(&conns, next) => Wake::Readable(i),
            _ = beat.tick() => Wake::Beat,
        };
        match wake {
            Wake::Beat => {
                if stop.is_stopped() {
                    break;
                }
                side.tick();
            }
            Wake::Accepted(accepted) => {
                let (stream, peer) = match accepted {
                    Ok(a) => a,
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                    // Descriptor exhaustion or a reset before accept: try again later.
                    Err(e)
                        if !matches!(
                            e.raw_os_error(),
                            Some(libc::EBADF | libc::ENOTSOCK | libc::EINVAL)
                        ) =>
                    {
                        tokio::time::sleep(Duration::from_millis(5)).await;
                        continue;
                    }
                    Err(e) => return Err(e),
                };
                accept(side, stats, &mut conns, stream, peer);
            }
            Wake::Readable(i) => {
                next = i + 1;
                if !serve_one(side, stats, &mut conns, i, &mut rx, &mut doc).await {
                    let c = conns.remove(i);
                    stats.disconnects += 1;
                    side.endpoint.connection_closed(c.peer);
                }
                side.tick();
            }
        }
    }
    for c in conns {
        stats.disconnects += 1;
        side.endpoint.connection_closed(c.peer);
    }
    Ok(())
}

/// A new connection: refused if its address may not talk now; room made by
/// closing the oldest one that is not the session's.
fn accept(
    side: &mut CycleSide,
    stats: &mut TcpStats,
    conns: &mut Vec<Conn>,
    stream: TcpStream,
    peer: SocketAddr,
) {
    let now = clock::now();
    if !side.endpoint.admits(now, peer) || stream.set_nodelay(true).is_err() {
        stats.refused += 1;
        side.endpoint.note_stranger(now, peer, &mut side.io);
        return;
    }
    if conns.len() >= MAX_CONNECTIONS {
        let session = side.endpoint.peer();
        if let Some(i) = conns.iter().position(|c| Some(c.peer) != session) {
            let c = conns.remove(i);
            side.endpoint.connection_closed(c.peer);
            stats.disconnects += 1;
        }
    }
    stats.connections += 1;
    conns.push(Conn {
        stream,
        peer,
        framer: Framer::new("Rob"),
        garbage: 0,
        discarded: 0,
    });
}

/// Connection `i` is readable: read, frame, offer, answer, write. `false`:
/// the connection is to be closed (EOF, an error, a stranger verdict, too
/// much garbage, a reply that could not be written).
async fn serve_one(
    side: &mut CycleSide,
    stats: &mut TcpStats,
    conns: &mut [Conn],
    i: usize,
    rx: &mut [u8],
    doc: &mut Vec<u8>,
) -> bool {
    let Some(c) = conns.get_mut(i) else {
        return true;
    };
    let t_rx = clock::now();
    let mut open = true;
    loop {
        match c.stream.try_read(rx) {
            Ok(0) => {
                open = false;
                break;
            }
            Ok(n) => c.framer.push(rx.get(..n).unwrap_or(&[])),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(_) => {
                open = false;
                break;
            }
        }
    }
    let mut stranger = false;
    while c.framer.next_document(doc) {
        match side.endpoint.offer(t_rx, c.peer, doc) {
            Offered::Stranger => stranger = true,
            Offered::Invalid => c.garbage += doc.len() as u64,
            Offered::Ignored | Offered::Answerable => {}
        }
    }
    c.garbage += c.framer.discarded() - c.discarded;
    c.discarded = c.framer.discarded();
    if stranger || c.garbage > GARBAGE_LIMIT {
        stats.refused += 1;
        open = false;
    }
    if let Some(reply) = side.endpoint.answer(t_rx, &mut side.io) {
        // Documents of this connection are answered on it.
        debug_assert_eq!(reply.to(), c.peer);
        let written = tokio::time::timeout(WRITE_TIMEOUT, c.stream.write_all(reply.bytes())).await;
        if matches!(written, Ok(Ok(()))) {
            reply.sent(clock::now());
        } else {
            reply.failed();
            open = false;
        }
    }
    open
}
