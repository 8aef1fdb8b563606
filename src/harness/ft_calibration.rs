//! The emulator's calibration services, as a Net F/T box offers them to clients that
//! configure themselves: the TCP interface (port 49151: READCALINFO, READFT; write
//! commands are answered "not accepted") and the web pages `GET /netftapi2.xml` and
//! `GET /netftcalapi.xml` (hyper, HTTP/1.1), both telling the emulator's own RDT
//! scaling ([`crate::ft::calibration`] encodes them).
//!
//! Both run on one current-thread tokio runtime on their own thread, and both are
//! bounded against hostile clients: at most [`MAX_CONNECTIONS`] connections each, a
//! command or request head must arrive within [`IDLE_TIMEOUT`], no connection lives
//! longer than [`LIFETIME`]; an unknown TCP command closes the connection, HTTP
//! garbage gets hyper's `400`, unknown paths `404`, other methods than GET/HEAD `405`.

use std::convert::Infallible;
use std::net::{SocketAddr, TcpListener as StdListener};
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
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Semaphore, watch};

use crate::ft::calibration::{COMMAND_LEN, CalInfo, Pages, TcpCommand, write_response};
use crate::harness::shared_wrench::SharedWrench;

/// Connections served at once, per service.
pub const MAX_CONNECTIONS: usize = 16;
/// A command / request head must arrive this soon.
pub const IDLE_TIMEOUT: Duration = Duration::from_secs(5);
/// No connection lives longer.
pub const LIFETIME: Duration = Duration::from_secs(30);

/// What the services answered.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct CalibrationStats {
    /// TCP commands answered.
    pub tcp_commands: u64,
    /// TCP connections closed for an unknown command.
    pub tcp_rejected: u64,
    /// HTTP requests answered (any status).
    pub http_requests: u64,
    /// Connections refused because all were busy.
    pub busy: u64,
}

#[derive(Debug, Default)]
struct Counters {
    tcp_commands: AtomicU64,
    tcp_rejected: AtomicU64,
    http_requests: AtomicU64,
    busy: AtomicU64,
}

/// Bound listeners, not yet serving.
#[derive(Debug)]
pub struct Bound {
    tcp: Option<(StdListener, SocketAddr)>,
    http: Option<(StdListener, SocketAddr)>,
}

fn bind(addr: SocketAddr) -> std::io::Result<(StdListener, SocketAddr)> {
    let l = StdListener::bind(addr)?;
    l.set_nonblocking(true)?;
    let local = l.local_addr()?;
    Ok((l, local))
}

impl Bound {
    /// Binds the TCP calibration port and/or the HTTP port (port 0: ephemeral).
    /// The error names which address failed.
    pub fn bind(
        tcp: Option<SocketAddr>,
        http: Option<SocketAddr>,
    ) -> Result<Bound, (SocketAddr, std::io::Error)> {
        let tcp = tcp.map(|a| bind(a).map_err(|e| (a, e))).transpose()?;
        let http = http.map(|a| bind(a).map_err(|e| (a, e))).transpose()?;
        Ok(Bound { tcp, http })
    }

    /// The TCP calibration address, if bound.
    pub(crate) fn tcp_addr(&self) -> Option<SocketAddr> {
        self.tcp.as_ref().map(|(_, a)| *a)
    }

    /// The HTTP address, if bound.
    pub fn http_addr(&self) -> Option<SocketAddr> {
        self.http.as_ref().map(|(_, a)| *a)
    }

    /// Starts serving on a thread of its own.
    pub fn serve(
        self,
        info: CalInfo,
        pages: Pages,
        wrench: Arc<SharedWrench>,
    ) -> std::io::Result<Running> {
        let (stop, rx) = watch::channel(false);
        let counters = Arc::new(Counters::default());
        let c = counters.clone();
        let thread = std::thread::Builder::new()
            .name("ft-calibration".into())
            .spawn(move || {
                let rt = match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(rt) => rt,
                    Err(e) => {
                        tracing::warn!("ft-emulator: calibration services not started: {e}");
                        return;
                    }
                };
                rt.block_on(async move {
                    let state = Arc::new(State {
                        info,
                        pages,
                        wrench,
                        counters: c,
                    });
                    let tcp = self.tcp.and_then(|(l, _)| TcpListener::from_std(l).ok());
                    let http = self.http.and_then(|(l, _)| TcpListener::from_std(l).ok());
                    let t = tokio::spawn(tcp_loop(tcp, state.clone(), rx.clone()));
                    let h = tokio::spawn(http_loop(http, state, rx));
                    let _ = tokio::join!(t, h);
                });
            })?;
        Ok(Running {
            stop,
            thread: Some(thread),
            counters,
        })
    }
}

/// Calibration services serving on their thread; stopped on [`Running::stop`] or drop.
#[derive(Debug)]
pub struct Running {
    stop: watch::Sender<bool>,
    thread: Option<std::thread::JoinHandle<()>>,
    counters: Arc<Counters>,
}

impl Running {
    /// What was answered so far.
    pub fn stats(&self) -> CalibrationStats {
        let c = &self.counters;
        CalibrationStats {
            tcp_commands: c.tcp_commands.load(Relaxed),
            tcp_rejected: c.tcp_rejected.load(Relaxed),
            http_requests: c.http_requests.load(Relaxed),
            busy: c.busy.load(Relaxed),
        }
    }

    /// Stops both services (open connections are dropped) and returns the counts.
    pub fn stop(mut self) -> CalibrationStats {
        self.halt();
        self.stats()
    }

