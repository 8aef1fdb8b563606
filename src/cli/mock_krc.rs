//! `forcegate mock-krc`: a mock KR C2 against a gateway.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, bail};

use forcegate::config::CorrectionMode;
use forcegate::harness::mock_krc::{self as mock_io, MockRun};
use forcegate::kin::{RobotConfig, RobotModel};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::mock_krc::{MAX_LATE_WINDOW, MockError, MockKrc, MockParams};

use super::flags::{LogArgs, duration};

/// `forcegate mock-krc`.
#[derive(Debug, clap::Args)]
pub struct MockKrcArgs {
    /// Controller-side Ethernet config (KUKA XML).
    #[arg(long)]
    pub rsi_config: PathBuf,
    /// Gateway address (default: IP_NUMBER:PORT of the config).
    #[arg(long)]
    pub gateway: Option<SocketAddr>,
    /// How the gateway's corrections are applied (must match the gateway).
    #[arg(long, value_enum, default_value_t = CorrectionMode::Absolute)]
    pub correction: CorrectionMode,
    /// Send the next telegram as soon as the reply arrives (faster than real
    /// time: serve the gateway with `--set rsi.clock_check=false`, or it
    /// takes the telegrams for a forged burst).
    #[arg(long)]
    pub lockstep: bool,
    /// Interpolation cycle: whole milliseconds, 1ms..=1s (the IPOC counts milliseconds).
    #[arg(long, default_value = "12ms", value_parser = duration)]
    pub cycle: Duration,
    /// Stop after this many telegrams.
    #[arg(long)]
    pub cycles: Option<u64>,
    /// Robot time constant T_Rob.
    #[arg(long, default_value = "500ms", value_parser = duration)]
    pub time_constant: Duration,
    /// Robot dead time T_d.
    #[arg(long, default_value = "36ms", value_parser = duration)]
    pub dead_time: Duration,
    /// eERXmaxLatePackages: more consecutive late replies than this stop RSI (0: the
    /// first late reply does).
    #[arg(long, default_value_t = 10)]
    pub max_late_consecutive: u32,
    /// eERXmaxLateInPercent, 0..=100: a larger share of late replies over the window
    /// stops RSI (100: never).
    #[arg(long, default_value_t = 20.0)]
    pub max_late_percent: f64,
    /// eERXmaxFieldOfView: window for the percentage, 1..=100000 telegrams.
    #[arg(long, default_value_t = 100)]
    pub window: u32,
    /// Send the RSI 2.2 IPOC-only first telegram.
    #[arg(long)]
    pub ipoc_only_first: bool,
    /// Position resolution of the actual pose, mm (0: exact).
    #[arg(long, default_value_t = 0.0)]
    pub quantum: f64,
    /// Correction limits ± X,Y,Z,A,B,C (mm, deg), POSCORR-style: saturate and count.
    #[arg(long, value_delimiter = ',', default_value = "100,100,100,10,10,10")]
    pub limits: Vec<f64>,
    /// Axis correction limits ± A1..A6 (deg), AXISCORR-style, when RECEIVE declares AK.
    #[arg(long, value_delimiter = ',', default_value = "45,45,45,45,45,45")]
    pub axis_limits: Vec<f64>,
    /// The arm: its kinematics give AIPos/ASPos and apply axis corrections (AK).
    #[arg(long, value_enum, default_value_t = RobotArg::Kr16_2)]
    pub robot: RobotArg,
    /// Start pose X,Y,Z,A,B,C (mm, deg) of the TCP. Default per --robot, each inside
    /// the arm's software limits, tool pointing down: kr16_2 and kr6_r900_2
    /// 500,0,800,0,0,180; kr6_r700_sixx 550,0,450,0,0,180; kr210_r3100_2
    /// 2000,0,1100,0,0,180.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub start_pose: Option<Vec<f64>>,
    /// Deterministic link faults between the mock and the gateway, e.g.
    /// `seed=1,drop@2s..3s:0.1,replay@4s,forge-ipoc@5s:+99,stranger-port@6s` (docs/rsi-protocol.md).
    #[arg(long, value_name = "SPEC", default_value = "")]
    pub faults: forcegate::sim::link::FaultSpec,
    #[command(flatten)]
    pub log: LogArgs,
}

