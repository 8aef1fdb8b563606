//! Issue 20, "the first day on a real cell": what the commands say, as a user runs
//! them (the binary, on loopback and lockstep only; every run ends by itself).
//! `identify --allow` and its no-snippet verdict, `sim`'s ignored `[control]`,
//! `experiment --config`, `--record FILE` refusals, `report`'s n/a, `demo`'s reason.

use std::path::PathBuf;
use std::process::{Command, Output, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_forcegate");

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("forcegate-day1-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn forcegate(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("run forcegate")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

const IDENTIFY_LOCKSTEP: [&str; 6] = [
    "identify",
    "--config",
    "rsi_configs/gateway/none.toml",
    "--lockstep",
    "rsi_configs/scenarios/approach_fast_paper.toml",
    "--lockstep-set",
];

#[test]
fn identify_prints_no_cell_snippet_when_nothing_was_identified() {
    // A robot that answers in 10 mm quanta never shows the 2 mm move: no fit.
    let mut args = IDENTIFY_LOCKSTEP.to_vec();
    args.push("robot.quantum=10.0");
    let out = forcegate(&args);
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(out.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(!stdout.contains("[cell]"), "no snippet: {stdout}");
    assert!(!stdout.contains("time_constant ="), "{stdout}");
    assert!(
        stderr.contains("nothing identified, no [cell] snippet")
            && stderr.contains("identified neither T_Rob nor T_d"),
        "{stderr}"
    );
    // --json says the same: no cell, the reason.
    args.push("--json");
    let out = forcegate(&args);
    assert_eq!(out.status.code(), Some(1));
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON document");
    assert!(doc["cell"].is_null(), "{doc}");
    assert!(
        doc["not_identified"]
            .as_str()
            .is_some_and(|w| w.contains("neither T_Rob nor T_d")),
        "{doc}"
    );
}

#[test]
fn identify_prints_the_snippet_when_the_fit_succeeds() {
    let mut args = IDENTIFY_LOCKSTEP.to_vec();
    args.push("robot.time_constant=\"500ms\"");
    let out = forcegate(&args);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", text(&out.stderr));
    assert!(stdout.contains("[cell]\n"), "{stdout}");
    assert!(stdout.contains("time_constant = \"500ms\""), "{stdout}");
}

#[test]
fn identify_takes_allow_like_serve_and_checks_it_the_same_way() {
    // --allow writes rsi.allow, validated as serve validates it.
    let out = forcegate(&[
        "identify",
        "--config",
        "rsi_configs/gateway/none.toml",
        "--allow",
        "0.0.0.0",
        "--lockstep",
        "rsi_configs/scenarios/approach_fast_paper.toml",
    ]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--allow: rsi.allow = 0.0.0.0") && err.contains("unicast"),
        "{err}"
    );
    // A unicast IP is taken (a lockstep robot has no address: it applies when served).
    let out = forcegate(&[
        "identify",
        "--config",
        "rsi_configs/gateway/none.toml",
        "--allow",
        "192.168.1.10",
        "--lockstep",
        "rsi_configs/scenarios/approach_fast_paper.toml",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("[cell]"));
    let help = text(&forcegate(&["identify", "--help"]).stdout);
    assert!(help.contains("--allow <IP>"), "{help}");
}

/// Served over loopback: `--allow 127.0.0.1` admits the mock KR C2 (the simulated cell
/// of a scenario, in this process), the move runs and the fit is printed.
#[test]
fn identify_served_answers_the_allowed_controller() {
    use std::io::{BufRead, BufReader};
    use std::net::SocketAddr;
    use std::path::Path;
    use std::sync::atomic::AtomicBool;

    use forcegate::harness::sim_cell::{self, Sensor};
    use forcegate::rsi::config::RsiConfig;
    use forcegate::sim::scenario::Scenario;

    let mut child = Command::new(BIN)
        .args([
            "identify",
            "--config",
            "rsi_configs/gateway/none.toml",
            "--listen",
            "127.0.0.1:0",
            "--allow",
            "127.0.0.1",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run forcegate identify");
    let stderr = child.stderr.take().unwrap();
    let mut lines = BufReader::new(stderr).lines();
    let addr: SocketAddr = loop {
        let line = lines
            .next()
            .expect("identify's start-up line")
            .expect("stderr readable");
        if let Some(rest) = line.split("commissioning move on ").nth(1) {
            assert!(line.contains("to 127.0.0.1;"), "{line}");
            break rest.split_whitespace().next().unwrap().parse().unwrap();
        }
    };
    let drain = std::thread::spawn(move || lines.map_while(Result::ok).collect::<Vec<_>>());
    let s = Scenario::load(
        Path::new("rsi_configs/scenarios/approach_fast_paper.toml"),
        &["duration=\"3s\"".into()],
    )
    .unwrap();
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    let sensor = Sensor::start(&s, "127.0.0.1:0".parse().unwrap()).unwrap();
    // The mock runs until identify has its move and stops answering (RSI stops).
    let _ = sim_cell::run(&s, &rsi, addr, &sensor, &AtomicBool::new(false));
    let out = child.wait_with_output().unwrap();
    let log = drain.join().unwrap();
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{log:#?}");
    assert!(stdout.contains("[cell]\n"), "{stdout}");
}
