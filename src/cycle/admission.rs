//! Who may talk RSI to the gateway, and when a new session may begin (sans-IO).
//!
//! RSI has no authentication; what the gateway can do is pin, confirm and
//! bound. A session belongs to one *peer*: an IP address **and** port for UDP
//! (the robot's port is ephemeral but fixed for one RSI run), one connection
//! for TCP. The rules, in the order they are applied:
//!
//! 1. A source port of 0, or an IP outside a non-empty `rsi.allow`, is a
//!    stranger: dropped before parsing, counted.
//! 2. With no session yet, the first valid telegram starts one (the law starts
//!    from zero, so nothing can move before the robot is talking).
//! 3. A session is *confirmed* once its peer has sent `confirmations`
//!    telegrams. While it is confirmed and alive (a telegram that continued
//!    the run within `peer_timeout`, by default the restart gap of 100
//!    cycles, and for TCP its connection open), every other source — also
//!    another connection from the peer's IP — is a stranger: a takeover only
//!    ever meets a controller that has stopped RSI, never a running one
//!    after a hiccup.
//! 4. Otherwise another source is a *takeover candidate*: its telegrams are
//!    answered with a zero correction (the baseline of a new RSI run; the reply
//!    goes to that source only) and, after `confirmations` consecutive
//!    telegrams of one consistent IPOC sequence, it becomes the new session.
//! 5. From the session's own peer, an IPOC that does not continue the run is
//!    judged by [`Session`](crate::rsi::session::Session): suspect (never
//!    answered) unless the run has been silent for the restart gap, in which
//!    case it is a *restart candidate*: not answered until `confirmations`
//!    consecutive telegrams of the new sequence arrived with the old run still
//!    silent.
//!
//! So one datagram — forged, replayed or delayed — can neither start a new
//! session on the robot's address nor move it; at most it is answered with
//! the held correction (a duplicate or stale IPOC), which the controller
//! discards because the IPOC is not its current one.

use std::net::{IpAddr, SocketAddr};

use crate::time::{Mono, Nanos};

/// Candidate table size: enough for a robot and a few strangers at once.
const CANDIDATES: usize = 4;

/// Largest IPOC advance between two telegrams of one candidate sequence, in
/// prior steps (a lost telegram or two between them is fine).
const CANDIDATE_MAX_STEPS: u64 = 4;

/// Admission settings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AdmissionConfig {
    /// Controller IPs allowed to talk; empty = any (the first sender starts).
    pub allow: Vec<IpAddr>,
    /// A confirmed peer is alive while it sent within this.
    pub peer_timeout_ns: Nanos,
    /// Telegrams that confirm a session, a takeover or a restart (≥ 1).
    pub confirmations: u32,
    /// The expected IPOC step (cycle in ms), for candidate sequences.
    pub prior_step: u64,
    /// A new source with the peer's IP is a takeover candidate even while
    /// the peer is alive (TCP: the controller reconnects and its new
    /// connection's first telegram may come before the old one's EOF). Its
    /// telegrams get the provisional zero reply on its own connection; it is
    /// confirmed only once the old connection is closed or silent.
    pub reconnect_same_ip: bool,
}

/// What the source of a datagram is to the gateway, before parsing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// Not allowed to talk now: drop unparsed.
    Stranger,
    /// The session's peer.
    Peer,
    /// Not the peer, but allowed to become one (no session, or the session is
    /// unconfirmed or its peer silent or gone).
    Newcomer,
}

/// Progress of a candidate sequence after one more telegram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// Consistent telegrams seen so far (1 after an inconsistent one).
    Pending(u32),
    /// Enough: start the new session with this telegram.
    Confirmed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Candidate {
    from: SocketAddr,
    last_ipoc: u64,
    count: u32,
    last_rx_ns: Mono,
}

