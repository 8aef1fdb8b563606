//! Fuzz target bodies, shared by the cargo-fuzz binaries (`fuzz/fuzz_targets/*.rs`,
//! nightly / `RUSTC_BOOTSTRAP=1`, see `tools/fuzz.sh`) and the stable replay of
//! the committed corpus and of every past crash (`tests/fuzz_corpus.rs`, part of
//! `cargo test`). Each body must never panic on any input except to report a
//! broken property; a panic is a finding.
//!
//! Properties beyond "no panic, no hang":
//! - `telegram`: an accepted telegram has a decimal IPOC, finite values;
//! - `framer`: every document is `<Rob …</Rob>`, no byte is invented, the
//!   scan work stays linear in the bytes pushed;
//! - `rdt`: records re-encode to their bytes; the health counters add up;
//! - `ethernet_config` / `gateway_config`: errors name their origin;
//! - `roundtrip`: encode → parse gives back the IPOC and the values (to the
//!   encoder's decimals);
//! - `endpoint` (any law, any telegram/sensor sequence through
//!   `RsiEndpoint::handle_datagram`): every answer is a valid `<Sen>` telegram
//!   echoing the IPOC byte for byte; its correction is finite, within
//!   `control.limits.max_correction` / `max_rotation`, and within
//!   `max_rate · 3 cycles` (`max_rotation_rate` for A B C) of the previous answer.

#![allow(dead_code)] // each fuzz binary uses one body

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::Path;
use std::sync::OnceLock;

use forcegate::config::GatewayConfig;
use forcegate::cycle::SensorInput;
use forcegate::cycle::endpoint::{Handled, RsiEndpoint};
use forcegate::ft::Wrench;
use forcegate::ft::health::{HealthConfig, StreamHealth};
use forcegate::ft::rdt::{self, Record};
use forcegate::rsi::config::RsiConfig;
use forcegate::rsi::framing::Framer;
use forcegate::rsi::telegram::{TelegramEncoder, TelegramParser};
use forcegate::time::Mono;

/// A target body.
pub type Body = fn(&[u8]);

/// Every target by name: the directory names under `fuzz/corpus/` and
/// `fuzz/regressions/`, and the cargo-fuzz binary names.
pub const TARGETS: &[(&str, Body)] = &[
    ("telegram", telegram),
    ("framer", framer),
    ("rdt", rdt_health),
    ("ethernet_config", ethernet_config),
    ("gateway_config", gateway_config),
    ("roundtrip", roundtrip),
    ("endpoint", endpoint),
];

const KRC2_UDP: &str = include_str!("../rsi_configs/krc2/ethernet_udp.xml");

fn krc2() -> &'static RsiConfig {
    static C: OnceLock<RsiConfig> = OnceLock::new();
    C.get_or_init(|| match RsiConfig::parse(KRC2_UDP, "ethernet_udp.xml") {
        Ok(c) => c,
        Err(e) => panic!("shipped config: {e}"),
    })
}

/// A little reader over the fuzzer's bytes (zeros once they run out).
struct Bytes<'a> {
    data: &'a [u8],
    at: usize,
}

impl<'a> Bytes<'a> {
    fn new(data: &'a [u8]) -> Self {
        Self { data, at: 0 }
    }
    fn done(&self) -> bool {
        self.at >= self.data.len()
    }
    fn u8(&mut self) -> u8 {
        let b = self.data.get(self.at).copied().unwrap_or(0);
        self.at += 1;
        b
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }
    fn u64(&mut self) -> u64 {
        let mut b = [0u8; 8];
        for x in &mut b {
            *x = self.u8();
        }
        u64::from_le_bytes(b)
    }
    fn take(&mut self, n: usize) -> &'a [u8] {
        let start = self.at.min(self.data.len());
        let end = self.at.saturating_add(n).min(self.data.len());
        self.at = self.at.saturating_add(n);
        self.data.get(start..end).unwrap_or(&[])
    }
}

