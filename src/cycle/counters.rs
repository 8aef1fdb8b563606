//! The RSI counters in one shape: [`RsiCounters`] names the set once (the
//! macro below is its only list), [`RsiCounters::of`] is the one place it is
//! read off the endpoint, and [`AtomicRsiCounters`] is the same set as
//! atomics, which the cycle thread stores (lock-free, allocation-free) and
//! the control plane loads. `/metrics`, `/health` and systemd's `STATUS=` read
//! the loaded [`RsiCounters`]; the exit report carries the endpoint's full
//! statistics (`SessionStats`, `EndpointStats`: also suspect, oversize,
//! provisional, …) and reads these through [`RsiCounters::from_stats`].

use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

use crate::cycle::endpoint::{EndpointStats, RsiEndpoint};
use crate::rsi::session::SessionStats;

/// Declares the counter set: each counter once, with its doc, the statistics
/// (`session` or `endpoint`) it is taken from, and its metric's name and help
/// (the names are a contract: docs/operations.md, tools/grafana/forcegate.json).
macro_rules! rsi_counters {
    ($session:ident, $endpoint:ident; $($(#[doc = $doc:literal])+ $name:ident <- $src:ident, $metric:literal, $help:literal;)+) => {
        /// The endpoint's cumulative telegram counters (process totals, never reset).
        #[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
        pub struct RsiCounters {
            $($(#[doc = $doc])+ pub $name: u64,)+
        }

        impl RsiCounters {
            /// The counters of `e` now.
            pub fn of(e: &RsiEndpoint) -> Self {
                Self::from_stats(&e.session_stats(), &e.stats())
            }

            /// Each counter as `/metrics` exports it: the name (after
            /// `forcegate_`, before the encoder's `_total`), the help text and
            /// the value, in the order declared.
            pub fn metrics(&self) -> [(&'static str, &'static str, u64); Self::COUNT] {
                [$(($metric, $help, self.$name),)+]
            }

            /// How many counters the set has.
            pub const COUNT: usize = [$(stringify!($name),)+].len();

            /// The counters out of the endpoint's full statistics (what the
            /// exit report carries).
            pub fn from_stats($session: &SessionStats, $endpoint: &EndpointStats) -> Self {
                Self { $($name: $src.$name,)+ }
            }
        }

        /// [`RsiCounters`] as `Relaxed` atomics: stored by the cycle thread,
        /// loaded by the control plane (field by field, not a consistent cut).
        #[derive(Debug, Default)]
        pub struct AtomicRsiCounters {
            $($name: AtomicU64,)+
        }

        impl AtomicRsiCounters {
            /// Stores every counter (a few uncontended stores, nothing else).
            pub fn store(&self, c: &RsiCounters) {
                $(self.$name.store(c.$name, Relaxed);)+
            }

            /// Loads every counter.
            pub fn load(&self) -> RsiCounters {
                RsiCounters { $($name: self.$name.load(Relaxed),)+ }
            }
        }
    };
}

rsi_counters! { session, endpoint;
    /// Telegrams accepted into a session.
    telegrams <- session, "rsi_telegrams",
        "Telegrams accepted into a session.";
    /// Replies sent.
    answered <- session, "rsi_answered",
        "Replies sent to the controller.";
    /// Replies later than `rsi.late_after`.
    late <- session, "rsi_late",
        "Replies later than rsi.late_after.";
    /// Telegrams the controller sent that never arrived.
    missed <- session, "rsi_missed",
        "Telegrams the controller sent that never arrived (IPOC gaps).";
    /// IPOC gap events.
    gaps <- session, "rsi_gaps",
        "IPOC gap events.";
    /// Duplicate IPOCs.
    duplicates <- session, "rsi_duplicates",
        "Duplicate IPOCs.";
    /// IPOCs older than one answered.
    stale <- session, "rsi_stale",
        "Telegrams older than one answered.";
    /// RSI restarts detected from the IPOC.
    restarts <- session, "rsi_restarts",
        "RSI restarts detected from the IPOC.";
    /// Datagrams / connections from addresses that may not talk to us.
    strangers <- endpoint, "rsi_strangers",
        "Datagrams or connections from addresses that may not talk to the gateway.";
    /// Datagrams that were not valid telegrams.
    invalid <- endpoint, "rsi_invalid",
        "Datagrams that were not valid telegrams.";
    /// Telegrams whose run-time setpoint was outside the law's range (refused,
    /// the last valid one held).
    setpoints_refused <- endpoint, "rsi_setpoints_refused",
        "Telegrams whose run-time setpoint (control.setpoint_source) was outside the law's range: refused, the last valid one held.";
    /// Per-axis mode: telegrams whose selection or a target was refused (the
    /// selection and targets in effect held).
    tasks_refused <- endpoint, "rsi_tasks_refused",
        "Telegrams whose per-axis selection (control.selection_source) or a target (control.target_sources) was refused: the selection and targets in effect held.";
    /// Telegrams left unanswered in fail-stop (after a restart that could not
    /// resume a session this process did not see begin).
    fail_stop <- endpoint, "rsi_fail_stop_telegrams",
        "Telegrams left unanswered in fail-stop (a restarted gateway that could not resume a session it did not see begin).";
    /// Sessions resumed from a predecessor's state record.
    resumed <- endpoint, "rsi_resumed",
        "Sessions a restarted gateway resumed from its state record.";
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_atomics_give_back_every_counter_stored() {
        let c = RsiCounters {
            telegrams: 1,
            answered: 2,
            late: 3,
            missed: 4,
            gaps: 5,
            duplicates: 6,
            stale: 7,
            restarts: 8,
            strangers: 9,
            invalid: 10,
            setpoints_refused: 11,
            tasks_refused: 14,
            fail_stop: 12,
            resumed: 13,
        };
        let a = AtomicRsiCounters::default();
        assert_eq!(a.load(), RsiCounters::default());
        a.store(&c);
        assert_eq!(a.load(), c);
    }
}
