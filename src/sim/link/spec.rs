//! The compact fault spec (`--faults`, `[link] faults`):
//!
//! ```text
//! spec   := item ("," item)*            "" or "none": no faults
//! item   := "seed=" N | fault
//! fault  := kind ["@" time [".." time]] [":" arg ("/" arg)*]
//! time   := number ("s" | "ms" | "c")   robot time, or cycles ("250c")
//! ```
//!
//! | kind | args (defaults) | what the link does in each cycle of the window |
//! |---|---|---|
//! | `drop` | `P` (1) | loses the robot's telegram with probability P |
//! | `duplicate` | `P` (1) | delivers it twice |
//! | `reorder` | `P` (1) | holds it and delivers it after the next one |
//! | `delay` | `N/P` (1/1) | delivers it N cycles later |
//! | `corrupt` | `N/P` (1/1) | flips N random bytes |
//! | `reply-drop`, `reply-duplicate`, `reply-reorder`, `reply-delay`, `reply-corrupt` | as above | the same to the gateway's replies |
//! | `replay` | `K` (200) | also delivers the robot's telegram of K cycles ago (spoofed robot address) |
//! | `forge-ipoc` | `±N` (required) | also delivers a copy of the robot's telegram with IPOC moved by N cycles (spoofed robot address) |
//! | `forge-ipoc-units` | `±N` (required) | the same, IPOC moved by N IPOC units (milliseconds on a real controller), e.g. less than one step |
//! | `stranger-port` | `±N` (0) | a copy (IPOC moved by N cycles) from another port of the robot's IP |
//! | `stranger-ip` | `±N` (0) | the same from another IP |
//! | `flood` | `N/S` (10/150) | N copies per cycle from another port of the robot's IP, IPOCs spread uniformly over ±S cycles |
//! | `gateway-crash` | `resume` or `cold` (resume) | not the link: the gateway process dies at the window's start (telegrams go unanswered, the robot holds its correction) and a new one starts at its end — `resume`: it finds the dead one's state record, `cold`: it has no state file (fail-stop) |
//!
//! A window without an end is open (from `time` on) for the per-telegram
//! kinds (drop … corrupt) and a single cycle for the injecting kinds (replay,
//! forge-ipoc, stranger-*, flood); without `@` a fault starts at 0. Injected
//! datagrams arrive just before the robot's telegram of their cycle.
//! Example: `seed=7,drop@2s..3s:0.1,replay@3s,forge-ipoc@4s:+99,stranger-port@5s`.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::time::Nanos;

/// A point in robot time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum At {
    /// Nanoseconds of robot time.
    Ns(u64),
    /// Controller cycles.
    Cycles(u64),
}

impl At {
    /// The cycle index this time falls in (rounded up), for a cycle of `cycle`.
    pub fn cycle(self, cycle: Nanos) -> u64 {
        match self {
            At::Cycles(c) => c,
            At::Ns(ns) => ns.div_ceil(cycle.as_ns().max(1)),
        }
    }
}

impl fmt::Display for At {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            At::Cycles(c) => write!(f, "{c}c"),
            At::Ns(ns) if ns % 1_000_000_000 == 0 => write!(f, "{}s", ns / 1_000_000_000),
            At::Ns(ns) if ns % 1_000_000 == 0 => write!(f, "{}ms", ns / 1_000_000),
            At::Ns(ns) => write!(f, "{}s", ns as f64 * 1e-9),
        }
    }
}

/// Which way a per-telegram fault acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Robot → gateway (telegrams).
    ToGateway,
    /// Gateway → robot (replies).
    ToRobot,
}

