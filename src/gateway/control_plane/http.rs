//! The control plane's HTTP endpoint: `GET /metrics` and `GET /health`, on
//! hyper 1.x (HTTP/1.1 only) running on the main tokio runtime.
//!
//! Where it listens is the operator's explicit choice: `[metrics] listen` in
//! the gateway TOML or `--metrics ADDR` (absent = no server). The documented
//! address is loopback, [`DEFAULT_LISTEN`]; any other address is served only
//! because it was written down, and a non-loopback one is logged as a warning
//! at start (anyone on that network can read the cell's state).
//!
//! Every request is hostile input, so the server is bounded by construction:
//! - at most [`HttpConfig::max_connections`] connections at a time (a
//!   semaphore); a connection beyond that is accepted and closed at once so
//!   the kernel backlog cannot fill with them;
//! - request heads must arrive within [`HttpConfig::header_read_timeout`]
//!   (slowloris: a connection that trickles or idles is closed) and fit in
//!   [`HttpConfig::max_header_bytes`] (else `431`); garbage is `400` (hyper);
//! - request bodies are never read; no connection lives longer than
//!   [`HttpConfig::connection_lifetime`] (slow readers, endless keep-alive);
//! - accept errors (a full descriptor table) back off instead of spinning.
//!
//! Handlers only *load* the telemetry atomics: nothing a client does can
//! reach the cycle thread. Unknown paths are `404`, other methods than
//! `GET`/`HEAD` on a known path `405`.

use std::convert::Infallible;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::time::Duration;

use http_body_util::Full;
use hyper::body::{Bytes, Incoming};
use hyper::header::{self, HeaderValue};
use hyper::server::conn::http1;
use hyper::service::service_fn;
use hyper::{Method, Request, Response, StatusCode};
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::server::graceful::GracefulShutdown;
use tokio::net::TcpListener;
use tokio::sync::{Semaphore, watch};
use tokio::task::JoinHandle;

use crate::gateway::control_plane::health::{self, HealthRules};
use crate::gateway::control_plane::metrics::{self, Exporter};
use crate::gateway::control_plane::telemetry::Telemetry;
use crate::time::Mono;

/// The conventional address (`127.0.0.1:9464`, the Prometheus exporter port range).
pub const DEFAULT_LISTEN: SocketAddr = SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), 9464);

/// hyper refuses a read buffer below this.
const MIN_HEADER_BYTES: usize = 8192;

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
pub enum HttpError {
    /// The listen address could not be bound (in use, not local, no permission).
    #[error("metrics/health server: cannot listen on {addr}")]
    Bind {
        /// The configured address.
        addr: SocketAddr,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

/// Limits and rules of the server; the defaults suit a Prometheus scraper
/// and a load balancer's health probe.
#[derive(Debug, Clone, Copy)]
pub struct HttpConfig {
    /// Connections served at once (64).
    pub max_connections: usize,
    /// A request head must be complete this soon after the connection opens
    /// or after the previous response (5 s).
    pub header_read_timeout: Duration,
    /// Largest request head accepted (8 KiB, hyper's minimum).
    pub max_header_bytes: usize,
    /// No connection lives longer (30 s).
    pub connection_lifetime: Duration,
    /// How long [`HttpServer::shutdown`] waits for open connections (1 s).
    pub shutdown_grace: Duration,
    /// `/health` rules.
    pub health: HealthRules,
    /// The clock the heartbeat is stamped with (`platform::clock::now`;
    /// tests pass a fixed one).
    pub now: fn() -> Mono,
}

impl Default for HttpConfig {
    fn default() -> Self {
        Self {
            max_connections: 64,
            header_read_timeout: Duration::from_secs(5),
            max_header_bytes: MIN_HEADER_BYTES,
            connection_lifetime: Duration::from_secs(30),
            shutdown_grace: Duration::from_secs(1),
            health: HealthRules::default(),
            now: crate::platform::clock::now,
        }
    }
}

/// Connection counters of a running server (for tests and diagnostics).
#[derive(Debug, Default)]
struct Counters {
    accepted: AtomicU64,
    rejected: AtomicU64,
    peak: AtomicU64,
}

/// What the server has seen so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HttpStats {
    /// Connections accepted and served.
    pub accepted: u64,
    /// Connections closed at once because `max_connections` were open.
    pub rejected: u64,
    /// Most connections open at the same time.
    pub peak: u64,
    /// Connections open now.
    pub open: u64,
}

/// A running server; dropping it stops accepting (as [`shutdown`](Self::shutdown)
/// does, without waiting).
#[derive(Debug)]
pub struct HttpServer {
    local_addr: SocketAddr,
    stop: watch::Sender<bool>,
    task: Option<JoinHandle<()>>,
    counters: Arc<Counters>,
    permits: Arc<Semaphore>,
    max_connections: usize,
}

impl HttpServer {
    /// The bound address (the real port when `:0` was asked for).
    pub fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }

