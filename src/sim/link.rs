//! Deterministic link faults between the mock controller and the gateway
//! endpoint (smoltcp's `FaultInjector` idea), sans-IO.
//!
//! The robot hands its telegram of each cycle to [`Link::transmit`]; the link
//! decides, with a seeded generator, what reaches the gateway in that cycle and
//! from which source: the telegram itself, nothing (dropped), twice, late
//! (delayed, reordered), corrupted, and datagrams nobody honest sent — an
//! earlier telegram replayed, a copy with a forged IPOC jump, copies from
//! another port of the robot's IP or from another IP, a flood. Each gateway
//! reply goes back through [`Link::reply`]; replies for the robot come out of
//! [`Link::take_replies`] (possibly dropped, late, doubled or corrupted),
//! replies addressed to a stranger never reach the robot and are counted.
//!
//! Time is the robot's: one `transmit` per controller cycle, windows in robot
//! time or cycles (see [`spec`] for the grammar). The same spec and seed give
//! the same datagrams, so a lockstep experiment with faults is as repeatable
//! as one without; `harness::mock_krc` puts the same decisions on real sockets.

pub mod spec;

use std::collections::VecDeque;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};

use serde::{Deserialize, Serialize};

use crate::sim::noise::Gaussian;
use crate::time::{Mono, Nanos};
pub use spec::{At, Direction, Fault, FaultSpec, Kind, SpecError};

/// Who a datagram on the robot side of the link comes from (or goes to).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Source {
    /// The robot's own address (also what a spoofed replay or forgery claims).
    Robot,
    /// Another port of the robot's IP.
    StrangerPort,
    /// Another IP.
    StrangerIp,
}

/// The addresses the sources have in a lockstep run (the endpoint sees them
/// as `from`). Real sockets use their own (`harness::mock_krc`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Addresses {
    /// The robot controller (an ephemeral port, as real controllers use).
    pub robot: SocketAddr,
    /// Another port of the robot's IP.
    pub stranger_port: SocketAddr,
    /// Another host.
    pub stranger_ip: SocketAddr,
}

/// The robot's address in lockstep runs.
pub const ROBOT_ADDR: SocketAddr =
    SocketAddr::new(IpAddr::V4(Ipv4Addr::new(192, 168, 1, 20)), 50_000);

impl Default for Addresses {
    fn default() -> Self {
        Self {
            robot: ROBOT_ADDR,
            stranger_port: SocketAddr::new(ROBOT_ADDR.ip(), 50_001),
            stranger_ip: SocketAddr::new(IpAddr::V4(Ipv4Addr::new(192, 168, 1, 99)), 50_000),
        }
    }
}

impl Addresses {
    /// The address of `source`.
    pub fn of(&self, source: Source) -> SocketAddr {
        match source {
            Source::Robot => self.robot,
            Source::StrangerPort => self.stranger_port,
            Source::StrangerIp => self.stranger_ip,
        }
    }

    /// The source `addr` stands for (a reply's destination), if any.
    pub fn source(&self, addr: SocketAddr) -> Option<Source> {
        [Source::Robot, Source::StrangerPort, Source::StrangerIp]
            .into_iter()
            .find(|s| self.of(*s) == addr)
    }
}

/// `[link]` of a scenario: faults on the simulated network.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkParams {
    /// The compact fault spec (see [`spec`]), e.g. `"seed=3,replay@10s"`.
    pub faults: FaultSpec,
}

/// A datagram the link delivers to the gateway.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Datagram {
    /// Who sent it.
    pub source: Source,
    /// When it arrives, on the lockstep's clock (injections and late ones half
    /// a cycle before the cycle's own telegram).
    pub at_ns: Mono,
    /// What arrives.
    pub bytes: Vec<u8>,
    /// What the link did to it (`None`: the robot's telegram as sent).
    pub fault: Option<Applied>,
}

/// What the link did to a datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Applied {
    /// A second copy.
    Duplicated,
    /// Delivered after its successor.
    Reordered,
    /// Delivered cycles late.
    Delayed,
    /// Bytes flipped.
    Corrupted,
    /// An earlier telegram again.
    Replayed,
    /// IPOC forged.
    Forged,
    /// From a stranger.
    Stranger,
    /// Part of a flood.
    Flood,
}

