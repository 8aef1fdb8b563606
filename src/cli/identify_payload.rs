//! `forcegate identify-payload`: the tool load (mass, centre of gravity, the sensor's
//! own bias) from a few held orientations of the tool in free space, fitted by least
//! squares (`ident::payload`), printed with its σ and as a ready
//! `[sensor.processing]` snippet.
//!
//! Served: the gateway answers the controller with zero correction (the robot
//! program holds the orientations, `docs/operations.md` "Tool load") or, with
//! `--tilt DEG`, serves the tilt sequence itself as its `[[script]]`. This thread
//! drains the cycle-record ring (`RIst`) and the sensor-sample ring (the raw,
//! sensor-frame wrench before tare and compensation), pairs each telegram with the
//! mean of the samples that arrived since the previous one, and finds the held
//! orientations with `ident::payload::HoldDetector`.
//!
//! `--lockstep SCENARIO`: the tilt sequence against the scenario's simulated cell
//! (`sim::payload`).

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use forcegate::platform::shutdown::Shutdown;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde::Serialize;

use forcegate::config::{GatewayConfig, ScriptStep};
use forcegate::cycle::record::CycleRecord;
use forcegate::ft::{SampleRecord, Wrench};
use forcegate::gateway::server::{Attachments, Gateway};
use forcegate::ident::payload::{self, HoldConfig, HoldDetector, Payload, Still};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::payload::TiltPlan;

/// Longest wait for the controller's first telegram in a served run.
const WAIT_FOR_CONTROLLER: Duration = Duration::from_secs(120);

/// `forcegate identify-payload`.
#[derive(Debug, clap::Args)]
pub struct IdentifyPayloadArgs {
    /// Gateway config (TOML): the sensor, `sensor.processing.sensor_to_tool` and
    /// `gravity`, the rotation limits. With --lockstep: default the scenario's.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Address to listen on (default: IP_NUMBER:PORT of the Ethernet config).
    #[arg(long)]
    pub listen: Option<SocketAddr>,
    /// Force/torque sensor address (ATI Net F/T RDT).
    #[arg(long)]
    pub sensor: Option<SocketAddr>,
    /// The controller's IP, allowed to talk RSI (repeatable); writes rsi.allow.
    #[arg(long = "allow", value_name = "IP")]
    pub allow: Vec<std::net::IpAddr>,
    /// Controller-side Ethernet config (KUKA XML); overrides rsi.ethernet_config.
    #[arg(long)]
    pub rsi_config: Option<PathBuf>,
    /// Tilt of the scripted orientations, deg (B and C corrections, within
    /// control.limits.max_rotation). Served: 0 (the default) answers zero correction
    /// and the robot program holds the orientations; --lockstep: default 30.
    #[arg(long, value_name = "DEG")]
    pub tilt: Option<f64>,
    /// How long each orientation must be held still to count, e.g. 1s.
    #[arg(long, default_value = "1s", value_parser = humantime::parse_duration)]
    pub hold: Duration,
    /// Served without --tilt: stop after this many distinct held orientations.
    #[arg(long, default_value_t = 6)]
    pub orientations: usize,
    /// Print one JSON document (`{"payload": {…}, "snippet": "…"}`).
    #[arg(long)]
    pub json: bool,
    /// Run the tilts in lockstep against this scenario's simulated cell instead.
    #[arg(long, value_name = "SCENARIO")]
    pub lockstep: Option<PathBuf>,
    /// Override keys of the --lockstep scenario (repeatable).
    #[arg(long = "lockstep-set", value_name = "KEY=VALUE", requires = "lockstep")]
    pub lockstep_sets: Vec<String>,
    #[command(flatten)]
    pub set: super::flags::SetArgs,
    #[command(flatten)]
    pub log: super::flags::LogArgs,
}

#[derive(Debug, Serialize)]
struct Report<'a> {
    payload: &'a Payload,
    /// The held orientations (RIst A B C, deg) the fit used.
    orientations: Vec<[f64; 3]>,
    snippet: String,
}