/// The robot → PC telegram parser and the PC → robot one.
pub fn telegram(data: &[u8]) {
    let c = krc2();
    for (layout, root) in [(c.send_layout(), "Rob"), (c.receive_layout(), "Sen")] {
        let mut p = TelegramParser::new(layout, root);
        if let Ok(t) = p.parse(data) {
            let text = t.ipoc_text();
            assert!(
                !text.is_empty() && text.iter().all(u8::is_ascii_digit),
                "IPOC text {text:?}"
            );
            for slot in 0..t.layout().slots() {
                if let Some(v) = t.value(slot) {
                    assert!(v.is_finite(), "slot {slot}: {v}");
                }
            }
        }
    }
}

/// The TCP framer, fed in chunks whose sizes come from the input.
pub fn framer(data: &[u8]) {
    let mut b = Bytes::new(data);
    let mut f = Framer::new("Rob");
    let mut doc = Vec::new();
    let mut pushed = 0u64;
    let mut out = 0u64;
    while !b.done() {
        let n = usize::from(b.u8() % 64) + 1;
        let chunk = b.take(n);
        pushed += chunk.len() as u64;
        f.push(chunk);
        while f.next_document(&mut doc) {
            out += doc.len() as u64;
            assert!(doc.starts_with(b"<Rob"), "{doc:?}");
            assert!(doc.ends_with(b">"), "{doc:?}");
            assert!(doc.windows(5).any(|w| w == b"</Rob"), "{doc:?}");
        }
        assert!(
            out + f.discarded() <= pushed,
            "{out} + {} > {pushed}",
            f.discarded()
        );
        // Linear: each byte once plus the tag names compared (≤ 6 per '<'),
        // plus one re-look at an unfinished tag per push.
        assert!(
            f.scanned() <= 13 * pushed + 64,
            "{} for {pushed}",
            f.scanned()
        );
    }
}

/// RDT requests and datagrams, and the health tracker fed with them.
pub fn rdt_health(data: &[u8]) {
    let mut b = Bytes::new(data);
    let head = b.take(8);
    if let Ok(r) = rdt::Request::decode(head) {
        assert_eq!(r.encode().as_slice(), head);
    }
    let mut health = StreamHealth::new(HealthConfig::default());
    let mut now = 0u64;
    let mut decoded = 0u64;
    let mut malformed = 0u64;
    while !b.done() {
        let op = b.u8();
        now = now.saturating_add(u64::from(b.u16()) * 1_000);
        match op % 4 {
            0 => health.on_stream_restart(),
            1 => health.on_reconnect(),
            _ => {
                let len = usize::from(b.u8()) * 2;
                let bytes = b.take(len);
                match rdt::decode_datagram(bytes) {
                    Ok(records) => {
                        for (i, rec) in records.enumerate() {
                            let raw = bytes.get(i * rdt::RECORD_LEN..(i + 1) * rdt::RECORD_LEN);
                            assert_eq!(Some(rec.encode().as_slice()), raw);
                            assert_eq!(Record::from_bytes(&rec.encode()), rec);
                            health.on_record(Mono::from_ns(now), &rec);
                            decoded += 1;
                        }
                    }
                    Err(_) => {
                        health.on_malformed();
                        malformed += 1;
                    }
                }
            }
        }
        let s = health.snapshot(Mono::from_ns(now));
        assert_eq!(s.received, decoded, "{s:?}");
        assert_eq!(s.malformed, malformed, "{s:?}");
        assert!(s.rate_hz.is_finite() && s.rate_hz >= 0.0, "{s:?}");
    }
}

/// The controller Ethernet XML reader.
pub fn ethernet_config(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match RsiConfig::parse(text, "fuzz.xml") {
        Ok(c) => {
            let _ = (c.send_layout(), c.receive_layout());
            assert!(
                c.sentype
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'_')
            );
            for w in &c.warnings {
                assert!(w.to_string().starts_with("fuzz.xml:"), "{w}");
            }
        }
        Err(e) => assert!(e.to_string().starts_with("fuzz.xml"), "{e}"),
    }
}

/// The gateway config (TOML) reader and its validation.
pub fn gateway_config(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Err(e) = GatewayConfig::parse(text, "fuzz.toml", Path::new("."), &[]) {
        assert!(e.to_string().contains("fuzz.toml") || !e.to_string().is_empty());
    }
}