/// What the link did so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct LinkStats {
    /// Telegrams the robot sent.
    pub sent: u64,
    /// Datagrams delivered to the gateway (all sources).
    pub delivered: u64,
    /// Robot telegrams lost.
    pub dropped: u64,
    /// Extra copies delivered.
    pub duplicated: u64,
    /// Telegrams delivered after their successor.
    pub reordered: u64,
    /// Telegrams delivered late.
    pub delayed: u64,
    /// Telegrams delivered corrupted.
    pub corrupted: u64,
    /// Earlier telegrams replayed.
    pub replayed: u64,
    /// Telegrams with a forged IPOC.
    pub forged: u64,
    /// Datagrams from strangers (incl. floods).
    pub stranger: u64,
    /// Replies the gateway sent to the robot's address.
    pub replies: u64,
    /// Replies the gateway sent to a stranger (the robot never sees them).
    pub replies_to_strangers: u64,
    /// Replies lost.
    pub replies_dropped: u64,
    /// Replies duplicated.
    pub replies_duplicated: u64,
    /// Replies delivered after their successor.
    pub replies_reordered: u64,
    /// Replies delivered late.
    pub replies_delayed: u64,
    /// Replies corrupted.
    pub replies_corrupted: u64,
}

/// One fault with its window in cycles.
#[derive(Debug, Clone, Copy)]
struct Active {
    fault: Fault,
    from: u64,
    until: u64,
}

impl Active {
    fn covers(&self, cycle: u64) -> bool {
        cycle >= self.from && cycle < self.until
    }
}

/// Most telegrams kept for replays.
const MAX_HISTORY: usize = 100_000;

/// The seeded fault layer.
pub struct Link {
    faults: Vec<Active>,
    dice: Gaussian,
    cycle_ns: Nanos,
    ipoc_step: u64,
    /// Index of the current cycle (incremented by `transmit`).
    cycle: u64,
    started: bool,
    history: VecDeque<Vec<u8>>,
    history_len: usize,
    /// Telegrams in flight to the gateway: (due cycle, datagram).
    delayed: Vec<(u64, Datagram)>,
    held: Option<Datagram>,
    /// Replies in flight to the robot: (due cycle, bytes).
    replies: Vec<(u64, Vec<u8>)>,
    held_reply: Option<Vec<u8>>,
    ready: Vec<Vec<u8>>,
    /// Byte buffers handed back ([`Link::recycle`]), reused for the next
    /// datagrams and replies instead of allocating and copying new ones.
    spare: Vec<Vec<u8>>,
    stats: LinkStats,
}

/// Most spare buffers kept (a cycle uses two without faults).
const MAX_SPARE: usize = 64;

/// What the link does to one datagram in a cycle ([`Link::fate`]).
struct Fate {
    /// Copies that arrive (0: dropped).
    copies: u32,
    /// Cycles it is held back.
    delay: u32,
    /// Held for the next datagram to overtake it.
    reorder: bool,
    /// Corruptions applied to its bytes.
    corrupted: u64,
}

impl Link {
    /// A link for a controller cycle of `cycle_ns` (its IPOC advances by the
    /// cycle in ms, as on a real controller).
    pub fn new(spec: &FaultSpec, cycle_ns: Nanos) -> Self {
        let cycle_ns = cycle_ns.max(Nanos::from_ns(1));
        let faults: Vec<Active> = spec
            .faults
            .iter()
            .map(|f| {
                let from = f.from.cycle(cycle_ns);
                let until = match f.until {
                    Some(u) => u.cycle(cycle_ns).max(from + 1),
                    None if f.kind.injects() => from + 1,
                    None => u64::MAX,
                };
                Active {
                    fault: *f,
                    from,
                    until,
                }
            })
            .collect();
        let history_len = faults
            .iter()
            .filter_map(|a| match a.fault.kind {
                Kind::Replay { back } => Some(back as usize + 1),
                _ => None,
            })
            .max()
            .unwrap_or(0)
            .min(MAX_HISTORY);
        Self {
            faults,
            dice: Gaussian::new(spec.seed),
            cycle_ns,
            ipoc_step: (cycle_ns.as_ns() / 1_000_000).max(1),
            cycle: 0,
            started: false,
            history: VecDeque::with_capacity(history_len),
            history_len,
            delayed: Vec::new(),
            held: None,
            replies: Vec::new(),
            held_reply: None,
            ready: Vec::new(),
            spare: Vec::new(),
            stats: LinkStats::default(),
        }
    }