/// Peer pinning and candidate confirmation.
#[derive(Debug, Clone)]
pub struct Admission {
    config: AdmissionConfig,
    peer: Option<SocketAddr>,
    peer_telegrams: u64,
    peer_last_ns: Mono,
    peer_closed: bool,
    candidates: [Option<Candidate>; CANDIDATES],
    /// The session peer's own restart sequence (IPOC jumps after a silence).
    restart: Option<Candidate>,
}

impl Admission {
    /// No session yet.
    pub fn new(mut config: AdmissionConfig) -> Self {
        config.confirmations = config.confirmations.max(1);
        config.prior_step = config.prior_step.max(1);
        Self {
            config,
            peer: None,
            peer_telegrams: 0,
            peer_last_ns: Mono::ZERO,
            peer_closed: false,
            candidates: [None; CANDIDATES],
            restart: None,
        }
    }

    /// The session's peer, once there is a session.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    /// Whether the session has been confirmed by enough telegrams.
    pub fn confirmed(&self) -> bool {
        self.peer.is_some() && self.peer_telegrams >= u64::from(self.config.confirmations)
    }

    /// Where a datagram from `from` at `now` stands, before it is parsed.
    pub fn source(&self, now: Mono, from: SocketAddr) -> Source {
        if from.port() == 0 || !self.allowed(from.ip()) {
            return Source::Stranger;
        }
        match self.peer {
            Some(p) if same_addr(p, from) => Source::Peer,
            Some(p) if self.config.reconnect_same_ip && same_ip(p.ip(), from.ip()) => {
                Source::Newcomer
            }
            Some(_) if self.peer_alive(now) => Source::Stranger,
            _ => Source::Newcomer,
        }
    }

    /// The session's peer continued the run at `now`: it is alive, and any
    /// restart sequence it seemed to start was not one.
    pub(crate) fn peer_continued(&mut self, now: Mono) {
        self.peer_telegrams = self.peer_telegrams.saturating_add(1);
        self.peer_last_ns = now;
        self.restart = None;
    }

    /// The session's peer sent an IPOC that may start a new run (after the
    /// restart gap); confirmed when the sequence is long enough.
    pub(crate) fn restart_candidate(&mut self, now: Mono, ipoc: u64) -> Progress {
        let Some(peer) = self.peer else {
            return Progress::Pending(0);
        };
        let next = self.advance(now, self.restart, peer, ipoc);
        self.restart = Some(next);
        self.progress(next.count)
    }

    /// A newcomer's valid telegram: a first session starts at once; otherwise
    /// it counts towards a takeover.
    pub fn newcomer(&mut self, now: Mono, from: SocketAddr, ipoc: u64) -> Progress {
        if self.peer.is_none() {
            return Progress::Confirmed;
        }
        let slot = self.slot_for(from);
        let previous = self.candidates.get(slot).copied().flatten();
        let next = self.advance(now, previous, from, ipoc);
        if let Some(s) = self.candidates.get_mut(slot) {
            *s = Some(next);
        }
        match self.progress(next.count) {
            // A running controller is never replaced (a reconnect waits for
            // the old connection's end).
            Progress::Confirmed if self.peer_alive(now) => Progress::Pending(next.count),
            p => p,
        }
    }

    /// A new session with `peer` begins at `now` (its first telegram counts).
    pub(crate) fn start_session(&mut self, now: Mono, peer: SocketAddr) {
        self.peer = Some(peer);
        self.peer_telegrams = 1;
        self.peer_last_ns = now;
        self.peer_closed = false;
        self.candidates = [None; CANDIDATES];
        self.restart = None;
    }

    /// The session a previous gateway process confirmed with `peer`, last
    /// heard at `last` (a resume from the state record): confirmed and
    /// alive, so no other source can take over a running controller.
    pub fn resume(&mut self, last: Mono, peer: SocketAddr) {
        self.start_session(last, peer);
        self.peer_telegrams = u64::from(self.config.confirmations);
    }

    /// Back to no session (fail-stop after a resume that did not continue).
    pub fn forget(&mut self) {
        self.peer = None;
        self.peer_telegrams = 0;
        self.peer_last_ns = Mono::ZERO;
        self.peer_closed = false;
        self.candidates = [None; CANDIDATES];
        self.restart = None;
    }

