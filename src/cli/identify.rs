//! `forcegate identify`: the commissioning move (a small correction along n in free
//! space, `[control.identification]`) served to a real or mock controller exactly like
//! `serve` serves a law, or run in lockstep against a scenario's cell
//! (`--lockstep SCENARIO`). The robot's answers (`RIst`) are fitted to eq. (9); the
//! result is printed with its confidence and as a ready `[cell]` snippet.
//!
//! Served: the gateway runs the move as its `[[script]]`; the cycle thread pushes one
//! `CycleRecord` per answered telegram into the `cycle_records` ring, and this thread
//! drains it into the estimator (the same `RecordEstimator` `serve` can keep refining).

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use forcegate::platform::shutdown::Shutdown;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde::Serialize;

use forcegate::config::GatewayConfig;
use forcegate::cycle::record::CycleRecord;
use forcegate::cycle::record_estimator::RecordEstimator;
use forcegate::gateway::server::{Attachments, Gateway};
use forcegate::ident::{self, CellEstimate};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::commissioning_move as commissioning;

/// Longest wait for the controller's first telegram in a served run.
const WAIT_FOR_CONTROLLER: Duration = Duration::from_secs(120);

/// `forcegate identify`.
#[derive(Debug, clap::Args)]
pub struct IdentifyArgs {
    /// Gateway config (TOML): limits, `[control.identification]`, `[cell]` prior.
    #[arg(long)]
    pub config: PathBuf,
    /// Address to listen on (default: IP_NUMBER:PORT of the Ethernet config).
    #[arg(long)]
    pub listen: Option<SocketAddr>,
    /// Force/torque sensor address (ATI Net F/T RDT).
    #[arg(long)]
    pub sensor: Option<SocketAddr>,
    /// The controller's IP, allowed to talk RSI (repeatable); writes rsi.allow, as
    /// `serve --allow` does. A unicast address: 0.0.0.0, ::, multicast and broadcast are
    /// refused.
    #[arg(long = "allow", value_name = "IP")]
    pub allow: Vec<std::net::IpAddr>,
    /// Controller-side Ethernet config (KUKA XML); overrides rsi.ethernet_config.
    #[arg(long)]
    pub rsi_config: Option<PathBuf>,
    /// Print one JSON document (`{"cell": {…}, "confidence": {…}}`).
    #[arg(long)]
    pub json: bool,
    /// Run the move in lockstep against this scenario's simulated cell instead.
    #[arg(long, value_name = "SCENARIO")]
    pub lockstep: Option<PathBuf>,
    /// Override keys of the --lockstep scenario (repeatable), e.g. robot.time_constant=300ms.
    #[arg(long = "lockstep-set", value_name = "KEY=VALUE", requires = "lockstep")]
    pub lockstep_sets: Vec<String>,
    #[command(flatten)]
    pub set: super::flags::SetArgs,
    #[command(flatten)]
    pub log: super::flags::LogArgs,
}

/// Runs `forcegate identify` from its command line.
pub fn run_cmd(a: IdentifyArgs) -> Result<ExitCode> {
    a.log.init()?;
    run(
        &Args {
            config: &a.config,
            listen: a.listen,
            sensor: a.sensor,
            allow: &a.allow,
            rsi_config: a.rsi_config.clone(),
            json: a.json,
            lockstep: a.lockstep.as_deref(),
            lockstep_sets: &a.lockstep_sets,
            sets: &a.set.sets,
        },
        super::stop_on_signals()?,
    )
}

/// The command's options.
pub struct Args<'a> {
    /// Gateway config.
    pub config: &'a Path,
    /// Listen address override.
    pub listen: Option<SocketAddr>,
    /// Sensor address override.
    pub sensor: Option<SocketAddr>,
    /// `--allow IP`: written to `rsi.allow` (replacing the file's list).
    pub allow: &'a [std::net::IpAddr],
    /// Controller-side Ethernet config override.
    pub rsi_config: Option<PathBuf>,
    /// Print one JSON document.
    pub json: bool,
    /// Run against this scenario in lockstep instead of serving.
    pub lockstep: Option<&'a Path>,
    /// `--lockstep-set` overrides of that scenario.
    pub lockstep_sets: &'a [String],
    /// `--set` overrides.
    pub sets: &'a [String],
}

/// The `[cell]` keys with their units, as a config writes them.
#[derive(Debug, Serialize)]
struct CellSnippet {
    stiffness: f64,
    time_constant: String,
    dead_time: String,
    cycle: String,
}

