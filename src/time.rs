//! Time as types: an instant on the monotonic clock ([`Mono`]), an instant on
//! the wall clock ([`UnixNs`]) and a span between two instants ([`Nanos`]).
//! The bottom layer: it imports nothing of the crate, so every module may
//! use it (`platform::clock` produces the instants).
//!
//! Why not bare `u64`: the gateway holds three kinds of nanoseconds — the
//! monotonic `now` of the sans-IO core, the Unix-epoch stamps of the
//! recording and spans (turnaround, timeouts, the cycle) — and a `u64` lets
//! any of them stand for another. The robot's own time is no nanosecond
//! count at all: the IPOC is a counter (a plain `u64` named `ipoc`), and
//! robot time in the cycle is `cycle_index × rsi.cycle` in seconds (`f64`).
//!
//! Why [`Nanos`] and not `std::time::Duration` for spans: the core does its
//! time arithmetic in saturating `u64` nanoseconds (a turnaround of an
//! instant before the receive time is 0, never a panic), the restart-state
//! record and the fixed-size events carry spans as one `u64`, and `Duration`
//! (16 bytes, panicking `-`) would change both. Configured durations stay
//! `Duration` (written with their unit, `units::duration`) and become a
//! [`Nanos`] once, where the config is read ([`Nanos::from_duration`]).
//!
//! All three are `#[repr(transparent)]` over `u64` and serialize as that
//! `u64` (`serde(transparent)`), so recordings, metrics and the state file
//! are the same bytes as before the types.

use std::ops::{Add, AddAssign, Div, Mul, Sub};

/// An instant of the monotonic clock, ns since an arbitrary origin
/// (`CLOCK_MONOTONIC`: the same in every process of one boot). What `now`
/// is in the sans-IO core; lockstep runs start theirs at 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, serde::Serialize)]
#[serde(transparent)]
#[repr(transparent)]
pub struct Mono(u64);

/// An instant of the wall clock, ns since the Unix epoch: the recording's
/// `log_time` and the names and headers of its files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, serde::Serialize)]
#[serde(transparent)]
#[repr(transparent)]
pub struct UnixNs(u64);

/// A span of time in ns: the difference of two instants of one clock, a
/// timeout, a cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, serde::Serialize)]
#[serde(transparent)]
#[repr(transparent)]
pub struct Nanos(u64);

impl Mono {
    /// The clock's origin (a lockstep run's first instant).
    pub const ZERO: Self = Self(0);

    /// The instant `ns` after the clock's origin.
    pub const fn from_ns(ns: u64) -> Self {
        Self(ns)
    }

    /// Nanoseconds since the clock's origin.
    pub const fn as_ns(self) -> u64 {
        self.0
    }

    /// The span since `earlier`; zero if `earlier` is in fact later.
    pub const fn saturating_since(self, earlier: Self) -> Nanos {
        Nanos(self.0.saturating_sub(earlier.0))
    }

    /// The span since `earlier`, `None` if `earlier` is later.
    pub const fn checked_since(self, earlier: Self) -> Option<Nanos> {
        match self.0.checked_sub(earlier.0) {
            Some(ns) => Some(Nanos(ns)),
            None => None,
        }
    }

    /// `span` later, the clock's end at most.
    pub const fn saturating_add(self, span: Nanos) -> Self {
        Self(self.0.saturating_add(span.0))
    }

    /// `span` earlier, the origin at least.
    pub const fn saturating_sub(self, span: Nanos) -> Self {
        Self(self.0.saturating_sub(span.0))
    }
}

impl UnixNs {
    /// The epoch itself (also what an unreadable wall clock reads).
    pub const EPOCH: Self = Self(0);

    /// The instant `ns` after the Unix epoch.
    pub const fn from_ns(ns: u64) -> Self {
        Self(ns)
    }

    /// Nanoseconds since the Unix epoch.
    pub const fn as_ns(self) -> u64 {
        self.0
    }

    /// The span since `earlier`; zero if `earlier` is in fact later.
    pub const fn saturating_since(self, earlier: Self) -> Nanos {
        Nanos(self.0.saturating_sub(earlier.0))
    }

    /// `span` later, the clock's end at most.
    pub const fn saturating_add(self, span: Nanos) -> Self {
        Self(self.0.saturating_add(span.0))
    }

    /// `span` earlier, the epoch at least.
    pub const fn saturating_sub(self, span: Nanos) -> Self {
        Self(self.0.saturating_sub(span.0))
    }
}

