//! Several robots on one PC, as `tools/systemd/forcegate@.service` runs them:
//! two `serve --config X.toml` processes (the unit's ExecStart), with configs
//! that differ in rsi.listen, metrics.listen, sensor.address, record.dir and
//! rsi.state_file, each against its own mock KR C2 and RDT emulator sharing one
//! simulated cell, side by side. And the Grafana dashboard's queries against a
//! live `/metrics` scrape over HTTP.
//!
//! Pass criteria are counts and physics, never time: every telegram answered,
//! the press reached. "0 late each" is a timing goal: `tools/fleet.sh`.

mod common;
#[path = "common/served.rs"]
mod served;

use std::net::{SocketAddr, TcpListener, UdpSocket};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use forcegate::harness::sim_cell::{self, Sensor};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::scenario::Scenario;
use served::{Served, mock_krc_lockstep};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("forcegate-fleet-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A free loopback UDP port and a free TCP port (bound, read, released: the
/// config needs fixed ports, as a unit's config has).
fn free_ports() -> (u16, u16) {
    let u = UdpSocket::bind("127.0.0.1:0").unwrap();
    let t = TcpListener::bind("127.0.0.1:0").unwrap();
    (
        u.local_addr().unwrap().port(),
        t.local_addr().unwrap().port(),
    )
}

/// `robotN.toml`: the shipped damping config with this robot's addresses,
/// state file and record dir — the table of docs/operations.md, "Several
/// robots on one PC", on loopback. Unprivileged, and no IPOC clock check (the
/// mock runs in lockstep, faster than real time).
fn robot_config(dir: &Path, name: &str, rsi: u16, metrics: u16, sensor: SocketAddr) -> PathBuf {
    let shipped = std::fs::read_to_string("rsi_configs/gateway/damping.toml").unwrap();
    let xml = std::fs::canonicalize("rsi_configs/krc2/ethernet_udp.xml").unwrap();
    let mut text = shipped;
    for (from, to) in [
        (
            "ethernet_config = \"../krc2/ethernet_udp.xml\"".to_string(),
            format!(
                "ethernet_config = \"{}\"\nlisten = \"127.0.0.1:{rsi}\"\nclock_check = false\nstate_file = \"{}\"",
                xml.display(),
                dir.join(format!("{name}.state")).display()
            ),
        ),
        (
            "allow = []".to_string(),
            "allow = [\"127.0.0.1\"]".to_string(),
        ),
        (
            "fifo_priority = 80".to_string(),
            "fifo_priority = 0".to_string(),
        ),
        (
            "lock_memory = true".to_string(),
            "lock_memory = false".to_string(),
        ),
        (
            "# address = \"192.168.1.1:49152\"".to_string(),
            format!("address = \"{sensor}\""),
        ),
        // A loaded test machine may starve the emulator's thread: a late sample
        // must not stop RSI here (no timing decides this test).
        (
            "stale_after = \"20ms\"".to_string(),
            "stale_after = \"1s\"".to_string(),
        ),
        (
            "max_hold = \"500ms\"".to_string(),
            "max_hold = \"1h\"".to_string(),
        ),
    ] {
        assert!(text.contains(&from), "damping.toml has no {from:?}");
        text = text.replacen(&from, &to, 1);
    }
    text.push_str(&format!(
        "\n[metrics]\nlisten = \"127.0.0.1:{metrics}\"\n\n[record]\ndir = \"{}\"\n",
        dir.join(name).join("recordings").display()
    ));
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// The value of an unlabelled series in a `/metrics` text.
fn series(text: &str, name: &str) -> f64 {
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' '))
        .unwrap_or_else(|| panic!("{name} missing"))
        .trim()
        .parse()
        .unwrap()
}

