//! RSI over TCP (KR C2 `PROTOCOL TCP`) as tasks on the cycle thread's
//! current-thread runtime: the robot connects to us, the stream is framed by
//! complete `<Rob>…</Rob>` documents, Nagle is off.
//!
//! One task accepts; each connection is a task of its own with its own framer
//! and buffers. Which connection is the controller's is the endpoint's
//! decision (the same admission rules as UDP, a connection being the peer): a
//! connection that has not produced a confirmed session does not block the
//! controller's; a connection whose telegrams the endpoint calls strangers is
//! closed, and so is one that has sent [`GARBAGE_LIMIT`] bytes that were not
//! a valid telegram over its lifetime (bytes outside documents, documents
//! that are not telegrams: a controller's TCP stream has none, and junk
//! would otherwise keep the cycle thread busy for nothing);
//! at most [`MAX_CONNECTIONS`] are open, the oldest one that is not the
//! session's making room for a new one.

use std::cell::RefCell;
use std::io;
use std::net::SocketAddr;
use std::rc::Rc;
use std::time::Duration;

use tokio::io::AsyncWriteExt;
use tokio::net::{TcpListener, TcpStream};
use tokio::task::AbortHandle;

use crate::cycle::endpoint::Offered;
use crate::gateway::responder::Responder;
use crate::gateway::stop::{StopSignal, heartbeat};
use crate::platform::clock::now_ns;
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

/// Serves the robot's connections until `stop`.
pub async fn serve(
    listener: TcpListener,
    r: Rc<RefCell<Responder>>,
    stop: StopSignal,
    stats: Rc<RefCell<TcpStats>>,
) -> io::Result<()> {
    let mut open: Vec<(SocketAddr, AbortHandle)> = Vec::with_capacity(MAX_CONNECTIONS + 1);
    let mut beat = heartbeat();
    loop {
        let accepted = tokio::select! {
            biased;
            () = stop.stopped() => break,
            a = listener.accept() => a,
            _ = beat.tick() => {
                if stop.is_stopped() {
                    break;
                }
                r.borrow_mut().tick();
                continue;
            }
        };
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
        let now = now_ns();
        if !r.borrow().endpoint.admits(now, peer) || stream.set_nodelay(true).is_err() {
            stats.borrow_mut().refused += 1;
            r.borrow_mut().endpoint.note_stranger(now, peer);
            continue;
        }
        open.retain(|(_, h)| !h.is_finished());
        if open.len() >= MAX_CONNECTIONS {
            let session = r.borrow().endpoint.peer();
            if let Some(i) = open.iter().position(|(a, _)| Some(*a) != session) {
                let (addr, handle) = open.remove(i);
                handle.abort();
                r.borrow_mut().endpoint.connection_closed(addr);
                stats.borrow_mut().disconnects += 1;
            }
        }
        stats.borrow_mut().connections += 1;
        let task = tokio::task::spawn_local(connection(
            stream,
            peer,
            r.clone(),
            stop.clone(),
            stats.clone(),
        ));
        open.push((peer, task.abort_handle()));
    }
    for (_, h) in open {
        h.abort();
    }
    Ok(())
}

/// One connection: read, frame, offer, answer, write, until EOF, an error,
/// a stranger verdict or `stop`.
async fn connection(
    stream: TcpStream,
    peer: SocketAddr,
    r: Rc<RefCell<Responder>>,
    stop: StopSignal,
    stats: Rc<RefCell<TcpStats>>,
) {
    let mut stream = stream;
    let mut framer = Framer::new("Rob");
    let mut rx = vec![0u8; 16 * 1024];
    let mut doc = Vec::with_capacity(64 * 1024);
    let mut out = Vec::with_capacity(64 * 1024);
    let mut open = true;
    // Bytes that were not a valid telegram, over the connection's lifetime.
    let mut garbage: u64 = 0;
    let mut discarded = 0u64;
    while open {
        tokio::select! {
            biased;
            () = stop.stopped() => break,
            ready = stream.readable() => if ready.is_err() { break },
        }
        let t_rx = now_ns();
        loop {
            match stream.try_read(&mut rx) {
                Ok(0) => {
                    open = false;
                    break;
                }
                Ok(n) => framer.push(rx.get(..n).unwrap_or(&[])),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(_) => {
                    open = false;
                    break;
                }
            }
        }
        let answer = {
            let mut rr = r.borrow_mut();
            let mut stranger = false;
            while framer.next_document(&mut doc) {
                match rr.offer(t_rx, peer, &doc) {
                    Offered::Stranger => stranger = true,
                    Offered::Invalid => garbage += doc.len() as u64,
                    Offered::Ignored | Offered::Answerable => {}
                }
            }
            garbage += framer.discarded() - discarded;
            discarded = framer.discarded();
            if stranger || garbage > GARBAGE_LIMIT {
                stats.borrow_mut().refused += 1;
                open = false;
            }
            rr.answer(t_rx, &mut out)
        };
        if let Some(a) = answer {
            // Documents of this connection are answered on it.
            debug_assert_eq!(a.to, peer);
            let written = tokio::time::timeout(WRITE_TIMEOUT, stream.write_all(&out)).await;
            let ok = matches!(written, Ok(Ok(())));
            let mut rr = r.borrow_mut();
            rr.sent(ok);
            rr.tick();
            if !ok {
                open = false;
            }
        }
    }
    stats.borrow_mut().disconnects += 1;
    r.borrow_mut().endpoint.connection_closed(peer);
}
