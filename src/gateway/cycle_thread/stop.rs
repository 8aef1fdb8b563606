//! The heartbeat the cycle thread's tasks wake on (the watchdog's evidence
//! that the cycle thread is alive, and when they see a stop a signal handler
//! set: the tasks are told to stop by a `platform::shutdown::Shutdown`).

use std::time::Duration;

/// The cycle thread wakes at least this often, telegrams or not.
///
/// The UDP task re-arms it after every telegram, so it fires only on silence.
/// It is longer than tokio's timer wheel's 64 ms slot plus a cycle on purpose:
/// a deadline that falls into the *next* 64 ms slot makes the driver wake at
/// that slot's start to move the timer down a level, which while telegrams
/// flow every 12 ms was a wake-up for nothing at every slot boundary (15.6 a
/// second, measured: 0.13–0.19 per telegram). A deadline 100 ms ahead lies in
/// the slot after next, so as long as telegrams come at least every 36 ms
/// the cycle thread wakes for them alone.
pub const HEARTBEAT: Duration = Duration::from_millis(100);

/// The heartbeat interval of a cycle-thread task (missed ticks are not made up).
pub fn heartbeat() -> tokio::time::Interval {
    let mut beat = tokio::time::interval(HEARTBEAT);
    beat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    beat
}