    fn halt(&mut self) {
        let _ = self.stop.send(true);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.halt();
    }
}

struct State {
    info: CalInfo,
    pages: Pages,
    wrench: Arc<SharedWrench>,
    counters: Arc<Counters>,
}

/// Accepts until stopped; `on` serves one connection while holding a permit.
async fn accept_loop<F, Fut>(
    listener: Option<TcpListener>,
    state: Arc<State>,
    mut stop: watch::Receiver<bool>,
    on: F,
) where
    F: Fn(TcpStream, Arc<State>) -> Fut,
    Fut: std::future::Future<Output = ()> + Send + 'static,
{
    let Some(listener) = listener else { return };
    let permits = Arc::new(Semaphore::new(MAX_CONNECTIONS));
    loop {
        let accepted = tokio::select! {
            biased;
            _ = stop.wait_for(|s| *s) => return,
            a = listener.accept() => a,
        };
        let Ok((stream, _)) = accepted else {
            // A full descriptor table: back off instead of spinning.
            tokio::time::sleep(Duration::from_millis(100)).await;
            continue;
        };
        let Ok(permit) = permits.clone().try_acquire_owned() else {
            state.counters.busy.fetch_add(1, Relaxed);
            continue;
        };
        let _ = stream.set_nodelay(true);
        let conn = on(stream, state.clone());
        let mut stop = stop.clone();
        tokio::spawn(async move {
            let _permit = permit;
            tokio::select! {
                _ = stop.wait_for(|s| *s) => {}
                _ = tokio::time::timeout(LIFETIME, conn) => {}
            }
        });
    }
}

async fn tcp_loop(listener: Option<TcpListener>, state: Arc<State>, stop: watch::Receiver<bool>) {
    accept_loop(listener, state, stop, tcp_connection).await;
}

/// One TCP client: 20-byte commands, one response each, until it goes quiet,
/// closes, or sends an unknown command.
async fn tcp_connection(mut stream: TcpStream, state: Arc<State>) {
    let mut cmd = [0u8; COMMAND_LEN];
    loop {
        match tokio::time::timeout(IDLE_TIMEOUT, stream.read_exact(&mut cmd)).await {
            Ok(Ok(_)) => {}
            _ => return,
        }
        let reply: Vec<u8> = match TcpCommand::decode(&cmd) {
            TcpCommand::ReadCalInfo => state.info.encode().to_vec(),
            TcpCommand::ReadFt { .. } => state
                .info
                .read_ft(state.wrench.get().to_array(), 0)
                .to_vec(),
            // The emulator keeps its transform and thresholds: not accepted.
            TcpCommand::Write(c) => write_response(c, 1).to_vec(),
            TcpCommand::Unknown(_) => {
                state.counters.tcp_rejected.fetch_add(1, Relaxed);
                return;
            }
        };
        state.counters.tcp_commands.fetch_add(1, Relaxed);
        match tokio::time::timeout(IDLE_TIMEOUT, stream.write_all(&reply)).await {
            Ok(Ok(())) => {}
            _ => return,
        }
    }
}

async fn http_loop(listener: Option<TcpListener>, state: Arc<State>, stop: watch::Receiver<bool>) {
    accept_loop(listener, state, stop, http_connection).await;
}

async fn http_connection(stream: TcpStream, state: Arc<State>) {
    let mut builder = http1::Builder::new();
    builder
        .timer(TokioTimer::new())
        .header_read_timeout(IDLE_TIMEOUT)
        .max_buf_size(8192)
        .keep_alive(true);
    let service = service_fn(move |req: Request<Incoming>| {
        let response = respond(&state, &req);
        async move { Ok::<_, Infallible>(response) }
    });
    let _ = builder
        .serve_connection(TokioIo::new(stream), service)
        .await;
}

fn respond(state: &State, req: &Request<Incoming>) -> Response<Full<Bytes>> {
    state.counters.http_requests.fetch_add(1, Relaxed);
    let page = match req.uri().path() {
        "/netftapi2.xml" => Some(state.pages.netftapi2()),
        "/netftcalapi.xml" => Some(state.pages.netftcalapi()),
        _ => None,
    };
    let reply = |status: StatusCode, body: String, xml: bool| {
        let mut r = Response::new(Full::new(Bytes::from(body)));
        *r.status_mut() = status;
        let kind = if xml {
            "text/xml; charset=utf-8"
        } else {
            "text/plain; charset=utf-8"
        };
        r.headers_mut()
            .insert(header::CONTENT_TYPE, HeaderValue::from_static(kind));
        r
    };
    let Some(body) = page else {
        return reply(StatusCode::NOT_FOUND, "not found\n".into(), false);
    };
    if req.method() != Method::GET && req.method() != Method::HEAD {
        return reply(StatusCode::METHOD_NOT_ALLOWED, "GET only\n".into(), false);
    }
    // `?index=N` picks a stored calibration (kuka-isir/ati_sensor): the emulator
    // has one, index 0.
    let index = req
        .uri()
        .query()
        .and_then(|q| q.split('&').find_map(|kv| kv.strip_prefix("index=")));
    if let Some(i) = index {
        if i.parse::<u32>() != Ok(state.pages.index) {
            return reply(
                StatusCode::NOT_FOUND,
                format!("no calibration {i:?}: the emulator has index 0\n"),
                false,
            );
        }
    }
    if req.method() == Method::HEAD {
        return reply(StatusCode::OK, String::new(), true);
    }
    reply(StatusCode::OK, body, true)
}
