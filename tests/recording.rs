//! The flight recorder driven exactly as `serve` drives it: a real
//! `Gateway::start_with` over loopback with the recorder's taps attached (the
//! cycle records and the sensor samples into their rings, the events through
//! the control plane's `EventLogger::forward_to`), the mock KR C2 sending a
//! bounded number of telegrams and the RDT emulator streaming. `report` on
//! the file must then agree with the run's own session report: counts
//! exactly, forces and corrections to 1e-9.
//!
//! Set `FORCEGATE_RECORDING_OUT=DIR` to keep the recording and the counts
//! the session report expects per topic (`expected.json`), for
//! `tools/check-recording.py` (the CI step does).

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use forcegate::config::GatewayConfig;
use forcegate::cycle::event_ring::{EVENT_RING_CAPACITY, event_ring};
use forcegate::ft::Wrench;
use forcegate::gateway::control_plane::events::EventLogger;
use forcegate::gateway::control_plane::telemetry::{Telemetry, TelemetryInfo};
use forcegate::gateway::server::{Attachments, Gateway};
use forcegate::harness::mock_krc::{self as mock_io, MockRun};
use forcegate::record::{self, Metadata, Recorder, RecorderConfig};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::ft_device::DeviceConfig;
use forcegate::sim::mock_krc::{MockKrc, MockParams};
use forcegate::time::Nanos;

use common::Emu;

/// Telegrams the mock sends (10 s at 12 ms).
const CYCLES: u64 = 834;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("forcegate-rec-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn loopback(dir: &Path) -> Vec<String> {
    vec![
        "rsi.listen=\"127.0.0.1:0\"".into(),
        "rsi.realtime.fifo_priority=0".into(),
        "rsi.realtime.lock_memory=false".into(),
        format!("record.dir=\"{}\"", dir.display()),
    ]
}