    /// Connection counters.
    pub fn stats(&self) -> HttpStats {
        let open = self
            .max_connections
            .saturating_sub(self.permits.available_permits());
        HttpStats {
            accepted: self.counters.accepted.load(Relaxed),
            rejected: self.counters.rejected.load(Relaxed),
            peak: self.counters.peak.load(Relaxed),
            open: open as u64,
        }
    }

    /// Stops accepting, lets open connections finish their current request
    /// (for at most `shutdown_grace`), then returns.
    pub async fn shutdown(mut self) {
        let _ = self.stop.send(true);
        if let Some(task) = self.task.take() {
            let _ = task.await;
        }
    }
}

impl Drop for HttpServer {
    fn drop(&mut self) {
        let _ = self.stop.send(true);
    }
}

/// Binds `addr` and serves `/metrics` and `/health` from `telemetry` on the
/// current tokio runtime until [`HttpServer::shutdown`].
pub async fn serve_http(
    addr: SocketAddr,
    telemetry: Arc<Telemetry>,
    config: HttpConfig,
) -> Result<HttpServer, HttpError> {
    let bind_err = |source| HttpError::Bind { addr, source };
    let listener = TcpListener::bind(addr).await.map_err(bind_err)?;
    let local_addr = listener.local_addr().map_err(bind_err)?;
    if !addr.ip().is_loopback() {
        tracing::warn!(
            %local_addr,
            "metrics and health are served on a non-loopback address, as configured: \
             anyone who can reach it can read the cell's state"
        );
    } else {
        tracing::info!(%local_addr, "serving /metrics and /health");
    }
    let max_connections = config.max_connections.max(1);
    let permits = Arc::new(Semaphore::new(max_connections));
    let counters = Arc::new(Counters::default());
    let (stop, stop_rx) = watch::channel(false);
    let state = Arc::new(State {
        exporter: Exporter::new(telemetry.clone(), config.now),
        telemetry,
        config,
    });
    let task = tokio::spawn(accept_loop(
        listener,
        state,
        permits.clone(),
        counters.clone(),
        max_connections,
        stop_rx,
    ));
    Ok(HttpServer {
        local_addr,
        stop,
        task: Some(task),
        counters,
        permits,
        max_connections,
    })
}

struct State {
    exporter: Exporter,
    telemetry: Arc<Telemetry>,
    config: HttpConfig,
}

