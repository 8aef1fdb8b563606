//! The hand-off of [`GatewayEvent`]s from the cycle thread to the control
//! plane, and their consumer: rate-limited `tracing` lines.
//!
//! The cycle thread owns an [`EventSink`] (the producer half of a bounded
//! `rtrb` SPSC ring): [`EventSink::emit`] is one wait-free push of a `Copy`
//! value; when the ring is full the event is dropped and counted, never
//! waited for. The control plane's [`EventLogger`] drains the
//! [`EventSource`] on the main runtime and writes at most one line per event
//! kind per second; the rest of a burst is counted and reported with the next
//! line ("… (and 41 more in the last 1 s)"). The [`RateLimiter`] deciding
//! that is a pure struct with `now` passed in.
//!
//! A second consumer (the MCAP recorder) gets the same events through the
//! logger: [`EventLogger::forward_to`] hands every drained event, before rate
//! limiting, to a second ring whose consumer the recorder owns. So the cycle
//! thread pays for one push per event, not one per consumer; a slow or absent
//! recorder can only fill its own ring (its drops counted by that ring's
//! sink), never the cycle's; and the recorder's `log_time` comes from the
//! event's own `at_ns`, so the extra hop costs it nothing but up to one
//! [`DRAIN_PERIOD`] of delay.

use std::sync::Arc;
use std::time::Duration;

use crate::cycle::event::{EventKind, EventLevel, GatewayEvent};
use crate::cycle::event_ring::{EventSink, EventSource};
use crate::gateway::control_plane::telemetry::Telemetry;
use crate::time::{Mono, Nanos};

/// How often the logger drains the ring. `serve` drains it on the control
/// plane's one periodic tick (`gateway::control_plane::service`), which also checks the stop
/// flag: one runtime worker wakes every 200 ms while telegrams flow (it was a
/// drain every 25 ms and a check every 50 ms, waking the main thread too). At
/// one event per telegram every 4 ms that is 50 events of the ring's 1024.
pub const DRAIN_PERIOD: Duration = Duration::from_millis(200);

/// One line per kind per this window.
pub const RATE_WINDOW: Duration = Duration::from_secs(1);

/// Number of [`EventKind`] variants.
pub const KINDS: usize = 24;

/// A dense index per kind. Exhaustive on purpose: a new kind does not
/// compile until it has its own rate-limit slot.
fn kind_index(kind: &EventKind) -> usize {
    match kind {
        EventKind::SessionStarted { .. } => 0,
        EventKind::RestartCandidate { .. } => 1,
        EventKind::Gap { .. } => 2,
        EventKind::Duplicate { .. } => 3,
        EventKind::Stale { .. } => 4,
        EventKind::LateReply { .. } => 5,
        EventKind::Backlog { .. } => 6,
        EventKind::SensorUnusable { .. } => 7,
        EventKind::SensorRecovered { .. } => 8,
        EventKind::SafetyStop { .. } => 9,
        EventKind::StopCleared { .. } => 10,
        EventKind::LawEnabled { .. } => 11,
        EventKind::Stranger { .. } => 12,
        EventKind::Invalid { .. } => 13,
        EventKind::Oversize { .. } => 14,
        EventKind::StepLimited { .. } => 15,
        EventKind::Suspect { .. } => 16,
        EventKind::Resumed { .. } => 17,
        EventKind::FailStop { .. } => 18,
        EventKind::FailStopEnded => 19,
        EventKind::SetpointRefused { .. } => 20,
        EventKind::SetpointAccepted { .. } => 21,
        EventKind::TaskRefused { .. } => 22,
        EventKind::TaskAccepted { .. } => 23,
    }
}

/// A line to write: an event, and how many others of its kind were
/// suppressed in the window it closes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogLine {
    /// The event shown.
    pub event: GatewayEvent,
    /// Others of the same kind not shown.
    pub more: u64,
}

#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    /// End of the current window; `None` = idle (the next event is shown at once).
    until: Option<Mono>,
    /// Events suppressed in the current window.
    suppressed: u64,
    /// The latest of them.
    latest: Option<GatewayEvent>,
}