/// How sure the fit is.
#[derive(Debug, Serialize)]
struct Confidence {
    /// One standard deviation of T_Rob, s.
    time_constant_std_s: Option<f64>,
    /// One standard deviation of T_d within its cycle, s.
    dead_time_std_s: Option<f64>,
    /// Whole cycles of T_d.
    delay_cycles: Option<usize>,
    /// Residual of the next-best dead time over the best (≥ 4 to be trusted).
    delay_ratio: Option<f64>,
    /// One standard deviation of c_E, N/mm (`null`: not identified).
    stiffness_std: Option<f64>,
    /// Which `[cell]` values were identified (the others are the config's).
    identified: Identified,
    /// Each value's status: `identified` (the data in memory support it), `held`
    /// (the last value they supported, at `held_since_s`) or `not identified`.
    status: Status,
    /// Telegrams behind the fit.
    records: u64,
}

#[derive(Debug, Serialize)]
struct Identified {
    time_constant: bool,
    dead_time: bool,
    stiffness: bool,
}

#[derive(Debug, Serialize)]
struct Status {
    time_constant: &'static str,
    dead_time: &'static str,
    stiffness: &'static str,
    /// When a held value was last supported, s of the session (`null`: not held).
    time_constant_held_since_s: Option<f64>,
    stiffness_held_since_s: Option<f64>,
}

#[derive(Debug, Serialize)]
struct Report {
    /// The `[cell]` values; `null` when T_Rob and T_d were not both identified.
    cell: Option<CellSnippet>,
    /// Why nothing is printed as `[cell]` (`null` when `cell` is given).
    not_identified: Option<String>,
    confidence: Confidence,
}

/// Why the run identified nothing worth a `[cell]` snippet, or `None` when T_Rob and
/// T_d were both identified.
fn not_identified(records: u64, e: &CellEstimate) -> Option<String> {
    const HOW: &str = "check that RSI runs on the controller, that its IP is in rsi.allow (--allow IP) and that the move ran to its end";
    match (records, e.time_constant.is_some(), e.dead_time.is_some()) {
        (0, _, _) => Some(format!(
            "no telegram was answered, so nothing was identified: {HOW}"
        )),
        (_, true, true) => None,
        (n, t, d) => Some(format!(
            "the fit over {n} telegrams identified {}: the robot's answers (RIst) did not follow the move clearly enough (too few telegrams, or the robot did not move); {HOW}",
            match (t, d) {
                (false, false) => "neither T_Rob nor T_d",
                (true, false) => "T_Rob but not T_d",
                _ => "T_d but not T_Rob",
            }
        )),
    }
}

/// A duration as the config writes it, to 0.1 ms.
fn duration(seconds: f64) -> String {
    let us = (seconds.max(0.0) * 1e4).round() * 100.0;
    humantime::format_duration(Duration::from_micros(us as u64)).to_string()
}

fn report(cfg: &GatewayConfig, e: &CellEstimate, records: u64) -> Report {
    let (c_e, t_rob, t_d) = e.values_or(cfg.cell.c_e, cfg.cell.t_rob, cfg.cell.t_d);
    let why = not_identified(records, e);
    Report {
        cell: why.is_none().then(|| CellSnippet {
            stiffness: (c_e * 10.0).round() / 10.0,
            time_constant: duration(t_rob),
            dead_time: duration(t_d),
            cycle: duration(cfg.rsi.cycle.as_secs_f64()),
        }),
        not_identified: why,
        confidence: Confidence {
            time_constant_std_s: e.time_constant.map(|v| v.std),
            dead_time_std_s: e.dead_time.map(|v| v.std),
            delay_cycles: e.delay_cycles,
            delay_ratio: e.delay_ratio.map(|r| if r.is_finite() { r } else { 1e12 }),
            stiffness_std: e.stiffness.map(|v| v.std),
            identified: Identified {
                time_constant: e.time_constant.is_some(),
                dead_time: e.dead_time.is_some(),
                stiffness: e.stiffness.is_some(),
            },
            status: Status {
                time_constant: ident::status(e.time_constant),
                dead_time: ident::status(e.dead_time),
                stiffness: ident::status(e.stiffness),
                time_constant_held_since_s: e.time_constant.and_then(|v| v.held_since),
                stiffness_held_since_s: e.stiffness.and_then(|v| v.held_since),
            },
            records,
        },
    }
}