/// What a fault does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kind {
    /// Lose the datagram.
    Drop,
    /// Deliver it twice.
    Duplicate,
    /// Deliver it after the next one.
    Reorder,
    /// Deliver it this many cycles later.
    Delay {
        /// Cycles, ≥ 1.
        cycles: u32,
    },
    /// Flip this many random bytes.
    Corrupt {
        /// Bytes, ≥ 1.
        bytes: u32,
    },
    /// Also deliver the robot's telegram of `back` cycles ago.
    Replay {
        /// Cycles back, ≥ 1.
        back: u32,
    },
    /// Also deliver the current telegram with its IPOC moved by `cycles`.
    ForgeIpoc {
        /// IPOC jump in cycles (negative: backwards).
        cycles: i64,
    },
    /// Also deliver the current telegram with its IPOC moved by `units`
    /// (raw IPOC units, not cycles: a forgery between two genuine IPOCs).
    ForgeIpocUnits {
        /// IPOC offset in IPOC units (negative: backwards).
        units: i64,
    },
    /// A copy from another port of the robot's IP, IPOC moved by `cycles`.
    StrangerPort {
        /// IPOC offset in cycles.
        cycles: i64,
    },
    /// A copy from another IP, IPOC moved by `cycles`.
    StrangerIp {
        /// IPOC offset in cycles.
        cycles: i64,
    },
    /// `per_cycle` copies from another port of the robot's IP, IPOCs within ±`spread` cycles.
    Flood {
        /// Datagrams per cycle.
        per_cycle: u32,
        /// IPOC spread, cycles.
        spread: u32,
    },
    /// The gateway process dies for the window and a new one starts at its
    /// end (the lockstep driver acts on it; the link passes datagrams as usual).
    GatewayCrash {
        /// The new process finds the dead one's state record.
        resume: bool,
    },
}

impl Kind {
    /// Whether the fault injects datagrams (rather than acting on the robot's or the gateway's).
    pub fn injects(&self) -> bool {
        matches!(
            self,
            Kind::Replay { .. }
                | Kind::ForgeIpoc { .. }
                | Kind::ForgeIpocUnits { .. }
                | Kind::StrangerPort { .. }
                | Kind::StrangerIp { .. }
                | Kind::Flood { .. }
        )
    }
}

/// One fault of a spec.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// What it does.
    pub kind: Kind,
    /// Telegrams or replies (per-telegram kinds; injections go to the gateway).
    pub direction: Direction,
    /// Probability per datagram (per-telegram kinds), 0..=1.
    pub probability: f64,
    /// Window start.
    pub from: At,
    /// Window end (exclusive); `None`: see the module docs.
    pub until: Option<At>,
}

/// A parsed fault spec: the faults and the seed of their dice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct FaultSpec {
    /// The faults, in the order written.
    pub faults: Vec<Fault>,
    /// Seed of the link's random decisions.
    pub seed: u64,
}

impl Default for FaultSpec {
    fn default() -> Self {
        Self {
            faults: Vec::new(),
            seed: 1,
        }
    }
}

impl FaultSpec {
    /// The gateway crashes of the spec: the cycle the process dies in, the
    /// cycle a new one starts in (`None`: never), and whether it resumes.
    pub(crate) fn gateway_crashes(&self, cycle_ns: Nanos) -> Vec<(u64, Option<u64>, bool)> {
        self.faults
            .iter()
            .filter_map(|f| match f.kind {
                Kind::GatewayCrash { resume } => Some((
                    f.from.cycle(cycle_ns),
                    f.until.map(|u| u.cycle(cycle_ns)),
                    resume,
                )),
                _ => None,
            })
            .collect()
    }

    /// Whether the link is clean.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }
}

/// Why a fault spec was refused; names the item and its byte offset.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum SpecError {
    /// Unknown fault kind.
    #[error(
        "fault spec byte {offset}: unknown fault {name:?} (known: drop duplicate reorder delay corrupt, reply-… of those, replay forge-ipoc forge-ipoc-units stranger-port stranger-ip flood, seed=N)"
    )]
    UnknownKind {
        /// Byte offset of the item.
        offset: usize,
        /// What was written.
        name: String,
    },
    /// A time that is not `<number>s`, `<number>ms` or `<number>c`.
    #[error("fault spec byte {offset}: time {text:?} is not e.g. 2s, 1.5s, 500ms or 250c")]
    BadTime {
        /// Byte offset of the time.
        offset: usize,
        /// What was written.
        text: String,
    },
    /// A window whose end is not after its start.
    #[error("fault spec byte {offset}: window {text:?} ends before it starts")]
    EmptyWindow {
        /// Byte offset of the window.
        offset: usize,
        /// What was written.
        text: String,
    },
    /// A bad argument.
    #[error("fault spec byte {offset}: {kind} argument {text:?}: expected {expected}")]
    BadArg {
        /// Byte offset of the argument list.
        offset: usize,
        /// Fault kind.
        kind: &'static str,
        /// What was written.
        text: String,
        /// What is allowed.
        expected: &'static str,
    },
    /// `seed=` with a bad number.
    #[error("fault spec byte {offset}: seed {text:?} is not an unsigned integer")]
    BadSeed {
        /// Byte offset.
        offset: usize,
        /// What was written.
        text: String,
    },
}

