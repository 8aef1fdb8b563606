//! The recorder's state machine and its messages, without threads or sockets.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use serde_json::Value;

use super::message::{self, Dropped, MessageBuilder};
use super::report;
use super::schema::{self, TOPICS};
use super::session::{Metadata, RecorderConfig, Sessions, Shared, Target};
use crate::config::{CorrectionMode, WrenchRecording};
use crate::control::{ControlConfig, LawKind};
use crate::cycle::event::{EventKind, GatewayEvent};
use crate::cycle::record::{CycleRecord, ReplyKind};
use crate::cycle::{CycleOutput, RobotState, StopReason};
use crate::ft::client::RecordFate;
use crate::ft::{SampleRecord, Wrench};
use crate::time::{Mono, Nanos, UnixNs};

const CYCLE_NS: u64 = 12_000_000;
/// 2026-05-01T14:03:07Z
const START: u64 = 1_777_644_187_000_000_000;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("forcegate-record-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn control() -> ControlConfig {
    let mut c = ControlConfig {
        law: LawKind::Damping,
        ..ControlConfig::default()
    };
    c.damping.d_free = Some(5.0);
    c.damping.d_contact = Some(33.0);
    c
}

fn config(target: Target) -> RecorderConfig {
    RecorderConfig {
        target,
        max_file_size: 512 << 20,
        max_duration: Duration::from_secs(3600),
        max_total_size: 0,
        wrench: WrenchRecording::All,
        control: control(),
        cycle: Duration::from_millis(12),
        overwrite: false,
    }
}

fn sessions(cfg: RecorderConfig) -> (Sessions, Arc<Shared>) {
    let shared = Arc::new(Shared::default());
    let meta = Metadata {
        source: "test".into(),
        ..Metadata::default()
    };
    (
        Sessions::new(cfg, meta, i128::from(START), shared.clone()),
        shared,
    )
}

fn record(session: u64, k: u64) -> CycleRecord {
    let kf = k as f64;
    CycleRecord {
        rx_ns: Mono::from_ns(k * CYCLE_NS),
        turnaround_ns: Nanos::from_ns(25_000 + k),
        late: k % 50 == 7,
        sent: true,
        session,
        reply: ReplyKind::Law,
        state: RobotState {
            ipoc: 1_000 + k * 12,
            actual: Some([500.0, 0.0, 800.0 - 0.01 * kf, 0.0, 0.0, 180.0]),
            programmed: Some([500.0, 0.0, 800.0, 0.0, 0.0, 180.0]),
            axes_actual: Some([0.0, -90.0, 90.0, 0.0, 0.0, 0.0]),
            axes_programmed: None,
            delay: Some(0.0),
            setpoint: Some(10.0),
            enabled: Some(true),
            reset: None,
            cycle_index: k,
            ..RobotState::default()
        },
        output: CycleOutput {
            correction: [0.0, 0.0, -0.01 * kf, 0.0, 0.0, 0.0],
            absolute: [0.0, 0.0, -0.01 * kf, 0.0, 0.0, 0.0],
            t: kf * 0.012,
            dt: 0.012,
            force: 0.1 * kf,
            reaction_base: [0.0, 0.0, -0.1 * kf, 0.0, 0.0, 0.0],
            force_usable: true,
            setpoint: 10.0,
            in_contact: k > 10,
            stop: (k == 99).then_some(StopReason::ForceLimit),
            law_ran: true,
            enabled: true,
            estimate: (k > 10).then(estimate),
            ..CycleOutput::default()
        },
        law: LawKind::Damping,
        mode: CorrectionMode::Absolute,
        samples: 3,
        status: Default::default(),
    }
}

