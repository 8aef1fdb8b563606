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

fn experiment_recording(path: &std::path::Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "experiment",
        "rsi_configs/scenarios/fig12_damping_free_space.toml",
        "--set",
        "duration=\"1s\"",
        "--record",
        path.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    forcegate(&args)
}

#[test]
fn record_refuses_an_existing_file_without_force_and_a_missing_directory() {
    let dir = temp_dir("record");
    let file = dir.join("run.mcap");
    let out = experiment_recording(&file, &[]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let first = std::fs::read(&file).unwrap();
    // Again: refused, naming the file and the way out; the file is untouched.
    let out = experiment_recording(&file, &[]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&file.display().to_string())
            && err.contains("exists")
            && err.contains("--force"),
        "{err}"
    );
    assert_eq!(std::fs::read(&file).unwrap(), first);
    // With --force it is replaced.
    let out = experiment_recording(&file, &["--force"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    // A missing directory is refused (as docs/operations.md says), not created.
    let deep = dir.join("no/such/run.mcap");
    let out = experiment_recording(&deep, &[]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("does not exist"), "{err}");
    assert!(!dir.join("no").exists());
    // --force without --record is a usage error.
    let out = forcegate(&["demo", "--force"]);
    assert_eq!(out.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn report_says_na_for_a_turnaround_it_has_no_timing_for() {
    // A lockstep recording has no /gateway/timing (nothing was sent over a socket).
    let dir = temp_dir("report-na");
    let file = dir.join("run.mcap");
    let out = experiment_recording(&file, &[]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let out = forcegate(&["report", file.to_str().unwrap()]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", text(&out.stderr));
    let line = stdout
        .lines()
        .find(|l| l.contains("turnaround"))
        .expect("a turnaround row");
    assert!(line.contains("n/a"), "{line}");
    assert!(!line.contains("0.0 / 0.0"), "{line}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn demo_says_why_it_exits_1() {
    // 0.3 s of robot time cannot reach a surface 5 mm away at 10 mm/s.
    let out = forcegate(&["demo", "--duration", "300ms"]);
    let stdout = text(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    let why = stdout
        .lines()
        .find(|l| l.contains("FAILED (exit 1)"))
        .unwrap_or_else(|| panic!("no reason in {stdout}"));
    assert!(
        why.contains("no contact in 0.30 s of robot time")
            && why.contains("5.0 mm from the surface")
            && why.contains("10 mm/s"),
        "{why}"
    );
}

const DAMPING_SERVE: [&str; 11] = [
    "serve",
    "--config",
    "rsi_configs/gateway/damping.toml",
    "--listen",
    "127.0.0.1:0",
    "--allow",
    "127.0.0.1",
    "--no-record",
    "--set",
    "rsi.realtime.fifo_priority=0",
    "--set",
];

#[test]
fn serve_waits_for_the_sensor_as_long_as_sensor_startup_wait_says() {
    // Nothing answers on a port this test holds (bound, never read).
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let sensor = silent.local_addr().unwrap().to_string();
    let mut args = DAMPING_SERVE.to_vec();
    args.extend([
        "rsi.realtime.lock_memory=false",
        "--sensor",
        &sensor,
        "--set",
        "sensor.startup_wait=1s",
    ]);
    let out = forcegate(&args);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("waiting up to 1s (sensor.startup_wait)"),
        "the wait names its key: {err}"
    );
    assert!(
        err.contains("needs a streaming sensor within sensor.startup_wait"),
        "{err}"
    );
    assert!(!err.contains("serving RSI"), "{err}");
    // The key is checked like every duration: 0 and beyond a day are refused.
    for bad in ["sensor.startup_wait=0s", "sensor.startup_wait=25h"] {
        let out = forcegate(&[
            "check-config",
            "rsi_configs/gateway/none.toml",
            "--set",
            bad,
        ]);
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{bad}: {err}");
        assert!(
            err.contains("sensor.startup_wait") && err.contains("1s"),
            "{err}"
        );
    }
    let help = text(&forcegate(&["serve", "--help"]).stdout);
    assert!(help.contains("sensor.startup_wait"), "{help}");
}

#[test]
fn sim_says_the_law_is_the_gateways_and_warns_about_ignored_control() {
    // A gateway that never answers (a bound, unread port): the mock stops RSI after its
    // late-reply limit, and sim still says what ran where.
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let gateway = silent.local_addr().unwrap().to_string();
    let out = forcegate(&[
        "sim",
        "--scenario",
        "rsi_configs/scenarios/fig12_damping_free_space.toml",
        "--gateway",
        &gateway,
        "--sensor-listen",
        "127.0.0.1:0",
        "--set",
        "duration=\"1s\"",
        "--set",
        "control.damping.d=8",
        "--set",
        "control.damping.velocity=3",
    ]);
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert!(
        stderr.contains("[control] (") && stderr.contains("is ignored"),
        "the scenario's [control]: {stderr}"
    );
    assert!(
        stderr.contains("--set control.damping.d=8 --set control.damping.velocity=3 ignored"),
        "{stderr}"
    );
    assert!(
        stderr.contains("the law that runs is the gateway's"),
        "{stderr}"
    );
    let header = stdout.lines().next().unwrap_or_default();
    assert!(
        header.contains("the law ran in the gateway at") && !header.contains("law damping"),
        "the header must not claim the scenario's law: {stdout}"
    );
}

fn experiment(args: &[&str]) -> (String, String) {
    let mut all = vec!["experiment"];
    all.extend_from_slice(args);
    let out = forcegate(&all);
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert!(out.status.success(), "{stdout}\n{stderr}");
    (stdout, stderr)
}

fn final_force(stdout: &str) -> f64 {
    stdout
        .lines()
        .find_map(|l| l.trim().strip_prefix("final force"))
        .and_then(|r| r.trim().trim_end_matches(" N").parse().ok())
        .unwrap_or_else(|| panic!("no final force in {stdout}"))
}

#[test]
fn experiment_with_config_runs_the_users_gateway_config() {
    let fig12 = "rsi_configs/scenarios/fig12_damping_free_space.toml";
    // The scenario's own law (the paper's, no approach compensation): d·Ẋ_d = 5·10 =
    // 50 N at the end, after an impact of ~160 N.
    let (own, _) = experiment(&[fig12]);
    assert!(own.contains("from the scenario's [control]"), "{own}");
    assert!((final_force(&own) - 50.0).abs() < 2.0, "{own}");
    // The user's config, with --set control.* written to it: 5·2 = 10 N.
    let (mine, err) = experiment(&[
        fig12,
        "--config",
        "rsi_configs/gateway/damping.toml",
        "--set",
        "control.damping.velocity=2",
    ]);
    assert!(
        mine.contains("from rsi_configs/gateway/damping.toml"),
        "{mine}"
    );
    assert!((final_force(&mine) - 10.0).abs() < 1.0, "{mine}\n{err}");
    // On a stiffness scenario the config's law runs, and the notes say what changed.
    let (mine, err) = experiment(&[
        "rsi_configs/scenarios/fig10_stiffness_steps.toml",
        "--config",
        "rsi_configs/gateway/damping.toml",
    ]);
    assert!(
        mine.starts_with("experiment fig10_stiffness_steps — law damping"),
        "{mine}"
    );
    assert!(
        err.contains("(law stiffness) is replaced by the config's (law damping)"),
        "{err}"
    );
    assert!(
        err.contains("[[schedule]] (3 setpoints) is not used"),
        "{err}"
    );
    assert!((final_force(&mine) - 50.0).abs() < 1.0, "{mine}");
}