impl Nanos {
    /// No time.
    pub const ZERO: Self = Self(0);
    /// The longest span (what "never" saturates to).
    pub const MAX: Self = Self(u64::MAX);

    /// A span of `ns` nanoseconds.
    pub const fn from_ns(ns: u64) -> Self {
        Self(ns)
    }

    /// A span of `ms` milliseconds (saturating).
    pub const fn from_millis(ms: u64) -> Self {
        Self(ms.saturating_mul(1_000_000))
    }

    /// A configured duration, saturating at [`Nanos::MAX`] (about 584 years).
    pub fn from_duration(d: std::time::Duration) -> Self {
        Self(u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
    }

    /// The span in nanoseconds.
    pub const fn as_ns(self) -> u64 {
        self.0
    }

    /// The span as a `Duration`.
    pub const fn as_duration(self) -> std::time::Duration {
        std::time::Duration::from_nanos(self.0)
    }

    /// The span in seconds.
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }

    /// Sum, [`Nanos::MAX`] at most.
    pub const fn saturating_add(self, other: Self) -> Self {
        Self(self.0.saturating_add(other.0))
    }

    /// Difference, zero at least.
    pub const fn saturating_sub(self, other: Self) -> Self {
        Self(self.0.saturating_sub(other.0))
    }

    /// `n` times the span, [`Nanos::MAX`] at most.
    pub const fn saturating_mul(self, n: u64) -> Self {
        Self(self.0.saturating_mul(n))
    }

    /// Difference, `None` if `other` is longer.
    pub const fn checked_sub(self, other: Self) -> Option<Self> {
        match self.0.checked_sub(other.0) {
            Some(ns) => Some(Self(ns)),
            None => None,
        }
    }
}

impl Add<Nanos> for Mono {
    type Output = Mono;
    fn add(self, span: Nanos) -> Mono {
        Mono(self.0 + span.0)
    }
}

impl AddAssign<Nanos> for Mono {
    fn add_assign(&mut self, span: Nanos) {
        self.0 += span.0;
    }
}

impl Sub<Nanos> for Mono {
    type Output = Mono;
    fn sub(self, span: Nanos) -> Mono {
        Mono(self.0 - span.0)
    }
}

impl Add for Nanos {
    type Output = Nanos;
    fn add(self, other: Nanos) -> Nanos {
        Nanos(self.0 + other.0)
    }
}

impl AddAssign for Nanos {
    fn add_assign(&mut self, other: Nanos) {
        self.0 += other.0;
    }
}

impl Sub for Nanos {
    type Output = Nanos;
    fn sub(self, other: Nanos) -> Nanos {
        Nanos(self.0 - other.0)
    }
}

impl Mul<u64> for Nanos {
    type Output = Nanos;
    fn mul(self, n: u64) -> Nanos {
        Nanos(self.0 * n)
    }
}

impl Div<u64> for Nanos {
    type Output = Nanos;
    fn div(self, n: u64) -> Nanos {
        Nanos(self.0 / n)
    }
}

impl From<Nanos> for std::time::Duration {
    fn from(n: Nanos) -> Self {
        n.as_duration()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spans_between_instants_saturate_instead_of_wrapping() {
        let a = Mono::from_ns(5);
        let b = Mono::from_ns(12);
        assert_eq!(b.saturating_since(a), Nanos::from_ns(7));
        assert_eq!(a.saturating_since(b), Nanos::ZERO);
        assert_eq!(a.checked_since(b), None);
        assert_eq!(a + Nanos::from_ns(7), b);
        assert_eq!(
            Mono::from_ns(u64::MAX - 1)
                .saturating_add(Nanos::from_ns(9))
                .as_ns(),
            u64::MAX
        );
        assert_eq!(
            Nanos::from_duration(std::time::Duration::from_secs(u64::MAX)),
            Nanos::MAX
        );
        assert_eq!(Nanos::from_millis(12).as_ns(), 12_000_000);
    }

    #[test]
    fn serialized_as_the_bare_number() {
        assert_eq!(serde_json::to_string(&Mono::from_ns(42)).unwrap(), "42");
        assert_eq!(serde_json::to_string(&UnixNs::from_ns(7)).unwrap(), "7");
        assert_eq!(serde_json::to_string(&Nanos::from_ns(9)).unwrap(), "9");
        assert_eq!(std::mem::size_of::<Mono>(), 8);
    }
}
