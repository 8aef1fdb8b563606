//! `serve --live`: the real binary with the damping law pressing (the sensor
//! emulator reads no force, so the law drives the tool at Ẋ_d and the
//! correction grows every cycle), a mock KR C2 at a 12 ms cycle in this
//! process, and Foxglove WebSocket clients (`foxglove.sdk.v1`) over loopback:
//!
//! - every advertised topic is one of the recording's, schema encoding
//!   `jsonschema`, and every payload validates against its advertised schema;
//! - `/rsi/state` log times strictly increase, ≥ 75 per second of log time;
//! - a second client that subscribes and never reads (a tiny receive buffer)
//!   and a third that vanishes with a TCP reset (no close frame) cost the
//!   first nothing: it gets every `/rsi/state` of every telegram the gateway
//!   answered in the span it watched, in IPOC order (when the report counts
//!   ring drops toward the feed, gaps up to that count are allowed);
//! - the cycle thread never waited on the live server: every telegram
//!   received was answered or skipped as backlog, and the live view's
//!   counters are in the report and `/metrics`.
//!
//! Whether a reply was late is timing (a loaded machine may deschedule the
//! cycle thread): `tools/live-view-late.sh` measures "0 late" with stalled
//! clients, this test does not assert it.
//!
//! With and without `--record`: the recording gets the same messages.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;

use forcegate::rsi::config::RsiConfig;
use forcegate::sim::ft_device::DeviceConfig;
use forcegate::sim::mock_krc::{MockKrc, MockParams};

const XML: &str = "rsi_configs/krc2/ethernet_udp.xml";
const CYCLE: Duration = Duration::from_millis(12);
/// The recording's topics.
const TOPICS: [&str; 6] = [
    "/rsi/state",
    "/rsi/correction",
    "/ft/wrench",
    "/control/state",
    "/gateway/timing",
    "/gateway/log",
];
/// `/rsi/state` messages the first client reads (≈ 5 s of telegrams).
const STATES: usize = 400;
/// Bound on every wait for one message (a bound, not a pass criterion).
const READ_BOUND: Duration = Duration::from_secs(30);

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

struct Served {
    child: Child,
    rsi: SocketAddr,
    live: SocketAddr,
    metrics: SocketAddr,
    log: Arc<Mutex<Vec<String>>>,
}

/// A test that fails half-way leaves no gateway running.
impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn addr_after(line: &str, marker: &str) -> Option<SocketAddr> {
    let rest = line.split(marker).nth(1)?;
    rest.split(|c: char| c.is_whitespace() || c == ',' || c == ';')
        .next()?
        .trim_end_matches('/')
        .parse()
        .ok()
}

fn serve(sensor: SocketAddr, record: Option<&Path>) -> Served {
    let sensor = sensor.to_string();
    let mut args = vec![
        "serve",
        "--config",
        "rsi_configs/gateway/damping.toml",
        "--rsi-config",
        XML,
        "--listen",
        "127.0.0.1:0",
        "--sensor",
        &sensor,
        "--allow",
        "127.0.0.1",
        "--live",
        "127.0.0.1:0",
        "--metrics",
        "127.0.0.1:0",
        "--json",
        "--set",
        "rsi.realtime.fifo_priority=0",
        "--set",
        "rsi.realtime.lock_memory=false",
        "--set",
        "rsi.clock_check=false",
    ];
    let dir;
    match record {
        Some(d) => {
            dir = d.display().to_string();
            args.extend(["--record", &dir]);
        }
        None => args.push("--no-record"),
    }
    let mut child = Command::new(env!("CARGO_BIN_EXE_forcegate"))
        .args(&args)
        .env("RUST_LOG", "info")
        .env_remove("NOTIFY_SOCKET")
        .env_remove("RUNTIME_DIRECTORY")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("forcegate runs");
    let mut lines = BufReader::new(child.stderr.take().expect("stderr")).lines();
    let log = Arc::new(Mutex::new(Vec::new()));
    let (mut live, mut rsi, mut metrics) = (None, None, None);
    let deadline = Instant::now() + Duration::from_secs(60);
    while rsi.is_none() {
        assert!(Instant::now() < deadline, "no start-up line: {log:?}");
        let Some(Ok(line)) = lines.next() else {
            panic!("serve ended before it served: {log:?}");
        };
        live = live.or_else(|| addr_after(&line, "live view on ws://"));
        if line.contains("serving RSI (Udp) on ") {
            rsi = addr_after(&line, "serving RSI (Udp) on ");
            metrics = addr_after(&line, "/metrics and /health on http://");
        }
        log.lock().unwrap().push(line);
    }
    let sink = log.clone();
    std::thread::spawn(move || {
        for line in lines.map_while(Result::ok) {
            sink.lock().unwrap().push(line);
        }
    });
    Served {
        child,
        rsi: rsi.expect("RSI address"),
        live: live.unwrap_or_else(|| panic!("no live view line: {log:?}")),
        metrics: metrics.unwrap_or_else(|| panic!("no metrics address: {log:?}")),
        log,
    }
}

