//! `serve --virtual-environment`: the shipped damping law against a virtual
//! 82 N/mm wall, driven by `forcegate mock-krc` in lockstep over loopback. The
//! wrench comes from each telegram's own RIst, so the run is deterministic: it
//! settles at d·Ẋ_d = 50 N (eq. 8), and the recording, `/health` and `/metrics`
//! say the force was virtual. Refused together with a sensor address; a bad
//! file is named with its line.

#[path = "common/served.rs"]
mod served;

use std::path::{Path, PathBuf};
use std::process::Command;

use served::{Served, mock_krc_lockstep};

const WALL: &str = "rsi_configs/virtual/wall_82.toml";

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("forcegate-virtual-{name}-{}", std::process::id()));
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

#[test]
fn damping_law_settles_at_50_n_against_a_virtual_82_n_per_mm_wall() {
    let dir = scratch("settle");
    let rec = dir.join("rec");
    let served = Served::start(&served::damping_serve_args(&[
        "--virtual-environment",
        WALL,
        "--record",
        rec.to_str().unwrap(),
        "--metrics",
        "127.0.0.1:0",
        "--json",
    ]));
    assert!(
        served
            .early_lines()
            .iter()
            .any(|l| l.contains("VIRTUAL ENVIRONMENT") && l.contains("82 N/mm")),
        "{:?}",
        served.early_lines()
    );
    // 2500 telegrams = 30 s of robot time: approach 5 mm at 10 mm/s, land, press.
    const CYCLES: u64 = 2500;
    let mock = mock_krc_lockstep(served.rsi, CYCLES, &[]);
    assert!(mock["stopped"].is_null(), "{mock}");

    // Marked on /health and /metrics (scraped after the run: no timing involved).
    let (code, health) = served.get("/health");
    let health: serde_json::Value = serde_json::from_str(&health).unwrap();
    assert_eq!(health["virtual_environment"], true, "{health}");
    assert_eq!(health["sensor"], "virtual", "{health}");
    assert_eq!(code, 200, "{health}");
    let (_, metrics) = served.get("/metrics");
    let info = metrics
        .lines()
        .find(|l| l.starts_with("forcegate_info{"))
        .unwrap_or_else(|| panic!("no forcegate_info in\n{metrics}"));
    assert!(
        info.contains("sensor=\"virtual\"")
            && info.contains("law=\"damping\"")
            && info.contains("config_file=\"rsi_configs/gateway/damping.toml\"")
            && info.ends_with(" 1"),
        "{info}"
    );

    let (stdout, _) = served.terminate();
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(report["session"]["answered"], CYCLES, "{report}");

    // The recording: virtual, and the force of the last 2 s.
    let file = mcap_in(&rec);
    let rep = forcegate::record::report::read(std::slice::from_ref(&file)).unwrap();
    let rows = &rep.runs[0].rows;
    assert_eq!(rows.len() as u64, CYCLES);
    let tail = &rows[rows.len() - 167..];
    let mean = tail.iter().map(|r| r.force).sum::<f64>() / tail.len() as f64;
    let spread = tail
        .iter()
        .map(|r| (r.force - mean).abs())
        .fold(0.0, f64::max);
    // RIst has 4 decimals: ±0.00005 mm is ±0.004 N on this wall.
    assert!((mean - 50.0).abs() < 0.1, "mean of the last 2 s: {mean} N");
    assert!(spread < 0.1, "settled: ±{spread} N around {mean} N");
    let peak = rows.iter().map(|r| r.force).fold(0.0, f64::max);
    assert!(peak > 50.0, "the wall was hit: peak {peak} N");
    let info = forcegate::record::reader::read_file(&file, &mut NoVisit).unwrap();
    assert_eq!(info.metadata["forcegate"]["sensor"], "virtual");
    let v = &info.metadata["virtual_environment"];
    assert_eq!(v["file"], WALL);
    assert!(v["toml"].contains("stiffness = 82.0"), "{v:?}");
    assert!(v["description"].contains("82 N/mm"), "{v:?}");
    assert!(
        info.metadata["config"]["toml"].contains("virtual_environment"),
        "the effective config names it too"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

struct NoVisit;
impl forcegate::record::reader::Visitor for NoVisit {
    fn message(
        &mut self,
        _: &forcegate::record::reader::Message<'_>,
    ) -> Result<(), serde_json::Error> {
        Ok(())
    }
}

fn refused(cmd: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_forcegate"))
        .args(cmd)
        .output()
        .expect("forcegate runs");
    assert!(!out.status.success(), "{cmd:?} must be refused");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_virtual_environment_is_refused_together_with_a_sensor() {
    let mut args = served::damping_serve_args(&["--no-record", "--virtual-environment", WALL]);
    args.extend(["--sensor", "127.0.0.1:49152"]);
    let e = refused(&args);
    assert!(
        e.contains("--virtual-environment")
            && e.contains("sensor.virtual_environment")
            && e.contains("sensor.address = 127.0.0.1:49152")
            && e.contains("remove one of them"),
        "{e}"
    );
    // check-config refuses it with the same words.
    let mut check = vec!["check-config", "rsi_configs/gateway/damping.toml"];
    check.extend(["--virtual-environment", WALL, "--sensor", "127.0.0.1:49152"]);
    let c = refused(&check);
    assert!(
        c.contains("cannot be used together with sensor.address"),
        "{c}"
    );
}

#[test]
fn a_bad_virtual_environment_file_is_named_with_its_line() {
    let dir = scratch("bad");
    let bad = dir.join("wall.toml");
    std::fs::write(&bad, "[environment]\nsurface = 5.0\nstiffness = -82.0\n").unwrap();
    let e = refused(&served::damping_serve_args(&[
        "--no-record",
        "--virtual-environment",
        bad.to_str().unwrap(),
    ]));
    assert!(
        e.contains(&format!("{}:3", bad.display()))
            && e.contains("environment.stiffness")
            && e.contains("must be > 0"),
        "{e}"
    );
    std::fs::write(
        &bad,
        "[environment]\nsurface = 5.0\n[sensor]\nnoise_force = 1.0\n",
    )
    .unwrap();
    let e = refused(&[
        "check-config",
        "rsi_configs/gateway/damping.toml",
        "--allow",
        "127.0.0.1",
        "--virtual-environment",
        bad.to_str().unwrap(),
    ]);
    assert!(
        e.contains(&format!("{}:3", bad.display())) && e.contains("sensor"),
        "{e}"
    );
    let missing = dir.join("missing.toml");
    let e = refused(&served::damping_serve_args(&[
        "--no-record",
        "--virtual-environment",
        missing.to_str().unwrap(),
    ]));
    assert!(e.contains("missing.toml"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
