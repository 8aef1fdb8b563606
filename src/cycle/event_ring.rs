//! The hand-off of [`GatewayEvent`]s off the cycle thread: a bounded `rtrb`
//! SPSC ring whose producer ([`EventSink`]) the cycle thread owns —
//! [`EventSink::emit`] is one wait-free push of a `Copy` value, dropped and
//! counted when the ring is full, never waited for — and whose consumer
//! ([`EventSource`]) the control plane (`gateway::control_plane::events`) or the recorder
//! drains.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

use crate::cycle::event::GatewayEvent;

/// Ring size used by `serve`: at a 4 ms cycle even one event per telegram
/// leaves the logger four seconds to catch up.
pub const EVENT_RING_CAPACITY: usize = 1024;

/// A bounded ring of `capacity` events: the sink for the producer (cycle
/// thread), the source for the consumer, sharing one drop counter.
pub fn event_ring(capacity: usize) -> (EventSink, EventSource) {
    let (producer, consumer) = rtrb::RingBuffer::new(capacity.max(1));
    let dropped = Arc::new(AtomicU64::new(0));
    (
        EventSink::new(producer, dropped.clone()),
        EventSource { consumer, dropped },
    )
}

/// The producer side: never blocks, never allocates.
#[derive(Debug)]
pub struct EventSink {
    producer: rtrb::Producer<GatewayEvent>,
    dropped: Arc<AtomicU64>,
}

impl EventSink {
    /// Wraps a producer; `dropped` counts the events the ring had no room for.
    pub fn new(producer: rtrb::Producer<GatewayEvent>, dropped: Arc<AtomicU64>) -> Self {
        Self { producer, dropped }
    }

    /// Pushes `event`, or drops and counts it when the ring is full. Returns
    /// whether it was queued.
    #[inline]
    pub fn emit(&mut self, event: GatewayEvent) -> bool {
        match self.producer.push(event) {
            Ok(()) => true,
            Err(_) => {
                self.dropped.fetch_add(1, Relaxed);
                false
            }
        }
    }

    /// Events dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Relaxed)
    }

    /// The shared drop counter (for a metric).
    pub(crate) fn drop_counter(&self) -> Arc<AtomicU64> {
        self.dropped.clone()
    }
}

/// The consumer side, with the producer's drop counter.
#[derive(Debug)]
pub struct EventSource {
    consumer: rtrb::Consumer<GatewayEvent>,
    dropped: Arc<AtomicU64>,
}

impl EventSource {
    /// The next queued event.
    pub fn pop(&mut self) -> Option<GatewayEvent> {
        self.consumer.pop().ok()
    }

    /// Events the producer dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Relaxed)
    }
}