    /// Takes back the datagrams of a cycle once they are handled (clearing
    /// `used`): their buffers carry the next cycle's bytes, so a run without
    /// faults allocates nothing per cycle.
    pub fn recycle(&mut self, used: &mut Vec<Datagram>) {
        for d in used.drain(..) {
            self.keep_spare(d.bytes);
        }
    }

    /// Takes back replies from [`Link::take_replies`] once they are read
    /// (clearing `used`).
    pub fn recycle_replies(&mut self, used: &mut Vec<Vec<u8>>) {
        for r in used.drain(..) {
            self.keep_spare(r);
        }
    }

    fn keep_spare(&mut self, buf: Vec<u8>) {
        if self.spare.len() < MAX_SPARE {
            self.spare.push(buf);
        }
    }

    /// `bytes` in a spare buffer (or a new one).
    fn copy_of(&mut self, bytes: &[u8]) -> Vec<u8> {
        let mut buf = self.spare.pop().unwrap_or_default();
        buf.clear();
        buf.extend_from_slice(bytes);
        buf
    }

    /// Counters so far.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// The cycle of the last `transmit` (0-based).
    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    fn roll(&mut self, p: f64) -> bool {
        p >= 1.0 || (p > 0.0 && self.dice.uniform() < p)
    }

    /// Faults of `direction` active now whose dice say yes, in spec order.
    fn hits(&mut self, direction: Direction) -> Vec<Kind> {
        let cycle = self.cycle;
        let candidates: Vec<(Kind, f64)> = self
            .faults
            .iter()
            .filter(|a| {
                !a.fault.kind.injects() && a.fault.direction == direction && a.covers(cycle)
            })
            .map(|a| (a.fault.kind, a.fault.probability))
            .collect();
        candidates
            .into_iter()
            .filter(|(_, p)| self.roll(*p))
            .map(|(k, _)| k)
            .collect()
    }

    /// What the faults that hit this cycle in `direction` do to its datagram `bytes`:
    /// corruptions are applied to them at once, the rest is returned.
    fn fate(&mut self, direction: Direction, bytes: &mut [u8]) -> Fate {
        let mut f = Fate {
            copies: 1,
            delay: 0,
            reorder: false,
            corrupted: 0,
        };
        for kind in self.hits(direction) {
            match kind {
                Kind::Drop => f.copies = 0,
                Kind::Duplicate => f.copies = f.copies.max(1) + 1,
                Kind::Reorder => f.reorder = true,
                Kind::Delay { cycles } => f.delay = f.delay.max(cycles),
                Kind::Corrupt { bytes: n } => {
                    self.corrupt(bytes, n);
                    f.corrupted += 1;
                }
                _ => {}
            }
        }
        f
    }

    fn corrupt(&mut self, bytes: &mut [u8], n: u32) {
        if bytes.is_empty() {
            return;
        }
        for _ in 0..n {
            let at = (self.dice.next_u64() % bytes.len() as u64) as usize;
            let flip = (self.dice.next_u64() % 255) as u8 + 1;
            if let Some(b) = bytes.get_mut(at) {
                *b ^= flip;
            }
        }
    }

