//! `forcegate sim`: the mock KR C2 and the RDT emulator sharing one world,
//! against a running gateway; and the CSV/SVG plots shared with `experiment`.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};

use forcegate::control::ControlConfig;
use forcegate::harness::sim_cell::{self, Sensor};
use forcegate::record::{Metadata, Recorder, RecorderConfig};
use forcegate::report::figures::{References, RunTraces, run_figure};
use forcegate::report::{csv, plot};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::experiment::Recorded;
use forcegate::sim::scenario::Scenario;

use super::flags::{LogArgs, SetArgs};

/// `forcegate sim`: plays the robot and the sensor only; the law runs in the gateway
/// it talks to (the scenario's `[control]` and `--set control.*` are not sent to it).
#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// Scenario (TOML), e.g. rsi_configs/scenarios/fig12_damping_free_space.toml.
    #[arg(long)]
    pub scenario: PathBuf,
    /// Gateway address (default: IP_NUMBER:PORT of the Ethernet config).
    #[arg(long)]
    pub gateway: Option<SocketAddr>,
    /// Where the RDT emulator listens.
    #[arg(long, default_value = "127.0.0.1:49152")]
    pub sensor_listen: SocketAddr,
    /// Controller-side Ethernet config (default: the embedded KR C2 UDP one).
    #[arg(long)]
    pub rsi_config: Option<PathBuf>,
    /// Print one JSON document.
    #[arg(long)]
    pub json: bool,
    /// Deterministic link faults (the scenario's `[link] faults`), e.g.
    /// `seed=1,drop@2s..3s:0.1,replay@4s,forge-ipoc@5s:+99`.
    #[arg(long, value_name = "SPEC")]
    pub faults: Option<forcegate::sim::link::FaultSpec>,
    /// Record the robot side as MCAP into FILE (its directory must exist; an existing
    /// FILE needs --force).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Let --record replace an existing FILE (without it an existing file is refused).
    #[arg(long, requires = "record")]
    pub force: bool,
    /// Live view (Foxglove WebSocket, read-only) of the robot side on this loopback
    /// address, e.g. 127.0.0.1:8766 (the gateway's own `--live` shows its side).
    #[arg(long, value_name = "ADDR")]
    pub live: Option<SocketAddr>,
    #[command(flatten)]
    pub set: SetArgs,
    #[command(flatten)]
    pub log: LogArgs,
}