    /// The resumed session's controller reconnected (TCP: a new connection
    /// from the peer's IP): the session is now that connection's.
    pub(crate) fn rebind(&mut self, peer: SocketAddr) {
        self.peer = Some(peer);
        self.peer_closed = false;
    }

    /// A TCP connection from `from` ended: if it was the peer's, the peer is gone.
    pub fn closed(&mut self, from: SocketAddr) {
        if self.peer.is_some_and(|p| same_addr(p, from)) {
            self.peer_closed = true;
        }
        for c in &mut self.candidates {
            if c.is_some_and(|c| same_addr(c.from, from)) {
                *c = None;
            }
        }
    }

    /// Whether `from` may talk at all (a port, and an IP in `rsi.allow`).
    pub fn allows(&self, from: SocketAddr) -> bool {
        from.port() != 0 && self.allowed(from.ip())
    }

    fn allowed(&self, ip: IpAddr) -> bool {
        self.config.allow.is_empty() || self.config.allow.iter().any(|a| same_ip(*a, ip))
    }

    fn peer_alive(&self, now: Mono) -> bool {
        self.confirmed()
            && !self.peer_closed
            && now.saturating_since(self.peer_last_ns) < self.config.peer_timeout_ns
    }

    fn progress(&self, count: u32) -> Progress {
        if count >= self.config.confirmations {
            Progress::Confirmed
        } else {
            Progress::Pending(count)
        }
    }

    /// The candidate after one more telegram: one longer if it continues the
    /// sequence, a new sequence of one otherwise.
    fn advance(
        &self,
        now: Mono,
        previous: Option<Candidate>,
        from: SocketAddr,
        ipoc: u64,
    ) -> Candidate {
        let max = self.config.prior_step.saturating_mul(CANDIDATE_MAX_STEPS);
        let count = match previous {
            Some(c)
                if same_addr(c.from, from) && ipoc > c.last_ipoc && ipoc - c.last_ipoc <= max =>
            {
                c.count.saturating_add(1)
            }
            _ => 1,
        };
        Candidate {
            from,
            last_ipoc: ipoc,
            count,
            last_rx_ns: now,
        }
    }

    /// The table slot of `from`, or the one heard from longest ago.
    fn slot_for(&self, from: SocketAddr) -> usize {
        if let Some(i) = self
            .candidates
            .iter()
            .position(|c| c.is_some_and(|c| same_addr(c.from, from)))
        {
            return i;
        }
        if let Some(i) = self.candidates.iter().position(Option::is_none) {
            return i;
        }
        self.candidates
            .iter()
            .enumerate()
            .min_by_key(|(_, c)| c.map_or(Mono::ZERO, |c| c.last_rx_ns))
            .map_or(0, |(i, _)| i)
    }
}

/// IPv4 and IPv4-mapped IPv6 compare equal (dual-stack sockets).
pub fn same_ip(a: IpAddr, b: IpAddr) -> bool {
    let canon = |ip: IpAddr| match ip {
        IpAddr::V6(v6) => v6.to_ipv4_mapped().map_or(ip, IpAddr::V4),
        v4 => v4,
    };
    canon(a) == canon(b)
}

