//! forcegate: a hardware-in-the-loop gateway that closes a force-control loop
//! around a KUKA robot's position control over RSI.
//!
//! Architecture (see `docs/architecture.md`): one pure cycle (`cycle`), thin
//! I/O around it (`gateway`). `rsi`, `ft`, `kin`, `control`, `analysis`, `sim` and
//! `cycle` never read a clock or touch a socket: bytes and `now` go in,
//! bytes and decisions come out.

pub mod analysis;
pub mod config;
pub mod control;
pub mod cycle;

pub mod ft;
pub mod gateway;
pub mod harness;
pub mod ident;
pub mod kin;
pub mod platform;
pub mod record;
pub mod report;
pub mod rsi;
pub mod signal;
pub mod sim;
pub mod time;
pub mod units;

/// An error and its sources on one line: `error: cause: root cause`.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(x) = src {
        s.push_str(": ");
        s.push_str(&x.to_string());
        src = x.source();
    }
    s
}
