//! `forcegate analyze`: pre-flight stability analysis of a gateway config's
//! law on the cell described by its `[cell]` section.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};

use forcegate::analysis::{CellModel, report};
use forcegate::config::GatewayConfig;
use forcegate::units::duration;

use super::flags::{ReportArgs, SetArgs};

/// `forcegate analyze`.
#[derive(Debug, clap::Args)]
pub struct AnalyzeArgs {
    /// Gateway config (TOML).
    #[arg(long)]
    pub config: PathBuf,
    /// `--json`, `--plot DIR` (Nyquist, Nichols and step-response CSV/SVG).
    #[command(flatten)]
    pub out: ReportArgs,
    #[command(flatten)]
    pub set: SetArgs,
    /// Analyse on the cell `forcegate identify --json` printed: its identified
    /// T_Rob and T_d replace `[cell]`'s, c_E too if identified (else `[cell]`'s, with a
    /// warning). Refused when T_Rob or T_d was not identified, or when identified at
    /// another cycle than rsi.cycle.
    #[arg(long, value_name = "FILE.json")]
    pub identified: Option<PathBuf>,
}

/// Runs the command; exit 1 when the loop would be unstable.
pub fn run(a: AnalyzeArgs) -> Result<ExitCode> {
    let (json, plot) = (a.out.json, a.out.plot.as_deref());
    let identified = a.identified.as_deref();
    let cfg = GatewayConfig::load(&a.config, &a.set.sets)?;
    if cfg.control.law == forcegate::control::LawKind::None {
        println!("law none: zero correction, no force loop to analyse");
        return Ok(ExitCode::SUCCESS);
    }
    let (cell, notes) = match identified {
        Some(path) => identified_cell(path, &cfg)?,
        None => (cfg.cell, Vec::new()),
    };
    let mut pre = report::analyze_on(&cfg.control, &cfg.cell, &cell)?;
    for n in notes.into_iter().rev() {
        eprintln!("analyze: warning: {n}");
        pre.warnings.insert(0, n);
    }
    if let Some(dir) = plot {
        let (law, _) = report::contact_law(&cfg.control, &cfg.cell, &cell)?;
        for f in forcegate::report::analysis_plots::write_plots(dir, &cell, &law)? {
            eprintln!("wrote {}", f.display());
        }
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&pre)?);
    } else {
        print!("{}", report::render_text(&pre));
    }
    Ok(if pre.stable_discrete {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// The cell of an `identify --json` document, checked against the config it is
/// analysed for; the strings are warnings to show.
fn identified_cell(path: &Path, cfg: &GatewayConfig) -> Result<(CellModel, Vec<String>)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let doc: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    identified_doc(&doc, cfg).with_context(|| path.display().to_string())
}

/// `confidence.identified` of an `identify --json` document.
#[derive(Debug, serde::Deserialize)]
struct Identified {
    time_constant: bool,
    dead_time: bool,
    stiffness: bool,
}

/// The `cell` of an `identify --json` document (the `[cell]` keys and units), using
/// only what was identified: refused when T_Rob or T_d was not (identify's own failure,
/// its cell then holds the prior), c_E from `cfg`'s `[cell]` when it was not (a
/// free-space move never identifies it), and refused when identified at another cycle
/// than `cfg` serves.
fn identified_doc(
    doc: &serde_json::Value,
    cfg: &GatewayConfig,
) -> Result<(CellModel, Vec<String>)> {
    let cell = doc
        .get("cell")
        .context("no \"cell\" object (the output of forcegate identify --json)")?;
    if cell.is_null() {
        // identify identified nothing (it exited 1) and says why.
        bail!(
            "the identification failed: \"cell\" is null: {}; run identify again, or analyse on [cell] without --identified",
            doc.get("not_identified")
                .and_then(|w| w.as_str())
                .unwrap_or("T_Rob and T_d were not identified")
        );
    }
    let mut cell: CellModel = serde_json::from_value(cell.clone()).context("cell")?;
    let mut notes = Vec::new();
    match doc.get("confidence").and_then(|c| c.get("identified")) {
        None => notes.push(
            "no confidence.identified (not forcegate identify --json output): every cell value is taken as measured"
                .into(),
        ),
        Some(v) => {
            let id: Identified =
                serde_json::from_value(v.clone()).context("confidence.identified")?;
            let missing: Vec<&str> = [
                (!id.time_constant).then_some("time_constant (T_Rob)"),
                (!id.dead_time).then_some("dead_time (T_d)"),
            ]
            .into_iter()
            .flatten()
            .collect();
            if !missing.is_empty() {
                bail!(
                    "the identification failed: {} not identified (confidence.identified), so its cell holds the prior, not a measurement; run identify again (a larger control.identification.amplitude, or a chirp), or analyse on [cell] without --identified",
                    missing.join(" and ")
                );
            }
            if !id.stiffness {
                notes.push(format!(
                    "c_E was not identified (confidence.identified.stiffness = false): analysing with [cell] stiffness = {} N/mm of the config, not the file's {} N/mm",
                    cfg.cell.c_e, cell.c_e
                ));
                cell.c_e = cfg.cell.c_e;
            }
        }
    }
    let served = cfg.rsi.cycle.as_secs_f64();
    if (cell.cycle - served).abs() > 1e-9 {
        bail!(
            "identified at cycle {} but the config serves rsi.cycle = {}: T_d and the discrete loop belong to the cycle they were measured at; identify at {} or analyse with --set rsi.cycle={}",
            duration::format_seconds(cell.cycle),
            duration::format_seconds(served),
            duration::format_seconds(served),
            duration::format_seconds(cell.cycle)
        );
    }
    Ok((cell, notes))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(text: &str) -> serde_json::Value {
        serde_json::from_str(text).unwrap()
    }

    const CELL: &str =
        r#""cell":{"stiffness":50,"time_constant":"350ms","dead_time":"48ms","cycle":"12ms"}"#;

    fn identified(t: bool, d: bool, s: bool) -> serde_json::Value {
        doc(&format!(
            r#"{{{CELL},"confidence":{{"identified":{{"time_constant":{t},"dead_time":{d},"stiffness":{s}}}}}}}"#
        ))
    }

    #[test]
    fn a_failed_identification_is_refused_naming_what_was_not_identified() {
        let cfg = GatewayConfig::default();
        let e = format!(
            "{:#}",
            identified_doc(&identified(false, false, false), &cfg).unwrap_err()
        );
        assert!(
            e.contains("time_constant (T_Rob) and dead_time (T_d) not identified"),
            "{e}"
        );
        let e = format!(
            "{:#}",
            identified_doc(&identified(true, false, false), &cfg).unwrap_err()
        );
        assert!(e.contains(": dead_time (T_d) not identified"), "{e}");
    }

    #[test]
    fn identifys_null_cell_is_refused_with_its_reason() {
        // What identify --json prints when nothing was identified.
        let d = doc(
            r#"{"cell":null,"not_identified":"no telegram was answered, so nothing was identified","confidence":{"identified":{"time_constant":false,"dead_time":false,"stiffness":false}}}"#,
        );
        let e = format!(
            "{:#}",
            identified_doc(&d, &GatewayConfig::default()).unwrap_err()
        );
        assert!(
            e.contains("\"cell\" is null: no telegram was answered"),
            "{e}"
        );
    }

    #[test]
    fn an_unidentified_stiffness_is_the_configs_with_a_warning() {
        let mut cfg = GatewayConfig::default();
        cfg.cell.c_e = 120.0;
        let (cell, notes) = identified_doc(&identified(true, true, false), &cfg).unwrap();
        assert_eq!((cell.c_e, cell.t_rob, cell.t_d), (120.0, 0.35, 0.048));
        assert_eq!(notes.len(), 1);
        assert!(
            notes[0].contains("stiffness = 120 N/mm of the config, not the file's 50"),
            "{}",
            notes[0]
        );
        let (cell, notes) = identified_doc(&identified(true, true, true), &cfg).unwrap();
        assert_eq!(cell.c_e, 50.0);
        assert!(notes.is_empty());
    }

    #[test]
    fn a_cell_without_confidence_is_taken_with_a_warning() {
        let (cell, notes) =
            identified_doc(&doc(&format!("{{{CELL}}}")), &GatewayConfig::default()).unwrap();
        assert_eq!(cell.c_e, 50.0);
        assert!(notes[0].contains("taken as measured"));
    }

    #[test]
    fn a_cell_identified_at_another_cycle_is_refused() {
        let mut cfg = GatewayConfig::default();
        cfg.rsi.cycle = std::time::Duration::from_millis(4);
        let e = format!(
            "{:#}",
            identified_doc(&identified(true, true, true), &cfg).unwrap_err()
        );
        assert!(
            e.contains("identified at cycle 12ms but the config serves rsi.cycle = 4ms"),
            "{e}"
        );
    }
}