/// Runs the simulated cell against the gateway until the scenario ends or SIGINT/SIGTERM.
pub fn run(a: SimArgs) -> Result<ExitCode> {
    a.log.init()?;
    let stop = super::stop_on_signals()?;
    let mut sets = a.set.sets.clone();
    if let Some(spec) = &a.faults {
        sets.push(format!("link.faults={:?}", spec.to_string()));
    }
    let s = Scenario::load(&a.scenario, &sets)?;
    for w in ignored_control(&a.scenario, &a.set.sets) {
        tracing::warn!("sim: {w}");
    }
    let rsi = match &a.rsi_config {
        Some(p) => RsiConfig::load(p)?,
        None => RsiConfig::parse(
            forcegate::sim::experiment::ETHERNET_CONFIG,
            "embedded rsi_configs/krc2/ethernet_udp.xml",
        )?,
    };
    let gateway = a
        .gateway
        .unwrap_or_else(|| SocketAddr::new(rsi.ip.into(), rsi.port));
    let sensor = Sensor::start(&s, a.sensor_listen)?;
    tracing::info!(
        "sim: scenario {} — plays the robot and the sensor only: mock KR C2 → {gateway} ({:?}, {} ms), RDT emulator on {}; the law runs in the gateway (its own config)",
        s.name,
        rsi.protocol,
        (s.robot.cycle * 1000.0).round(),
        sensor.local_addr()
    );
    if let Some(addr) = a.live.filter(|l| !l.ip().is_loopback()) {
        anyhow::bail!(
            "--live {addr}: must be a loopback address (127.0.0.1:8766, [::1]:8766): the live view has no authentication"
        );
    }
    let live = super::start_live(a.live)?;
    let mut recorder = None;
    let mut taps = None;
    let cycle = std::time::Duration::from_secs_f64(s.robot.cycle);
    let target = match &a.record {
        Some(path) => Some(
            RecorderConfig::for_simulation(path.clone(), &s.control, cycle).overwriting(a.force),
        ),
        // The recorder thread for the live view alone.
        None => live
            .as_ref()
            .map(|_| RecorderConfig::for_simulation(PathBuf::new(), &s.control, cycle).live_only()),
    };
    if let Some(cfg) = target {
        let meta = Metadata {
            source: "sim".into(),
            config_toml: toml::to_string(&s).unwrap_or_default(),
            ethernet_xml: String::new(),
            scenario: Some(s.name.clone()),
            sensor: "simulated".into(),
            ..Metadata::new("sim", &forcegate::config::GatewayConfig::default(), "")
        };
        let feed = live.as_ref().map(forcegate::record::LiveServer::feed);
        let (r, t) = Recorder::start_with_live(cfg, meta, feed)?;
        recorder = Some(r);
        taps = Some(t);
    }
    let mut report =
        sim_cell::run_recorded(&s, &rsi, gateway, &sensor, stop.flag(), taps.as_mut())?;
    // sim does not know the gateway's law: the scenario's is not what ran.
    report.metrics.law = GATEWAY_LAW.into();
    if let Some(r) = recorder {
        let stats = r.stop()?;
        super::stop_live(live, "sim");
        if let Some(why) = &stats.failed {
            tracing::error!("sim: recording failed: {why}");
        }
        if let Some(path) = &a.record {
            tracing::info!(
                "sim: recorded {} exchanges (robot side) to {}",
                stats.cycles,
                path.display()
            );
        }
    }
    for m in &report.invalid_replies {
        tracing::warn!("sim: invalid reply: {m}");
    }
    if let Some(r) = &report.stopped {
        tracing::warn!("KRC: {r}");
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let m = &report.metrics;
        println!(
            "sim {} — robot + sensor simulated; the law ran in the gateway at {gateway} (its config, not the scenario's [control])",
            m.scenario
        );
        println!(
            "  telegrams {}  replies {}  late {}",
            report.mock.sent, report.mock.replies, report.mock.late
        );
        println!(
            "  contact at {}  peak {:.2} N  final {:.2} N  stable {}",
            m.time_to_contact_s
                .map_or("never".into(), |t| format!("{t:.3} s")),
            m.peak_force_n,
            m.final_force_n,
            if m.stable { "yes" } else { "NO" }
        );
        // The pass's target is the scenario's setpoint (the gateway's is not on the wire).
        if let Some(p) = &m.pass {
            println!("  {}", p.summary());
        }
    }
    Ok(if report.stopped.is_some() {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// What `sim --json` gives as the law: sim plays the robot and the sensor, the law is
/// the gateway's (of its own config), which sim does not know.
const GATEWAY_LAW: &str = "gateway's (not known to sim)";

/// The warnings for what `sim` ignores: the scenario file's `[control]` keys and `--set
/// control.*`, except `control.contact_direction` (the world's pressing direction, which
/// sim uses). sim plays only the robot and the sensor; the law is the gateway's.
fn ignored_control(scenario: &Path, sets: &[String]) -> Vec<String> {
    const USED: &str = "contact_direction";
    let why = "sim plays only the robot (mock KR C2) and the sensor (RDT emulator); the law that runs is the gateway's, from the config the gateway was started with (serve --config FILE). To run this scenario's law in lockstep use `forcegate experiment SCENARIO`; to run your config on this scenario, `forcegate experiment --config FILE SCENARIO`";
    let mut out = Vec::new();
    let in_file: Vec<String> = std::fs::read_to_string(scenario)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("control").and_then(|c| c.as_table()).cloned())
        .map(|c| c.keys().filter(|k| *k != USED).cloned().collect())
        .unwrap_or_default();
    if !in_file.is_empty() {
        out.push(format!(
            "warning: {}: [control] ({}) is ignored: {why}",
            scenario.display(),
            in_file.join(", ")
        ));
    }
    let set: Vec<&str> = sets
        .iter()
        .map(String::as_str)
        .filter(|a| {
            let key = a.split('=').next().unwrap_or("").trim();
            (key == "control" || key.starts_with("control.")) && key != "control.contact_direction"
        })
        .collect();
    if !set.is_empty() {
        out.push(format!(
            "warning: --set {} ignored: {why}",
            set.join(" --set ")
        ));
    }
    out
}

/// Writes `<name>.csv` and `<name>.svg` (force, position and correction
/// panels over robot time, with the setpoint, the target force and the
/// contact instant).
pub fn write_plots(
    dir: &Path,
    name: &str,
    r: &Recorded,
    control: &ControlConfig,
    contact_s: Option<f64>,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let traces = RunTraces {
        title: name.to_string(),
        control,
        t: &r.t,
        force: vec![("true F", &r.true_force), ("measured F", &r.force)],
        setpoint: &r.setpoint,
        position: &r.position,
        correction: &r.correction,
        contact_s,
        stops: Vec::new(),
    };
    let files = write_run(
        dir,
        name,
        &[
            "t_s",
            "force_n",
            "true_force_n",
            "setpoint",
            "position_mm",
            "correction_mm",
        ],
        &[
            &r.t,
            &r.force,
            &r.true_force,
            &r.setpoint,
            &r.position,
            &r.correction,
        ],
        &traces,
    )?;
    Ok(files.to_vec())
}

/// Writes `<dir>/<name>.csv` (`columns` under `headers`) and `<dir>/<name>.svg` (the
/// run figure of `traces`) into an existing `dir` (`sim`, `experiment`, `report`).
pub fn write_run(
    dir: &Path,
    name: &str,
    headers: &[&str],
    columns: &[&[f64]],
    traces: &RunTraces<'_>,
) -> Result<[PathBuf; 2]> {
    let csv_path = dir.join(format!("{name}.csv"));
    std::fs::write(&csv_path, csv::table(headers, columns))
        .with_context(|| format!("writing {}", csv_path.display()))?;
    let svg_path = dir.join(format!("{name}.svg"));
    let refs = References::new(traces);
    plot::write(&svg_path, &run_figure(traces, &refs))?;
    Ok([csv_path, svg_path])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ignored_control_is_named() {
        let file = Path::new("rsi_configs/scenarios/fig12_damping_free_space.toml");
        let w = ignored_control(
            file,
            &[
                "control.damping.d=8".into(),
                "robot.dead_time=\"40ms\"".into(),
            ],
        );
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(
            w[0].contains("[control] (") && w[0].contains("law"),
            "{}",
            w[0]
        );
        assert!(
            w[1].starts_with("warning: --set control.damping.d=8 ignored"),
            "{}",
            w[1]
        );
        assert!(
            w[1].contains("the law that runs is the gateway's"),
            "{}",
            w[1]
        );
        // The world's pressing direction is used, not ignored.
        let w = ignored_control(
            Path::new("no/such/file.toml"),
            &["control.contact_direction=[0,0,1]".into()],
        );
        assert!(w.is_empty(), "{w:?}");
    }
}