async fn accept_loop(
    listener: TcpListener,
    state: Arc<State>,
    permits: Arc<Semaphore>,
    counters: Arc<Counters>,
    max_connections: usize,
    mut stop: watch::Receiver<bool>,
) {
    let graceful = GracefulShutdown::new();
    let mut builder = http1::Builder::new();
    builder
        .timer(TokioTimer::new())
        .header_read_timeout(state.config.header_read_timeout)
        .max_buf_size(state.config.max_header_bytes.max(MIN_HEADER_BYTES))
        .keep_alive(true);
    loop {
        let accepted = tokio::select! {
            biased;
            _ = stop.wait_for(|s| *s) => break,
            accepted = listener.accept() => accepted,
        };
        let stream = match accepted {
            Ok((stream, _peer)) => stream,
            Err(e) => {
                // EMFILE/ENFILE/ENOBUFS: the next accept would fail the same
                // way at once; wait for descriptors to be freed.
                tracing::warn!(error = %e, "metrics/health server: accept failed; retrying in 100 ms");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let Ok(permit) = permits.clone().try_acquire_owned() else {
            counters.rejected.fetch_add(1, Relaxed);
            drop(stream);
            continue;
        };
        counters.accepted.fetch_add(1, Relaxed);
        let open = max_connections.saturating_sub(permits.available_permits()) as u64;
        counters.peak.fetch_max(open, Relaxed);
        let _ = stream.set_nodelay(true);
        let svc_state = state.clone();
        let service = service_fn(move |req: Request<Incoming>| {
            let response = svc_state.respond(&req);
            async move { Ok::<_, Infallible>(response) }
        });
        let conn = graceful.watch(builder.serve_connection(TokioIo::new(stream), service));
        let lifetime = state.config.connection_lifetime;
        tokio::spawn(async move {
            let _permit = permit;
            match tokio::time::timeout(lifetime, conn).await {
                Ok(Ok(())) => {}
                // Garbage, oversize heads, header timeouts, resets: the
                // client's problem, already answered or closed by hyper.
                Ok(Err(e)) => tracing::debug!(error = %e, "metrics/health connection ended"),
                Err(_) => tracing::debug!("metrics/health connection closed: lifetime reached"),
            }
        });
    }
    drop(listener);
    if tokio::time::timeout(state.config.shutdown_grace, graceful.shutdown())
        .await
        .is_err()
    {
        tracing::debug!("metrics/health server: connections still open after the grace period");
    }
}

fn response(
    status: StatusCode,
    content_type: &'static str,
    body: impl Into<Bytes>,
) -> Response<Full<Bytes>> {
    let mut r = Response::new(Full::new(body.into()));
    *r.status_mut() = status;
    r.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    r
}

const TEXT: &str = "text/plain; charset=utf-8";
const JSON: &str = "application/json";

impl State {
    fn respond(&self, req: &Request<Incoming>) -> Response<Full<Bytes>> {
        let path = req.uri().path();
        let known = matches!(path, "/metrics" | "/health");
        if !known {
            return response(
                StatusCode::NOT_FOUND,
                TEXT,
                "not found: try /metrics or /health\n",
            );
        }
        if req.method() != Method::GET && req.method() != Method::HEAD {
            let mut r = response(
                StatusCode::METHOD_NOT_ALLOWED,
                TEXT,
                "method not allowed: use GET\n",
            );
            r.headers_mut()
                .insert(header::ALLOW, HeaderValue::from_static("GET, HEAD"));
            return r;
        }
        if path == "/metrics" {
            return match self.exporter.render() {
                Ok(text) => response(StatusCode::OK, metrics::CONTENT_TYPE, text),
                Err(e) => {
                    tracing::warn!(error = %e, "metrics/health server: /metrics failed");
                    response(
                        StatusCode::INTERNAL_SERVER_ERROR,
                        TEXT,
                        "metrics encoding failed\n",
                    )
                }
            };
        }
        let h = health::evaluate(
            (self.config.now)(),
            self.telemetry.info(),
            &self.telemetry.snapshot(),
            &self.config.health,
        )
        .with_identity(self.telemetry.identity());
        let status = if h.is_ok() {
            StatusCode::OK
        } else {
            StatusCode::SERVICE_UNAVAILABLE
        };
        match serde_json::to_vec(&h) {
            Ok(mut body) => {
                body.push(b'\n');
                response(status, JSON, body)
            }
            Err(_) => response(status, TEXT, "\n"),
        }
    }
}

#[cfg(test)]
#[path = "http_tests.rs"]
mod tests;
