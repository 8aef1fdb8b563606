//! `forcegate report RECORDING.mcap… [--json] [--plot DIR]`: the metrics and
//! health of recorded runs, also of files a crash cut short.
//!
//! Bad input is one line on stderr naming the file and byte offset, exit 1.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};

use forcegate::record::report::{self, Report, RunReport};
use forcegate::report::figures::RunTraces;

use super::flags::ReportArgs;

/// `forcegate report`.
#[derive(Debug, clap::Args)]
pub struct ReportCmdArgs {
    /// Recordings (`forcegate-*.mcap`, or any `--record` file).
    #[arg(required = true, value_name = "RECORDING.mcap")]
    pub files: Vec<PathBuf>,
    /// `--json` (one run: the `experiment --json` metrics plus `health`; several
    /// runs: `{"runs": [...]}` of those), `--plot DIR`.
    #[command(flatten)]
    pub out: ReportArgs,
}

/// Runs the command.
pub fn run(a: ReportCmdArgs) -> Result<ExitCode> {
    let (files, json, plot_dir) = (&a.files, a.out.json, a.out.plot.as_deref());
    let report = match report::read(files) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("forcegate report: {}", forcegate::error_chain(&e));
            return Ok(ExitCode::from(1));
        }
    };
    for w in &report.warnings {
        eprintln!("forcegate report: warning: {w}");
    }
    for run in &report.runs {
        for f in &run.health.files {
            if let Some(note) = f.recovery_note() {
                eprintln!("forcegate report: {note}");
            }
        }
        for w in &run.health.warnings {
            eprintln!("forcegate report: warning: {}: {w}", run.name);
        }
    }
    if let Some(dir) = plot_dir {
        for f in write_plots(dir, &report)? {
            eprintln!("wrote {}", f.display());
        }
    }
    if json {
        #[derive(serde::Serialize)]
        struct Runs<'a> {
            runs: &'a [RunReport],
        }
        let doc = match report.runs.as_slice() {
            [one] => serde_json::to_string_pretty(one)?,
            runs => serde_json::to_string_pretty(&Runs { runs })?,
        };
        println!("{doc}");
    } else {
        for run in &report.runs {
            print_run(run);
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn write_plots(dir: &Path, report: &Report) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut out = Vec::new();
    for run in &report.runs {
        let name = if report.runs.len() > 1 {
            format!("{}-session{}", run.name, run.health.session)
        } else {
            run.name.clone()
        };
        let col = |f: fn(&report::ControlRow) -> f64| run.rows.iter().map(f).collect::<Vec<f64>>();
        let (t, force, setpoint) = (col(|r| r.t), col(|r| r.force), col(|r| r.setpoint));
        let (position, correction) = (col(|r| r.position), col(|r| r.correction));
        let target = col(|r| r.target_force);
        let control = run.control();
        let traces = RunTraces {
            title: name.clone(),
            control: &control,
            t: &t,
            force: vec![("measured F", &force)],
            setpoint: &setpoint,
            position: &position,
            correction: &correction,
            contact_s: run.metrics.as_ref().and_then(|m| m.time_to_contact_s),
            stops: run
                .health
                .safety_stops
                .iter()
                .map(|s| (s.t_s, s.reason.clone()))
                .collect(),
        };
        out.extend(super::sim::write_run(
            dir,
            &name,
            &[
                "t_s",
                "force_n",
                "setpoint",
                "target_force_n",
                "position_mm",
                "correction_mm",
            ],
            &[&t, &force, &setpoint, &target, &position, &correction],
            &traces,
        )?);
    }
    Ok(out)
}

/// The turnaround row: "n/a" when nothing was measured, never 0.0 µs: a robot-side
/// `sim` recording has no `/gateway/timing`, and a lockstep one (`experiment`) stamps
/// every reply 0 ns (no clock is read; a measured turnaround is never 0).
fn turnaround(t: &forcegate::record::report::TurnaroundStats) -> String {
    if t.count == 0 {
        "n/a (not measured: a lockstep run, the robot side of sim, or no /gateway/timing)".into()
    } else {
        format!(
            "{:.1} / {:.1} / {:.1} µs ({} replies)",
            t.p50_us, t.p99_us, t.max_us, t.count
        )
    }
}

fn row(label: &str, value: String) {
    println!("  {label:<28} {value}");
}

fn print_run(run: &RunReport) {
    let h = &run.health;
    // A sim recording is the robot side: the law ran in the gateway, which sim does
    // not know; the name recorded is the scenario's.
    let law = if h.source == "sim" {
        format!(
            "{} (the scenario's; the gateway's law is not recorded by sim)",
            run.law
        )
    } else {
        run.law.clone()
    };
    println!(
        "report {} — law {} ({}, session {}, {} → {})",
        run.name,
        law,
        h.source,
        h.session,
        h.start.as_deref().unwrap_or("?"),
        h.end.as_deref().unwrap_or("?")
    );
    match &run.metrics {
        Some(m) => {
            row("stable", if m.stable { "yes" } else { "NO" }.into());
            row(
                "time to contact",
                m.time_to_contact_s
                    .map_or("never".into(), |t| format!("{t:.3} s")),
            );
            row("peak force", format!("{:.2} N", m.peak_force_n));
            row("final force", format!("{:.2} N", m.final_force_n));
            super::experiment::print_segments(&m.segments);
            // From the tool's measured motion along the surface (RIst), not the program's.
            if let Some(p) = &m.pass {
                println!("  {} (measured motion)", p.summary());
            }
        }
        None => row("metrics", "none (no force trace)".into()),
    }
    if let Some(id) = &run.identification {
        let v = |x: &forcegate::record::message::IdentifiedValue, scale, decimals, unit| {
            forcegate::ident::describe(x.estimated(), scale, decimals, unit)
        };
        row(
            "identified (T_Rob, T_d, c_E)",
            format!(
                "{}, {}, {}",
                v(&id.t_rob, 1e3, 1, "ms"),
                v(&id.t_d, 1e3, 1, "ms"),
                v(&id.c_e, 1.0, 2, "N/mm")
            ),
        );
    }
    println!("  health");
    row("telegrams answered", h.telegrams.to_string());
    row("late replies", h.late.to_string());
    row(
        "gaps (missed telegrams)",
        format!("{} ({})", h.gaps, h.missed),
    );
    row(
        "duplicates / stale / provisional",
        format!("{} / {} / {}", h.duplicates, h.stale, h.provisional),
    );
    row("restarts before this session", h.restarts.to_string());
    row("turnaround p50 / p99 / max", turnaround(&h.turnaround));
    let s = &h.sensor;
    row(
        "sensor samples / missing",
        format!(
            "{} / {} (in {} gaps)",
            s.samples, s.missing, s.sequence_gaps
        ),
    );
    row(
        "sensor not usable",
        format!(
            "{} samples, {} cycles without force, {} outages",
            s.not_usable, s.cycles_without_force, s.outages
        ),
    );
    if h.safety_stops.is_empty() {
        row("safety stops", "none".into());
    }
    for stop in &h.safety_stops {
        row(
            "safety stop",
            format!(
                "{} at t = {:.3} s ({}), IPOC {}",
                stop.reason, stop.t_s, stop.time, stop.ipoc
            ),
        );
    }
    let d = &h.recorder_dropped;
    row(
        "recorder drops",
        format!(
            "{} cycle records, {} sensor samples, {} events",
            d.cycles, d.samples, d.events
        ),
    );
    for f in &h.files {
        row(
            "file",
            format!(
                "{} ({} bytes, {} messages, {})",
                f.path.display(),
                f.bytes,
                f.messages,
                f.state()
            ),
        );
    }
}
