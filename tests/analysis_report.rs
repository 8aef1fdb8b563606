//! `forcegate analyze` output: the config mapping, the JSON document, the text table and
//! the plot files.

use forcegate::analysis::report::{analyze, law_params, render_text};
use forcegate::analysis::{CellModel, LawParams};
use forcegate::control::{ControlConfig, LawKind};
use forcegate::report::analysis_plots::write_plots;

#[derive(serde::Deserialize)]
struct File {
    control: ControlConfig,
    #[serde(default)]
    cell: CellModel,
}

#[test]
fn gateway_sections_to_report() {
    let f: File = toml::from_str(
        r#"
[control]
law = "explicit_i"
[control.explicit_i]
ki = 0.1
force = 50.0
[cell]
stiffness = 82.0
time_constant = "500ms"
dead_time = "36ms"
cycle = "12ms"
"#,
    )
    .unwrap();
    assert_eq!(f.cell, CellModel::default());
    assert_eq!(
        law_params(&f.control).unwrap(),
        LawParams::ExplicitI {
            ki: 0.1,
            force: 50.0
        }
    );
    let p = analyze(&f.control, &f.cell).unwrap();
    let json = serde_json::to_value(&p).unwrap();
    assert_eq!(json["law"], "explicit_i");
    assert_eq!(json["stable_discrete"], true);
    assert_eq!(json["cell"]["dead_time"], "36ms");
    assert_eq!(json["params"]["law"], "explicit_i");
    assert_eq!(json["critical"][0]["name"], "control.explicit_i.ki");
    let ki = json["critical"][0]["value"].as_f64().unwrap();
    assert!(ki > 0.1 && ki < 0.4, "{ki}");
    let text = render_text(&p);
    assert!(
        text.contains("control.explicit_i.ki") && text.contains("50.00 N"),
        "{text}"
    );
}

#[test]
fn plots_are_written_as_csv_and_svg() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("analysis_plots");
    let cfg = ControlConfig {
        law: LawKind::Damping,
        ..Default::default()
    };
    let law = law_params(&cfg).unwrap();
    let files = write_plots(&dir, &CellModel::default(), &law).unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    for n in [
        "nyquist.csv",
        "nichols.csv",
        "step.csv",
        "nyquist.svg",
        "nichols.svg",
        "step.svg",
    ] {
        assert!(names.iter().any(|x| x == n), "{n} missing: {names:?}");
    }
    let step = std::fs::read_to_string(dir.join("step.csv")).unwrap();
    let mut lines = step.lines();
    assert_eq!(lines.next(), Some("t_s,force_n"));
    let last: Vec<f64> = lines
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert!((last[1] - 50.0).abs() < 1.0, "F = d·Ẋ_d: {last:?}");
    let nyq = std::fs::read_to_string(dir.join("nyquist.csv")).unwrap();
    assert!(nyq.lines().count() > 100);
    let svg = std::fs::read_to_string(dir.join("nyquist.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    // Not a directory: a clear error naming the path.
    let e = write_plots(&dir.join("step.csv"), &CellModel::default(), &law).unwrap_err();
    assert!(e.to_string().contains("step.csv"), "{e}");
}

/// Issue 20's plot fixes, in the SVG text: the margins `analyze` prints are drawn with
/// the same numbers, the Nichols phase axis spans the curve (not −800…0°), and the
/// continuous loop is drawn wide and pale under the discrete one.
#[test]
fn plots_draw_the_margins_on_fitted_axes_and_both_loops() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("analysis_plots_fixes");
    let cfg = ControlConfig {
        law: LawKind::Damping,
        ..Default::default()
    };
    let law = law_params(&cfg).unwrap();
    write_plots(&dir, &CellModel::default(), &law).unwrap();
    let printed = render_text(&analyze(&cfg, &CellModel::default()).unwrap());
    let nichols = std::fs::read_to_string(dir.join("nichols.svg")).unwrap();
    let nyquist = std::fs::read_to_string(dir.join("nyquist.svg")).unwrap();
    // The discrete margins as printed ("margins (disc.)  gain G dB, phase P °") are
    // the ones drawn.
    let line = printed
        .lines()
        .find(|l| l.starts_with("margins (disc.)"))
        .unwrap_or_else(|| panic!("{printed}"));
    let gain = line
        .split("gain ")
        .nth(1)
        .unwrap()
        .split(" dB")
        .next()
        .unwrap();
    let phase = line
        .split("phase ")
        .nth(1)
        .unwrap()
        .split(" °")
        .next()
        .unwrap();
    assert!(
        gain.parse::<f64>().is_ok() && phase.parse::<f64>().is_ok(),
        "{line}"
    );
    for svg in [&nichols, &nyquist] {
        assert!(
            svg.contains(&format!("phase margin {phase}° (discrete)")),
            "phase margin {phase} not drawn"
        );
        assert!(
            svg.contains(&format!("gain margin {gain} dB (discrete)")),
            "gain margin {gain} not drawn"
        );
        assert!(svg.contains("continuous (paper, Fig. 16): wide, pale"));
        // The wide band: a 7 px stroke; the discrete line on it: 2 px.
        assert!(
            svg.contains("stroke-width=\"7\""),
            "no wide continuous line"
        );
    }
    // The phase axis is fitted to the curve (about −220…−90° within ±40 dB): its
    // lowest tick is about −250°, not −800°.
    let ticks: Vec<f64> = nichols
        .split("<text")
        .skip(1)
        .filter_map(|t| t.split('>').nth(1)?.split('<').next()?.trim().parse().ok())
        .collect();
    let lowest = ticks.iter().copied().fold(f64::INFINITY, f64::min);
    assert!((-300.0..=-200.0).contains(&lowest), "phase ticks {ticks:?}");
    assert!(nyquist.contains("|L| = 1"), "unit circle");
}