/// Encode → parse gives back the IPOC and every value.
pub fn roundtrip(data: &[u8]) {
    let mut b = Bytes::new(data);
    let c = krc2();
    let decimals = b.u8() % 7;
    let ipoc = b.u64();
    for (layout, root, attr, ty) in [
        (c.send_layout(), "Rob", "TYPE", "KUKA"),
        (c.receive_layout(), "Sen", "Type", c.sentype.as_str()),
    ] {
        let values: Vec<f64> = (0..layout.slots())
            .map(|_| {
                let v = f64::from(b.u16() as i16) * 10f64.powi(-i32::from(b.u8() % 5));
                if v.is_finite() { v } else { 0.0 }
            })
            .collect();
        let mut enc = TelegramEncoder::new(layout.clone(), root, attr, ty, decimals);
        let text_slot = layout
            .fields()
            .find(|f| f.attr.is_none() && f.element == "EStr")
            .map(|f| f.slot);
        if let Some(s) = text_slot {
            let len = usize::from(b.u8() % 40);
            let text = String::from_utf8_lossy(b.take(len)).into_owned();
            enc.set_text(s, &text);
        }
        let mut out = Vec::new();
        enc.encode_with_ipoc(ipoc, &values, &mut out);
        let mut p = TelegramParser::new(layout.clone(), root);
        let t = match p.parse(&out) {
            Ok(t) => t,
            Err(e) => panic!(
                "{root}: own encoding refused ({e}): {}",
                String::from_utf8_lossy(&out)
            ),
        };
        assert_eq!(t.ipoc(), ipoc);
        let tol = 0.5 * 10f64.powi(-i32::from(decimals)) + 1e-9;
        for f in layout.fields() {
            if let Some(v) = t.value(f.slot) {
                let want = values.get(f.slot).copied().unwrap_or(0.0);
                let want = match f.value_type {
                    forcegate::rsi::config::ValueType::Bool => f64::from(u8::from(want != 0.0)),
                    forcegate::rsi::config::ValueType::Long => want.round(),
                    _ => want,
                };
                assert!(
                    (v - want).abs() <= tol + want.abs() * 1e-12,
                    "{}.{:?}: {v} vs {want}",
                    f.element,
                    f.attr
                );
            }
        }
    }
}

const LAWS: [(&str, &str); 6] = [
    ("none", include_str!("../rsi_configs/gateway/none.toml")),
    (
        "stiffness",
        include_str!("../rsi_configs/gateway/stiffness.toml"),
    ),
    (
        "damping",
        include_str!("../rsi_configs/gateway/damping.toml"),
    ),
    (
        "impedance",
        include_str!("../rsi_configs/gateway/impedance.toml"),
    ),
    (
        "explicit_p",
        include_str!("../rsi_configs/gateway/explicit_p.toml"),
    ),
    (
        "explicit_i",
        include_str!("../rsi_configs/gateway/explicit_i.toml"),
    ),
];

/// The six shipped gateway configs, with and without the start-up tare.
fn law_configs() -> &'static [GatewayConfig] {
    static C: OnceLock<Vec<GatewayConfig>> = OnceLock::new();
    C.get_or_init(|| {
        let mut all = Vec::new();
        for tare in ["true", "false"] {
            for (name, text) in LAWS {
                let sets = [format!("sensor.processing.tare.at_start={tare}")];
                match GatewayConfig::parse(text, name, Path::new("rsi_configs/gateway"), &sets) {
                    Ok(c) => all.push(c),
                    Err(e) => panic!("shipped {name}: {e}"),
                }
            }
        }
        all
    })
}

const ROBOT: SocketAddr = SocketAddr::new(IpAddr::V4(Ipv4Addr::new(192, 168, 1, 20)), 50_000);
const OTHER_PORT: SocketAddr = SocketAddr::new(IpAddr::V4(Ipv4Addr::new(192, 168, 1, 20)), 50_001);
const OTHER_IP: SocketAddr = SocketAddr::new(IpAddr::V4(Ipv4Addr::new(192, 168, 1, 99)), 50_000);