#[test]
fn two_gateways_side_by_side_each_press_and_answer_every_telegram() {
    let dir = scratch("two");
    // The damping law from 1 mm above an 82 N/mm surface; a 7 kHz sensor.
    let s = Scenario::load(
        Path::new("rsi_configs/scenarios/fig12_damping_free_space.toml"),
        &[
            "duration=4s".into(),
            "environment.surface=1.0".into(),
            "sensor.samples_per_cycle=84".into(),
        ],
    )
    .unwrap();
    let rsi_xml = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let mut robots = Vec::new();
    for name in ["robot1", "robot2"] {
        // The emulator first: serve waits for its sensor to stream before it is ready.
        let sensor = Sensor::start(&s, any).expect("RDT emulator");
        let (rsi, metrics) = free_ports();
        let config = robot_config(&dir, name, rsi, metrics, sensor.local_addr());
        robots.push((name, sensor, config, rsi, metrics));
    }
    let served: Vec<Served> = robots
        .iter()
        .map(|(_, _, config, ..)| Served::start(&["serve", "--config", config.to_str().unwrap()]))
        .collect();
    for ((name, _, _, rsi, metrics), g) in robots.iter().zip(&served) {
        assert_eq!(g.rsi.port(), *rsi, "{name}");
        assert_eq!(g.metrics.map(|m| m.port()), Some(*metrics), "{name}");
    }
    // Both cells at once, each against its own gateway.
    let stop = AtomicBool::new(false);
    let cells: Vec<_> = std::thread::scope(|scope| {
        let handles: Vec<_> = robots
            .iter()
            .zip(&served)
            .map(|((_, sensor, ..), g)| {
                let (s, rsi_xml, stop, gateway) = (&s, &rsi_xml, &stop, g.rsi);
                scope.spawn(move || sim_cell::run_lockstep(s, rsi_xml, gateway, sensor, stop))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap().expect("the cell runs"))
            .collect()
    });
    let cycles = (s.duration / s.robot.cycle).round() as u64;
    for ((name, ..), (cell, g)) in robots.iter().zip(cells.iter().zip(&served)) {
        assert!(cell.stopped.is_none(), "{name}: {:?}", cell.stopped);
        assert_eq!(cell.mock.sent, cycles, "{name}");
        assert_eq!(cell.mock.replies, cycles, "{name}: every telegram answered");
        assert_eq!(cell.mock.invalid, 0, "{name}");
        // Pressing: in contact and near d·Ẋ_d = 50 N at the end.
        let f = *cell.trace.true_force.last().unwrap();
        assert!(f > 25.0 && f < 100.0, "{name}: final force {f} N");
        // Each instance's own /metrics, on its own port: every telegram answered.
        // (Its force gauge is one cycle's reading, which a sample made stale by a
        // starved emulator thread can zero: the recording below shows the press.)
        let (_, text) = g.get("/metrics");
        assert_eq!(series(&text, "forcegate_rsi_answered_total"), cycles as f64);
        assert!(
            text.contains("sensor=\"ati\"") && text.contains(&format!("{name}.toml")),
            "{name}: {}",
            text.lines()
                .find(|l| l.starts_with("forcegate_info"))
                .unwrap_or("")
        );
    }
    for ((name, ..), g) in robots.iter().zip(served) {
        let (stdout, _) = g.terminate();
        assert!(stdout.contains("session report"), "{name}: {stdout}");
        let recordings = dir.join(name).join("recordings");
        let n = std::fs::read_dir(&recordings)
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .path()
                    .extension()
                    .is_some_and(|x| x == "mcap")
            })
            .count();
        assert_eq!(n, 1, "{name}: one recording in its own record.dir");
        let file = std::fs::read_dir(&recordings)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.extension().is_some_and(|x| x == "mcap"))
            .unwrap();
        let rep = forcegate::record::report::read(std::slice::from_ref(&file)).unwrap();
        let rows = &rep.runs[0].rows;
        assert_eq!(rows.len() as u64, cycles, "{name}: every cycle recorded");
        assert!(
            rows.iter().any(|r| r.contact && r.force > 25.0),
            "{name}: the gateway saw the press"
        );
        assert!(
            dir.join(format!("{name}.state")).exists(),
            "{name}: its own state file"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The `forcegate_…` names in a PromQL expression.
fn metric_names(expr: &str, out: &mut Vec<String>) {
    let mut rest = expr;
    while let Some(i) = rest.find("forcegate_") {
        let tail = &rest[i..];
        let end = tail
            .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
            .unwrap_or(tail.len());
        out.push(tail[..end].to_string());
        rest = &tail[end..];
    }
}

#[test]
fn every_metric_the_dashboard_queries_is_in_a_live_scrape() {
    let dashboard: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string("tools/grafana/forcegate.json").unwrap())
            .unwrap();
    let mut names = Vec::new();
    for panel in dashboard["panels"].as_array().unwrap() {
        for t in panel["targets"].as_array().into_iter().flatten() {
            metric_names(t["expr"].as_str().unwrap(), &mut names);
        }
    }
    for v in dashboard["templating"]["list"].as_array().unwrap() {
        if let Some(d) = v["definition"].as_str() {
            metric_names(d, &mut names);
        }
    }
    names.sort();
    names.dedup();
    assert!(names.len() > 15, "{names:?}");
    assert!(names.iter().any(|n| n == "forcegate_info"), "{names:?}");

    let mut args = common::SERVE_ARGS.to_vec();
    args.extend(["--metrics", "127.0.0.1:0"]);
    let g = Served::start(&args);
    // A session's worth of telegrams, so the scrape is of a gateway at work.
    let mock = mock_krc_lockstep(g.rsi, 20, &[]);
    assert!(mock["stopped"].is_null(), "{mock}");
    let (code, text) = g.get("/metrics");
    assert_eq!(code, 200, "{text}");
    let scraped: std::collections::BTreeSet<&str> = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .filter_map(|l| l.split(['{', ' ']).next())
        .collect();
    let missing: Vec<_> = names
        .iter()
        .filter(|n| !scraped.contains(n.as_str()))
        .collect();
    assert!(missing.is_empty(), "not in the scrape: {missing:?}\n{text}");
    g.terminate();
}