/// `--robot`: the built-in arms.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum RobotArg {
    /// KUKA KR 16-2 (KR C2).
    #[value(name = "kr16_2")]
    Kr16_2,
    /// KUKA KR 6 R700 sixx.
    #[value(name = "kr6_r700_sixx")]
    Kr6R700Sixx,
    /// KUKA KR 6 R900-2.
    #[value(name = "kr6_r900_2")]
    Kr6R900_2,
    /// KUKA KR 210 R3100-2.
    #[value(name = "kr210_r3100_2")]
    Kr210R3100_2,
}

impl From<RobotArg> for RobotModel {
    fn from(r: RobotArg) -> Self {
        match r {
            RobotArg::Kr16_2 => RobotModel::Kr16_2,
            RobotArg::Kr6R700Sixx => RobotModel::Kr6R700Sixx,
            RobotArg::Kr6R900_2 => RobotModel::Kr6R900_2,
            RobotArg::Kr210R3100_2 => RobotModel::Kr210R3100_2,
        }
    }
}

fn six(v: &[f64], flag: &str, non_negative: bool) -> Result<[f64; 6]> {
    <[f64; 6]>::try_from(v)
        .ok()
        .filter(|l| {
            l.iter()
                .all(|x| x.is_finite() && (!non_negative || *x >= 0.0))
        })
        .with_context(|| {
            format!(
                "{flag} takes six {}values",
                if non_negative {
                    "non-negative "
                } else {
                    "finite "
                }
            )
        })
}

/// The mock's parameters from the flags (before the XML is read).
fn params(a: &MockKrcArgs) -> Result<MockParams> {
    let model = RobotModel::from(a.robot);
    let cycle = forcegate::units::duration::format(a.cycle);
    if a.cycle.subsec_nanos() % 1_000_000 != 0
        || a.cycle < Duration::from_millis(1)
        || a.cycle > Duration::from_secs(1)
    {
        bail!(
            "--cycle {cycle}: must be whole milliseconds, 1ms..=1s (the IPOC counts milliseconds; a KR C2 runs 12ms, a KR C4 4ms)"
        );
    }
    if !(a.max_late_percent.is_finite() && (0.0..=100.0).contains(&a.max_late_percent)) {
        bail!(
            "--max-late-percent {}: must be 0..=100 (a share of the --window)",
            a.max_late_percent
        );
    }
    if !(1..=MAX_LATE_WINDOW).contains(&a.window) {
        bail!(
            "--window {}: must be 1..={MAX_LATE_WINDOW} telegrams",
            a.window
        );
    }
    let mut params = MockParams {
        cycle_ms: u64::try_from(a.cycle.as_millis()).context("--cycle is too long")?,
        correction: a.correction,
        max_late_consecutive: a.max_late_consecutive,
        max_late_percent: a.max_late_percent,
        window: a.window,
        ipoc_only_first: a.ipoc_only_first,
        ..MockParams::default()
    };
    params.plant.cycle = a.cycle.as_secs_f64();
    params.plant.time_constant = a.time_constant.as_secs_f64();
    params.plant.dead_time = a.dead_time.as_secs_f64();
    params.plant.quantum = a.quantum;
    params.limits = six(&a.limits, "--limits (X,Y,Z,A,B,C)", true)?;
    params.axis_limits = six(&a.axis_limits, "--axis-limits (A1..A6)", true)?;
    params.start_pose = match &a.start_pose {
        Some(p) => six(p, "--start-pose (X,Y,Z,A,B,C)", false)?,
        None => model
            .default_start_pose()
            .context("--robot has no default start pose: give --start-pose")?,
    };
    params.robot = RobotConfig {
        model,
        ..RobotConfig::default()
    };
    Ok(params)
}

