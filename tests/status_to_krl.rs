//! Issue 18, status to the robot program: `[rsi.status]` maps in contact, force
//! within tolerance, law active and the stop code to RECEIVE fields of the
//! controller's XML (`rsi_configs/krc2/ethernet_udp_status.xml`: `Fg.Contact`,
//! `Fg.Tol`, `Fg.Law`, `Fg.Code`). Over the lockstep driver and through real
//! `serve` + `mock-krc` processes on loopback: the mock controller reads them from
//! every reply, and the recording's `/rsi/correction` has them. A field the
//! RECEIVE list lacks is refused, naming it.

#[path = "common/served.rs"]
mod served;

use std::path::{Path, PathBuf};
use std::process::Command;

use forcegate::config::{GatewayConfig, StatusSection};
use forcegate::cycle::record::{CycleRecord, ReplyStatus};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::lockstep::{Lockstep, Observer};
use forcegate::sim::scenario::Scenario;
use served::Served;

const XML: &str = "rsi_configs/krc2/ethernet_udp_status.xml";

fn repo(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn status() -> StatusSection {
    StatusSection {
        in_contact: Some("Fg.Contact".into()),
        in_tolerance: Some("Fg.Tol".into()),
        law_active: Some("Fg.Law".into()),
        stop_code: Some("Fg.Code".into()),
        tolerance: 2.0,
    }
}

#[derive(Default)]
struct Records(Vec<CycleRecord>);

impl Observer for Records {
    fn record(&mut self, r: &CycleRecord) {
        self.0.push(*r);
    }
}

/// What the mock controller read from the last reply, as a status.
fn seen(run: &Lockstep) -> ReplyStatus {
    let v = |f: &str| {
        run.mock
            .received(f)
            .unwrap_or_else(|| panic!("{f} not read"))
    };
    ReplyStatus {
        in_contact: v("Fg.Contact") != 0.0,
        in_tolerance: v("Fg.Tol") != 0.0,
        law_active: v("Fg.Law") != 0.0,
        stop_code: v("Fg.Code") as u8,
    }
}

/// demo.toml (damping, 50 N from 5 mm of free space) on the status XML; the
/// mock's reading compared with the record of every reply.
fn lockstep(sets: &[&str], cycles: u64) -> (Vec<CycleRecord>, Vec<ReplyStatus>, Lockstep) {
    let sets: Vec<String> = sets.iter().map(|s| (*s).to_string()).collect();
    let s = Scenario::load(&repo("rsi_configs/scenarios/demo.toml"), &sets).unwrap();
    let rsi = RsiConfig::load(&repo(XML)).unwrap();
    let mut gw: GatewayConfig = s.gateway_config();
    gw.rsi.status = status();
    let mut run = Lockstep::new(&s, &rsi, &gw, s.mock_params()).unwrap();
    let mut rec = Records::default();
    let mut seen_by_mock = Vec::new();
    for k in 0..cycles {
        let before = rec.0.len();
        if run.step(k, &mut rec).unwrap().is_none() {
            break;
        }
        if rec.0.len() > before && run.mock.stats().replies > 0 {
            seen_by_mock.push(seen(&run));
        } else {
            rec.0.truncate(before);
        }
    }
    (rec.0, seen_by_mock, run)
}

#[test]
fn lockstep_the_mock_reads_every_status_the_gateway_decided() {
    // 8 s: approach, contact, settle at d·Ẋ_d = 50 N.
    let (records, seen, _) = lockstep(&[], 667);
    assert_eq!(records.len(), seen.len());
    // The first reply answers the IPOC-only telegram (provisional: all zero).
    for (k, (r, m)) in records.iter().zip(&seen).enumerate() {
        assert_eq!(r.status, *m, "reply {k}: recorded vs read by the mock");
    }
    let first_contact = records
        .iter()
        .position(|r| r.status.in_contact)
        .expect("contact");
    assert!(first_contact > 50, "free space first: {first_contact}");
    assert!(
        records[..first_contact]
            .iter()
            .all(|r| !r.status.in_tolerance)
    );
    let last = records.last().unwrap();
    assert!((last.output.force - 50.0).abs() < 1.0, "{:?}", last.output);
    assert_eq!(
        last.status,
        ReplyStatus {
            in_contact: true,
            in_tolerance: true,
            law_active: true,
            stop_code: 0
        }
    );
    // in_tolerance follows the force: never set more than 2 N away from 50 N.
    for r in &records {
        if r.status.in_tolerance {
            assert!((r.output.force - 50.0).abs() <= 2.0, "{:?}", r.output);
        }
    }
}

#[test]
fn lockstep_a_force_limit_stop_reaches_the_robot_program_as_code_2() {
    let (records, seen, run) = lockstep(&["control.limits.max_force=30"], 667);
    let stopped = records
        .iter()
        .position(|r| r.status.stop_code != 0)
        .expect("the 30 N limit stops");
    assert_eq!(records[stopped].status.stop_code, 2, "force limit");
    assert!(!records[stopped].status.law_active);
    assert_eq!(seen[stopped], records[stopped].status);
    assert_eq!(run.mock.received("Stop"), Some(1.0));
    assert_eq!(run.mock.received("Fg.Code"), Some(2.0));
}

#[test]
fn a_status_field_missing_from_the_receive_list_is_refused_naming_it() {
    let out = Command::new(env!("CARGO_BIN_EXE_forcegate"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "check-config",
            "rsi_configs/gateway/damping.toml",
            "--rsi-config",
            "rsi_configs/krc2/ethernet_udp.xml",
            "--sensor",
            "127.0.0.1:49152",
            "--allow",
            "127.0.0.1",
            "--set",
            "rsi.status.in_contact=\"Fg.Contact\"",
            "--set",
            "rsi.status.stop_code=\"Fg.Code\"",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("rsi.status.in_contact")
            && stderr.contains("Fg.Contact")
            && stderr.contains("not in the RECEIVE list"),
        "{stderr}"
    );
    // Each missing field is offered its own free output channel and the type the
    // shipped status XML gives it (ethernet_udp.xml's RECEIVE ends at Stop, output 7).
    assert!(
        stderr.contains("TAG=\"Fg.Contact\" TYPE=\"BOOL\" INDX=\"8\"")
            && stderr.contains("TAG=\"Fg.Code\" TYPE=\"LONG\" INDX=\"9\""),
        "{stderr}"
    );
    // The correction is the gateway's own: refused as a status field too.
    let out = Command::new(env!("CARGO_BIN_EXE_forcegate"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "check-config",
            "rsi_configs/gateway/damping.toml",
            "--rsi-config",
            XML,
            "--sensor",
            "127.0.0.1:49152",
            "--allow",
            "127.0.0.1",
            "--set",
            "rsi.status.stop_code=\"RKorr.X\"",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("rsi.status.stop_code"), "{stderr}");
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("forcegate-status-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn mcap_in(dir: &Path) -> PathBuf {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("a recording")
}

/// Counts per status of the recording's `/rsi/correction` messages.
#[derive(Default)]
struct Statuses {
    messages: u64,
    contact: u64,
    tolerance: u64,
    law: u64,
    last: Option<serde_json::Value>,
}

impl forcegate::record::reader::Visitor for Statuses {
    fn message(
        &mut self,
        m: &forcegate::record::reader::Message<'_>,
    ) -> Result<(), serde_json::Error> {
        if m.topic.topic == "/rsi/correction" {
            let v: serde_json::Value = serde_json::from_slice(m.data)?;
            let st = &v["status"];
            self.messages += 1;
            self.contact += u64::from(st["in_contact"] == true);
            self.tolerance += u64::from(st["in_tolerance"] == true);
            self.law += u64::from(st["law_active"] == true);
            self.last = Some(st.clone());
        }
        Ok(())
    }
}

#[test]
fn served_over_loopback_the_mock_controller_reads_the_status_and_the_recording_has_it() {
    let dir = scratch("served");
    let rec = dir.join("rec");
    let served = Served::start(&served::damping_serve_args(&[
        "--rsi-config",
        XML,
        "--virtual-environment",
        "rsi_configs/virtual/wall_82.toml",
        "--record",
        rec.to_str().unwrap(),
        "--set",
        "rsi.status.in_contact=\"Fg.Contact\"",
        "--set",
        "rsi.status.in_tolerance=\"Fg.Tol\"",
        "--set",
        "rsi.status.law_active=\"Fg.Law\"",
        "--set",
        "rsi.status.stop_code=\"Fg.Code\"",
        "--set",
        "rsi.status.tolerance=2.0",
    ]));
    assert!(served.rsi.ip().is_loopback());
    // 2500 telegrams = 30 s of robot time: approach, land, settle at 50 N.
    const CYCLES: u64 = 2500;
    let out = Command::new(env!("CARGO_BIN_EXE_forcegate"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["mock-krc", "--rsi-config", XML, "--gateway"])
        .arg(served.rsi.to_string())
        .args(["--lockstep", "--cycles", &CYCLES.to_string()])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mock: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let got = &mock["received"];
    for f in ["Fg.Contact", "Fg.Tol", "Fg.Law"] {
        assert_eq!(got[f]["last"], 1.0, "{f}: {got}");
    }
    assert_eq!(got["Fg.Code"]["last"], 0.0, "{got}");
    let (_, _) = served.terminate();

    let mut st = Statuses::default();
    forcegate::record::reader::read_file(&mcap_in(&rec), &mut st).unwrap();
    assert_eq!(st.messages, CYCLES);
    let last = st.last.clone().unwrap();
    assert_eq!(
        last,
        serde_json::json!({"in_contact": true, "in_tolerance": true, "law_active": true, "stop_code": 0})
    );
    // The mock saw each status in as many replies as the recording has it in
    // (the first reply, answering the IPOC-only telegram, is all zero in both).
    let n = |f: &str| got[f]["nonzero_replies"].as_u64().unwrap();
    assert_eq!(n("Fg.Contact"), st.contact, "{got}");
    assert_eq!(n("Fg.Tol"), st.tolerance, "{got}");
    assert_eq!(n("Fg.Law"), st.law, "{got}");
    assert!(
        st.contact > 0 && st.contact < CYCLES,
        "free space first, then contact"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