/// T_Rob and T_d identified, c_E held since 0.1 s.
fn estimate() -> crate::ident::CellEstimate {
    let v = |value, std, held_since| {
        Some(crate::ident::Estimated {
            value,
            std,
            held_since,
        })
    };
    crate::ident::CellEstimate {
        time_constant: v(0.5, 1e-3, None),
        dead_time: v(0.036, 1e-4, None),
        stiffness: v(82.0, 0.1, Some(0.1)),
        ..crate::ident::CellEstimate::default()
    }
}

fn sample(t_ns: u64, seq: u32) -> SampleRecord {
    SampleRecord {
        t_ns: Mono::from_ns(t_ns),
        rdt_sequence: seq,
        ft_sequence: seq * 7,
        status: 0,
        wrench: Wrench::ZERO,
        fate: RecordFate::Accepted,
        usable: true,
    }
}

/// Enough of JSON Schema for ours: type, properties (every key of the value
/// must be declared), required, enum, oneOf/const, minimum/maximum.
fn validate(schema: &Value, v: &Value, at: &str) -> Result<(), String> {
    if let Some(options) = schema.get("oneOf").and_then(Value::as_array) {
        return options
            .iter()
            .any(|o| o.get("const") == Some(v))
            .then_some(())
            .ok_or(format!("{at}: {v} matches no oneOf"));
    }
    if let Some(e) = schema.get("enum").and_then(Value::as_array) {
        if !e.contains(v) {
            return Err(format!("{at}: {v} not in {e:?}"));
        }
    }
    let ty = schema.get("type").and_then(Value::as_str).unwrap_or("");
    let ok = match ty {
        "object" => v.is_object(),
        "string" => v.is_string(),
        "number" => v.is_number(),
        "integer" => v.is_u64() || v.is_i64(),
        "boolean" => v.is_boolean(),
        _ => return Err(format!("{at}: schema without type")),
    };
    if !ok {
        return Err(format!("{at}: {v} is not {ty}"));
    }
    if let (Some(min), Some(x)) = (schema.get("minimum").and_then(Value::as_f64), v.as_f64()) {
        if x < min {
            return Err(format!("{at}: {x} < {min}"));
        }
    }
    if let (Some(max), Some(x)) = (schema.get("maximum").and_then(Value::as_f64), v.as_f64()) {
        if x > max {
            return Err(format!("{at}: {x} > {max}"));
        }
    }
    if let Some(obj) = v.as_object() {
        let props = schema
            .get("properties")
            .and_then(Value::as_object)
            .ok_or(format!("{at}: object schema without properties"))?;
        for key in schema
            .get("required")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            let k = key.as_str().unwrap_or("");
            if !obj.contains_key(k) {
                return Err(format!("{at}: required {k} missing"));
            }
        }
        for (k, x) in obj {
            let s = props
                .get(k)
                .ok_or(format!("{at}: {k} is not in the schema"))?;
            validate(s, x, &format!("{at}.{k}"))?;
        }
    }
    Ok(())
}