/// Runs `forcegate identify-payload`; exit 1 (the reason on stderr) when the held
/// orientations do not determine the load.
pub fn run(a: IdentifyPayloadArgs) -> Result<ExitCode> {
    a.log.init()?;
    let stop = super::stop_on_signals()?;
    let (cfg, stills, how) = match &a.lockstep {
        Some(path) => {
            let s = forcegate::sim::scenario::Scenario::load(path, &a.lockstep_sets)?;
            let mut cfg = match &a.config {
                Some(c) => super::flags::load_gateway(c, &a.set.sets, &[])?,
                None => s.gateway_config(),
            };
            cfg.rsi.allow.clear();
            let tilt = a.tilt.unwrap_or(30.0);
            check_tilt(&cfg, tilt)?;
            let plan = TiltPlan::for_config(&cfg, tilt, a.hold.as_secs_f64());
            let hold = HoldConfig::for_hold(a.hold.as_secs_f64(), s.robot.cycle);
            let out = forcegate::sim::payload::collect(&s, &cfg, &plan, hold)?;
            if let Some(r) = out.stopped {
                bail!("the mock KR C2 stopped RSI: {r}");
            }
            (cfg, out.stills, format!("lockstep on {}", path.display()))
        }
        None => {
            let Some(path) = &a.config else {
                bail!(
                    "--config is needed for a served run (the sensor, its mounting and the limits)"
                );
            };
            let mut cfg = super::flags::load_gateway(path, &a.set.sets, &a.allow)?;
            if a.sensor.is_some() {
                cfg.sensor.address = a.sensor;
            }
            let rsi = match a
                .rsi_config
                .clone()
                .or_else(|| cfg.rsi.ethernet_config.clone())
            {
                Some(p) => RsiConfig::load(&p)?,
                None => bail!(
                    "no controller Ethernet config: pass --rsi-config or set rsi.ethernet_config"
                ),
            };
            let tilt = a.tilt.unwrap_or(0.0);
            check_tilt(&cfg, tilt)?;
            let stills = served(&mut cfg, &rsi, &a, tilt, &stop)?;
            (cfg, stills, "served".to_string())
        }
    };
    let p = &cfg.sensor.processing;
    let fit = payload::fit(
        &stills,
        (p.sensor_to_tool.translation, p.sensor_to_tool.abc),
        p.gravity,
    );
    let fit = match fit {
        Ok(f) => f,
        Err(e) => {
            eprintln!(
                "identify-payload: nothing identified ({} held orientation(s), {how}): {e}",
                stills.len()
            );
            return Ok(ExitCode::from(1));
        }
    };
    let report = Report {
        payload: &fit,
        orientations: stills.iter().map(|s| s.abc_deg).collect(),
        snippet: fit.snippet(),
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_text(&report, &how);
    }
    Ok(ExitCode::SUCCESS)
}

/// The scripted tilts must fit within the validated rotation limit.
fn check_tilt(cfg: &GatewayConfig, tilt: f64) -> Result<()> {
    let max = cfg.control.limits.max_rotation;
    if !(tilt.is_finite() && tilt >= 0.0) {
        bail!("--tilt {tilt}: must be a finite angle ≥ 0 deg");
    }
    if tilt > max {
        bail!(
            "--tilt {tilt} deg exceeds control.limits.max_rotation = {max} deg: raise it (at most 90) with --set control.limits.max_rotation={tilt} or tilt less"
        );
    }
    Ok(())
}

fn print_text(r: &Report<'_>, how: &str) {
    let p = r.payload;
    println!(
        "forcegate identify-payload — {} held orientations ({how}), condition {:.3}",
        p.orientations, p.condition
    );
    println!("  mass    {:.4} kg ± {:.4} kg (1σ)", p.mass, p.mass_sigma);
    println!(
        "  cog     [{:.2}, {:.2}, {:.2}] mm ± [{:.2}, {:.2}, {:.2}] mm (1σ), sensor frame",
        p.cog_mm[0],
        p.cog_mm[1],
        p.cog_mm[2],
        p.cog_sigma_mm[0],
        p.cog_sigma_mm[1],
        p.cog_sigma_mm[2]
    );
    println!(
        "  bias    [{:.3}, {:.3}, {:.3}] N, [{:.4}, {:.4}, {:.4}] N·m",
        p.bias[0], p.bias[1], p.bias[2], p.bias[3], p.bias[4], p.bias[5]
    );
    println!(
        "  residual RMS {:.3} N, {:.4} N·m (one rigid load explains the readings this well)",
        p.residual_force, p.residual_torque
    );
    println!();
    print!("{}", r.snippet);
}

