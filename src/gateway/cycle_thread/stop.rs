//! How the cycle thread's tasks are told to stop, and the heartbeat they wake
//! on (the watchdog's evidence that the cycle thread is alive).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use tokio::sync::Notify;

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

/// How the cycle thread is told to stop: a flag (also set by signal
/// handlers) and a wake-up for tasks waiting on their sockets.
#[derive(Clone)]
pub struct StopSignal {
    flag: Arc<AtomicBool>,
    wake: Arc<Notify>,
}

impl StopSignal {
    /// A signal around `flag`.
    pub fn new(flag: Arc<AtomicBool>) -> Self {
        Self {
            flag,
            wake: Arc::new(Notify::new()),
        }
    }

    /// Asks every task to stop.
    pub fn stop(&self) {
        self.flag.store(true, Ordering::Relaxed);
        self.wake.notify_waiters();
    }

    /// The flag itself (shared with signal handlers).
    pub fn flag(&self) -> Arc<AtomicBool> {
        self.flag.clone()
    }

    /// Whether a stop was asked for.
    pub(crate) fn is_stopped(&self) -> bool {
        self.flag.load(Ordering::Relaxed)
    }

    /// Completes once a stop is asked for through [`stop`](Self::stop); a
    /// flag set elsewhere is seen at the next heartbeat.
    pub async fn stopped(&self) {
        loop {
            let notified = self.wake.notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            if self.is_stopped() {
                return;
            }
            notified.await;
        }
    }
}