fn print_text(cfg: &GatewayConfig, r: &Report, how: &str) {
    let i = &cfg.control.identification;
    let c = &r.confidence;
    println!(
        "forcegate identify — {} move of {} mm along n over {} s ({how}), {} telegrams",
        match i.shape {
            forcegate::control::MoveShape::Steps => "steps",
            forcegate::control::MoveShape::Chirp => "chirp",
        },
        i.amplitude,
        i.duration,
        c.records
    );
    let Some(cell) = &r.cell else {
        // Nothing to paste: the reason, on stderr, and no snippet.
        eprintln!(
            "identify: nothing identified, no [cell] snippet: {}",
            r.not_identified
                .as_deref()
                .unwrap_or("T_Rob and T_d were not identified")
        );
        return;
    };
    let held = |since: Option<f64>| {
        since.map_or(String::new(), |t| {
            format!(", held since t = {t:.1} s (no excitation since)")
        })
    };
    let std = |v: Option<f64>, scale: f64, unit: &str| {
        v.map_or_else(
            || "not identified: [cell] value kept".to_string(),
            |s| format!("± {:.2} {unit} (1σ)", s * scale),
        )
    };
    println!(
        "  T_Rob   {:<12} {}{}",
        cell.time_constant,
        std(c.time_constant_std_s, 1e3, "ms"),
        held(c.status.time_constant_held_since_s)
    );
    println!(
        "  T_d     {:<12} {}{}{}",
        cell.dead_time,
        std(c.dead_time_std_s, 1e3, "ms"),
        held(c.status.time_constant_held_since_s),
        c.delay_cycles.map_or(String::new(), |d| format!(
            ", {d} whole cycles (next best fits {:.0}× worse)",
            c.delay_ratio.unwrap_or(1.0)
        ))
    );
    println!(
        "  c_E     {:<12} {}",
        format!("{} N/mm", cell.stiffness),
        if c.identified.stiffness {
            std(c.stiffness_std, 1.0, "N/mm") + &held(c.status.stiffness_held_since_s)
        } else {
            STIFFNESS_NOT_ESTIMATED.into()
        }
    );
    println!();
    println!("[cell]");
    println!("stiffness = {:?}", cell.stiffness);
    println!("time_constant = {:?}", cell.time_constant);
    println!("dead_time = {:?}", cell.dead_time);
    println!("cycle = {:?}", cell.cycle);
}

/// The c_E line when it was not identified: the commissioning move is a script, which
/// the cycle serves without reading the force, wherever the tool is.
const STIFFNESS_NOT_ESTIMATED: &str = "not estimated: identify fits T_Rob and T_d only (the commissioning move does not read the force); [cell] value kept; serve identifies c_E in contact";

/// A warning when the commissioning move goes towards the surface (n, the pressing
/// direction): steps with a positive amplitude, or a chirp (it swings both ways).
fn towards_surface(i: &forcegate::control::IdentificationConfig) -> Option<String> {
    let a = i.amplitude;
    match i.shape {
        forcegate::control::MoveShape::Steps if a > 0.0 => Some(format!(
            "control.identification.amplitude = {a} mm moves {a} mm along n = control.contact_direction, towards the surface (the pressing direction): the commissioning move is meant for free space; a negative amplitude (default -2) moves away"
        )),
        forcegate::control::MoveShape::Chirp => Some(format!(
            "control.identification.shape = chirp swings ±{} mm along n = control.contact_direction, so {} mm towards the surface whatever the amplitude's sign: keep that clearance",
            a.abs(),
            a.abs()
        )),
        _ => None,
    }
}