#[test]
fn every_message_matches_its_schema() {
    let mut b = MessageBuilder::new(&control());
    let mut checked = [0; TOPICS.len()];
    for k in [0, 12, 99] {
        let (st, co, cs, ti) = b.cycle(&record(1, k), UnixNs::from_ns(START), Dropped::default());
        let values = [
            (0, serde_json::to_value(&st).unwrap()),
            (1, serde_json::to_value(&co).unwrap()),
            (3, serde_json::to_value(&cs).unwrap()),
            (4, serde_json::to_value(&ti).unwrap()),
        ];
        for (i, v) in values {
            validate(&schema::schema(TOPICS[i]), &v, TOPICS[i].topic).unwrap();
            checked[i] += 1;
        }
        let id = cs.identification.as_ref();
        assert_eq!(id.is_some(), k > 10, "{k}");
        if let Some(id) = id {
            assert_eq!(
                (id.t_rob.status.as_str(), id.c_e.status.as_str()),
                ("identified", "held")
            );
            assert_eq!(id.c_e.held_since, Some(0.1));
        }
        if k == 99 {
            assert_eq!(co.stop_reason.as_deref(), Some("force_limit"));
            assert_eq!(cs.gain_name.as_deref(), Some("d_contact"));
            assert_eq!(cs.target_force, Some(50.0));
            assert!(
                (cs.position.unwrap() - 0.99).abs() < 1e-9,
                "{:?}",
                cs.position
            );
        }
    }
    let w = serde_json::to_value(message::wrench(&sample(5, 1), UnixNs::from_ns(START))).unwrap();
    validate(&schema::schema(TOPICS[2]), &w, "/ft/wrench").unwrap();
    let ev = GatewayEvent {
        at_ns: Mono::from_ns(1),
        kind: EventKind::SafetyStop {
            ipoc: 5,
            reason: StopReason::SensorStale,
            rsi_stop: true,
        },
    };
    let l = serde_json::to_value(message::event_log(&ev, UnixNs::from_ns(START))).unwrap();
    validate(&schema::schema(TOPICS[5]), &l, "/gateway/log").unwrap();
    assert_eq!(l["level"], 4);
    assert_eq!(l["name"], "forcegate.safety_stop");
    assert!(
        checked
            .iter()
            .enumerate()
            .all(|(i, n)| *n == 3 || i == 2 || i == 5)
    );
    // Foxglove: no $ref anywhere, and every schema is an object at the top.
    for t in TOPICS {
        let text = schema::schema_text(t);
        assert!(!text.contains("$ref"), "{}", t.topic);
        assert_eq!(schema::schema(t)["type"], "object");
    }
}