/// The mock controller, an unusable start pose named with the preset's reachable one.
fn mock(rsi: &RsiConfig, a: &MockKrcArgs, params: MockParams) -> Result<MockKrc> {
    let model = params.robot.model;
    let pose = params.start_pose;
    MockKrc::new(rsi, params).map_err(|e| {
        let start = matches!(
            e,
            MockError::StartBeyondLimit { .. } | MockError::Kinematics { .. }
        );
        match (start, model.default_start_pose()) {
            (true, Some(home)) if a.start_pose.is_some() => anyhow::Error::new(e).context(format!(
                "--start-pose {pose:?} is not usable for --robot {model}; {home:?} (its default) is"
            )),
            _ => e.into(),
        }
    })
}

/// Runs the mock until `--cycles`, a stop by the robot's rules, or SIGINT/SIGTERM.
pub fn run(a: MockKrcArgs) -> Result<ExitCode> {
    a.log.init()?;
    let params = params(&a)?;
    let rsi = RsiConfig::load(&a.rsi_config)?;
    let gateway = a
        .gateway
        .unwrap_or_else(|| SocketAddr::new(rsi.ip.into(), rsi.port));
    let mut mock = mock(&rsi, &a, params)?;
    let stop = super::stop_on_signals()?;
    let run = MockRun {
        gateway,
        protocol: rsi.protocol,
        lockstep: a.lockstep,
        cycle: a.cycle,
        cycles: a.cycles,
        reply_timeout: Duration::from_secs(1),
    };
    tracing::info!(
        "mock-krc: sending {:?} telegrams to {gateway} every {:?}{}; {} corrections, robot {} at A1..A6 {:.3?}",
        rsi.protocol,
        a.cycle,
        if a.lockstep { " (lockstep)" } else { "" },
        match mock.correction_kind() {
            forcegate::rsi::correction::CorrectionKind::Cartesian => "Cartesian (RKorr)",
            forcegate::rsi::correction::CorrectionKind::Axis => "axis (AK)",
        },
        mock.robot().model(),
        mock.start_axes()
    );
    // Every numeric RECEIVE field as the robot program reads it (`[rsi.status]`
    // among them): its last value, its largest and in how many replies it was ≠ 0.
    let mut received: Vec<(String, Option<f64>, f64, u64)> = rsi
        .receive_layout()
        .fields()
        .filter(|f| f.value_type != forcegate::rsi::config::ValueType::String)
        .map(|f| {
            let name = match f.attr {
                Some(attr) => format!("{}.{attr}", f.element),
                None => f.element.to_string(),
            };
            (name, None, f64::NEG_INFINITY, 0)
        })
        .collect();
    let mut seen_replies = 0u64;
    let report = mock_io::run_faulty(
        &mut mock,
        &run,
        &a.faults,
        stop.flag(),
        |m| {
            // Before each telegram: the reply to the previous one has been applied.
            let replies = m.stats().replies;
            if replies == seen_replies {
                return;
            }
            seen_replies = replies;
            for (name, last, max, nonzero) in &mut received {
                if let Some(v) = m.received(name) {
                    *last = Some(v);
                    *max = max.max(v);
                    *nonzero += u64::from(v != 0.0);
                }
            }
        },
        |_| {},
    )?;
    for (name, last, max, nonzero) in &mut received {
        if let Some(v) = mock.received(name)
            && mock.stats().replies > seen_replies
        {
            *last = Some(v);
            *max = max.max(v);
            *nonzero += u64::from(v != 0.0);
        }
    }
    let received: serde_json::Map<String, serde_json::Value> = received
        .into_iter()
        .map(|(name, last, max, nonzero)| {
            (
                name,
                serde_json::json!({
                    "last": last,
                    "max": last.map(|_| max),
                    "nonzero_replies": nonzero,
                }),
            )
        })
        .collect();
    for m in &report.invalid_messages {
        tracing::warn!("mock-krc: invalid reply: {m}");
    }
    if let Some(reason) = mock.stop_reason() {
        for line in reason.controller_messages() {
            tracing::warn!("KRC: {line}");
        }
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::json!({
            "stats": mock.stats(),
            "final_pose": mock.actual_pose(),
            "final_axes": mock.axes_actual(),
            "correction": mock.correction(),
            "stopped": mock.stop_reason().map(|r| format!("{r:?}")),
            "link": report.link,
            "received": received,
        }))?
    );
    Ok(if mock.stop_reason().is_some() {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: MockKrcArgs,
    }

    fn args(extra: &[&str]) -> MockKrcArgs {
        let xml = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/rsi_configs/krc2/ros_rsi_ethernet_ak.xml"
        );
        let mut argv = vec!["mock-krc", "--rsi-config", xml];
        argv.extend_from_slice(extra);
        Cli::try_parse_from(argv).unwrap().args
    }

    #[test]
    fn every_robot_starts_at_its_default_pose() {
        for robot in ["kr16_2", "kr6_r700_sixx", "kr6_r900_2", "kr210_r3100_2"] {
            for xml in ["ros_rsi_ethernet_ak.xml", "ethernet_udp.xml"] {
                let a = args(&["--robot", robot]);
                let rsi = RsiConfig::load(&a.rsi_config.with_file_name(xml)).unwrap();
                let p = params(&a).unwrap();
                if let Err(e) = mock(&rsi, &a, p) {
                    panic!("{robot} with {xml}: {e:#}");
                }
            }
        }
    }

    #[test]
    fn out_of_range_flags_are_refused_naming_the_flag() {
        for (flag, value, want) in [
            (
                "--cycle",
                "12.5ms",
                "--cycle 12ms 500us: must be whole milliseconds",
            ),
            (
                "--cycle",
                "0ms",
                "--cycle 0s: must be whole milliseconds, 1ms..=1s",
            ),
            (
                "--cycle",
                "2s",
                "--cycle 2s: must be whole milliseconds, 1ms..=1s",
            ),
            ("--window", "0", "--window 0: must be 1..=100000 telegrams"),
            ("--window", "100001", "--window 100001: must be 1..=100000"),
            (
                "--max-late-percent",
                "500",
                "--max-late-percent 500: must be 0..=100",
            ),
            (
                "--max-late-percent",
                "-1",
                "--max-late-percent -1: must be 0..=100",
            ),
            (
                "--max-late-percent",
                "NaN",
                "--max-late-percent NaN: must be 0..=100",
            ),
        ] {
            let a = args(&[&format!("{flag}={value}")]);
            let e = format!(
                "{:#}",
                params(&a)
                    .err()
                    .unwrap_or_else(|| panic!("{flag} {value} accepted"))
            );
            assert!(e.contains(want), "{flag} {value}: {e}");
        }
        for ok in [
            "--cycle=4ms",
            "--window=1",
            "--max-late-percent=0",
            "--max-late-percent=100",
            "--max-late-consecutive=0",
        ] {
            let p = params(&args(&[ok])).unwrap_or_else(|e| panic!("{ok}: {e:#}"));
            assert!(p.cycle_ms == 4 || p.cycle_ms == 12, "{ok}");
        }
    }

    #[test]
    fn an_unreachable_start_pose_names_the_reachable_default() {
        let a = args(&[
            "--robot",
            "kr6_r700_sixx",
            "--start-pose",
            "500,0,800,0,0,180",
        ]);
        let rsi = RsiConfig::load(&a.rsi_config).unwrap();
        let e = format!("{:#}", mock(&rsi, &a, params(&a).unwrap()).err().unwrap());
        assert!(
            e.contains("[550.0, 0.0, 450.0, 0.0, 0.0, 180.0] (its default)"),
            "{e}"
        );
        assert!(e.contains("A5 beyond its software limit"), "{e}");
    }
}