/// The mock KR C2 until `stop`: absolute-deadline pacing at 12 ms, each
/// telegram waiting at most one cycle for its reply. The IPOCs of every reply.
fn robot(to: SocketAddr, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<(Vec<u64>, u64)> {
    std::thread::spawn(move || {
        let rsi = RsiConfig::load(Path::new(XML)).expect("xml");
        let mut mock = MockKrc::new(
            &rsi,
            MockParams {
                max_late_consecutive: u32::MAX,
                max_late_percent: 100.0,
                ..MockParams::default()
            },
        )
        .expect("mock");
        let socket = UdpSocket::bind("127.0.0.1:0").expect("bind");
        let (mut tx, mut buf) = (Vec::new(), [0u8; 4096]);
        let mut replied = Vec::new();
        let start = Instant::now();
        let mut k: u32 = 0;
        // Bounded: 10 min of cycles at most.
        while !stop.load(Ordering::Relaxed) && k < 50_000 {
            let Some(ipoc) = mock.tick(&mut tx) else {
                break;
            };
            socket.send_to(&tx, to).expect("send");
            let deadline = start + CYCLE * (k + 1);
            loop {
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    break;
                }
                socket.set_read_timeout(Some(left)).expect("timeout");
                let Ok((n, _)) = socket.recv_from(&mut buf) else {
                    break;
                };
                let reply = &buf[..n];
                if let Some(i) = ipoc_of(reply) {
                    replied.push(i);
                    mock.on_reply(reply);
                    if i == ipoc {
                        break;
                    }
                }
            }
            k += 1;
            if let Some(rest) = (start + CYCLE * k).checked_duration_since(Instant::now()) {
                std::thread::sleep(rest);
            }
        }
        (replied, mock.stats().sent)
    })
}

fn ipoc_of(reply: &[u8]) -> Option<u64> {
    let text = std::str::from_utf8(reply).ok()?;
    let rest = text.split("<IPOC>").nth(1)?;
    rest.split("</IPOC>").next()?.trim().parse().ok()
}

/// A client speaking `foxglove.sdk.v1` on a socket with `rcvbuf` (bytes) if given.
async fn connect(live: SocketAddr, rcvbuf: Option<usize>, linger0: bool) -> Ws {
    let socket =
        socket2::Socket::new(socket2::Domain::IPV4, socket2::Type::STREAM, None).expect("socket");
    if let Some(n) = rcvbuf {
        socket.set_recv_buffer_size(n).expect("rcvbuf");
    }
    if linger0 {
        socket.set_linger(Some(Duration::ZERO)).expect("linger");
    }
    socket.connect(&live.into()).expect("connect");
    socket.set_nonblocking(true).expect("nonblocking");
    let tcp = tokio::net::TcpStream::from_std(socket.into()).expect("tokio stream");
    let mut req = format!("ws://{live}")
        .into_client_request()
        .expect("request");
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        HeaderValue::from_static("foxglove.sdk.v1"),
    );
    let (ws, resp) =
        tokio_tungstenite::client_async(req, tokio_tungstenite::MaybeTlsStream::Plain(tcp))
            .await
            .expect("handshake");
    assert_eq!(
        resp.headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|v| v.to_str().ok()),
        Some("foxglove.sdk.v1")
    );
    ws
}