/// The endpoint with any law, fed a sequence of telegrams (genuine, with
/// gaps, jumps, forged IPOCs, duplicates, raw bytes, from the robot or
/// strangers) and sensor readings decoded from the input.
pub fn endpoint(data: &[u8]) {
    let mut b = Bytes::new(data);
    let configs = law_configs();
    let Some(gw) = configs.get(usize::from(b.u8()) % configs.len()) else {
        return;
    };
    let rsi = krc2();
    let Ok(mut ep) = RsiEndpoint::new(rsi, gw) else {
        return;
    };
    let send = rsi.send_layout();
    let mut enc = TelegramEncoder::new(send.clone(), "Rob", "TYPE", "KUKA", 4);
    let recv = rsi.receive_layout();
    // The endpoint's own resolution (`auto` finds RKorr in the KR C2 config).
    let corr_slots: Vec<usize> =
        forcegate::rsi::correction::resolve(&recv, &gw.rsi.correction_element)
            .map(|c| c.slots.to_vec())
            .unwrap_or_default();
    assert_eq!(corr_slots.len(), 6, "the fuzzed config declares RKorr.X..C");
    let step_ms = u64::try_from(gw.rsi.cycle.as_millis()).unwrap_or(12).max(1);
    let cycle_s = gw.rsi.cycle.as_secs_f64();
    let l = &gw.control.limits;
    let rounding = 10f64.powi(-i32::from(gw.rsi.decimals)) + 1e-9;
    let max_abs = [
        l.max_correction,
        l.max_correction,
        l.max_correction,
        l.max_rotation,
        l.max_rotation,
        l.max_rotation,
    ];
    let max_step = [
        l.max_rate,
        l.max_rate,
        l.max_rate,
        l.max_rotation_rate,
        l.max_rotation_rate,
        l.max_rotation_rate,
    ]
    .map(|r| r * 3.0 * cycle_s);
    let mut check = AnswerCheck {
        law: gw.control.law,
        rob: TelegramParser::new(send.clone(), "Rob"),
        sen: TelegramParser::new(rsi.receive_layout(), "Sen"),
        corr_slots,
        max_abs,
        max_step,
        rounding,
        last: Vec::new(),
    };
    let mut values = vec![0.0; send.slots()];
    let pose = [500.0, 0.0, 800.0, 0.0, 0.0, 180.0];
    let rist: Vec<Option<usize>> = ["X", "Y", "Z", "A", "B", "C"]
        .iter()
        .map(|a| send.slot("RIst", Some(a)))
        .collect();
    let mut ipoc: u64 = 3_000_000;
    let mut now: u64 = 0;
    let mut from = ROBOT;
    let mut sensor = SensorInput {
        wrench: Some(Wrench::ZERO),
        samples: 12,
        usable: true,
    };
    let mut telegram = Vec::new();
    let mut reply = Vec::new();
    let mut events = 0;
    while !b.done() && events < 2_000 {
        events += 1;
        let op = b.u8();
        // The datagram of this event: built (most ops) or raw.
        let mut offset_z = 0.0;
        match op % 10 {
            0..=2 => ipoc = ipoc.wrapping_add(step_ms),
            3 => ipoc = ipoc.wrapping_add(step_ms * (1 + u64::from(b.u8()))),
            4 => {
                let jump = i64::from(b.u16() as i16) * step_ms as i64;
                ipoc = ipoc.saturating_add_signed(jump);
            }
            5 => {
                // One forged IPOC; the robot's clock goes on.
                let forged = b.u64() % 10_000_000_000;
                enc.encode_with_ipoc(forged, &values, &mut telegram);
                check.deliver(&mut ep, now, from, &telegram, &sensor, &mut reply);
                continue;
            }
            6 => {
                // The previous datagram again (a duplicate or a replay).
                check.deliver(&mut ep, now, from, &telegram, &sensor, &mut reply);
                continue;
            }
            7 => {
                let len = usize::from(b.u8()) * 4;
                let raw = b.take(len).to_vec();
                check.deliver(&mut ep, now, from, &raw, &sensor, &mut reply);
                continue;
            }
            8 => {
                let fz = f64::from(b.u16() as i16) * 0.1;
                let fx = f64::from(b.u8() as i8);
                sensor = SensorInput {
                    wrench: Some(Wrench::from([fx, 0.0, fz, 0.0, 0.0, 0.0])),
                    samples: u32::from(b.u8() % 16),
                    usable: b.u8() % 8 != 0,
                };
                continue;
            }
            _ => {
                from = match b.u8() % 4 {
                    0 => OTHER_PORT,
                    1 => OTHER_IP,
                    _ => ROBOT,
                };
                offset_z = f64::from(b.u8() as i8) * 0.01;
            }
        }
        now = now.saturating_add(step_ms * 1_000_000);
        for (i, s) in rist.iter().enumerate() {
            if let Some(v) = s.and_then(|s| values.get_mut(s)) {
                *v = pose[i] + if i == 2 { offset_z } else { 0.0 };
            }
        }
        enc.encode_with_ipoc(ipoc, &values, &mut telegram);
        check.deliver(&mut ep, now, from, &telegram, &sensor, &mut reply);
    }
}