/// At most one line per kind per window.
///
/// The first event of a kind is shown at once and opens a window; events of
/// that kind inside it are counted, and when it ends ([`poll`](Self::poll))
/// the latest of them is shown with the count of the others, opening the next
/// window. A window that ends with nothing counted leaves the kind idle.
#[derive(Debug, Clone)]
pub struct RateLimiter {
    window: Nanos,
    slots: [Slot; KINDS],
}

impl RateLimiter {
    /// A limiter with the given window (the logger uses [`RATE_WINDOW`]).
    pub fn new(window: Duration) -> Self {
        Self {
            window: Nanos::from_duration(window),
            slots: [Slot::default(); KINDS],
        }
    }

    /// An event arrived at `now`: the line to write now, if any.
    pub fn offer(&mut self, now: Mono, event: GatewayEvent) -> Option<LogLine> {
        let window = self.window;
        let slot = self.slots.get_mut(kind_index(&event.kind))?;
        if slot.until.is_some_and(|until| now < until) {
            slot.suppressed += 1;
            slot.latest = Some(event);
            return None;
        }
        // Idle, or a window that ended without being polled: show this event
        // with whatever that window had counted.
        let more = slot.suppressed;
        *slot = Slot {
            until: Some(now.saturating_add(window)),
            suppressed: 0,
            latest: None,
        };
        Some(LogLine { event, more })
    }

    /// Closes the windows that ended by `now`, calling `out` with the
    /// summary line of each that counted something.
    pub fn poll(&mut self, now: Mono, mut out: impl FnMut(LogLine)) {
        let window = self.window;
        for slot in &mut self.slots {
            let Some(until) = slot.until else { continue };
            if now < until {
                continue;
            }
            match slot.latest.take() {
                Some(event) => {
                    out(LogLine {
                        event,
                        more: slot.suppressed.saturating_sub(1),
                    });
                    slot.until = Some(now.saturating_add(window));
                }
                None => slot.until = None,
            }
            slot.suppressed = 0;
        }
    }

    /// Writes out every counted event regardless of its window (shutdown).
    pub fn flush(&mut self, mut out: impl FnMut(LogLine)) {
        for slot in &mut self.slots {
            if let Some(event) = slot.latest.take() {
                out(LogLine {
                    event,
                    more: slot.suppressed.saturating_sub(1),
                });
            }
            *slot = Slot::default();
        }
    }
}

/// Writes one line as a `tracing` event at the kind's level.
pub(crate) fn log_line(line: &LogLine, window: Duration) {
    let ev = &line.event;
    let kind = ev.kind.name();
    let at_ns = ev.at_ns.as_ns();
    let more = line.more;
    let window_s = window.as_secs_f64();
    macro_rules! emit {
        ($mac:ident) => {
            if more == 0 {
                tracing::$mac!(event = kind, at_ns, "{ev}");
            } else {
                tracing::$mac!(
                    event = kind,
                    at_ns,
                    suppressed = more,
                    "{ev} (and {more} more in the last {window_s} s)"
                );
            }
        };
    }
    match ev.kind.level() {
        EventLevel::Info => emit!(info),
        EventLevel::Warn => emit!(warn),
        EventLevel::Error => emit!(error),
    }
}

/// The control-plane consumer: drains the ring, forwards, rate-limits, logs.
#[derive(Debug)]
pub struct EventLogger {
    source: EventSource,
    limiter: RateLimiter,
    window: Duration,
    forward: Option<EventSink>,
    telemetry: Option<Arc<Telemetry>>,
    drops_reported: u64,
    drops_next_report_ns: Mono,
}

impl EventLogger {
    /// A logger over `source` with the one-second window.
    pub fn new(source: EventSource) -> Self {
        Self {
            source,
            limiter: RateLimiter::new(RATE_WINDOW),
            window: RATE_WINDOW,
            forward: None,
            telemetry: None,
            drops_reported: 0,
            drops_next_report_ns: Mono::ZERO,
        }
    }

    /// Publishes the ring's drop count as `event_queue_drops`.
    pub(crate) fn with_telemetry(mut self, telemetry: Arc<Telemetry>) -> Self {
        self.telemetry = Some(telemetry);
        self
    }

