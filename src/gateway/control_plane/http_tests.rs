//! The HTTP endpoint over real loopback sockets: routes, health flips, and
//! hostile clients (garbage, oversize heads, slowloris, a connection flood).
//! Timeouts here are hang guards only; nothing asserts how fast anything is.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use super::*;
use crate::gateway::control_plane::telemetry::{ControlTelemetry, SensorTelemetry, test_telemetry};
use crate::time::Mono;

const GUARD: Duration = Duration::from_secs(30);
const NOW: u64 = 1_000_000_000_000;

fn fixed_clock() -> Mono {
    Mono::from_ns(NOW)
}

fn config() -> HttpConfig {
    HttpConfig {
        now: fixed_clock,
        ..HttpConfig::default()
    }
}

fn loopback() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

/// A telemetry whose every value is finite (so snapshots compare equal).
fn telemetry() -> Arc<Telemetry> {
    let t = Arc::new(test_telemetry("damping", true));
    t.store_control(&ControlTelemetry {
        force_n: 49.8,
        setpoint: 50.0,
        correction_norm_mm: 0.5,
    });
    t
}

/// Writes `raw`, reads until the server closes; write errors (a server that
/// refused early) are not the test's concern, the reply is.
async fn exchange(addr: SocketAddr, raw: &[u8]) -> Vec<u8> {
    let mut s = tokio::time::timeout(GUARD, TcpStream::connect(addr))
        .await
        .expect("connect hangs")
        .expect("connect");
    let _ = s.write_all(raw).await;
    let mut buf = Vec::new();
    let _ = tokio::time::timeout(GUARD, s.read_to_end(&mut buf))
        .await
        .expect("the server never closed the connection");
    buf
}

fn status(resp: &[u8]) -> Option<u16> {
    let text = std::str::from_utf8(resp.get(..12)?).ok()?;
    text.strip_prefix("HTTP/1.1 ")?.get(..3)?.parse().ok()
}

fn body(resp: &[u8]) -> &str {
    let text = std::str::from_utf8(resp).unwrap();
    text.split_once("\r\n\r\n").map_or("", |(_, b)| b)
}

async fn get(addr: SocketAddr, path: &str) -> Vec<u8> {
    exchange(
        addr,
        format!("GET {path} HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n").as_bytes(),
    )
    .await
}