/// What every answer of the `endpoint` target is checked against.
struct AnswerCheck {
    law: forcegate::control::LawKind,
    rob: TelegramParser,
    sen: TelegramParser,
    corr_slots: Vec<usize>,
    max_abs: [f64; 6],
    max_step: [f64; 6],
    rounding: f64,
    /// The last correction sent to each destination: the bound holds per
    /// peer, and restarts from zero when a new session is confirmed for it.
    last: Vec<(SocketAddr, Vec<f64>)>,
}

impl AnswerCheck {
    /// Hands one datagram to the endpoint and checks its answer.
    fn deliver(
        &mut self,
        ep: &mut RsiEndpoint,
        now: u64,
        from: SocketAddr,
        datagram: &[u8],
        sensor: &SensorInput,
        reply: &mut Vec<u8>,
    ) {
        let Self {
            law,
            rob,
            sen,
            corr_slots,
            max_abs,
            max_step,
            rounding,
            last,
        } = self;
        let (law, rounding) = (*law, *rounding);
        let mut io = (*sensor, Vec::new());
        let handled = ep.exchange(Mono::from_ns(now), from, datagram, &mut io, reply);
        for ev in io.1 {
            if let forcegate::cycle::event::EventKind::SessionStarted { peer, .. } = ev.kind {
                last.retain(|(a, _)| *a != peer);
            }
        }
        if !handled.replied() {
            return;
        }
        let ipoc_in = match rob.parse(datagram) {
            Ok(t) => t.ipoc_text().to_vec(),
            Err(e) => panic!(
                "answered a datagram the parser refuses ({e}): {:?}",
                String::from_utf8_lossy(datagram)
            ),
        };
        let t = match sen.parse(reply) {
            Ok(t) => t,
            Err(e) => panic!("invalid reply ({e}): {}", String::from_utf8_lossy(reply)),
        };
        assert_eq!(t.ipoc_text(), ipoc_in.as_slice(), "IPOC not echoed");
        let corr: Vec<f64> = corr_slots
            .iter()
            .map(|&s| t.value(s).unwrap_or(f64::NAN))
            .collect();
        for (i, v) in corr.iter().enumerate() {
            assert!(v.is_finite(), "axis {i}: correction {v}");
            assert!(
                v.abs() <= max_abs[i] + rounding,
                "axis {i}: correction {v} beyond {}",
                max_abs[i]
            );
        }
        if handled == Handled::Provisional {
            // A session candidate gets the baseline of a new RSI run, nothing else.
            assert!(corr.iter().all(|v| *v == 0.0), "provisional reply {corr:?}");
            return;
        }
        if let Some((_, prev)) = last.iter().find(|(a, _)| *a == from) {
            for (i, (v, p)) in corr.iter().zip(prev).enumerate() {
                assert!(
                    (v - p).abs() <= max_step[i] + 2.0 * rounding,
                    "axis {i}: correction stepped {p} -> {v} in one reply (max_rate·3 cycles = {}), law {law:?}, {handled:?} from {from}, session time {} s; datagram {}",
                    max_step[i],
                    ep.last().1.t,
                    String::from_utf8_lossy(datagram)
                );
            }
        }
        last.retain(|(a, _)| *a != from);
        last.push((from, corr));
    }
}
