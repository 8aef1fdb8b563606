//! The control plane's own warnings and errors for the recordings'
//! `/gateway/log`: a `tracing` layer ([`ControlLogTap`], installed by
//! `gateway::control_plane::logging::init`) that, while a recorder is subscribed, keeps the
//! last [`TAP_CAPACITY`] of them in a bounded queue per recorder, which its
//! thread drains ([`ControlLogSubscription`]). The cycle's events are recorded
//! from their own ring (and the recorder's notes by the recorder), so their
//! log lines are not taken twice.

use std::collections::VecDeque;
use std::fmt::Write as _;
use std::sync::{Arc, Mutex, MutexGuard};

use tracing::field::{Field, Visit};
use tracing_subscriber::Layer;
use tracing_subscriber::layer::Context;

use crate::time::UnixNs;

/// Warnings and errors the tap keeps per recorder (older ones are dropped
/// and counted when a recorder falls this far behind).
pub const TAP_CAPACITY: usize = 256;

/// Targets whose lines are recorded by other means: the cycle's events (from
/// their ring) and the recorder's own notes; and the live view's server
/// (`foxglove`), whose errors are its clients' (a client that resets its
/// connection logs one): a viewer must not be able to fill `/gateway/log`.
const NOT_TAPPED: [&str; 3] = [
    "forcegate::gateway::control_plane::events",
    "forcegate::record",
    "foxglove",
];

/// One control-plane warning or error, as the tap kept it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ControlLog {
    /// Unix time, ns.
    pub unix_ns: UnixNs,
    /// `foxglove.Log` level: 3 WARNING, 4 ERROR.
    pub level: u8,
    /// The `tracing` target (module path), e.g. `forcegate::gateway::sensor`.
    pub target: String,
    /// Source file, if known.
    pub file: String,
    /// Source line, if known (0 otherwise).
    pub line: u32,
    /// The message and its fields (`key=value`).
    pub message: String,
}

#[derive(Debug, Default)]
struct Queue {
    entries: VecDeque<ControlLog>,
    dropped: u64,
}

impl Queue {
    fn push(&mut self, log: ControlLog) {
        if self.entries.len() >= TAP_CAPACITY {
            self.entries.pop_front();
            self.dropped += 1;
        }
        self.entries.push_back(log);
    }
}

/// Every subscribed recorder's queue.
static SUBSCRIBERS: Mutex<Vec<Arc<Mutex<Queue>>>> = Mutex::new(Vec::new());

/// A lock that a panic elsewhere does not poison for good: the queues stay
/// consistent whatever was interrupted.
fn locked<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The `tracing` layer that keeps control-plane warnings and errors for the
/// recorders. It does nothing while no recorder is subscribed.
#[derive(Debug, Clone, Copy, Default)]
pub struct ControlLogTap;

impl<S: tracing::Subscriber> Layer<S> for ControlLogTap {
    fn on_event(&self, event: &tracing::Event<'_>, _ctx: Context<'_, S>) {
        let meta = event.metadata();
        let level = match *meta.level() {
            tracing::Level::ERROR => 4,
            tracing::Level::WARN => 3,
            _ => return,
        };
        if NOT_TAPPED.iter().any(|t| meta.target().starts_with(t)) {
            return;
        }
        let subscribers = locked(&SUBSCRIBERS);
        if subscribers.is_empty() {
            return;
        }
        let mut text = MessageText::default();
        event.record(&mut text);
        let log = ControlLog {
            unix_ns: crate::platform::clock::unix_now(),
            level,
            target: meta.target().to_string(),
            file: meta.file().unwrap_or_default().to_string(),
            line: meta.line().unwrap_or(0),
            message: text.0,
        };
        for queue in subscribers.iter() {
            locked(queue).push(log.clone());
        }
    }
}

/// The message first, then the other fields as ` key=value`.
#[derive(Default)]
struct MessageText(String);

impl Visit for MessageText {
    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0.insert_str(0, value);
        } else {
            let _ = write!(self.0, " {}={value}", field.name());
        }
    }

    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0.insert_str(0, &format!("{value:?}"));
        } else {
            let _ = write!(self.0, " {}={value:?}", field.name());
        }
    }
}

/// A recorder's subscription to the tap: while it is alive, warnings and
/// errors are kept for it (each recorder in the process gets its own copy).
#[derive(Debug)]
pub struct ControlLogSubscription(Arc<Mutex<Queue>>);

impl ControlLogSubscription {
    /// Starts keeping warnings and errors.
    pub fn new() -> Self {
        let queue = Arc::new(Mutex::new(Queue::default()));
        locked(&SUBSCRIBERS).push(queue.clone());
        Self(queue)
    }

    /// Hands every kept entry to `f`, oldest first; returns how many were
    /// dropped (the queue was full) since the last call.
    pub fn drain(&self, f: impl FnMut(ControlLog)) -> u64 {
        let Queue { entries, dropped } = std::mem::take(&mut *locked(&self.0));
        entries.into_iter().for_each(f);
        dropped
    }
}

impl Default for ControlLogSubscription {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for ControlLogSubscription {
    fn drop(&mut self) {
        locked(&SUBSCRIBERS).retain(|q| !Arc::ptr_eq(q, &self.0));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracing_subscriber::layer::SubscriberExt;

    #[test]
    fn the_tap_keeps_warnings_and_errors_only_while_subscribed() {
        let subscriber = tracing_subscriber::registry().with(ControlLogTap);
        tracing::subscriber::with_default(subscriber, || {
            tracing::warn!(target: "forcegate::gateway::sensor", sensor = "10.0.0.5:49152", "F/T sensor silent");
            let sub = ControlLogSubscription::new();
            tracing::info!(target: "forcegate::gateway::sensor", "streaming");
            tracing::warn!(target: "forcegate::gateway::sensor", sensor = "10.0.0.5:49152", "F/T sensor silent");
            tracing::error!(target: "forcegate::gateway::control_plane::service", "the recorder did not stop cleanly");
            tracing::warn!(target: "forcegate::gateway::control_plane::events", "a cycle event, recorded from its ring");
            tracing::warn!(target: "forcegate::record::session", "a recorder note");
            let mut got = Vec::new();
            assert_eq!(sub.drain(|l| got.push(l)), 0);
            let seen: Vec<(u8, &str)> = got.iter().map(|l| (l.level, l.message.as_str())).collect();
            assert_eq!(
                seen,
                [
                    (3, "F/T sensor silent sensor=10.0.0.5:49152"),
                    (4, "the recorder did not stop cleanly"),
                ]
            );
            assert_eq!(got[0].target, "forcegate::gateway::sensor");
            // Full: the oldest go, and are counted.
            for k in 0..TAP_CAPACITY + 5 {
                tracing::warn!(target: "forcegate::gateway::control_plane::http", k, "accept failed");
            }
            let mut n = 0;
            assert_eq!(sub.drain(|_| n += 1), 5);
            assert_eq!(n, TAP_CAPACITY);
            drop(sub);
            // Nobody subscribed: nothing is kept for a later subscriber.
            tracing::warn!(target: "forcegate::gateway::control_plane::http", "accept failed");
            let late = ControlLogSubscription::new();
            assert_eq!(late.drain(|l| panic!("{l:?}")), 0);
        });
    }
}