async fn next(ws: &mut Ws) -> Message {
    match tokio::time::timeout(READ_BOUND, ws.next()).await {
        Ok(Some(Ok(m))) => m,
        Ok(other) => panic!("the live view ended the connection: {other:?}"),
        Err(_) => panic!("no message from the live view within {READ_BOUND:?}"),
    }
}

/// serverInfo, then the channels advertised (by topic), subscribed to all:
/// subscription id → topic.
async fn subscribe_all(ws: &mut Ws) -> (Value, BTreeMap<String, Value>, BTreeMap<u32, String>) {
    let mut info = Value::Null;
    let mut channels = BTreeMap::new();
    for _ in 0..100 {
        if channels.len() == TOPICS.len() && !info.is_null() {
            break;
        }
        if let Message::Text(t) = next(ws).await {
            let v: Value = serde_json::from_str(t.as_str()).expect("a JSON control message");
            match v["op"].as_str() {
                Some("serverInfo") => info = v,
                Some("advertise") => {
                    for ch in v["channels"].as_array().expect("channels") {
                        let topic = ch["topic"].as_str().expect("topic").to_string();
                        channels.insert(topic, ch.clone());
                    }
                }
                _ => {}
            }
        }
    }
    let mut subs = BTreeMap::new();
    let mut list = Vec::new();
    for (i, (topic, ch)) in channels.iter().enumerate() {
        let id = u32::try_from(i).expect("few") + 1;
        list.push(json!({ "id": id, "channelId": ch["id"] }));
        subs.insert(id, topic.clone());
    }
    ws.send(Message::text(
        json!({ "op": "subscribe", "subscriptions": list }).to_string(),
    ))
    .await
    .expect("subscribe");
    (info, channels, subs)
}

/// One binary MessageData frame: (subscription, log time, payload).
fn message_data(bytes: &[u8]) -> Option<(u32, u64, &[u8])> {
    if bytes.first() != Some(&1) || bytes.len() < 13 {
        return None;
    }
    let sub = u32::from_le_bytes(bytes.get(1..5)?.try_into().ok()?);
    let log = u64::from_le_bytes(bytes.get(5..13)?.try_into().ok()?);
    Some((sub, log, bytes.get(13..)?))
}

