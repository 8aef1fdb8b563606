//! `forcegate experiment`: lockstep runs of a scenario, one or a sweep.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};

use std::time::Duration;

use forcegate::analysis::metrics::{ExperimentMetrics, SegmentMetrics};
use forcegate::config::GatewayConfig;
use forcegate::platform::clock;
use forcegate::record::{LockstepRecorder, Metadata, RecorderConfig};
use forcegate::report::figures::{Variant, sweep_figure};
use forcegate::report::plot;
use forcegate::sim::experiment::{self, Outcome};
use forcegate::sim::scenario::Scenario;

use super::flags::{ReportArgs, SetArgs};

/// A parsed `--sweep KEY=A..B:N`.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// The argument as given (what errors name).
    pub spec: String,
    /// Dotted key.
    pub key: String,
    /// The values, A to B inclusive, N of them (seconds for a duration key).
    pub values: Vec<f64>,
    /// Whether the key is a duration (values are written with a unit).
    pub duration: bool,
}

/// `forcegate experiment`.
#[derive(Debug, clap::Args)]
pub struct ExperimentArgs {
    /// Scenario (TOML), e.g. rsi_configs/scenarios/fig10_stiffness_steps.toml.
    pub scenario: PathBuf,
    /// `--json`, `--plot DIR` (force, position, correction CSV/SVG).
    #[command(flatten)]
    pub out: ReportArgs,
    #[command(flatten)]
    pub set: SetArgs,
    /// Run this gateway config (TOML, e.g. your cell.toml) in lockstep instead of the
    /// scenario's [control]: its law, setpoint, limits, [cell] and sensor processing, in
    /// the scenario's world and robot. With it, --set control.*, cell.* and rsi.* keys
    /// write the config; the others the scenario.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Sweep one key: KEY=A..B:N (N values; A and B both numbers, or both durations
    /// such as 0ms..100ms), with a progress bar and a summary table.
    #[arg(long, value_name = "KEY=A..B:N")]
    pub sweep: Option<String>,
    /// Record the run as MCAP into FILE (log_time from simulated time; its directory
    /// must exist; an existing FILE needs --force).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Let --record replace an existing FILE (without it an existing file is refused).
    #[arg(long, requires = "record")]
    pub force: bool,
}

/// Parses `KEY=A..B:N` (N ≥ 2 evenly spaced values from A to B; A and B both plain
/// numbers, or both durations with a unit, which sweep a duration key).
pub fn parse_sweep(arg: &str) -> Result<Sweep> {
    let usage = || {
        format!(
            "--sweep {arg:?}: expected KEY=A..B:N, e.g. control.damping.d=2..10:9 or robot.dead_time=0ms..60ms:6"
        )
    };
    let (key, range) = arg.split_once('=').with_context(usage)?;
    let (span, n) = range.rsplit_once(':').with_context(usage)?;
    let (a, b) = span.split_once("..").with_context(usage)?;
    let n: usize = n.trim().parse().with_context(usage)?;
    let (a, b, unit) = match (a.trim().parse::<f64>(), b.trim().parse::<f64>()) {
        (Ok(a), Ok(b)) => (a, b, false),
        _ => {
            let d = |s: &str| forcegate::units::duration::parse(s).map(|d| d.as_secs_f64());
            (
                d(a).ok().with_context(usage)?,
                d(b).ok().with_context(usage)?,
                true,
            )
        }
    };
    if key.trim().is_empty() || !(a.is_finite() && b.is_finite()) || !(2..=1000).contains(&n) {
        bail!("{}; N must be 2..=1000", usage());
    }
    let values = (0..n)
        .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
        .collect();
    Ok(Sweep {
        spec: arg.to_string(),
        key: key.trim().to_string(),
        values,
        duration: unit,
    })
}