const KINDS: [&str; 17] = [
    "drop",
    "duplicate",
    "reorder",
    "delay",
    "corrupt",
    "reply-drop",
    "reply-duplicate",
    "reply-reorder",
    "reply-delay",
    "reply-corrupt",
    "replay",
    "forge-ipoc",
    "forge-ipoc-units",
    "stranger-port",
    "stranger-ip",
    "flood",
    "gateway-crash",
];

fn parse_time(text: &str, offset: usize) -> Result<At, SpecError> {
    let bad = || SpecError::BadTime {
        offset,
        text: text.to_owned(),
    };
    let t = text.trim();
    if let Some(c) = t.strip_suffix('c') {
        return c.parse::<u64>().map(At::Cycles).map_err(|_| bad());
    }
    let (num, scale) = if let Some(ms) = t.strip_suffix("ms") {
        (ms, 1e6)
    } else if let Some(s) = t.strip_suffix('s') {
        (s, 1e9)
    } else {
        return Err(bad());
    };
    let v: f64 = num.parse().map_err(|_| bad())?;
    let ns = v * scale;
    if !(ns.is_finite() && (0.0..1e19).contains(&ns)) {
        return Err(bad());
    }
    Ok(At::Ns(ns.round() as u64))
}

fn parse_prob(kind: &'static str, text: &str, offset: usize) -> Result<f64, SpecError> {
    match text.parse::<f64>() {
        Ok(p) if (0.0..=1.0).contains(&p) => Ok(p),
        _ => Err(SpecError::BadArg {
            offset,
            kind,
            text: text.to_owned(),
            expected: "a probability 0..1",
        }),
    }
}

fn parse_count(
    kind: &'static str,
    text: &str,
    offset: usize,
    expected: &'static str,
) -> Result<u32, SpecError> {
    match text.parse::<u32>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(SpecError::BadArg {
            offset,
            kind,
            text: text.to_owned(),
            expected,
        }),
    }
}

fn parse_signed(kind: &'static str, text: &str, offset: usize) -> Result<i64, SpecError> {
    let t = text.strip_prefix('+').unwrap_or(text);
    match t.parse::<i64>() {
        Ok(n) if n.unsigned_abs() <= 1 << 40 => Ok(n),
        _ => Err(SpecError::BadArg {
            offset,
            kind,
            text: text.to_owned(),
            expected: "a whole number of cycles such as +99 or -500",
        }),
    }
}