    /// The robot sends `bytes` (its telegram of this cycle) at `now`; what
    /// reaches the gateway in this cycle is appended to `out`, in arrival order.
    pub fn transmit(&mut self, now: Mono, bytes: &[u8], out: &mut Vec<Datagram>) {
        if self.started {
            self.cycle += 1;
        }
        self.started = true;
        self.stats.sent += 1;
        let early = now.saturating_sub(self.cycle_ns / 2);
        let first = out.len();
        // Late ones due now arrived during the previous cycle.
        let cycle = self.cycle;
        let mut due: Vec<(u64, Datagram)> = Vec::new();
        self.delayed.retain(|(c, d)| {
            if *c <= cycle {
                due.push((*c, d.clone()));
                false
            } else {
                true
            }
        });
        for (_, mut d) in due {
            d.at_ns = early;
            out.push(d);
        }
        self.inject(early, bytes, out);
        // The robot's own telegram.
        let mut own = Datagram {
            source: Source::Robot,
            at_ns: now,
            bytes: self.copy_of(bytes),
            fault: None,
        };
        let Fate {
            copies,
            delay,
            reorder,
            corrupted,
        } = self.fate(Direction::ToGateway, &mut own.bytes);
        if corrupted > 0 {
            own.fault = Some(Applied::Corrupted);
            self.stats.corrupted += corrupted;
        }
        let released = self.held.take();
        if copies == 0 {
            self.stats.dropped += 1;
        } else if delay > 0 {
            self.stats.delayed += 1;
            own.fault = Some(Applied::Delayed);
            for _ in 0..copies {
                self.delayed
                    .push((self.cycle + u64::from(delay), own.clone()));
            }
        } else if reorder && released.is_none() {
            self.stats.reordered += 1;
            own.fault = Some(Applied::Reordered);
            self.held = Some(own.clone());
        } else {
            // The telegram itself first, then its copies.
            let at = out.len();
            for _ in 1..copies {
                self.stats.duplicated += 1;
                let mut d = own.clone();
                d.fault = Some(Applied::Duplicated);
                out.push(d);
            }
            out.insert(at, own);
        }
        if let Some(mut r) = released {
            r.at_ns = now;
            out.push(r);
        }
        // Remember what the robot really sent, for replays.
        if self.history_len > 0 {
            if self.history.len() >= self.history_len {
                self.history.pop_front();
            }
            self.history.push_back(bytes.to_vec());
        }
        self.stats.delivered += (out.len() - first) as u64;
    }

    /// Injections of this cycle, derived from the robot's current telegram.
    fn inject(&mut self, at_ns: Mono, current: &[u8], out: &mut Vec<Datagram>) {
        let cycle = self.cycle;
        let now: Vec<Kind> = self
            .faults
            .iter()
            .filter(|a| a.fault.kind.injects() && a.covers(cycle))
            .map(|a| a.fault.kind)
            .collect();
        if now.is_empty() {
            // Nothing to inject (every run without injection faults): no scan
            // of the telegram for its IPOC.
            return;
        }
        let ipoc = ipoc_of(current);
        let step = self.ipoc_step as i64;
        for kind in now {
            let moved_by_units = |units: i128| -> Option<Vec<u8>> {
                let target = i128::from(ipoc?) + units;
                with_ipoc(current, u64::try_from(target.max(0)).unwrap_or(u64::MAX))
            };
            let moved = |cycles: i64| moved_by_units(i128::from(cycles) * i128::from(step));
            let mut push = |source: Source, bytes: Vec<u8>, fault: Applied| {
                out.push(Datagram {
                    source,
                    at_ns,
                    bytes,
                    fault: Some(fault),
                });
            };
            match kind {
                Kind::Replay { back } => {
                    // The telegram of `back` cycles ago, or the oldest kept.
                    let k = (back as usize).min(self.history.len());
                    let old = if k == 0 {
                        None
                    } else {
                        self.history.get(self.history.len() - k).cloned()
                    };
                    let bytes = old.unwrap_or_else(|| current.to_vec());
                    self.stats.replayed += 1;
                    push(Source::Robot, bytes, Applied::Replayed);
                }
                Kind::ForgeIpoc { cycles } => {
                    if let Some(b) = moved(cycles) {
                        self.stats.forged += 1;
                        push(Source::Robot, b, Applied::Forged);
                    }
                }
                Kind::ForgeIpocUnits { units } => {
                    if let Some(b) = moved_by_units(i128::from(units)) {
                        self.stats.forged += 1;
                        push(Source::Robot, b, Applied::Forged);
                    }
                }
                Kind::StrangerPort { cycles } | Kind::StrangerIp { cycles } => {
                    if let Some(b) = moved(cycles) {
                        self.stats.stranger += 1;
                        let source = if matches!(kind, Kind::StrangerPort { .. }) {
                            Source::StrangerPort
                        } else {
                            Source::StrangerIp
                        };
                        push(source, b, Applied::Stranger);
                    }
                }
                Kind::Flood { per_cycle, spread } => {
                    for _ in 0..per_cycle {
                        let width = 2 * u64::from(spread) + 1;
                        let offset = (self.dice.next_u64() % width) as i64 - i64::from(spread);
                        let Some(b) = moved(offset) else { break };
                        self.stats.stranger += 1;
                        out.push(Datagram {
                            source: Source::StrangerPort,
                            at_ns,
                            bytes: b,
                            fault: Some(Applied::Flood),
                        });
                    }
                }
                _ => {}
            }
        }
    }