#[test]
fn a_served_run_reads_back_as_its_own_session_report() {
    let dir = temp_dir("served");
    let cfg_path = Path::new("rsi_configs/gateway/damping.toml");
    let mut cfg = GatewayConfig::load(cfg_path, &loopback(&dir)).unwrap();
    let emu = Emu::start(
        DeviceConfig {
            output_rate_hz: 1000,
            records_per_packet: 1,
            noise_force_n: 0.3,
            ..DeviceConfig::default()
        },
        7,
    );
    cfg.sensor.address = Some(emu.addr);
    let _fault_injection_unused = &emu.control;
    let ethernet = cfg.rsi.ethernet_config.clone().unwrap();
    let xml = std::fs::read_to_string(&ethernet).unwrap();
    let rsi = RsiConfig::load(&ethernet).unwrap();

    // What serve does, in its order: the directory is checked before READY,
    // the recorder starts, its taps go into the attachments and the logger.
    record::check_dir(&dir).unwrap();
    let rcfg = RecorderConfig::from_gateway(&cfg).unwrap();
    let meta = Metadata::new("serve", &cfg, &xml).with_preflight("stable");
    let (recorder, taps) = Recorder::start(rcfg, meta).unwrap();
    let runtime = common::runtime();
    let telemetry = Arc::new(Telemetry::new(TelemetryInfo {
        law: "damping".into(),
        rsi_cycle: cfg.rsi.cycle,
        sensor_required: true,
    }));
    let (events, source) = event_ring(EVENT_RING_CAPACITY);
    let logger = EventLogger::new(source).forward_to(taps.events);
    let (done, shutdown) = tokio::sync::oneshot::channel::<()>();
    let logging = runtime.spawn(logger.run(async {
        let _ = shutdown.await;
    }));
    let gw = Gateway::start_with(
        &cfg,
        &rsi,
        None,
        &forcegate::platform::shutdown::Shutdown::new(),
        Attachments {
            runtime: Some(runtime.handle().clone()),
            telemetry: Some(telemetry.clone()),
            events: Some(events),
            sensor_records: Some(taps.sensor_records),
            cycle_records: Some(taps.cycle_records),
        },
    )
    .unwrap();

    let mut mock = MockKrc::new(
        &rsi,
        MockParams {
            // A loaded CI machine may deschedule a thread: no RSI stop over it.
            max_late_consecutive: 1000,
            max_late_percent: 100.0,
            ..MockParams::default()
        },
    )
    .unwrap();
    let run = MockRun {
        gateway: gw.local_addr(),
        protocol: rsi.protocol,
        lockstep: false,
        cycle: Duration::from_millis(12),
        cycles: Some(CYCLES),
        reply_timeout: Duration::from_secs(1),
    };
    let mut k = 0;
    let mut contact_ipoc = None;
    let wrench = emu.wrench.clone();
    mock_io::run(&mut mock, &run, &AtomicBool::new(false), |x| {
        k += 1;
        if k == 120 {
            // Contact after the start-up tare: 30 N pressing, from the next
            // telegram on (the robot side's time of contact).
            let mut w = Wrench::ZERO;
            w.force.z = 30.0;
            wrench.set(w);
            contact_ipoc = Some(x.ipoc + 12);
        }
    })
    .unwrap();
    let report = gw.stop().unwrap();
    let _ = done.send(());
    runtime.block_on(logging).unwrap();
    let sensor = report.sensor.expect("the gateway used the sensor");
    recorder.set_sensor_dropped(sensor.recorder_dropped);
    let stats = recorder.stop().unwrap();
    drop(emu);

    assert_eq!(stats.failed, None);
    assert_eq!(
        stats.files.len(),
        1,
        "one session, one file: {:?}",
        stats.files
    );
    let file = &stats.files[0];
    let name = file.file_name().unwrap().to_str().unwrap();
    assert!(
        name.starts_with("forcegate-") && name.ends_with("-damping.mcap"),
        "{name}"
    );
    let rep = record::report::read(std::slice::from_ref(file)).unwrap();
    assert_eq!(rep.runs.len(), 1);
    let run = &rep.runs[0];
    let h = &run.health;
    eprintln!(
        "session {:?}\nrecorder {stats:?}\nhealth {h:?}",
        report.session
    );

    // Counts, exactly.
    let s = &report.session;
    assert_eq!(s.telegrams, CYCLES);
    assert_eq!(h.telegrams, s.answered);
    assert_eq!(h.late, s.late);
    // Unanswered telegrams: lost on the way (the session's gaps) or skipped
    // for a newer one after a stall (backlog events).
    let backlogs = h.events.get("forcegate.backlog").copied().unwrap_or(0);
    assert_eq!(h.gaps, s.gaps + backlogs);
    assert_eq!(h.missed, s.missed + s.backlog_skipped);
    assert_eq!(h.duplicates, s.duplicates);
    assert_eq!(h.stale, s.stale);
    assert_eq!(h.restarts, s.restarts);
    assert_eq!(h.provisional, report.endpoint.provisional);
    assert_eq!(h.send_errors, report.endpoint.send_errors);
    assert_eq!(h.turnaround.count, report.turnaround.count);
    assert_eq!(stats.cycles, s.answered);
    assert_eq!(h.sensor.samples, stats.samples);
    assert_eq!(
        sensor.received,
        stats.samples + stats.samples_before_session + sensor.recorder_dropped,
        "every decoded record is recorded, left out before the session or counted as dropped"
    );
    assert_eq!(h.sensor.missing, sensor.lost + sensor.recorder_dropped);
    assert_eq!(h.recorder_dropped.cycles, 0);
    assert_eq!(h.events.get("forcegate.session_started"), Some(&1));
    let n = |t: &str| stats.messages.get(t).copied().unwrap_or(0);
    for t in [
        "/rsi/state",
        "/rsi/correction",
        "/control/state",
        "/gateway/timing",
    ] {
        // One message per answered telegram (a stall may leave one unanswered).
        assert_eq!(n(t), s.answered, "{t}");
    }
    assert_eq!(n("/ft/wrench"), stats.samples);
    let f = &h.files[0];
    assert!(f.complete && f.incomplete_at.is_none(), "{f:?}");
    assert_eq!(f.messages, stats.messages.values().sum::<u64>());

    // Values, to 1e-9: the last cycle as the gateway published it.
    let last = run.rows.last().unwrap();
    let published = telemetry.snapshot().control;
    assert!(
        (last.force - published.force_n).abs() <= 1e-9,
        "{} vs {}",
        last.force,
        published.force_n
    );
    assert!((last.setpoint - published.setpoint).abs() <= 1e-9);
    // Contact direction −Z: the correction along n is −RKorr.Z.
    assert!((last.correction + report.last_correction[2]).abs() <= 1e-9);
    let pose = report.last_pose.unwrap();
    let first_z = 800.0;
    assert!(
        (last.position - (first_z - pose[2])).abs() <= 1e-9,
        "{last:?} {pose:?}"
    );
    assert!(run.rows.iter().any(|r| r.force > 20.0), "the contact shows");
    let m = run.metrics.as_ref().expect("metrics of the force trace");
    assert_eq!(m.law, "damping");
    assert!(m.peak_force_n >= last.force);
    // Time to contact: the cycle of the telegram the 30 N came with, although
    // the gateway's reading (the mean since the previous cycle) shows it one
    // cycle later. (A sample that slips in just before that telegram arrives
    // was measured during the cycle before: that one is accepted too.)
    let mut cycles = IpocTimes::default();
    record::reader::read_file(file, &mut cycles).unwrap();
    let rows_ipoc = cycles.0;
    let t_of = |ipoc: u64| {
        rows_ipoc
            .iter()
            .find(|(i, _)| *i == ipoc)
            .map(|(_, t)| *t)
            .unwrap_or_else(|| panic!("no cycle with IPOC {ipoc}"))
    };
    let at = contact_ipoc.expect("contact applied");
    let (exact, boundary) = (t_of(at), t_of(at - 12));
    let tc = m.time_to_contact_s.expect("contact seen");
    assert!(
        tc == exact || tc == boundary,
        "time to contact {tc} s, the 30 N came with the telegram at {exact} s"
    );

    // The metadata the issue lists.
    let info = record::reader::read_file(file, &mut NoVisit).unwrap();
    let fg = &info.metadata["forcegate"];
    for key in ["version", "host", "started", "law", "schema_version"] {
        assert!(fg.contains_key(key), "forcegate.{key}");
    }
    assert!(info.metadata["config"]["toml"].contains("[control"));
    assert!(info.metadata["controller"]["ethernet_xml"].contains("<ROOT>"));
    assert_eq!(info.metadata["preflight"]["verdict"], "stable");

    if let Some(out) = std::env::var_os("FORCEGATE_RECORDING_OUT") {
        let out = PathBuf::from(out);
        std::fs::create_dir_all(&out).unwrap();
        std::fs::copy(file, out.join("served.mcap")).unwrap();
        let expected: BTreeMap<&str, u64> = [
            ("/rsi/state", s.answered),
            ("/rsi/correction", s.answered),
            ("/control/state", s.answered),
            ("/gateway/timing", s.answered),
            (
                "/ft/wrench",
                sensor.received - stats.samples_before_session - sensor.recorder_dropped,
            ),
        ]
        .into_iter()
        .collect();
        std::fs::write(
            out.join("expected.json"),
            serde_json::to_string_pretty(&expected).unwrap(),
        )
        .unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}

struct NoVisit;

/// (IPOC, t) of every `/control/state` message.
#[derive(Default)]
struct IpocTimes(Vec<(u64, f64)>);

impl record::reader::Visitor for IpocTimes {
    fn message(&mut self, m: &record::reader::Message<'_>) -> Result<(), serde_json::Error> {
        if m.topic.topic == "/control/state" {
            let v: serde_json::Value = serde_json::from_slice(m.data)?;
            if let (Some(i), Some(t)) = (v["ipoc"].as_u64(), v["t"].as_f64()) {
                self.0.push((i, t));
            }
        }
        Ok(())
    }
}

impl record::reader::Visitor for NoVisit {
    fn message(&mut self, _: &record::reader::Message<'_>) -> Result<(), serde_json::Error> {
        Ok(())
    }
}

/// The directory removed mid-run: recording stops with an error, the
/// producers (the cycle side) never block and the recorder stops cleanly.
#[test]
fn removing_the_record_directory_stops_recording_not_the_producers() {
    use forcegate::config::CorrectionMode;
    use forcegate::control::LawKind;
    use forcegate::cycle::record::{CycleRecord, ReplyKind};
    use forcegate::cycle::{CycleOutput, RobotState};

    let dir = temp_dir("removed");
    let mut cfg = GatewayConfig::default();
    cfg.record.dir = Some(dir.clone());
    let (recorder, mut taps) = Recorder::start(
        RecorderConfig::from_gateway(&cfg).unwrap(),
        Metadata::new("serve", &cfg, ""),
    )
    .unwrap();
    let start = forcegate::platform::clock::now();
    let mut pushed = 0u64;
    let mut removed = false;
    let give_up = std::time::Instant::now() + Duration::from_secs(20);
    let mut k = 0u64;
    while recorder.stats().failed.is_none() {
        assert!(
            std::time::Instant::now() < give_up,
            "{:?}",
            recorder.stats()
        );
        let record = CycleRecord {
            rx_ns: start + Nanos::from_ns(k * 4_000_000),
            turnaround_ns: Nanos::from_ns(20_000),
            late: false,
            sent: true,
            session: 1,
            reply: ReplyKind::Law,
            state: RobotState {
                ipoc: k * 4,
                cycle_index: k,
                ..RobotState::default()
            },
            output: CycleOutput::default(),
            law: LawKind::None,
            mode: CorrectionMode::Absolute,
            samples: 0,
            status: Default::default(),
        };
        let (ring, dropped) = &mut taps.cycle_records;
        if ring.push(record).is_err() {
            dropped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        pushed += 1;
        k += 1;
        if !removed && recorder.stats().current_file.is_some() {
            std::fs::remove_dir_all(&dir).unwrap();
            removed = true;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let stats = recorder.stop().unwrap();
    assert!(removed);
    assert_eq!(stats.errors, 1);
    let why = stats.failed.unwrap();
    assert!(why.contains("removed"), "{why}");
    assert!(pushed > stats.cycles);
    assert!(!dir.exists());
}

/// Not writable at start: a clear error before anything starts.
#[test]
fn an_unusable_record_directory_is_refused_at_start() {
    let dir = temp_dir("notadir");
    let file = dir.join("plain-file");
    std::fs::write(&file, b"x").unwrap();
    let mut cfg = GatewayConfig::default();
    cfg.record.dir = Some(file.join("sub"));
    let e = record::check_dir(cfg.record.dir.as_deref().unwrap()).unwrap_err();
    assert!(e.to_string().contains("plain-file/sub"), "{e}");
    assert!(e.to_string().contains("not writable"), "{e}");
    let e = Recorder::start(
        RecorderConfig::from_gateway(&cfg).unwrap(),
        Metadata::new("serve", &cfg, ""),
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("not writable"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