/// Pairs cycle records with the raw samples that arrived up to their receive time.
struct Pairing {
    samples: VecDeque<SampleRecord>,
    holds: HoldDetector,
    records: u64,
    robot_time: f64,
}

impl Pairing {
    fn sample(&mut self, s: SampleRecord) {
        if s.usable {
            self.samples.push_back(s);
        }
    }

    fn record(&mut self, r: &CycleRecord) {
        self.records += 1;
        self.robot_time = self.robot_time.max(r.output.t);
        let (mut sum, mut n) = (Wrench::ZERO, 0u32);
        while self.samples.front().is_some_and(|s| s.t_ns <= r.rx_ns) {
            if let Some(s) = self.samples.pop_front() {
                sum += s.wrench;
                n += 1;
            }
        }
        let raw = (n > 0).then(|| Wrench::from(<[f64; 6]>::from(sum).map(|v| v / f64::from(n))));
        match r.state.actual {
            Some(pose) => self.holds.push(pose, raw),
            None => self.holds.close(),
        }
    }
}

/// Serves zero correction (or the tilts) and collects the held orientations until
/// enough are found, the tilts ran to their end, RSI ended or Ctrl-C.
fn served(
    cfg: &mut GatewayConfig,
    rsi: &RsiConfig,
    a: &IdentifyPayloadArgs,
    tilt: f64,
    stop: &Shutdown,
) -> Result<Vec<Still>> {
    if cfg.sensor.address.is_none() {
        bail!("no sensor address: set sensor.address or pass --sensor ADDR");
    }
    let h = cfg.rsi.cycle.as_secs_f64();
    let end = if tilt > 0.0 {
        let plan = TiltPlan::for_config(cfg, tilt, a.hold.as_secs_f64());
        let (script, end) = plan.script(h);
        cfg.script = script;
        Some(end)
    } else {
        // Zero correction from the first telegram: the law does not run.
        cfg.script = vec![ScriptStep {
            at: Duration::ZERO,
            correction: [0.0; 6],
        }];
        None
    };
    let (producer, mut records) = rtrb::RingBuffer::<CycleRecord>::new(4096);
    let (sample_producer, mut samples) = rtrb::RingBuffer::<SampleRecord>::new(1 << 16);
    let dropped = Arc::new(AtomicU64::new(0));
    let attach = Attachments {
        cycle_records: Some((producer, dropped.clone())),
        sensor_records: Some(sample_producer),
        ..Attachments::default()
    };
    let mut gw =
        Gateway::start_with(cfg, rsi, a.listen, stop, attach).context("starting the gateway")?;
    let what = if end.is_some() {
        format!(
            "the tilt sequence on {} ({:?}); start RSI on the controller with the tool in free space: the gateway tilts it by {tilt}° and holds each orientation for {:?} (Ctrl-C stops)",
            gw.local_addr(),
            rsi.protocol,
            a.hold
        )
    } else {
        format!(
            "zero correction on {} ({:?}); start RSI on the controller and hold the tool still in {} orientations for {:?} each (Ctrl-C stops)",
            gw.local_addr(),
            rsi.protocol,
            a.orientations,
            a.hold
        )
    };
    eprintln!("identify-payload: serving {what}");
    // The gateway's events (a fail-stop start after a killed predecessor, sensor
    // outages, the session) as serve logs them: without it a fail-stop successor
    // sat silent until Ctrl-C.
    let mut events = gw
        .take_events()
        .map(forcegate::gateway::control_plane::events::EventLogger::new);
    let mut pairing = Pairing {
        samples: VecDeque::new(),
        holds: HoldDetector::new(HoldConfig::for_hold(a.hold.as_secs_f64(), h)),
        records: 0,
        robot_time: 0.0,
    };
    let started = Instant::now();
    let mut drain = |pairing: &mut Pairing| {
        while let Ok(s) = samples.pop() {
            pairing.sample(s);
        }
        while let Ok(r) = records.pop() {
            pairing.record(&r);
        }
    };
    while !stop.is_stopped() && !gw.finished() {
        drain(&mut pairing);
        if let Some(e) = &mut events {
            e.drain(forcegate::platform::clock::now());
        }
        if end.is_some_and(|e| pairing.robot_time >= e) {
            break;
        }
        if end.is_none() && pairing.holds.stills().len() >= a.orientations {
            break;
        }
        if pairing.records == 0 && started.elapsed() > WAIT_FOR_CONTROLLER {
            bail!(
                "no telegram from the controller within {WAIT_FOR_CONTROLLER:?}: check that RSI runs on the controller, that it sends to {} and that its IP is in rsi.allow (--allow IP)",
                gw.local_addr()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    gw.request_stop();
    gw.join()?;
    if let Some(e) = events {
        e.finish(forcegate::platform::clock::now());
    }
    drain(&mut pairing);
    pairing.holds.close();
    let lost = dropped.load(Ordering::Relaxed);
    if lost > 0 {
        eprintln!("identify-payload: warning: {lost} cycle records dropped");
    }
    Ok(pairing.holds.stills().to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;
    use forcegate::cycle::record::ReplyKind;
    use forcegate::cycle::{CycleOutput, RobotState};

    fn record(k: u64, pose: [f64; 6]) -> CycleRecord {
        CycleRecord {
            rx_ns: forcegate::time::Mono::from_ns(k * 12_000_000),
            turnaround_ns: forcegate::time::Nanos::ZERO,
            late: false,
            sent: true,
            session: 1,
            reply: ReplyKind::Law,
            state: RobotState {
                ipoc: k,
                actual: Some(pose),
                cycle_index: k,
                ..RobotState::default()
            },
            output: CycleOutput {
                t: k as f64 * 0.012,
                ..CycleOutput::default()
            },
            law: forcegate::control::LawKind::None,
            mode: forcegate::config::CorrectionMode::Absolute,
            samples: 0,
            status: Default::default(),
        }
    }

    fn sample(t_ns: u64, fz: f64, usable: bool) -> SampleRecord {
        SampleRecord {
            t_ns: forcegate::time::Mono::from_ns(t_ns),
            rdt_sequence: 0,
            ft_sequence: 0,
            status: 0,
            wrench: Wrench::from([0.0, 0.0, fz, 0.0, 0.0, 0.0]),
            fate: forcegate::ft::client::RecordFate::Accepted,
            usable,
        }
    }

    #[test]
    fn each_telegram_gets_the_mean_of_the_usable_samples_before_it() {
        let cfg = HoldConfig {
            min_cycles: 10,
            settle_cycles: 0,
            position_tol: 0.05,
            angle_tol: 0.02,
            distinct_deg: 5.0,
        };
        let mut p = Pairing {
            samples: VecDeque::new(),
            holds: HoldDetector::new(cfg),
            records: 0,
            robot_time: 0.0,
        };
        let pose = |b: f64| [500.0, 0.0, 800.0, 0.0, b, 180.0];
        for k in 1..=20u64 {
            let t = k * 12_000_000;
            // Two samples per cycle, 4 ms and 8 ms before the telegram: −10 and −12 N;
            // an unusable one in between is left out.
            p.sample(sample(t - 8_000_000, -10.0, true));
            p.sample(sample(t - 6_000_000, 500.0, false));
            p.sample(sample(t - 4_000_000, -12.0, true));
            // One that arrives after this telegram belongs to the next.
            p.record(&record(k, pose(0.0)));
        }
        // Tilted: a new hold; a telegram without RIst ends it.
        for k in 21..=32u64 {
            let t = k * 12_000_000;
            p.sample(sample(t - 1, -8.0, true));
            p.record(&record(k, pose(30.0)));
        }
        let mut gap = record(33, pose(30.0));
        gap.state.actual = None;
        p.record(&gap);
        let s = p.holds.stills();
        assert_eq!(s.len(), 2, "{s:?}");
        assert!((s[0].raw.force.z + 11.0).abs() < 1e-12, "{s:?}");
        assert!((s[1].raw.force.z + 8.0).abs() < 1e-12, "{s:?}");
        assert_eq!(s[1].abc_deg, [0.0, 30.0, 180.0]);
        assert_eq!(p.records, 33);
        assert!(p.samples.is_empty());
    }
}