    /// The gateway sent `bytes` to `to`. Replies for the robot come out of
    /// [`Link::take_replies`] (now or, if delayed, in a later cycle); replies
    /// to a stranger are counted and vanish.
    pub fn reply(&mut self, to: Source, bytes: &[u8]) {
        if to != Source::Robot {
            self.stats.replies_to_strangers += 1;
            return;
        }
        self.stats.replies += 1;
        let mut reply = self.copy_of(bytes);
        let Fate {
            copies,
            delay,
            reorder,
            corrupted,
        } = self.fate(Direction::ToRobot, &mut reply);
        self.stats.replies_corrupted += corrupted;
        let released = self.held_reply.take();
        if copies == 0 {
            self.stats.replies_dropped += 1;
        } else if delay > 0 {
            self.stats.replies_delayed += 1;
            for _ in 0..copies {
                self.replies
                    .push((self.cycle + u64::from(delay), reply.clone()));
            }
        } else if reorder && released.is_none() {
            self.stats.replies_reordered += 1;
            self.held_reply = Some(reply);
        } else {
            self.stats.replies_duplicated += u64::from(copies - 1);
            for _ in 1..copies {
                self.ready.push(reply.clone());
            }
            self.ready.push(reply);
        }
        if let Some(r) = released {
            self.ready.push(r);
        }
    }

    /// Replies that reach the robot now (late ones first), in arrival order.
    pub fn take_replies(&mut self, out: &mut Vec<Vec<u8>>) {
        let cycle = self.cycle;
        let mut i = 0;
        while i < self.replies.len() {
            if self.replies.get(i).is_some_and(|(c, _)| *c <= cycle) {
                let (_, r) = self.replies.remove(i);
                out.push(r);
            } else {
                i += 1;
            }
        }
        out.append(&mut self.ready);
    }
}

/// The IPOC of a telegram (the text of its last `<IPOC>` element).
pub fn ipoc_of(bytes: &[u8]) -> Option<u64> {
    let (start, end) = ipoc_span(bytes)?;
    std::str::from_utf8(bytes.get(start..end)?)
        .ok()?
        .trim()
        .parse()
        .ok()
}

/// `bytes` with its IPOC replaced by `ipoc`.
pub(crate) fn with_ipoc(bytes: &[u8], ipoc: u64) -> Option<Vec<u8>> {
    let (start, end) = ipoc_span(bytes)?;
    let mut out = Vec::with_capacity(bytes.len() + 20);
    out.extend_from_slice(bytes.get(..start)?);
    out.extend_from_slice(ipoc.to_string().as_bytes());
    out.extend_from_slice(bytes.get(end..)?);
    Some(out)
}

fn ipoc_span(bytes: &[u8]) -> Option<(usize, usize)> {
    const OPEN: &[u8] = b"<IPOC>";
    const CLOSE: &[u8] = b"</IPOC>";
    let open = bytes.windows(OPEN.len()).rposition(|w| w == OPEN)?;
    let start = open + OPEN.len();
    let len = bytes
        .get(start..)?
        .windows(CLOSE.len())
        .position(|w| w == CLOSE)?;
    Some((start, start + len))
}

#[cfg(test)]
mod tests;