    /// Every drained event is also pushed into `sink` (before rate limiting):
    /// the recorder's tap. Its drops are counted by `sink`'s own counter.
    pub fn forward_to(mut self, sink: EventSink) -> Self {
        self.forward = Some(sink);
        self
    }

    /// Drains everything queued at `now`, handing each line to `out`;
    /// returns how many events were drained.
    pub fn drain_with(&mut self, now: Mono, mut out: impl FnMut(&LogLine)) -> usize {
        let mut n = 0;
        while let Some(event) = self.source.pop() {
            n += 1;
            if let Some(fwd) = self.forward.as_mut() {
                fwd.emit(event);
            }
            if let Some(line) = self.limiter.offer(now, event) {
                out(&line);
            }
        }
        self.limiter.poll(now, |line| out(&line));
        self.account_drops(now);
        n
    }

    /// [`drain_with`](Self::drain_with) writing `tracing` lines.
    pub fn drain(&mut self, now: Mono) -> usize {
        let window = self.window;
        self.drain_with(now, |line| log_line(line, window))
    }

    fn account_drops(&mut self, now: Mono) {
        let dropped = self.source.dropped();
        if let Some(t) = &self.telemetry {
            t.store_event_drops(dropped);
        }
        if dropped > self.drops_reported && now >= self.drops_next_report_ns {
            tracing::warn!(
                dropped = dropped - self.drops_reported,
                total = dropped,
                "gateway events dropped: the event ring was full"
            );
            self.drops_reported = dropped;
            self.drops_next_report_ns = now.saturating_add(self.limiter.window);
        }
    }

    /// Drains every [`DRAIN_PERIOD`] until `shutdown` resolves, then drains
    /// once more and writes the pending summaries. Run it on the main runtime.
    pub async fn run(mut self, shutdown: impl Future<Output = ()>) {
        let mut tick = tokio::time::interval(DRAIN_PERIOD);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        tokio::pin!(shutdown);
        loop {
            tokio::select! {
                _ = &mut shutdown => break,
                _ = tick.tick() => {
                    self.drain(crate::platform::clock::now());
                }
            }
        }
        self.finish(crate::platform::clock::now());
    }