fn files_in(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

#[test]
fn rotation_and_new_sessions_open_new_files_that_read_back_as_two_runs() {
    let dir = temp_dir("rotation");
    let mut cfg = config(Target::Dir(dir.clone()));
    cfg.max_duration = Duration::from_secs(1);
    let (mut s, shared) = sessions(cfg);
    // 2.5 s of session 1 → three files; then session 2 → a fourth.
    for k in 0..209 {
        s.on_cycle(&record(1, k));
        s.on_sample(&sample(k * CYCLE_NS + 1, k as u32 + 1));
        s.tick(Mono::from_ns(k * CYCLE_NS));
    }
    let mut r2 = record(2, 0);
    r2.rx_ns = Mono::from_ns(300 * CYCLE_NS);
    s.on_cycle(&r2);
    let stats = s.finish();
    assert_eq!(stats.failed, None);
    assert_eq!(stats.files.len(), 4, "{:?}", stats.files);
    assert_eq!(files_in(&dir).len(), 4);
    for f in &stats.files {
        let name = f.file_name().unwrap().to_str().unwrap();
        assert!(super::file::is_recording_name(name), "{name}");
        assert!(
            name.ends_with("-damping.mcap") || name.contains("-damping-"),
            "{name}"
        );
    }
    let rep = report::read(&stats.files).unwrap();
    assert_eq!(rep.runs.len(), 2);
    let run1 = &rep.runs[0];
    assert_eq!(run1.health.telegrams, 209);
    assert_eq!(run1.health.sensor.samples, 209);
    assert_eq!(run1.health.files.len(), 3);
    assert!(run1.health.files.iter().all(|f| f.complete));
    assert_eq!(
        run1.health.late,
        (0..209).filter(|k| k % 50 == 7).count() as u64
    );
    assert_eq!(run1.health.safety_stops.len(), 1);
    assert_eq!(run1.health.safety_stops[0].reason, "force_limit");
    // The last cycle's identification, as `report` prints it.
    let id = run1
        .identification
        .as_ref()
        .expect("identification recorded");
    assert_eq!(id.c_e.estimated(), estimate().stiffness);
    assert_eq!(id.t_rob.estimated(), estimate().time_constant);
    assert_eq!(rep.runs[1].health.session, 2);
    assert_eq!(rep.runs[1].health.restarts, 1);
    assert_eq!(shared.snapshot().cycles, 210);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn retention_deletes_only_the_oldest_forcegate_files() {
    let dir = temp_dir("retention");
    let mb = vec![0u8; 1 << 20];
    let old1 = dir.join("forcegate-20000101T000000Z-damping.mcap");
    let old2 = dir.join("forcegate-20000102T000000Z-damping.mcap");
    let foreign = [
        dir.join("notes.txt"),
        dir.join("other-20000101T000000Z-damping.mcap"),
        dir.join("forcegate-20000101T000000Z-damping.mcap.bak"),
    ];
    for p in [&old1, &old2].into_iter().chain(foreign.iter()) {
        std::fs::write(p, &mb).unwrap();
    }
    let mut cfg = config(Target::Dir(dir.clone()));
    cfg.max_total_size = 3 << 19; // 1.5 MiB
    let (mut s, shared) = sessions(cfg);
    s.on_cycle(&record(1, 0));
    let stats = s.finish();
    assert!(!old1.exists(), "the oldest forcegate file goes");
    assert!(old2.exists(), "the total fits after one deletion");
    for p in &foreign {
        assert!(p.exists(), "{} is not forcegate's: kept", p.display());
    }
    assert_eq!(stats.files_deleted, 1);
    assert_eq!(shared.snapshot().files_deleted, 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_full_disk_stops_recording_and_later_records_are_discarded() {
    let full = Path::new("/dev/full");
    if !full.exists() {
        eprintln!("skipped: no /dev/full");
        return;
    }
    let (mut s, shared) = sessions(config(Target::File(full.to_path_buf())));
    for k in 0..5 {
        s.on_cycle(&record(1, k));
        s.tick(Mono::from_ns(k * CYCLE_NS));
    }
    let stats = s.finish();
    assert_eq!(stats.errors, 1);
    let why = stats.failed.clone().unwrap_or_default();
    assert!(why.contains("/dev/full"), "{why}");
    assert!(stats.discarded >= 4, "{stats:?}");
    assert!(s.take_error().is_some());
    assert_eq!(shared.snapshot().errors, 1);
}

#[test]
fn a_silent_session_is_closed_with_its_summary_and_reopened() {
    let dir = temp_dir("idle");
    let (mut s, _) = sessions(config(Target::Dir(dir.clone())));
    for k in 0..10 {
        s.on_cycle(&record(1, k));
    }
    s.tick(Mono::from_ns(10 * CYCLE_NS + 6_000_000_000));
    let closed = files_in(&dir);
    assert_eq!(closed.len(), 1);
    let rep = report::read(&closed).unwrap();
    assert!(
        rep.runs[0].health.files[0].complete,
        "closed with its summary"
    );
    let mut later = record(1, 1000);
    later.rx_ns = Mono::from_ns(20_000_000_000);
    s.on_cycle(&later);
    let stats = s.finish();
    assert_eq!(stats.files.len(), 2);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn samples_before_the_session_are_left_out_and_per_cycle_keeps_one() {
    let dir = temp_dir("samples");
    let path = dir.join("one.mcap");
    let mut cfg = config(Target::File(path.clone()));
    cfg.wrench = WrenchRecording::PerCycle;
    let (mut s, _) = sessions(cfg);
    let mut seq = 0;
    // 5 samples before the first telegram (at 100 ms), then 4 per cycle.
    for i in 0..5 {
        seq += 1;
        s.on_sample(&sample(i * 1_000_000, seq));
    }
    for k in 0..20u64 {
        let mut r = record(1, k);
        r.rx_ns = Mono::from_ns(100_000_000 + k * CYCLE_NS);
        s.on_cycle(&r);
        for i in 0..4 {
            seq += 1;
            s.on_sample(&sample(r.rx_ns.as_ns() + 1 + i * 3_000_000, seq));
        }
    }
    let stats = s.finish();
    assert_eq!(stats.samples_before_session, 5);
    assert_eq!(stats.samples, 19, "one per cycle after the first");
    assert_eq!(stats.samples_decimated, 20 * 4 - 19 - 1);
    let rep = report::read(&[path]).unwrap();
    assert_eq!(rep.runs[0].health.sensor.samples, 19);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every message path of the shipped Foxglove layout names a field our
/// schemas declare (a renamed field would leave a panel empty).
#[test]
fn the_foxglove_layout_plots_fields_that_exist() {
    let layout: Value =
        serde_json::from_str(include_str!("../../tools/foxglove/forcegate-layout.json")).unwrap();
    let mut paths = Vec::new();
    for panel in layout["configById"].as_object().unwrap().values() {
        for p in panel["paths"].as_array().into_iter().flatten() {
            paths.push(p["value"].as_str().unwrap().to_string());
        }
        for key in ["topicPath", "topicToRender"] {
            if let Some(t) = panel[key].as_str() {
                paths.push(t.to_string());
            }
        }
    }
    assert!(paths.len() >= 8, "{paths:?}");
    for path in paths {
        let (topic, fields) = path.split_once('.').unwrap_or((path.as_str(), ""));
        let t = TOPICS
            .iter()
            .find(|t| t.topic == topic)
            .unwrap_or_else(|| panic!("{path}: no such topic"));
        let mut s = schema::schema(*t);
        for f in fields.split('.').filter(|f| !f.is_empty()) {
            s = s["properties"][f].clone();
            assert!(s.is_object(), "{path}: {f} is not in {}", t.schema);
        }
    }
}

struct Count(u64);

impl super::reader::Visitor for Count {
    fn message(&mut self, _: &super::reader::Message<'_>) -> Result<(), serde_json::Error> {
        self.0 += 1;
        Ok(())
    }
}

/// A recording is hostile input: any flipped byte or cut anywhere gives a
/// result or an error, never a panic; a cut never yields more messages and
/// is never read as a complete file.
#[test]
fn damaged_recordings_never_panic_the_reader() {
    use proptest::prelude::*;
    let dir = temp_dir("fuzz");
    let path = dir.join("good.mcap");
    let (mut s, _) = sessions(config(Target::File(path.clone())));
    for k in 0..120 {
        s.on_cycle(&record(1, k));
        s.on_sample(&sample(k * CYCLE_NS + 1, k as u32 + 1));
        s.tick(Mono::from_ns(k * CYCLE_NS));
    }
    s.finish();
    let good = std::fs::read(&path).unwrap();
    let mut all = Count(0);
    super::reader::read_file(&path, &mut all).unwrap();
    let damaged = dir.join("damaged.mcap");
    let len = good.len();
    let mut runner = proptest::test_runner::TestRunner::new(proptest::test_runner::Config {
        cases: 300,
        ..Default::default()
    });
    runner
        .run(
            &(0..len, any::<u8>(), 0..len, any::<bool>()),
            |(at, byte, cut, flip)| {
                let mut b = good.clone();
                if flip {
                    b[at] ^= byte | 1;
                } else {
                    b.truncate(cut);
                }
                std::fs::write(&damaged, &b).unwrap();
                let mut n = Count(0);
                let r = super::reader::read_file(&damaged, &mut n);
                if !flip {
                    prop_assert!(n.0 <= all.0);
                    if let Ok(info) = r {
                        prop_assert!(info.file.recovered_bytes <= cut as u64);
                        // Only the whole file, closing magic included, is complete.
                        prop_assert!(!info.file.complete, "cut at {cut} of {len}");
                        prop_assert_eq!(info.file.incomplete_at.is_some(), !info.file.complete);
                    }
                }
                Ok(())
            },
        )
        .unwrap();
    // Every cut in the summary, footer and closing magic (rare above).
    for cut in len - 64..len {
        std::fs::write(&damaged, &good[..cut]).unwrap();
        let info = super::reader::read_file(&damaged, &mut Count(0)).unwrap();
        assert!(!info.file.complete, "cut at {cut} of {len}");
        assert!(
            info.file.data_complete,
            "cut at {cut} of {len}: after the data"
        );
        assert_eq!(info.messages.values().sum::<u64>(), all.0, "cut at {cut}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_file_target_that_cannot_be_created_is_refused_naming_the_file() {
    let dir = temp_dir("file-target");
    let check = |p: &Path| super::recorder::check_target(&Target::File(p.to_path_buf()), false);
    // A directory given as the file.
    let e = check(&dir).unwrap_err();
    assert!(
        matches!(&e, super::RecordError::Create { path, .. } if *path == dir),
        "{e}"
    );
    assert!(format!("{:#}", anyhow::Error::new(e)).contains("is a directory"));
    // Below a regular file: the file is named, with the OS's reason.
    let plain = dir.join("plain");
    std::fs::write(&plain, b"x").unwrap();
    let inside = plain.join("run.mcap");
    let e = check(&inside).unwrap_err();
    assert!(
        matches!(&e, super::RecordError::Create { path, .. } if *path == inside),
        "{e}"
    );
    // A writable name passes and leaves nothing behind.
    let fine = dir.join("run.mcap");
    check(&fine).unwrap();
    assert!(!fine.exists());
    // A missing directory is refused (not created), naming the file and the directory.
    let missing = dir.join("new/run.mcap");
    let e = check(&missing).unwrap_err();
    assert!(
        matches!(&e, super::RecordError::Create { path, .. } if *path == missing),
        "{e}"
    );
    let msg = format!("{:#}", anyhow::Error::new(e));
    assert!(
        msg.contains("does not exist") && msg.contains("new"),
        "{msg}"
    );
    assert!(!dir.join("new").exists());
    // An existing file is refused without --force, taken with it, and kept as it is.
    let e = check(&plain).unwrap_err();
    let msg = format!("{:#}", anyhow::Error::new(e));
    assert!(msg.contains("--force"), "{msg}");
    super::recorder::check_target(&Target::File(plain.clone()), true).unwrap();
    assert_eq!(std::fs::read(&plain).unwrap(), b"x");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A foxglove sink that keeps what the live feed published: (topic, log time, bytes).
struct LiveSeen {
    id: foxglove::SinkId,
    got: std::sync::Mutex<Vec<(String, u64, Vec<u8>)>>,
}

impl foxglove::Sink for LiveSeen {
    fn id(&self) -> foxglove::SinkId {
        self.id
    }

    fn log(
        &self,
        channel: &foxglove::RawChannel,
        msg: &[u8],
        metadata: &foxglove::Metadata,
    ) -> Result<(), foxglove::FoxgloveError> {
        self.got.lock().unwrap().push((
            channel.topic().to_string(),
            metadata.log_time,
            msg.to_vec(),
        ));
        Ok(())
    }
}

fn live_feed() -> (super::LiveFeed, Arc<LiveSeen>, Arc<foxglove::Context>) {
    let ctx = foxglove::Context::new();
    let feed = super::LiveFeed::in_context(&ctx).unwrap();
    let seen = Arc::new(LiveSeen {
        id: foxglove::SinkId::next(),
        got: std::sync::Mutex::new(Vec::new()),
    });
    ctx.add_sink(seen.clone());
    (feed, seen, ctx)
}

/// Each message once, live and in the file alike: what came before the
/// session's file opened (kept, then written) is not published twice.
#[test]
fn the_live_feed_gets_each_message_once_with_the_file_s_bytes() {
    let dir = temp_dir("live");
    let (feed, seen, _ctx) = live_feed();
    let (s, _) = sessions(config(Target::Dir(dir.clone())));
    let mut s = s.with_live(Some(feed));
    // 3 samples and an event before the first telegram, then 5 cycles with a
    // sample each. The samples before the session are live (they came then)
    // but not in the file (not the session's, `samples_before_session`).
    for i in 0..3 {
        s.on_sample(&sample(i, i as u32 + 1));
    }
    s.on_event(&GatewayEvent {
        at_ns: Mono::from_ns(1),
        kind: EventKind::SessionStarted {
            peer: "127.0.0.1:1".parse().unwrap(),
            ipoc: 1000,
            restart: false,
        },
    });
    for k in 1..=5 {
        s.on_cycle(&record(1, k));
        s.on_sample(&sample(k * CYCLE_NS + 1, 10 + k as u32));
    }
    let stats = s.finish();
    let got = seen.got.lock().unwrap().clone();
    let count = |t: &str| got.iter().filter(|(topic, _, _)| topic == t).count() as u64;
    for t in TOPICS {
        assert_eq!(
            count(t.topic),
            stats.messages.get(t.topic).copied().unwrap_or(0)
                + if t.topic == "/ft/wrench" { 3 } else { 0 },
            "{}: live vs file {:?}",
            t.topic,
            stats.messages
        );
    }
    assert_eq!(count("/rsi/state"), 5);
    // The file and the live view carry the same bytes for a cycle.
    let files = files_in(&dir);
    let mut file_states = Vec::new();
    let bytes = std::fs::read(&files[0]).unwrap();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/rsi/state" {
            file_states.push((m.log_time, m.data.to_vec()));
        }
    }
    let live_states: Vec<(u64, Vec<u8>)> = got
        .iter()
        .filter(|(t, _, _)| t == "/rsi/state")
        .map(|(_, l, b)| (*l, b.clone()))
        .collect();
    assert_eq!(live_states, file_states);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Without a file (the live view alone) everything is published, nothing is
/// kept for a file and nothing is written.
#[test]
fn the_live_view_alone_writes_no_file_and_keeps_nothing() {
    let (feed, seen, _ctx) = live_feed();
    let (s, _) = sessions(config(Target::LiveOnly));
    let mut s = s.with_live(Some(feed));
    for i in 0..3 {
        s.on_sample(&sample(i, i as u32 + 1));
    }
    for k in 1..=4 {
        s.on_cycle(&record(1, k));
        s.tick(Mono::from_ns(k * CYCLE_NS));
    }
    let stats = s.finish();
    assert!(stats.files.is_empty(), "{stats:?}");
    assert_eq!(
        (stats.cycles, stats.samples, stats.samples_before_session),
        (0, 0, 0)
    );
    let got = seen.got.lock().unwrap();
    let count = |t: &str| got.iter().filter(|(topic, _, _)| topic == t).count();
    assert_eq!(count("/ft/wrench"), 3);
    assert_eq!(count("/rsi/state"), 4);
    assert_eq!(count("/control/state"), 4);
    // log time = the record's monotonic stamp + the offset, as in a file.
    let first = got.iter().find(|(t, _, _)| t == "/rsi/state").unwrap();
    assert_eq!(first.1, START + CYCLE_NS);
}

/// The live channels are the recording's: one per topic the layout and the
/// file use, JSON with the same JSON Schema text and schema version.
#[test]
fn the_live_channels_are_the_recording_s_topics_and_schemas() {
    let (_feed, _seen, ctx) = live_feed();
    for t in TOPICS {
        let ch = ctx
            .get_channel_by_topic(t.topic)
            .unwrap_or_else(|| panic!("{}: no live channel", t.topic));
        assert_eq!(ch.message_encoding(), "json");
        let s = ch.schema().expect("a schema");
        assert_eq!(
            (s.name.as_str(), s.encoding.as_str()),
            (t.schema, "jsonschema")
        );
        assert_eq!(&s.data[..], schema::schema_text(t).as_bytes());
        assert_eq!(
            ch.metadata().get("schema_version").map(String::as_str),
            Some(super::schema::SCHEMA_VERSION.to_string().as_str())
        );
    }
}
