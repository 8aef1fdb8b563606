//! The live view: a Foxglove WebSocket server (protocol `foxglove.sdk.v1`,
//! the `foxglove` crate's own server) publishing the recording's topics with
//! the recording's JSON Schemas — the very bytes the MCAP writer gets, built
//! once by the recorder thread (`record::session::Sessions`), never on the
//! cycle thread.
//!
//! Why nothing on the cycle path can wait on it: the cycle thread only pushes
//! `Copy` records into the recorder's bounded rings (a full ring drops and
//! counts); the recorder thread hands each message to [`LiveFeed::publish`],
//! which gives it to every subscribed client's bounded queue
//! ([`BACKLOG`] messages) without blocking: a full queue drops its oldest
//! message (the crate's lossy send). The server's sockets run on a runtime of
//! their own (one worker thread, `live-view`), not on the control plane's.
//!
//! Read-only: no capability is advertised (no client publish, parameters,
//! services, assets or time), no listener is installed; a client can only
//! subscribe.
//!
//! The crate does not report per-client drops (its lossy send only writes a
//! throttled `info` line), so what is counted here is what the feed saw:
//! messages published, clients connected. Ring drops toward the feed are the
//! recorder's ring drops (`RecorderStats::dropped`).

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use foxglove::websocket::Capability;
use foxglove::{
    Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};
use thiserror::Error;

use super::schema::{self, SCHEMA_VERSION, TOPICS};
use crate::time::UnixNs;

/// Messages each client's queue holds before its oldest are dropped: about
/// 3 s of every topic with a 1 kHz sensor (one telegram: 4 messages; one
/// sample: 1).
pub const BACKLOG: usize = 4096;

/// Why the live view could not start.
#[derive(Debug, Error)]
pub enum LiveError {
    /// Its runtime could not be built.
    #[error("cannot start the live view's runtime")]
    Runtime(#[source] std::io::Error),
    /// A channel could not be created (a bug: the topics are fixed).
    #[error("cannot create the live channel {topic}")]
    Channel {
        /// The topic.
        topic: &'static str,
        /// The crate's error.
        #[source]
        source: foxglove::FoxgloveError,
    },
    /// The address could not be bound (in use, not this machine's, no permission).
    #[error(
        "cannot serve the live view on {addr} (live.listen / --live): is the port in use, or the address not this PC's?"
    )]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The crate's error.
        #[source]
        source: foxglove::FoxgloveError,
    },
}

/// The channels the recorder thread publishes into (cheap to clone).
#[derive(Clone)]
pub struct LiveFeed {
    channels: Arc<[Arc<RawChannel>; TOPICS.len()]>,
    published: Arc<AtomicU64>,
}

impl std::fmt::Debug for LiveFeed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveFeed")
            .field("published", &self.published.load(Ordering::Relaxed))
            .finish_non_exhaustive()
    }
}

impl LiveFeed {
    /// One channel per recorded topic in `ctx`, with the recording's schema:
    /// whatever sink `ctx` has (the WebSocket server) gets what is published.
    pub(crate) fn in_context(ctx: &Arc<Context>) -> Result<Self, LiveError> {
        let version = SCHEMA_VERSION.to_string();
        let mut channels = Vec::with_capacity(TOPICS.len());
        for topic in TOPICS {
            let text = schema::schema_text(topic);
            let ch = ctx
                .channel_builder(topic.topic)
                .message_encoding("json")
                .schema(Schema::new(topic.schema, "jsonschema", text.into_bytes()))
                .add_metadata("schema_version", &version)
                .build_raw()
                .map_err(|source| LiveError::Channel {
                    topic: topic.topic,
                    source,
                })?;
            channels.push(ch);
        }
        let channels: [Arc<RawChannel>; TOPICS.len()] = match channels.try_into() {
            Ok(c) => c,
            Err(_) => unreachable!("one channel per topic"),
        };
        Ok(Self {
            channels: Arc::new(channels),
            published: Arc::new(AtomicU64::new(0)),
        })
    }

    /// One message of topic `topic` (index in [`TOPICS`]) with its `log_time`
    /// (Unix ns): queued for every subscribed client, never waiting. Nothing
    /// happens while nobody subscribed to the topic.
    pub fn publish(&self, topic: usize, log_time: UnixNs, json: &[u8]) {
        let Some(ch) = self.channels.get(topic) else {
            return;
        };
        if ch.has_sinks() {
            ch.log_with_meta(
                json,
                PartialMetadata {
                    log_time: Some(log_time.as_ns()),
                },
            );
            self.published.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// What the live view did so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct LiveStats {
    /// Clients connected now.
    pub clients: u64,
    /// Messages handed to the server while a client was subscribed to their topic.
    pub published: u64,
    /// Records and events the feed lost because the recorder's rings were full
    /// (the cycle thread never waits for room; filled in by the caller).
    pub ring_dropped: u64,
}

/// The running server; dropping it stops it.
pub struct LiveServer {
    handle: Option<WebSocketServerHandle>,
    addr: SocketAddr,
    feed: LiveFeed,
    /// Held: the server and the channels only keep weak references to it.
    _context: Arc<Context>,
    runtime: Option<tokio::runtime::Runtime>,
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer")
            .field("addr", &self.addr)
            .finish_non_exhaustive()
    }
}

impl LiveServer {
    /// Binds `listen` (port 0: any free port) and serves the recording's
    /// topics. Call from a thread that is not inside a tokio runtime.
    pub fn start(listen: SocketAddr) -> Result<Self, LiveError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("live-view")
            .enable_all()
            .build()
            .map_err(LiveError::Runtime)?;
        // A context of its own: nothing else in the process logs into it.
        let ctx = Context::new();
        let feed = LiveFeed::in_context(&ctx)?;
        let handle = WebSocketServer::new()
            .name(format!("forcegate {}", env!("CARGO_PKG_VERSION")))
            .bind(listen.ip().to_string(), listen.port())
            .context(&ctx)
            .capabilities(std::iter::empty::<Capability>())
            .message_backlog_size(BACKLOG)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|source| LiveError::Bind {
                addr: listen,
                source,
            })?;
        let addr = SocketAddr::new(listen.ip(), handle.port());
        Ok(Self {
            handle: Some(handle),
            addr,
            feed,
            _context: ctx,
            runtime: Some(runtime),
        })
    }

    /// The bound address (the port chosen for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The channels, for the recorder thread.
    pub fn feed(&self) -> LiveFeed {
        self.feed.clone()
    }

    /// Clients connected now, messages published so far.
    pub fn stats(&self) -> LiveStats {
        LiveStats {
            clients: self
                .handle
                .as_ref()
                .map_or(0, |h| u64::try_from(h.client_count()).unwrap_or(u64::MAX)),
            published: self.feed.published.load(Ordering::Relaxed),
            ring_dropped: 0,
        }
    }

    /// Closes every connection and the listener.
    pub fn stop(mut self) -> LiveStats {
        let stats = self.stats();
        self.shutdown();
        stats
    }

    fn shutdown(&mut self) {
        if let (Some(h), Some(rt)) = (self.handle.take(), self.runtime.as_ref()) {
            let done = h.stop();
            // Bounded: a client that never reads cannot hold the stop.
            let _ = rt.block_on(async {
                tokio::time::timeout(std::time::Duration::from_secs(2), done.wait()).await
            });
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(std::time::Duration::from_secs(1));
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}