/// Asks until the server answers (it may be shedding connections).
async fn get_eventually(addr: SocketAddr, path: &str) -> Vec<u8> {
    tokio::time::timeout(GUARD, async {
        loop {
            let r = get(addr, path).await;
            if status(&r).is_some() {
                return r;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await
    .expect("the server never answered again")
}

async fn stop(server: HttpServer) {
    tokio::time::timeout(GUARD, server.shutdown())
        .await
        .expect("shutdown hangs");
}

#[tokio::test]
async fn routes_methods_and_health() {
    let t = telemetry();
    let server = serve_http(loopback(), t.clone(), config()).await.unwrap();
    let addr = server.local_addr();
    assert!(addr.ip().is_loopback() && addr.port() != 0);

    let r = get(addr, "/metrics").await;
    assert_eq!(status(&r), Some(200));
    let text = String::from_utf8_lossy(&r);
    assert!(
        text.contains("content-type: text/plain; version=0.0.4"),
        "{text}"
    );
    assert!(
        body(&r).contains("forcegate_rsi_telegrams_total 0"),
        "{text}"
    );

    // Not started: 503 with the reason, as JSON.
    let r = get(addr, "/health").await;
    assert_eq!(status(&r), Some(503));
    let h: serde_json::Value = serde_json::from_str(body(&r)).unwrap();
    assert_eq!(h["status"], "unavailable");
    assert_eq!(h["reasons"][0], "cycle thread has not started");

    // Alive, session with fresh force: 200; the sensor stops: 503; back: 200.
    t.beat(Mono::from_ns(NOW - 1_000_000));
    t.record_session_started();
    let fresh = |fresh| SensorTelemetry {
        samples: 1,
        age_ns: Some(crate::time::Nanos::from_ns(1_000_000)),
        fresh,
        ..SensorTelemetry::default()
    };
    t.store_sensor(&fresh(true));
    let r = get(addr, "/health?verbose").await;
    assert_eq!(status(&r), Some(200), "{}", body(&r));
    assert!(body(&r).contains("\"status\":\"ok\""));
    t.store_sensor(&fresh(false));
    assert_eq!(status(&get(addr, "/health").await), Some(503));
    t.store_sensor(&fresh(true));
    assert_eq!(status(&get(addr, "/health").await), Some(200));

    // HEAD: headers only.
    let r = exchange(
        addr,
        b"HEAD /metrics HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n",
    )
    .await;
    assert_eq!(status(&r), Some(200));
    assert_eq!(body(&r), "");

    assert_eq!(status(&get(addr, "/").await), Some(404));
    assert_eq!(status(&get(addr, "/metrics/x").await), Some(404));
    let r = exchange(
        addr,
        b"POST /metrics HTTP/1.1\r\nHost: t\r\nContent-Length: 0\r\nConnection: close\r\n\r\n",
    )
    .await;
    assert_eq!(status(&r), Some(405));
    assert!(String::from_utf8_lossy(&r).contains("allow: GET, HEAD"));
    assert_eq!(
        status(
            &exchange(
                addr,
                b"DELETE /health HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n"
            )
            .await
        ),
        Some(405)
    );

    // Keep-alive: two pipelined requests on one connection.
    let r = exchange(
        addr,
        b"GET /health HTTP/1.1\r\nHost: t\r\n\r\nGET /metrics HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n",
    )
    .await;
    assert_eq!(
        String::from_utf8_lossy(&r).matches("HTTP/1.1 200").count(),
        2
    );
    stop(server).await;
}

#[tokio::test]
async fn a_bind_failure_names_the_address() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap();
    let err = serve_http(addr, telemetry(), config()).await.unwrap_err();
    assert!(err.to_string().contains(&addr.to_string()), "{err}");
    assert!(std::error::Error::source(&err).is_some());
}

#[tokio::test]
async fn garbage_and_oversize_requests_are_refused_and_the_server_stays_up() {
    let t = telemetry();
    let before = t.snapshot();
    let server = serve_http(loopback(), t.clone(), config()).await.unwrap();
    let addr = server.local_addr();

    assert_eq!(
        status(&exchange(addr, b"\x00\x01\x02garbage\r\n\r\n").await),
        Some(400)
    );
    assert_eq!(
        status(&exchange(addr, b"GET /metrics HTTP/9.9\r\n\r\n").await),
        Some(400)
    );
    assert_eq!(
        status(&exchange(addr, b"GET /metrics HTTP/1.1\r\n\xff\xfe: x\r\n\r\n").await),
        Some(400)
    );

    // A head far beyond 8 KiB: 431, or a reset if the server closed before
    // reading it all; never a served request.
    let mut big = b"GET /metrics HTTP/1.1\r\nHost: t\r\nX-Big: ".to_vec();
    big.extend(std::iter::repeat_n(b'a', 64 * 1024));
    big.extend_from_slice(b"\r\n\r\n");
    let r = exchange(addr, &big).await;
    assert!(matches!(status(&r), Some(431) | None), "{:?}", status(&r));

    // Many headers within the size limit are fine; a huge body is never read.
    let r = exchange(
        addr,
        b"GET /health HTTP/1.1\r\nHost: t\r\nContent-Length: 1000000000\r\nConnection: close\r\n\r\n",
    )
    .await;
    assert_eq!(status(&r), Some(503));

    assert_eq!(status(&get(addr, "/metrics").await), Some(200));
    assert_eq!(t.snapshot(), before, "HTTP never writes the telemetry");
    stop(server).await;
}

#[tokio::test]
async fn slowloris_is_cut_off_by_the_header_timeout() {
    let server = serve_http(
        loopback(),
        telemetry(),
        HttpConfig {
            header_read_timeout: Duration::from_millis(200),
            ..config()
        },
    )
    .await
    .unwrap();
    let addr = server.local_addr();

    // One connection trickles an unfinished head, another sends nothing.
    let mut slow = TcpStream::connect(addr).await.unwrap();
    let mut idle = TcpStream::connect(addr).await.unwrap();
    slow.write_all(b"GET /metrics HTTP/1.1\r\nHo")
        .await
        .unwrap();
    // Meanwhile others are served.
    assert_eq!(status(&get(addr, "/metrics").await), Some(200));
    let trickle = async {
        for b in b"st: t\r\nX-A: b\r\n" {
            if slow.write_all(&[*b]).await.is_err() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    };
    let _ = tokio::time::timeout(Duration::from_secs(5), trickle).await;
    for s in [&mut slow, &mut idle] {
        let mut buf = Vec::new();
        let r = tokio::time::timeout(GUARD, s.read_to_end(&mut buf))
            .await
            .expect("a partial request is never closed");
        // Closed (EOF or reset) without a served response.
        assert!(r.is_err() || status(&buf) != Some(200), "{buf:?}");
    }
    tokio::time::timeout(GUARD, async {
        while server.stats().open > 0 {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await
    .expect("connection slots are never released");
    stop(server).await;
}

#[tokio::test]
async fn a_thousand_connections_are_bounded_and_the_server_recovers() {
    const N: usize = 1000;
    const MAX: usize = 16;
    let server = serve_http(
        loopback(),
        telemetry(),
        HttpConfig {
            max_connections: MAX,
            // Long enough that the first MAX idle connections keep their
            // slots for the whole flood: the numbers below are exact.
            header_read_timeout: Duration::from_secs(120),
            connection_lifetime: Duration::from_secs(120),
            ..config()
        },
    )
    .await
    .unwrap();
    let addr = server.local_addr();

    let mut flood = Vec::with_capacity(N);
    for _ in 0..N {
        let s = tokio::time::timeout(GUARD, TcpStream::connect(addr))
            .await
            .expect("connect hangs")
            .expect("connect");
        flood.push(s);
    }
    tokio::time::timeout(GUARD, async {
        loop {
            let s = server.stats();
            if s.accepted + s.rejected >= N as u64 {
                return;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await
    .expect("the server did not take every connection");
    let s = server.stats();
    assert_eq!(s.accepted, MAX as u64, "{s:?}");
    assert_eq!(s.rejected, (N - MAX) as u64, "{s:?}");
    assert_eq!(s.peak, MAX as u64, "{s:?}");

    // The flood ends; the slots come back and a scrape is served.
    drop(flood);
    let r = get_eventually(addr, "/metrics").await;
    assert_eq!(status(&r), Some(200));
    assert!(server.stats().peak <= MAX as u64);
    stop(server).await;
}

#[tokio::test]
async fn shutdown_stops_accepting() {
    let server = serve_http(loopback(), telemetry(), config()).await.unwrap();
    let addr = server.local_addr();
    // An idle keep-alive connection does not hold shutdown up beyond the grace.
    let _idle = TcpStream::connect(addr).await.unwrap();
    stop(server).await;
    assert!(TcpStream::connect(addr).await.is_err(), "still listening");
}

#[test]
fn the_metrics_section_is_off_unless_written() {
    use crate::config::GatewayConfig;
    use std::path::Path;
    let off = GatewayConfig::parse("", "g.toml", Path::new("."), &[]).unwrap();
    assert_eq!(off.metrics.listen, None);
    let on = GatewayConfig::parse(
        "[metrics]\nlisten = \"127.0.0.1:9464\"\n",
        "g.toml",
        Path::new("."),
        &[],
    )
    .unwrap();
    assert_eq!(on.metrics.listen, Some(DEFAULT_LISTEN));
    let err = GatewayConfig::parse(
        "[metrics]\nlisten = \"nowhere\"\n",
        "g.toml",
        Path::new("."),
        &[],
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("listen"), "{err}");
}