fn parse_fault(item: &str, offset: usize) -> Result<Fault, SpecError> {
    let (head, args) = match item.split_once(':') {
        Some((h, a)) => (h, Some(a)),
        None => (item, None),
    };
    let args_offset = offset + head.len() + 1;
    let (name, window) = match head.split_once('@') {
        Some((n, w)) => (n.trim(), Some(w)),
        None => (head.trim(), None),
    };
    let Some(&kind_name) = KINDS.iter().find(|k| **k == name) else {
        return Err(SpecError::UnknownKind {
            offset,
            name: name.to_owned(),
        });
    };
    let window_offset = offset + name.len() + 1;
    let (from, until) = match window {
        None => (At::Ns(0), None),
        Some(w) => match w.split_once("..") {
            Some((a, b)) => {
                let from = parse_time(a, window_offset)?;
                let until = parse_time(b, window_offset + a.len() + 2)?;
                let key = |t: At| match t {
                    At::Ns(ns) => (0, ns),
                    At::Cycles(c) => (1, c),
                };
                // Mixed units are only compared once the cycle is known.
                if key(from).0 == key(until).0 && key(until).1 <= key(from).1 {
                    return Err(SpecError::EmptyWindow {
                        offset: window_offset,
                        text: w.to_owned(),
                    });
                }
                (from, Some(until))
            }
            None => (parse_time(w, window_offset)?, None),
        },
    };
    let parts: Vec<&str> = args.map_or_else(Vec::new, |a| a.split('/').map(str::trim).collect());
    let arg = |i: usize| parts.get(i).copied().filter(|s| !s.is_empty());
    let too_many = |n: usize, expected: &'static str| {
        if parts.len() > n {
            Err(SpecError::BadArg {
                offset: args_offset,
                kind: kind_name,
                text: args.unwrap_or("").to_owned(),
                expected,
            })
        } else {
            Ok(())
        }
    };
    let base = kind_name.strip_prefix("reply-");
    let direction = if base.is_some() {
        Direction::ToRobot
    } else {
        Direction::ToGateway
    };
    let mut probability = 1.0;
    let kind = match base.unwrap_or(kind_name) {
        "drop" | "duplicate" | "reorder" => {
            too_many(1, "at most one argument, a probability 0..1")?;
            if let Some(p) = arg(0) {
                probability = parse_prob(kind_name, p, args_offset)?;
            }
            match base.unwrap_or(kind_name) {
                "drop" => Kind::Drop,
                "duplicate" => Kind::Duplicate,
                _ => Kind::Reorder,
            }
        }
        "delay" | "corrupt" => {
            too_many(2, "N or N/P (count ≥ 1, probability 0..1)")?;
            let n = match arg(0) {
                Some(n) => parse_count(kind_name, n, args_offset, "a count ≥ 1")?,
                None => 1,
            };
            if let Some(p) = arg(1) {
                probability = parse_prob(kind_name, p, args_offset)?;
            }
            if base.unwrap_or(kind_name) == "delay" {
                Kind::Delay { cycles: n }
            } else {
                Kind::Corrupt { bytes: n }
            }
        }
        "replay" => {
            too_many(1, "K, the cycles back")?;
            Kind::Replay {
                back: match arg(0) {
                    Some(k) => parse_count(kind_name, k, args_offset, "cycles back ≥ 1")?,
                    None => 200,
                },
            }
        }
        "forge-ipoc-units" => {
            too_many(1, "the IPOC offset in IPOC units, e.g. +1 or -11")?;
            let Some(n) = arg(0) else {
                return Err(SpecError::BadArg {
                    offset: args_offset.min(offset + item.len()),
                    kind: kind_name,
                    text: String::new(),
                    expected: "the IPOC offset in IPOC units, e.g. forge-ipoc-units@4s:-11",
                });
            };
            Kind::ForgeIpocUnits {
                units: parse_signed(kind_name, n, args_offset)?,
            }
        }
        "forge-ipoc" => {
            too_many(1, "the IPOC jump in cycles, e.g. +99 or -500")?;
            let Some(n) = arg(0) else {
                return Err(SpecError::BadArg {
                    offset: args_offset.min(offset + item.len()),
                    kind: kind_name,
                    text: String::new(),
                    expected: "the IPOC jump in cycles, e.g. forge-ipoc@4s:+99",
                });
            };
            Kind::ForgeIpoc {
                cycles: parse_signed(kind_name, n, args_offset)?,
            }
        }
        "gateway-crash" => {
            too_many(1, "resume or cold")?;
            let resume = match arg(0) {
                None | Some("resume") => true,
                Some("cold") => false,
                Some(other) => {
                    return Err(SpecError::BadArg {
                        offset: args_offset,
                        kind: kind_name,
                        text: other.to_owned(),
                        expected: "resume (with the state record) or cold (without one)",
                    });
                }
            };
            Kind::GatewayCrash { resume }
        }
        "stranger-port" | "stranger-ip" => {
            too_many(1, "the IPOC offset in cycles")?;
            let cycles = match arg(0) {
                Some(n) => parse_signed(kind_name, n, args_offset)?,
                None => 0,
            };
            if kind_name == "stranger-port" {
                Kind::StrangerPort { cycles }
            } else {
                Kind::StrangerIp { cycles }
            }
        }
        _ => {
            too_many(2, "N or N/S (datagrams per cycle, IPOC spread in cycles)")?;
            let per_cycle = match arg(0) {
                Some(n) => parse_count(kind_name, n, args_offset, "datagrams per cycle ≥ 1")?,
                None => 10,
            };
            let spread = match arg(1) {
                Some(s) => parse_count(kind_name, s, args_offset, "an IPOC spread ≥ 1 cycle")?,
                None => 150,
            };
            Kind::Flood { per_cycle, spread }
        }
    };
    Ok(Fault {
        kind,
        direction,
        probability,
        from,
        until,
    })
}

