//! RSI over UDP as a task on the cycle thread's current-thread tokio runtime:
//! one datagram is one telegram, replies go to the source address of the
//! telegram answered (the robot's port is ephemeral).
//!
//! On read readiness the non-blocking socket is drained with `recv_from` —
//! bounded in count and time, so a flood cannot hold a reply back — and
//! everything drained is offered to the endpoint, which parses each datagram
//! once and chooses the one reply (after a stall: the newest valid telegram
//! of the controller). Per telegram that is one `epoll_wait`, two
//! `recvfrom` (the second says the queue is empty) and one `sendto`.

use std::io;
use std::net::SocketAddr;

use tokio::net::UdpSocket;

use crate::gateway::cycle_thread::cycle_io::CycleSide;
use crate::gateway::cycle_thread::stop::HEARTBEAT;
use crate::platform::clock;
use crate::platform::shutdown::Shutdown;
use crate::time::Nanos;

/// Receive buffer: larger than any legal telegram (64 KiB) so oversize shows.
const RX_BUF: usize = 64 * 1024 + 1;

/// Most datagrams drained per wake-up; the rest wait for the next one.
pub const MAX_DRAIN: usize = 64;

/// Longest time spent draining per wake-up.
pub const MAX_DRAIN_NS: Nanos = Nanos::from_millis(2);

/// Binds the RSI UDP socket: exclusive (no SO_REUSEADDR, so a leftover
/// server cannot silently share the port), non-blocking, modest buffer.
pub fn bind(addr: SocketAddr) -> io::Result<std::net::UdpSocket> {
    let domain = socket2::Domain::for_address(addr);
    let s = socket2::Socket::new(domain, socket2::Type::DGRAM, Some(socket2::Protocol::UDP))?;
    if addr.is_ipv6() {
        // Dual-stack when bound to [::] so IPv4 controllers reach us too.
        let _ = s.set_only_v6(false);
    }
    s.bind(&addr.into())?;
    s.set_nonblocking(true)?;
    Ok(s.into())
}

/// Serves telegrams until `stop`. Only a failure of the socket itself ends
/// it; anything a peer causes (garbage, unreachable, port 0) is counted.
///
/// The socket is watched for **readability only** (`AsyncFd` with
/// `Interest::READABLE`, see `platform::sys::register_readable`): a `tokio::net::UdpSocket` registers for writable
/// edges too, and every reply sent then woke the cycle thread once more for
/// nothing (one extra `epoll_wait` per telegram, measured). Replies are a
/// non-blocking `send_to`: a datagram socket whose send buffer is full drops
/// the reply (counted), as `try_send_to` did.
pub async fn serve(socket: UdpSocket, side: &mut CycleSide, stop: Shutdown) -> io::Result<()> {
    let socket = crate::platform::sys::register_readable(socket.into_std()?)?;
    let mut rx = vec![0u8; RX_BUF];
    // The heartbeat is for silence: while telegrams arrive they prove the
    // thread alive. The timer is re-armed after every wake-up, as a new
    // `Sleep` (dropping the old one takes it off the wheel; `reset` to a later
    // deadline is lazy and still woke the driver at the old one), so it fires
    // only after HEARTBEAT without any telegram.
    let beat = tokio::time::sleep(HEARTBEAT);
    tokio::pin!(beat);
    loop {
        let mut ready = tokio::select! {
            biased;
            () = stop.stopped() => return Ok(()),
            ready = socket.readable() => ready?,
            () = &mut beat => {
                side.tick();
                beat.set(tokio::time::sleep(HEARTBEAT));
                continue;
            }
        };
        let t_rx = clock::now();
        for _ in 0..MAX_DRAIN {
            match socket.get_ref().recv_from(&mut rx) {
                Ok((n, src)) => {
                    side.endpoint.offer(t_rx, src, rx.get(..n).unwrap_or(&[]));
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    ready.clear_ready();
                    break;
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) if fatal(&e) => return Err(e),
                // ICMP errors from earlier sends (refused, unreachable) concern
                // a peer, not this socket; readiness is kept, so the next
                // wake-up drains on.
                Err(_) => break,
            }
            if clock::now().saturating_since(t_rx) > MAX_DRAIN_NS {
                break;
            }
        }
        drop(ready);
        if let Some(reply) = side.endpoint.answer(t_rx, &mut side.io) {
            match socket.get_ref().send_to(reply.bytes(), reply.to()) {
                Ok(_) => reply.sent(clock::now()),
                Err(e) if fatal(&e) => return Err(e),
                Err(_) => reply.failed(),
            }
        }
        side.tick();
        beat.set(tokio::time::sleep(HEARTBEAT));
    }
}

/// Errors that mean the socket itself is unusable (a bug or a closed fd),
/// as opposed to a peer's problem.
pub fn fatal(e: &io::Error) -> bool {
    matches!(
        e.raw_os_error(),
        Some(libc::EBADF | libc::ENOTSOCK | libc::EFAULT)
    )
}
