//! `forcegate report` as a user runs it: on recordings made by `experiment
//! --record`, on a file cut short by SIGKILL of a recording process, and on
//! bad input (each case one line on stderr naming the file and the byte
//! offset, exit 1, never a panic).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use forcegate::record::report;

const BIN: &str = env!("CARGO_BIN_EXE_forcegate");

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("forcegate-cli-{}-{name}", std::process::id()));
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

/// A 2 s lockstep recording of the paper's damping scenario.
fn recording(dir: &Path) -> PathBuf {
    let path = dir.join("run.mcap");
    let out = forcegate(&[
        "experiment",
        "rsi_configs/scenarios/fig12_damping_free_space.toml",
        "--set",
        "duration=\"2s\"",
        "--record",
        path.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    path
}

/// `report` fails with one stderr line naming `path` and containing `what`.
fn refused(path: &Path, what: &[&str]) -> String {
    let out = forcegate(&["report", path.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(1), "exit code; stderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(
        err.contains(&path.display().to_string()),
        "names the file: {err}"
    );
    assert!(err.contains("byte "), "names the offset: {err}");
    for w in what {
        assert!(err.contains(w), "{w:?} in {err}");
    }
    assert!(out.stdout.is_empty());
    err
}

/// Offsets of the top-level records: (offset, opcode).
fn records(bytes: &[u8]) -> Vec<(usize, u8)> {
    let mut out = Vec::new();
    let mut at = 8;
    while at + 9 <= bytes.len() {
        let op = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        out.push((at, op));
        at += 9 + len;
    }
    out
}

#[test]
fn report_matches_the_experiment_and_writes_plots() {
    let dir = temp_dir("matches");
    let path = recording(&dir);
    let exp = forcegate(&[
        "experiment",
        "rsi_configs/scenarios/fig12_damping_free_space.toml",
        "--set",
        "duration=\"2s\"",
        "--json",
    ]);
    assert!(exp.status.success());
    let exp: serde_json::Value = serde_json::from_slice(&exp.stdout).unwrap();
    let plots = dir.join("plots");
    let out = forcegate(&[
        "report",
        path.to_str().unwrap(),
        "--json",
        "--plot",
        plots.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // The experiment's schema, field for field, plus health.
    for key in exp.as_object().unwrap().keys() {
        assert!(rep.get(key).is_some(), "report --json lacks {key}");
    }
    assert_eq!(rep["law"], exp["law"]);
    assert_eq!(rep["scenario"], exp["scenario"]);
    assert_eq!(rep["time_to_contact_s"], exp["time_to_contact_s"]);
    // Noise-free scenario: the measured force is the true one.
    let (a, b) = (
        rep["peak_force_n"].as_f64().unwrap(),
        exp["peak_force_n"].as_f64().unwrap(),
    );
    assert!((a - b).abs() <= 1e-9, "{a} vs {b}");
    assert_eq!(rep["health"]["telegrams"], 167);
    assert_eq!(rep["health"]["source"], "experiment");
    // The pre-flight verdict serve would publish for the scenario's law on its cell.
    let info = forcegate::record::reader::read_file(&path, &mut Nothing).unwrap();
    assert_eq!(info.metadata["preflight"]["verdict"], "stable");
    // Two runs: {"runs": [one such document per run]}.
    std::fs::create_dir_all(dir.join("b")).unwrap();
    let other = recording(&dir.join("b"));
    let out = forcegate(&[
        "report",
        path.to_str().unwrap(),
        other.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success());
    let both: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let runs = both["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 2, "{both}");
    for run in runs {
        assert_eq!(run["law"], rep["law"]);
        assert_eq!(run["health"]["telegrams"], 167);
    }
    assert!(plots.join("fig12_damping_free_space.svg").exists());
    let svg = std::fs::read_to_string(plots.join("fig12_damping_free_space.svg")).unwrap();
    assert!(
        svg.contains("F / N") && svg.contains("target d·Ẋ_d"),
        "reference line and units"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A pass recorded in lockstep: `report` finds the motion from the recorded RIst
/// (no programmed start and stop in a recording) and its force error agrees with
/// the experiment's, which takes the mock's programmed path and the true force.
#[test]
fn report_gives_the_pass_from_the_measured_motion() {
    let dir = temp_dir("pass");
    let path = dir.join("pass.mcap");
    let exp = forcegate(&[
        "experiment",
        "rsi_configs/scenarios/pass_pad_rising_5deg.toml",
        "--config",
        "rsi_configs/gateway/follow_surface.toml",
        "--record",
        path.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        exp.status.success(),
        "{}",
        String::from_utf8_lossy(&exp.stderr)
    );
    let exp: serde_json::Value = serde_json::from_slice(&exp.stdout).unwrap();
    let out = forcegate(&["report", path.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let f = |v: &serde_json::Value, k: &str| {
        v["pass"][k].as_f64().unwrap_or_else(|| panic!("{k}: {v}"))
    };
    // The tool starts moving after the program (its lag), and coasts after the program
    // stops (T_Rob 0.5 s: 50 mm/s decays to 1 mm/s in 0.5 s · ln 50 ≈ 2 s).
    assert!(f(&rep, "from_s") >= f(&exp, "from_s"), "{rep} vs {exp}");
    assert!(
        f(&rep, "from_s") <= f(&exp, "from_s") + 0.5,
        "{rep} vs {exp}"
    );
    assert!(f(&rep, "to_s") >= f(&exp, "to_s"), "{rep} vs {exp}");
    assert!(f(&rep, "to_s") <= f(&exp, "to_s") + 2.5, "{rep} vs {exp}");
    // The measured force (sensor noise, filter) against the true one: close, and
    // within the pass criterion.
    assert!(
        (f(&rep, "rms_error_n") - f(&exp, "rms_error_n")).abs() < 0.5,
        "{rep} vs {exp}"
    );
    assert!(
        f(&rep, "rms_error_n") <= 3.0 && f(&rep, "max_error_n") <= 10.0,
        "{rep}"
    );
    assert_eq!(rep["pass"]["contact_losses"], 0);
    // The online identification keeps the stiffness it fitted while the tool stood
    // still (the pad is 20 N/mm): moving over the slope, X_E is no constant and the
    // fit read 17.3 ± 0.3 N/mm before it stopped taking samples in motion.
    let c_e = &rep["identification"]["c_e"];
    let (c, sd) = (c_e["value"].as_f64().unwrap(), c_e["std"].as_f64().unwrap());
    assert!(
        (c - 20.0).abs() <= 0.02 * 20.0 && (c - 20.0).abs() <= 3.0 * sd + 0.1,
        "{c_e}"
    );
    let text = forcegate(&["report", path.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&text.stdout).contains("(measured motion)"));
    // A press that does not move along the surface has no pass.
    let still = recording(&dir);
    let out = forcegate(&["report", still.to_str().unwrap(), "--json"]);
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(rep.get("pass").is_none(), "{rep}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_is_one_line_with_file_and_offset() {
    let dir = temp_dir("bad");
    let good = std::fs::read(recording(&dir)).unwrap();

    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    refused(&empty, &["empty file", "byte 0"]);

    let text = dir.join("notes.mcap");
    std::fs::write(&text, b"this is a text file, not a recording\n").unwrap();
    refused(&text, &["not an MCAP file", "byte 0"]);

    let magic = dir.join("magic.mcap");
    let mut b = good.clone();
    b[5] = b'1';
    std::fs::write(&magic, &b).unwrap();
    refused(&magic, &["wrong magic", "89 4D 43 41 50 31 0D 0A"]);

    let header = dir.join("header.mcap");
    std::fs::write(&header, &good[..20]).unwrap();
    refused(
        &header,
        &["byte 8", "truncated header record", "ends at byte 20"],
    );

    let crc = dir.join("crc.mcap");
    let mut b = good.clone();
    let (chunk, _) = *records(&good).iter().find(|r| r.1 == 0x06).unwrap();
    b[chunk + 9 + 24] ^= 0x5a; // the chunk's stored CRC of its content
    std::fs::write(&crc, &b).unwrap();
    refused(&crc, &[&format!("byte {chunk}"), "CRC mismatch"]);

    let foreign = dir.join("imu.mcap");
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(&foreign).unwrap(),
        ))
        .unwrap();
        let schema = w
            .add_schema("sensor_msgs/msg/Imu", "ros2msg", b"float64 x")
            .unwrap();
        let ch = w
            .add_channel(schema, "/imu", "cdr", &BTreeMap::new())
            .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 1,
                log_time: 1,
                publish_time: 1,
            },
            &[0u8; 8],
        )
        .unwrap();
        w.finish().unwrap();
    }
    refused(&foreign, &["unknown schema", "sensor_msgs/msg/Imu"]);

    // Several files: the bad one is named, the run stops at it.
    let out = forcegate(&["report", empty.to_str().unwrap(), text.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_newer_schema_version_is_read_as_far_as_known_with_a_warning() {
    use forcegate::record::schema::{RSI_STATE, schema_text};
    let dir = temp_dir("newer");
    let path = dir.join("newer.mcap");
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(&path).unwrap(),
        ))
        .unwrap();
        let schema = w
            .add_schema(
                RSI_STATE.schema,
                "jsonschema",
                schema_text(RSI_STATE).as_bytes(),
            )
            .unwrap();
        let future = w
            .add_schema(
                "forcegate.SomethingNew",
                "jsonschema",
                b"{\"type\":\"object\"}",
            )
            .unwrap();
        let meta = BTreeMap::from([("schema_version".to_string(), "2".to_string())]);
        let ch = w
            .add_channel(schema, RSI_STATE.topic, "json", &meta)
            .unwrap();
        let other = w.add_channel(future, "/new/topic", "json", &meta).unwrap();
        let msg = br#"{"header":{"stamp":{"sec":1,"nsec":0},"frame_id":"base"},"session":1,"ipoc":12,"cycle_index":0,"a_field_from_the_future":{"x":1}}"#;
        for (channel_id, data) in [(ch, &msg[..]), (other, &b"{}"[..])] {
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id,
                    sequence: 1,
                    log_time: 1_000_000_000,
                    publish_time: 1_000_000_000,
                },
                data,
            )
            .unwrap();
        }
        w.finish().unwrap();
    }
    let out = forcegate(&["report", path.to_str().unwrap(), "--json"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("warning") && err.contains("schema version 2"),
        "{err}"
    );
    assert!(err.contains("forcegate.SomethingNew"), "{err}");
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(rep["health"]["telegrams"], 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_file_cut_short_is_recovered_up_to_its_last_complete_chunk() {
    let dir = temp_dir("cut");
    let good = std::fs::read(recording(&dir)).unwrap();
    let recs = records(&good);
    // Cut inside the last chunk (where a crash leaves a torn chunk).
    let (last_chunk, _) = *recs.iter().rfind(|r| r.1 == 0x06).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &good[..last_chunk + 40]).unwrap();
    let out = forcegate(&["report", cut.to_str().unwrap(), "--json"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("no summary") && err.contains("recovered"),
        "{err}"
    );
    assert!(
        err.contains(&format!("the record at byte {last_chunk} is incomplete")),
        "{err}"
    );
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let n = rep["health"]["telegrams"].as_u64().unwrap();
    assert!(
        n > 100 && n < 167,
        "{n} of 167 telegrams before the last chunk"
    );
    assert_eq!(
        rep["health"]["files"][0]["incomplete_at"],
        last_chunk as u64
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Cut near the end — in the closing magic, the footer, the summary, at the
/// data section's end — a file is never "complete": it is reported as cut,
/// with where and how much was recovered (all of it when the data section is
/// whole). A damaged closing magic is an error.
#[test]
fn a_file_cut_in_its_summary_or_footer_is_not_complete() {
    let dir = temp_dir("cut-end");
    let good = std::fs::read(recording(&dir)).unwrap();
    let len = good.len();
    let recs = records(&good);
    let at = |op: u8| recs.iter().rfind(|r| r.1 == op).unwrap().0;
    let (data_end, footer) = (at(0x0F), at(0x02));
    assert_eq!(footer + 9 + 20 + 8, len, "footer, then the closing magic");
    let summary = data_end + 9 + 4;
    assert!(summary < footer, "a summary section");
    let full = forcegate(&["report", dir.join("run.mcap").to_str().unwrap(), "--json"]);
    let full: serde_json::Value = serde_json::from_slice(&full.stdout).unwrap();
    let all = full["health"]["files"][0]["messages"].as_u64().unwrap();
    assert_eq!(full["health"]["files"][0]["complete"], true);
    // (cut length, where the cut is reported, data section whole, phrase)
    let closing = "the closing magic at byte";
    let record = "is incomplete";
    let between = "where the next record would start";
    let cases = [
        (len - 1, footer + 29, true, closing),
        (len - 7, footer + 29, true, closing),
        (len - 8, footer + 29, true, closing),
        (len - 9, footer, true, record),
        (footer + 5, footer, true, record),
        (footer, footer, true, between),
        ((summary + footer) / 2, 0, true, record),
        (summary, summary, true, between),
        (data_end + 9, data_end, false, record),
        (data_end, data_end, false, between),
    ];
    for (n, where_, whole, phrase) in cases {
        let cut = dir.join(format!("cut{n}.mcap"));
        std::fs::write(&cut, &good[..n]).unwrap();
        let out = forcegate(&["report", cut.to_str().unwrap(), "--json"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "cut at {n}: {err}");
        assert!(err.contains(phrase), "cut at {n}: {err}");
        assert!(err.contains(&format!("of {n} bytes")), "cut at {n}: {err}");
        let rep: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let f = &rep["health"]["files"][0];
        assert_eq!(f["complete"], false, "cut at {n}: {f}");
        assert_eq!(f["data_complete"], whole, "cut at {n}: {f}");
        if where_ != 0 {
            assert_eq!(f["incomplete_at"], where_ as u64, "cut at {n}: {f}");
            assert!(err.contains(&format!("byte {where_}")), "cut at {n}: {err}");
        }
        if whole {
            assert!(err.contains("summary or footer"), "cut at {n}: {err}");
        } else {
            assert!(err.contains("no summary"), "cut at {n}: {err}");
        }
        // Nothing before the data section's end is lost.
        assert_eq!(f["messages"].as_u64().unwrap(), all, "cut at {n}");
        let text = forcegate(&["report", cut.to_str().unwrap()]);
        let text = String::from_utf8_lossy(&text.stdout);
        assert!(
            text.contains("truncated") && !text.contains("complete)"),
            "cut at {n}: {text}"
        );
    }
    let mut b = good.clone();
    b[len - 1] ^= 0xff;
    let bad = dir.join("bad-magic.mcap");
    std::fs::write(&bad, &b).unwrap();
    refused(&bad, &[&format!("byte {}", len - 8), "closing magic"]);
    let mut b = good.clone();
    b.extend_from_slice(b"tail");
    let tail = dir.join("tail.mcap");
    std::fs::write(&tail, &b).unwrap();
    refused(&tail, &["closing magic", "12 bytes"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A recording process killed with SIGKILL mid-run (`forcegate demo
/// --record`, the gateway with the recorder thread as `serve` runs it).
#[test]
fn sigkill_mid_run_loses_at_most_the_last_flush() {
    let dir = temp_dir("sigkill");
    let path = dir.join("killed.mcap");
    let mut child = Command::new(BIN)
        .args([
            "demo",
            "--duration",
            "120s",
            "--record",
            path.to_str().unwrap(),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait (bounded) until about 2.5 s of telegrams are on disk.
    let give_up = Instant::now() + Duration::from_secs(60);
    loop {
        assert!(
            Instant::now() < give_up,
            "the demo recorded nothing in 60 s"
        );
        std::thread::sleep(Duration::from_millis(100));
        if let Ok(r) = report::read(std::slice::from_ref(&path))
            && r.runs.first().is_some_and(|x| x.health.telegrams >= 200)
        {
            break;
        }
    }
    child.kill().unwrap(); // SIGKILL
    let killed_at = forcegate::platform::clock::unix_now().as_ns();
    child.wait().unwrap();

    let r = report::read(std::slice::from_ref(&path)).unwrap();
    let run = &r.runs[0];
    let h = &run.health;
    let f = &h.files[0];
    eprintln!(
        "recovered {} telegrams, {} samples, {} bytes of {}, incomplete at {:?}",
        h.telegrams, h.sensor.samples, f.recovered_bytes, f.bytes, f.incomplete_at
    );
    assert!(!f.complete, "no summary after SIGKILL");
    assert!(h.telegrams >= 200);
    // Every recovered telegram has all four of its messages.
    let info = forcegate::record::reader::read_file(&path, &mut Nothing).unwrap();
    let count = |t: &str| info.messages.get(t).copied().unwrap_or(0);
    assert_eq!(count("/rsi/state"), h.telegrams);
    for t in ["/rsi/correction", "/control/state", "/gateway/timing"] {
        assert_eq!(count(t), count("/rsi/state"), "{t}");
    }
    // The demo records the pre-flight verdict as serve does (written at the file's start).
    assert_eq!(info.metadata["forcegate"]["source"], "demo");
    assert_eq!(info.metadata["preflight"]["verdict"], "stable");
    let last = h.end_unix_ns.unwrap();
    let lag = killed_at.saturating_sub(last);
    eprintln!(
        "last recovered message {:.3} s before the kill",
        lag as f64 * 1e-9
    );
    assert!(lag <= 1_500_000_000, "lost {:.3} s", lag as f64 * 1e-9);
    let _ = std::fs::remove_dir_all(&dir);
}

struct Nothing;

impl forcegate::record::reader::Visitor for Nothing {
    fn message(
        &mut self,
        _: &forcegate::record::reader::Message<'_>,
    ) -> Result<(), serde_json::Error> {
        Ok(())
    }
}