/// Same IP (see [`same_ip`]) and port.
pub(crate) fn same_addr(a: SocketAddr, b: SocketAddr) -> bool {
    a.port() == b.port() && same_ip(a.ip(), b.ip())
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn admission(allow: &[&str]) -> Admission {
        Admission::new(AdmissionConfig {
            allow: allow.iter().map(|a| a.parse().unwrap()).collect(),
            peer_timeout_ns: Nanos::from_ns(36 * MS),
            confirmations: 3,
            prior_step: 12,
            reconnect_same_ip: false,
        })
    }

    fn addr(s: &str) -> SocketAddr {
        s.parse().unwrap()
    }

    #[test]
    fn strangers_by_port_zero_and_allow_list() {
        let a = admission(&["10.0.0.5"]);
        assert_eq!(
            a.source(Mono::from_ns(0), addr("10.0.0.5:0")),
            Source::Stranger
        );
        assert_eq!(
            a.source(Mono::from_ns(0), addr("10.0.0.6:5000")),
            Source::Stranger
        );
        assert_eq!(
            a.source(Mono::from_ns(0), addr("10.0.0.5:5000")),
            Source::Newcomer
        );
        assert_eq!(
            a.source(Mono::from_ns(0), addr("[::ffff:10.0.0.5]:5000")),
            Source::Newcomer
        );
    }

    #[test]
    fn the_first_sender_starts_and_is_pinned_by_ip_and_port_once_confirmed() {
        let mut a = admission(&[]);
        let robot = addr("127.0.0.1:40000");
        let other_port = addr("127.0.0.1:40001");
        assert_eq!(
            a.newcomer(Mono::from_ns(0), robot, 1_000),
            Progress::Confirmed
        );
        a.start_session(Mono::from_ns(0), robot);
        // Unconfirmed: another source may still take over (after confirming).
        assert_eq!(a.source(Mono::from_ns(MS), other_port), Source::Newcomer);
        a.peer_continued(Mono::from_ns(12 * MS));
        a.peer_continued(Mono::from_ns(24 * MS));
        assert!(a.confirmed());
        assert_eq!(a.source(Mono::from_ns(25 * MS), robot), Source::Peer);
        assert_eq!(
            a.source(Mono::from_ns(25 * MS), other_port),
            Source::Stranger
        );
        // Silent for the peer timeout: a newcomer may try.
        assert_eq!(
            a.source(Mono::from_ns(24 * MS + 36 * MS), other_port),
            Source::Newcomer
        );
    }

    #[test]
    fn a_takeover_needs_consecutive_consistent_telegrams() {
        let mut a = admission(&[]);
        let robot = addr("127.0.0.1:40000");
        let new = addr("127.0.0.1:40002");
        a.start_session(Mono::from_ns(0), robot);
        assert_eq!(
            a.newcomer(Mono::from_ns(MS), new, 500),
            Progress::Pending(1)
        );
        // A jump breaks the sequence.
        assert_eq!(
            a.newcomer(Mono::from_ns(2 * MS), new, 5_000),
            Progress::Pending(1)
        );
        assert_eq!(
            a.newcomer(Mono::from_ns(3 * MS), new, 5_012),
            Progress::Pending(2)
        );
        assert_eq!(
            a.newcomer(Mono::from_ns(4 * MS), new, 5_024),
            Progress::Confirmed
        );
    }

    #[test]
    fn a_restart_sequence_is_void_when_the_old_run_goes_on() {
        let mut a = admission(&[]);
        let robot = addr("127.0.0.1:40000");
        a.start_session(Mono::from_ns(0), robot);
        assert_eq!(
            a.restart_candidate(Mono::from_ns(MS), 12),
            Progress::Pending(1)
        );
        assert_eq!(
            a.restart_candidate(Mono::from_ns(2 * MS), 24),
            Progress::Pending(2)
        );
        a.peer_continued(Mono::from_ns(3 * MS));
        assert_eq!(
            a.restart_candidate(Mono::from_ns(4 * MS), 36),
            Progress::Pending(1)
        );
    }

    #[test]
    fn a_closed_connection_is_a_gone_peer() {
        let mut a = admission(&[]);
        let robot = addr("127.0.0.1:40000");
        a.start_session(Mono::from_ns(0), robot);
        a.peer_continued(Mono::from_ns(MS));
        a.peer_continued(Mono::from_ns(2 * MS));
        let new = addr("127.0.0.1:40003");
        assert_eq!(a.source(Mono::from_ns(3 * MS), new), Source::Stranger);
        a.closed(robot);
        assert_eq!(a.source(Mono::from_ns(3 * MS), new), Source::Newcomer);
    }
}