    /// The end: drains once more and writes the pending summaries.
    pub fn finish(mut self, now: Mono) {
        self.drain(now);
        let window = self.window;
        self.limiter.flush(|line| log_line(&line, window));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cycle::event_ring::event_ring;
    use std::net::SocketAddr;

    const S: u64 = 1_000_000_000;
    const MS: u64 = 1_000_000;

    fn gap(at_ns: u64) -> GatewayEvent {
        GatewayEvent {
            at_ns: crate::time::Mono::from_ns(at_ns),
            kind: EventKind::Gap {
                ipoc: at_ns,
                missed: 1,
            },
        }
    }

    fn stranger(at_ns: u64) -> GatewayEvent {
        let from: SocketAddr = "127.0.0.1:9".parse().unwrap();
        GatewayEvent {
            at_ns: crate::time::Mono::from_ns(at_ns),
            kind: EventKind::Stranger { from },
        }
    }

    fn collect(l: &mut RateLimiter, now: u64) -> Vec<LogLine> {
        let mut v = Vec::new();
        l.poll(Mono::from_ns(now), |line| v.push(line));
        v
    }

    #[test]
    fn first_event_shows_then_a_burst_is_one_line_with_a_count() {
        let mut l = RateLimiter::new(RATE_WINDOW);
        assert_eq!(
            l.offer(Mono::from_ns(0), gap(0)),
            Some(LogLine {
                event: gap(0),
                more: 0
            })
        );
        for i in 1..=42 {
            assert_eq!(l.offer(Mono::from_ns(i * 10 * MS), gap(i * 10 * MS)), None);
        }
        assert!(collect(&mut l, S - 1).is_empty(), "window still open");
        let lines = collect(&mut l, S);
        assert_eq!(
            lines,
            [LogLine {
                event: gap(420 * MS),
                more: 41
            }]
        );
        // The summary opened a new window: nothing counted in it → idle …
        assert!(collect(&mut l, 2 * S).is_empty());
        // … so the next event shows at once.
        assert_eq!(
            l.offer(Mono::from_ns(3 * S), gap(3 * S)).map(|x| x.more),
            Some(0)
        );
    }

    #[test]
    fn a_steady_stream_gives_at_most_one_line_per_window() {
        let mut l = RateLimiter::new(RATE_WINDOW);
        let mut lines = 0;
        // 10 s of one event every 4 ms, polled every 25 ms.
        let mut t = 0;
        while t < 10 * S {
            if l.offer(Mono::from_ns(t), gap(t)).is_some() {
                lines += 1;
            }
            if t % (25 * MS) == 0 {
                l.poll(Mono::from_ns(t), |_| lines += 1);
            }
            t += 4 * MS;
        }
        assert!((10..=11).contains(&lines), "{lines} lines");
    }

    #[test]
    fn kinds_are_limited_independently() {
        let mut l = RateLimiter::new(RATE_WINDOW);
        assert!(l.offer(Mono::from_ns(0), gap(0)).is_some());
        assert!(l.offer(Mono::from_ns(1), stranger(1)).is_some());
        assert!(l.offer(Mono::from_ns(2), gap(2)).is_none());
        assert!(l.offer(Mono::from_ns(3), stranger(3)).is_none());
        let lines = collect(&mut l, S + 5);
        assert_eq!(lines.len(), 2);
    }

    #[test]
    fn an_unpolled_window_reports_its_count_with_the_next_event() {
        let mut l = RateLimiter::new(RATE_WINDOW);
        l.offer(Mono::from_ns(0), gap(0));
        l.offer(Mono::from_ns(1), gap(1));
        l.offer(Mono::from_ns(2), gap(2));
        assert_eq!(
            l.offer(Mono::from_ns(5 * S), gap(5 * S)).map(|x| x.more),
            Some(2)
        );
    }

    #[test]
    fn flush_writes_pending_counts() {
        let mut l = RateLimiter::new(RATE_WINDOW);
        l.offer(Mono::from_ns(0), gap(0));
        l.offer(Mono::from_ns(1), gap(1));
        let mut v = Vec::new();
        l.flush(|x| v.push(x));
        assert_eq!(
            v,
            [LogLine {
                event: gap(1),
                more: 0
            }]
        );
    }

    #[test]
    fn a_full_ring_drops_and_counts_and_the_logger_publishes_it() {
        let (mut sink, source) = event_ring(4);
        for i in 0..10 {
            sink.emit(gap(i));
        }
        assert_eq!(sink.dropped(), 6);
        let telemetry = Arc::new(crate::gateway::control_plane::telemetry::test_telemetry(
            "none", false,
        ));
        let (fwd, mut recorder) = event_ring(2);
        let mut logger = EventLogger::new(source)
            .with_telemetry(telemetry.clone())
            .forward_to(fwd);
        let mut lines = Vec::new();
        assert_eq!(logger.drain_with(Mono::ZERO, |l| lines.push(*l)), 4);
        assert_eq!(lines.len(), 1, "one gap line, three suppressed");
        assert_eq!(telemetry.snapshot().event_drops, 6);
        // The recorder's tap got the first two, and counted the other two.
        assert_eq!(recorder.pop(), Some(gap(0)));
        assert_eq!(recorder.pop(), Some(gap(1)));
        assert_eq!(recorder.pop(), None);
        assert_eq!(recorder.dropped(), 2);
        // The ring has room again.
        assert!(sink.emit(gap(11)));
    }

    #[tokio::test]
    async fn the_logger_task_drains_until_shutdown() {
        let (mut sink, source) = event_ring(16);
        let (fwd, mut tap) = event_ring(16);
        sink.emit(gap(1));
        sink.emit(stranger(2));
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(EventLogger::new(source).forward_to(fwd).run(async {
            let _ = rx.await;
        }));
        let _ = tx.send(());
        tokio::time::timeout(Duration::from_secs(10), task)
            .await
            .expect("logger stops on shutdown")
            .unwrap();
        assert_eq!(tap.pop(), Some(gap(1)));
        assert_eq!(tap.pop(), Some(stranger(2)));
    }
}