/// `/metrics` text over a plain HTTP/1.1 GET.
fn scrape(addr: SocketAddr) -> String {
    let mut s = TcpStream::connect(addr).expect("metrics");
    s.set_read_timeout(Some(READ_BOUND)).expect("timeout");
    s.write_all(b"GET /metrics HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        .expect("get");
    let mut out = String::new();
    let _ = s.read_to_string(&mut out);
    out
}

fn metric(text: &str, name: &str) -> Option<f64> {
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.trim().parse().ok())
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("forcegate-live-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

struct Seen {
    /// (log time, IPOC) of every /rsi/state, in arrival order.
    states: Vec<(u64, u64)>,
    /// Messages per topic.
    counts: BTreeMap<String, u64>,
    /// Schema violations (topic: error).
    invalid: Vec<String>,
    /// The advertised channels by topic.
    channels: BTreeMap<String, Value>,
    info: Value,
}

fn run(record: Option<&Path>) -> (Seen, Vec<u64>, Value, Vec<String>) {
    let emu = common::Emu::start(DeviceConfig::default(), 1);
    let served = serve(emu.addr, record);
    let stop = Arc::new(AtomicBool::new(false));
    let robot = robot(served.rsi, stop.clone());
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let seen = rt.block_on(async {
        let mut first = connect(served.live, None, false).await;
        let (info, channels, subs) = subscribe_all(&mut first).await;
        // The second: subscribed, never read, a tiny receive buffer.
        let mut stalled = connect(served.live, Some(4096), false).await;
        let _ = subscribe_all(&mut stalled).await;
        // The third: subscribed, reads a little, then a reset (no close frame).
        let mut vanishing = connect(served.live, None, true).await;
        let _ = subscribe_all(&mut vanishing).await;
        for _ in 0..50 {
            let _ = next(&mut vanishing).await;
        }
        drop(vanishing);

        let validators: BTreeMap<String, jsonschema::Validator> = channels
            .iter()
            .map(|(topic, ch)| {
                let schema: Value =
                    serde_json::from_str(ch["schema"].as_str().expect("schema text"))
                        .expect("the schema is JSON");
                let v = jsonschema::validator_for(&schema)
                    .unwrap_or_else(|e| panic!("{topic}: not a valid JSON Schema: {e}"));
                (topic.clone(), v)
            })
            .collect();
        // The check is not vacuous: a wrong type and a missing field fail.
        let state = validators.get("/rsi/state").expect("/rsi/state schema");
        assert!(!state.is_valid(&json!({ "ipoc": "not a number" })));
        let mut seen = Seen {
            states: Vec::new(),
            counts: BTreeMap::new(),
            invalid: Vec::new(),
            channels,
            info,
        };
        // Bounded: at most 200 000 messages.
        for _ in 0..200_000 {
            if seen.states.len() >= STATES {
                break;
            }
            let Message::Binary(b) = next(&mut first).await else {
                continue;
            };
            let Some((sub, log, payload)) = message_data(&b) else {
                continue;
            };
            let topic = subs.get(&sub).expect("a known subscription").clone();
            *seen.counts.entry(topic.clone()).or_default() += 1;
            let v: Value = match serde_json::from_slice(payload) {
                Ok(v) => v,
                Err(e) => {
                    seen.invalid.push(format!("{topic}: not JSON: {e}"));
                    continue;
                }
            };
            if let Some(val) = validators.get(&topic) {
                for e in val.iter_errors(&v) {
                    seen.invalid.push(format!("{topic}: {e} in {v}"));
                }
            }
            if topic == "/rsi/state" {
                seen.states.push((log, v["ipoc"].as_u64().expect("ipoc")));
            }
        }
        // /metrics while the clients are connected: the gauge is stored at 1 Hz,
        // so it is polled (bounded), not waited for.
        let mut text = String::new();
        for _ in 0..300 {
            text = scrape(served.metrics);
            if metric(&text, "forcegate_live_clients").is_some_and(|c| c >= 1.0)
                && metric(&text, "forcegate_live_messages_total").is_some_and(|m| m > 0.0)
            {
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        assert!(
            metric(&text, "forcegate_live_clients").is_some_and(|c| c >= 1.0),
            "{text}"
        );
        assert!(
            metric(&text, "forcegate_live_ring_drops_total").is_some(),
            "{text}"
        );
        drop(stalled);
        drop(first);
        seen
    });
    stop.store(true, Ordering::Relaxed);
    let (replied, sent) = robot.join().expect("robot");
    assert!(sent > 0);
    let pid = served.child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .expect("kill")
            .success()
    );
    let mut served = served;
    let mut stdout = Vec::new();
    served
        .child
        .stdout
        .take()
        .expect("stdout")
        .read_to_end(&mut stdout)
        .expect("report");
    let status = served.child.wait().expect("exits");
    let log = served.log.lock().unwrap().clone();
    assert!(status.success(), "exit {status:?}: {log:#?}");
    let report: Value = serde_json::from_slice(&stdout)
        .unwrap_or_else(|e| panic!("the report as JSON: {e}: {log:#?}"));
    emu.stop();
    (seen, replied, report, log)
}

fn check(seen: &Seen, replied: &[u64], report: &Value) {
    // The channels: exactly the recording's topics, JSON with JSON Schemas.
    let topics: BTreeSet<&str> = seen.channels.keys().map(String::as_str).collect();
    assert_eq!(topics, TOPICS.into_iter().collect(), "{:?}", seen.channels);
    for (topic, ch) in &seen.channels {
        assert_eq!(ch["schemaEncoding"], "jsonschema", "{topic}");
        assert_eq!(ch["encoding"], "json", "{topic}");
    }
    // Read-only: nothing to publish, no parameters, no services.
    let caps = seen.info["capabilities"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    assert!(caps.is_empty(), "capabilities advertised: {caps:?}");
    assert!(
        seen.invalid.is_empty(),
        "{:#?}",
        &seen.invalid[..seen.invalid.len().min(5)]
    );
    for t in [
        "/rsi/state",
        "/rsi/correction",
        "/control/state",
        "/gateway/timing",
        "/ft/wrench",
    ] {
        assert!(
            seen.counts.get(t).is_some_and(|n| *n > 0),
            "no {t}: {:?}",
            seen.counts
        );
    }

    // /rsi/state: log times strictly increase, ≥ 75 per second of log time.
    let s = &seen.states;
    assert!(s.len() >= STATES, "{} /rsi/state", s.len());
    for w in s.windows(2) {
        assert!(w[1].0 > w[0].0, "log time not increasing: {w:?}");
        assert!(w[1].1 > w[0].1, "IPOC not increasing: {w:?}");
    }
    let span_s = (s[s.len() - 1].0 - s[0].0) as f64 * 1e-9;
    let rate = (s.len() - 1) as f64 / span_s;
    assert!(rate >= 75.0, "{rate:.1} /rsi/state per second of log time");

    // Every telegram answered in the span the first client watched is there,
    // in order (up to what the report counts as lost to full rings).
    let (first, last) = (s[0].1, s[s.len() - 1].1);
    let got: BTreeSet<u64> = s.iter().map(|x| x.1).collect();
    let answered: BTreeSet<u64> = replied
        .iter()
        .copied()
        .filter(|i| (first..=last).contains(i))
        .collect();
    let missing: Vec<u64> = answered.difference(&got).copied().collect();
    let ring_dropped = report["live"]["ring_dropped"]
        .as_u64()
        .expect("live.ring_dropped");
    assert!(
        missing.len() as u64 <= ring_dropped,
        "{} answered telegrams missing on the live feed ({ring_dropped} ring drops): {:?}",
        missing.len(),
        &missing[..missing.len().min(10)]
    );
    assert!(
        answered.len() >= STATES - 1,
        "{} replies in the span",
        answered.len()
    );

    // The cycle thread never waited: every telegram was answered or skipped
    // as a backlog (never left unanswered), and the feed published.
    let session = &report["session"];
    let n = |k: &str| {
        session[k]
            .as_u64()
            .unwrap_or_else(|| panic!("session.{k}: {report}"))
    };
    assert_eq!(
        n("answered") + n("backlog_skipped"),
        n("telegrams"),
        "{session}"
    );
    assert!(
        report["live"]["published"].as_u64().is_some_and(|p| p > 0),
        "{report}"
    );
    eprintln!(
        "live view: {} /rsi/state at {rate:.1}/s of log time, counts {:?}; gateway late {}, turnaround max {} ns, live {}",
        s.len(),
        seen.counts,
        n("late"),
        n("max_turnaround_ns"),
        report["live"]
    );
}

#[test]
fn live_view_without_recording_serves_every_topic_and_stalled_clients_cost_nothing() {
    let (seen, replied, report, _) = run(None);
    check(&seen, &replied, &report);
    assert!(report["recording"].is_null(), "{}", report["recording"]);
}

#[test]
fn live_view_and_recording_together_get_the_same_messages() {
    let dir = temp_dir("record");
    let (seen, replied, report, log) = run(Some(&dir));
    check(&seen, &replied, &report);
    let rec = &report["recording"];
    let msgs = |t: &str| rec["messages"][t].as_u64().unwrap_or(0);
    // The file has at least what the live client saw of /rsi/state.
    assert!(
        msgs("/rsi/state") >= seen.states.len() as u64,
        "{rec} {log:#?}"
    );
    assert!(msgs("/ft/wrench") > 0, "{rec}");
    let files = rec["files"].as_array().expect("files");
    assert!(!files.is_empty(), "{rec}");
    let _ = std::fs::remove_dir_all(&dir);
}
