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

/// Issue 18: the pre-flight covers every force-controlled axis of per-axis
/// mode. The torque law with its lead equal to the robot's lag is the loop
/// `K/(d_rot·s)·e^{−s·T_d}` (the zero cancels the robot's pole): its
/// continuous phase margin is `90° − ω_c·T_d` at `ω_c = K/d_rot` — checked
/// against that formula, not against the code. A too small `d_rot` on one
/// axis makes the whole pre-flight unstable.
#[test]
fn the_pre_flight_covers_every_force_controlled_axis_and_the_torque_law() {
    use forcegate::analysis::preflight;
    use forcegate::analysis::report::{analyze_axes, analyze_on};
    #[derive(serde::Deserialize)]
    struct Gw {
        control: ControlConfig,
        cell: CellModel,
    }
    let text = std::fs::read_to_string("rsi_configs/gateway/align_flat_tool.toml").unwrap();
    let Gw { control, cell } = toml::from_str::<toml::Table>(&text)
        .map(|t| {
            let pick = |k: &str| toml::Value::Table(t[k].as_table().unwrap().clone());
            Gw {
                control: pick("control").try_into().unwrap(),
                cell: pick("cell").try_into().unwrap(),
            }
        })
        .unwrap();
    let axes = analyze_axes(&control, &cell, &cell).unwrap();
    let names: Vec<&str> = axes.iter().map(|a| a.axis).collect();
    assert_eq!(names, ["Z", "B", "C"]);
    assert!(
        axes.iter().all(|a| a.stable_discrete == Some(true)),
        "{axes:?}"
    );
    // The torque loop analytically.
    let t = control.per_axis["B"].torque.clone().unwrap();
    let k = t.stiffness.unwrap();
    let law = LawParams::ExplicitPi {
        ki: 1.0 / t.d,
        kp: t.lead / t.d,
        force: 0.0,
    };
    let p = preflight(&CellModel { c_e: k, ..cell }, &law).unwrap();
    let wc = k / t.d;
    let expected = 90.0 - (wc * cell.t_d).to_degrees();
    let pm = p.phase_margin_deg.unwrap();
    assert!((pm - expected).abs() < 0.5, "{pm} vs {expected}");
    assert!((p.gain_crossover_rad_s.unwrap() - wc).abs() < 0.02 * wc);
    // One unstable rotational axis: the pre-flight says so, naming it.
    let mut bad = control.clone();
    bad.per_axis
        .get_mut("B")
        .unwrap()
        .torque
        .as_mut()
        .unwrap()
        .d = 0.005;
    let p = analyze_on(&bad, &cell, &cell).unwrap();
    assert!(!p.stable_discrete);
    assert!(
        p.warnings
            .iter()
            .any(|w| w.starts_with("axis B (torque): UNSTABLE")),
        "{:?}",
        p.warnings
    );
    // Without its stiffness a rotational axis is named as not analysed.
    let mut unknown = control;
    unknown
        .per_axis
        .get_mut("C")
        .unwrap()
        .torque
        .as_mut()
        .unwrap()
        .stiffness = None;
    let axes = analyze_axes(&unknown, &cell, &cell).unwrap();
    assert!(axes[2].stable_discrete.is_none() && axes[2].note.contains("torque.stiffness"));
}