/// Runs the command; exit 1 (the reason on stderr, no `[cell]` snippet) when T_Rob
/// and T_d were not both identified — also after 0 telegrams.
pub fn run(args: &Args<'_>, stop: Shutdown) -> Result<ExitCode> {
    let mut cfg = super::flags::load_gateway(args.config, args.sets, args.allow)?;
    let i = &cfg.control.identification;
    if i.amplitude.abs() > cfg.control.limits.max_correction {
        bail!(
            "control.identification.amplitude = {} mm: must be within ±control.limits.max_correction = {} mm",
            i.amplitude,
            cfg.control.limits.max_correction
        );
    }
    if let Some(w) = towards_surface(i) {
        eprintln!("identify: warning: {w}");
    }
    let (estimate, records, how) = match args.lockstep {
        Some(path) => {
            let s = forcegate::sim::scenario::Scenario::load(path, args.lockstep_sets)?;
            // The simulated robot has no address on the cell's network: `--allow`
            // (checked above) applies to a served run.
            cfg.rsi.allow.clear();
            let out = forcegate::sim::commissioning::run(&s, &cfg)?;
            if let Some(r) = out.stopped {
                bail!("the mock KR C2 stopped RSI: {r}");
            }
            (
                out.estimate,
                out.records,
                format!("lockstep on {}", path.display()),
            )
        }
        None => {
            if args.sensor.is_some() {
                cfg.sensor.address = args.sensor;
            }
            let rsi = match args
                .rsi_config
                .clone()
                .or_else(|| cfg.rsi.ethernet_config.clone())
            {
                Some(p) => RsiConfig::load(&p)?,
                None => bail!(
                    "no controller Ethernet config: pass --rsi-config or set rsi.ethernet_config"
                ),
            };
            let (e, n) = served(&mut cfg, &rsi, args.listen, stop)?;
            (e, n, "served".to_string())
        }
    };
    let r = report(&cfg, &estimate, records);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        print_text(&cfg, &r, &how);
    }
    Ok(if r.cell.is_some() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// Serves the move until the robot has run it (robot time), then stops.
fn served(
    cfg: &mut GatewayConfig,
    rsi: &RsiConfig,
    listen: Option<SocketAddr>,
    stop: Shutdown,
) -> Result<(CellEstimate, u64)> {
    let h = cfg.rsi.cycle.as_secs_f64();
    let n = forcegate::ident::direction::direction(&cfg.control);
    cfg.script = commissioning::script(&cfg.control.identification, n, h);
    let end = cfg.control.identification.duration + forcegate::sim::commissioning::TAIL;
    let (producer, mut consumer) = rtrb::RingBuffer::<CycleRecord>::new(4096);
    let dropped = Arc::new(AtomicU64::new(0));
    let attach = Attachments {
        cycle_records: Some((producer, dropped.clone())),
        ..Attachments::default()
    };
    let mut gw =
        Gateway::start_with(cfg, rsi, listen, &stop, attach).context("starting the gateway")?;
    let allowed = if cfg.rsi.allow.is_empty() {
        "the first sender (no rsi.allow / --allow)".to_string()
    } else {
        cfg.rsi
            .allow
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join(", ")
    };
    eprintln!(
        "identify: serving the commissioning move on {} ({:?}) to {allowed}; start RSI on the controller (Ctrl-C stops)",
        gw.local_addr(),
        rsi.protocol
    );
    let mut est = RecordEstimator::new(&cfg.control, h);
    let started = Instant::now();
    let mut robot_time = 0.0f64;
    while !stop.is_stopped() && !gw.finished() {
        while let Ok(r) = consumer.pop() {
            est.feed(&r);
            robot_time = robot_time.max(r.output.t);
        }
        if robot_time >= end {
            break;
        }
        if est.records() == 0 && started.elapsed() > WAIT_FOR_CONTROLLER {
            bail!(
                "no telegram from the controller within {WAIT_FOR_CONTROLLER:?}, so nothing was identified: check that RSI runs on the controller, that it sends to {} and that its IP is in rsi.allow (--allow IP)",
                gw.local_addr()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    gw.request_stop();
    gw.join()?;
    while let Ok(r) = consumer.pop() {
        est.feed(&r);
    }
    let lost = dropped.load(Ordering::Relaxed);
    if lost > 0 {
        eprintln!("identify: warning: {lost} cycle records dropped (the fit skips the gaps)");
    }
    Ok((est.estimate(), est.records()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use forcegate::control::{IdentificationConfig, MoveShape};

    #[test]
    fn a_move_towards_the_surface_is_warned_about() {
        let steps = |amplitude| IdentificationConfig {
            amplitude,
            ..IdentificationConfig::default()
        };
        assert_eq!(towards_surface(&IdentificationConfig::default()), None);
        assert_eq!(towards_surface(&steps(-5.0)), None);
        let w = towards_surface(&steps(2.0)).unwrap();
        assert!(
            w.contains("= 2 mm moves 2 mm along n") && w.contains("towards the surface"),
            "{w}"
        );
        let chirp = IdentificationConfig {
            shape: MoveShape::Chirp,
            ..steps(-3.0)
        };
        let w = towards_surface(&chirp).unwrap();
        assert!(
            w.contains("±3 mm") && w.contains("whatever the amplitude's sign"),
            "{w}"
        );
    }

    #[test]
    fn nothing_identified_gives_a_reason_and_no_snippet() {
        let cfg = GatewayConfig::default();
        let none = CellEstimate::default();
        let r = report(&cfg, &none, 0);
        assert!(r.cell.is_none());
        let why = r.not_identified.unwrap();
        assert!(why.contains("no telegram was answered"), "{why}");
        assert!(why.contains("--allow IP"), "{why}");
        let r = report(&cfg, &none, 250);
        assert!(r.cell.is_none());
        let why = r.not_identified.unwrap();
        assert!(
            why.contains("over 250 telegrams identified neither"),
            "{why}"
        );
        let json = serde_json::to_value(report(&cfg, &none, 0)).unwrap();
        assert!(json["cell"].is_null(), "{json}");
    }

    #[test]
    fn the_stiffness_line_does_not_claim_free_space() {
        assert!(!STIFFNESS_NOT_ESTIMATED.contains("free space"));
        assert!(
            STIFFNESS_NOT_ESTIMATED.starts_with("not estimated: identify fits T_Rob and T_d only")
        );
    }
}