impl FromStr for FaultSpec {
    type Err = SpecError;

    fn from_str(s: &str) -> Result<Self, SpecError> {
        let mut spec = FaultSpec::default();
        if s.trim().is_empty() || s.trim() == "none" {
            return Ok(spec);
        }
        let mut offset = 0;
        for raw in s.split(',') {
            let lead = raw.len() - raw.trim_start().len();
            let item = raw.trim();
            let at = offset + lead;
            offset += raw.len() + 1;
            if item.is_empty() {
                continue;
            }
            if let Some(seed) = item.strip_prefix("seed=") {
                spec.seed = seed.trim().parse().map_err(|_| SpecError::BadSeed {
                    offset: at,
                    text: seed.to_owned(),
                })?;
                continue;
            }
            spec.faults.push(parse_fault(item, at)?);
        }
        Ok(spec)
    }
}

impl TryFrom<String> for FaultSpec {
    type Error = SpecError;

    fn try_from(s: String) -> Result<Self, SpecError> {
        s.parse()
    }
}

impl From<FaultSpec> for String {
    fn from(s: FaultSpec) -> String {
        s.to_string()
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let prefix = if self.direction == Direction::ToRobot && !self.kind.injects() {
            "reply-"
        } else {
            ""
        };
        let name = match self.kind {
            Kind::Drop => "drop",
            Kind::Duplicate => "duplicate",
            Kind::Reorder => "reorder",
            Kind::Delay { .. } => "delay",
            Kind::Corrupt { .. } => "corrupt",
            Kind::Replay { .. } => "replay",
            Kind::ForgeIpoc { .. } => "forge-ipoc",
            Kind::ForgeIpocUnits { .. } => "forge-ipoc-units",
            Kind::StrangerPort { .. } => "stranger-port",
            Kind::StrangerIp { .. } => "stranger-ip",
            Kind::Flood { .. } => "flood",
            Kind::GatewayCrash { .. } => "gateway-crash",
        };
        write!(f, "{prefix}{name}@{}", self.from)?;
        if let Some(u) = self.until {
            write!(f, "..{u}")?;
        }
        let p = self.probability;
        match self.kind {
            Kind::Drop | Kind::Duplicate | Kind::Reorder => write!(f, ":{p}"),
            Kind::Delay { cycles: n } | Kind::Corrupt { bytes: n } => write!(f, ":{n}/{p}"),
            Kind::Replay { back } => write!(f, ":{back}"),
            Kind::ForgeIpocUnits { units } => write!(f, ":{units:+}"),
            Kind::ForgeIpoc { cycles }
            | Kind::StrangerPort { cycles }
            | Kind::StrangerIp { cycles } => {
                write!(f, ":{cycles:+}")
            }
            Kind::Flood { per_cycle, spread } => write!(f, ":{per_cycle}/{spread}"),
            Kind::GatewayCrash { resume } => {
                write!(f, ":{}", if resume { "resume" } else { "cold" })
            }
        }
    }
}

impl fmt::Display for FaultSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "seed={}", self.seed)?;
        for fault in &self.faults {
            write!(f, ",{fault}")?;
        }
        Ok(())
    }
}