impl Sweep {
    /// The `--set` argument for one value of the sweep.
    pub fn set(&self, v: f64) -> String {
        if self.duration {
            // Whole nanoseconds, written with a unit as every duration is.
            format!("{}={}ns", self.key, (v * 1e9).round() as u64)
        } else if v.fract() == 0.0 && v.abs() < 1e15 {
            // An integer as TOML writes it (integer keys accept it; float keys too).
            format!("{}={}", self.key, v as i64)
        } else {
            // A TOML float, never a 300-digit decimal: `{:?}` is the shortest
            // round-trip form with a `.` or an exponent (`1e300`, `0.5`).
            format!("{}={v:?}", self.key)
        }
    }
}

/// Runs the command.
pub fn run(a: ExperimentArgs) -> Result<ExitCode> {
    let (scenario, json, sets) = (a.scenario.as_path(), a.out.json, a.set.sets.as_slice());
    let plot = a.out.plot.as_deref();
    let record = a.record.as_deref();
    if let Some(spec) = &a.sweep {
        if record.is_some() {
            bail!("--record records one run: use it without --sweep");
        }
        if a.config.is_some() {
            bail!("--config runs one gateway config: use it without --sweep");
        }
        return run_sweep(scenario, json, plot, sets, &parse_sweep(spec)?);
    }
    let (scenario_sets, config_sets) = split_sets(sets, a.config.is_some());
    let mut s = Scenario::load(scenario, &scenario_sets)?;
    let own = match &a.config {
        None => None,
        Some(file) => Some(own_gateway(&mut s, file, &config_sets)?),
    };
    let (gw, rsi) = match own {
        Some((gw, rsi)) => (gw, rsi),
        None => (s.gateway_config(), None),
    };
    let outcome = match record {
        None => experiment::run_gateway(&s, rsi.as_ref(), &gw, None)?,
        Some(path) => run_recording(&s, &gw, rsi.as_ref(), path, a.force)?,
    };
    if let Some(dir) = plot {
        let files = super::sim::write_plots(
            dir,
            &s.name,
            &outcome.trace,
            &s.control,
            outcome.metrics.time_to_contact_s,
        )?;
        for f in files {
            eprintln!("wrote {}", f.display());
        }
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&outcome.metrics)?);
    } else {
        print_table(&s, &outcome, a.config.as_deref());
    }
    Ok(ExitCode::SUCCESS)
}

/// The `--set` arguments for the scenario and for the `--config` file: with a config,
/// keys under `control.`, `cell.` and `rsi.` are the gateway's.
fn split_sets(sets: &[String], config: bool) -> (Vec<String>, Vec<String>) {
    if !config {
        return (sets.to_vec(), Vec::new());
    }
    sets.iter().cloned().partition(|a| {
        let key = a.split('=').next().unwrap_or("").trim();
        !["control", "cell", "rsi"]
            .iter()
            .any(|s| key == *s || key.starts_with(&format!("{s}.")))
    })
}

/// Loads and validates the user's gateway config (offline, as `analyze` does) and makes
/// it the one the lockstep run serves; its Ethernet config too when it names one.
fn own_gateway(
    s: &mut Scenario,
    file: &Path,
    sets: &[String],
) -> Result<(GatewayConfig, Option<forcegate::rsi::config::RsiConfig>)> {
    let cfg = GatewayConfig::load(file, sets)?;
    let rsi = match &cfg.rsi.ethernet_config {
        Some(p) => Some(forcegate::rsi::config::RsiConfig::load(p)?),
        None => None,
    };
    let (gw, notes) = experiment::own_gateway(s, cfg);
    eprintln!(
        "experiment: running {} (its law, limits, [cell]) in lockstep on the world and robot of scenario {}",
        file.display(),
        s.name
    );
    for n in notes {
        eprintln!("experiment: note: {n}");
    }
    Ok((gw, rsi))
}

/// One lockstep run recorded into `path` (log_time from simulated time).
fn run_recording(
    s: &Scenario,
    gw: &GatewayConfig,
    rsi: Option<&forcegate::rsi::config::RsiConfig>,
    path: &Path,
    force: bool,
) -> Result<Outcome> {
    let cycle = Duration::from_secs_f64(s.robot.cycle);
    let cfg =
        RecorderConfig::for_simulation(path.to_path_buf(), &s.control, cycle).overwriting(force);
    let meta = Metadata {
        source: "experiment".into(),
        config_toml: toml::to_string(s).unwrap_or_default(),
        ethernet_xml: experiment::ETHERNET_CONFIG.into(),
        scenario: Some(s.name.clone()),
        sensor: "simulated".into(),
        ..Metadata::new("experiment", &GatewayConfig::default(), "")
    }
    // The analysis serve runs on the config that serves the scenario's law (its
    // `cell`, the gateway's prior); an experiment runs an unstable law anyway.
    .with_preflight(if super::preflight_stable(gw) {
        "stable"
    } else {
        "unstable (experiment runs it anyway)"
    });
    let mut recorder = LockstepRecorder::create(cfg, meta, clock::unix_now())?;
    let outcome = experiment::run_gateway(s, rsi, gw, Some(&mut recorder))?;
    let stats = recorder.finish()?;
    eprintln!(
        "recorded {} cycles, {} sensor samples, {} events to {}",
        stats.cycles,
        stats.samples,
        stats.events,
        path.display()
    );
    Ok(outcome)
}

fn print_table(s: &Scenario, o: &Outcome, config: Option<&Path>) {
    let m = &o.metrics;
    let from = config.map_or_else(
        || "the scenario's [control]".to_string(),
        |c| c.display().to_string(),
    );
    println!(
        "experiment {} — law {} from {from} ({} s robot time, lockstep)",
        m.scenario, m.law, s.duration
    );
    if !s.description.is_empty() {
        match config {
            // The description tells of the scenario's own law, not of this run's.
            Some(_) => println!("  scenario (world and robot): {}", s.description),
            None => println!("  {}", s.description),
        }
    }
    println!("  {:<24} {}", "stable", if m.stable { "yes" } else { "NO" });
    println!(
        "  {:<24} {}",
        "time to contact",
        m.time_to_contact_s
            .map_or("never".into(), |t| format!("{t:.3} s"))
    );
    println!("  {:<24} {:.2} N", "peak force", m.peak_force_n);
    println!("  {:<24} {:.2} N", "final force", m.final_force_n);
    if let Some(r) = &o.stopped {
        println!("  controller stopped RSI: {r}");
    }
    print_segments(&m.segments);
    if let Some(p) = &m.pass {
        println!("  {}", p.summary());
    } else if s.robot.path.is_some() {
        println!(
            "  pass: no metrics (law {} holds a position, not a force target)",
            m.law
        );
    }
}

/// The per-segment table of a run's metrics (`experiment`, `report`).
pub fn print_segments(segments: &[SegmentMetrics]) {
    println!(
        "  {:>8} {:>8} {:>10} {:>12} {:>10} {:>10} {:>10}",
        "start s", "end s", "setpoint", "steady N", "overshoot", "settle s", "p-p N"
    );
    for g in segments {
        println!(
            "  {:>8.2} {:>8.2} {:>10.3} {:>12.3} {:>9.1}% {:>10} {:>10.3}",
            g.start_s,
            g.end_s,
            g.setpoint,
            g.steady_state_force_n,
            g.overshoot_pct,
            g.settling_time_s.map_or("—".into(), |t| format!("{t:.3}")),
            g.oscillation_pp_n
        );
    }
}

fn run_sweep(
    scenario: &Path,
    json: bool,
    plot: Option<&Path>,
    sets: &[String],
    sweep: &Sweep,
) -> Result<ExitCode> {
    let bar = indicatif::ProgressBar::new(sweep.values.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut rows: Vec<(f64, ExperimentMetrics)> = Vec::new();
    let mut traces = Vec::new();
    let mut name = String::new();
    for &v in &sweep.values {
        bar.set_message(format!("{}={}", sweep.key, forcegate::units::number(v)));
        let s = Scenario::load_swept(scenario, sets, Some((&sweep.spec, &sweep.set(v))))?;
        let outcome = experiment::run(&s)?;
        rows.push((v, outcome.metrics));
        if plot.is_some() {
            let target: Vec<f64> = outcome
                .trace
                .setpoint
                .iter()
                .map(|sp| s.control.target_force(*sp).unwrap_or(f64::NAN))
                .collect();
            traces.push((v, outcome.trace, target));
        }
        name.clone_from(&s.name);
        bar.inc(1);
    }
    bar.finish_and_clear();
    if let Some(dir) = plot {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let variants: Vec<Variant<'_>> = traces
            .iter()
            .map(|(v, tr, target)| Variant {
                label: format!("{} = {}", sweep.key, trim_number(*v)),
                t: &tr.t,
                force: &tr.true_force,
                target: target
                    .iter()
                    .any(|x| x.is_finite())
                    .then_some(target.as_slice()),
            })
            .collect();
        let fig = sweep_figure(
            format!("{name}: step response, sweep of {}", sweep.key),
            &variants,
        );
        let path = dir.join(format!("{name}_sweep.svg"));
        plot::write(&path, &fig)?;
        eprintln!("wrote {}", path.display());
    }
    if json {
        let doc: Vec<_> = rows
            .iter()
            .map(|(v, m)| serde_json::json!({ "value": v, "metrics": m }))
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "key": sweep.key, "runs": doc }))?
        );
        return Ok(ExitCode::SUCCESS);
    }
    println!("sweep of {} over {} values", sweep.key, rows.len());
    println!(
        "  {:>12} {:>7} {:>10} {:>10} {:>12} {:>10} {:>10}",
        "value", "stable", "contact s", "peak N", "steady N", "settle s", "p-p N"
    );
    for (v, m) in &rows {
        let last = m.segments.last();
        println!(
            "  {:>12} {:>7} {:>10} {:>10.2} {:>12.3} {:>10} {:>10.3}",
            forcegate::units::fixed(*v, 4),
            if m.stable { "yes" } else { "NO" },
            m.time_to_contact_s
                .map_or("never".into(), |t| format!("{t:.3}")),
            m.peak_force_n,
            last.map_or(f64::NAN, |g| g.steady_state_force_n),
            last.and_then(|g| g.settling_time_s)
                .map_or("—".into(), |t| format!("{t:.3}")),
            last.map_or(f64::NAN, |g| g.oscillation_pp_n),
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// `5`, `2.5`, `0.333333` rather than `5.0` or `0.3333333333333333`.
fn trim_number(v: f64) -> String {
    if v.is_finite() && (v.abs() >= 1e9 || (v != 0.0 && v.abs() < 1e-6)) {
        return forcegate::units::number(v);
    }
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweep_syntax() {
        let s = parse_sweep("control.damping.d=2..10:5").unwrap();
        assert_eq!(s.key, "control.damping.d");
        assert_eq!(s.values, vec![2.0, 4.0, 6.0, 8.0, 10.0]);
        assert!(parse_sweep("x=1..2:1").is_err());
        assert!(parse_sweep("x=1..2").is_err());
        assert!(parse_sweep("=1..2:3").is_err());
        let d = parse_sweep("robot.dead_time=0ms..60ms:3").unwrap();
        assert_eq!(d.set(d.values[1]), "robot.dead_time=30000000ns");
        // Huge and tiny values stay TOML floats (not a 300-digit "string").
        let h = parse_sweep("cell.stiffness=1e-300..1e300:2").unwrap();
        assert_eq!(h.set(h.values[0]), "cell.stiffness=1e-300");
        assert_eq!(h.set(h.values[1]), "cell.stiffness=1e300");
        assert_eq!(h.set(2.5), "cell.stiffness=2.5");
        assert_eq!(h.set(4.0), "cell.stiffness=4");
        for v in [1e-300, 1e300, 2.5, 4.0, -1e20] {
            let (_, value) = forcegate::config::overrides::parse("--sweep", &h.set(v)).unwrap();
            assert_eq!(
                value.as_float().or(value.as_integer().map(|i| i as f64)),
                Some(v)
            );
        }
        assert!(parse_sweep("robot.dead_time=0ms..0.06:3").is_err());
    }
}
