//! The figures of a run, shared by `experiment --plot`, `report --plot` and
//! `sim`: force, commanded-vs-actual position and lag panels over robot time, with the
//! setpoint and the law's target force as reference lines and the contact
//! instant and safety stops marked; and the step-response overlay of a sweep.

use crate::control::{ControlConfig, LawKind};
use crate::report::plot::{COLORS, CONTACT, Figure, Line, Marker, Panel, REFERENCE, STOP, Stroke};

/// One run's traces, sampled per cycle.
#[derive(Debug, Clone)]
pub struct RunTraces<'a> {
    /// Figure title (scenario or recording name).
    pub title: String,
    /// The law (decides where the setpoint goes and what the target force is).
    pub control: &'a ControlConfig,
    /// Robot time, s.
    pub t: &'a [f64],
    /// Force traces, N, with their legend text (e.g. true and measured F).
    pub force: Vec<(&'a str, &'a [f64])>,
    /// Setpoint in the law's unit.
    pub setpoint: &'a [f64],
    /// Position along n from the start pose, mm.
    pub position: &'a [f64],
    /// Total correction along n, mm.
    pub correction: &'a [f64],
    /// First contact, s.
    pub contact_s: Option<f64>,
    /// Safety stops: robot time and reason.
    pub stops: Vec<(f64, String)>,
}

/// The owned series a figure borrows (reference lines computed from the setpoint).
#[derive(Debug, Clone, Default)]
pub struct References {
    target: Vec<f64>,
    /// Commanded minus actual position along n, mm.
    lag: Vec<f64>,
}

/// Distinct values of a series, in order (at most `max`).
fn distinct(v: &[f64], max: usize) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    for &x in v.iter().filter(|x| x.is_finite()) {
        if out.last() != Some(&x) && !out.contains(&x) {
            out.push(x);
            if out.len() > max {
                break;
            }
        }
    }
    out
}

fn values_text(v: &[f64], unit: &str) -> String {
    let d = distinct(v, 4);
    let shown: Vec<String> = d.iter().take(4).map(|x| format!("{x}")).collect();
    let more = if d.len() > 4 { " …" } else { "" };
    format!("{}{more} {unit}", shown.join(" → "))
}

impl References {
    /// The target force of every sample.
    pub fn new(tr: &RunTraces<'_>) -> Self {
        Self {
            target: tr
                .setpoint
                .iter()
                .map(|s| tr.control.target_force(*s).unwrap_or(f64::NAN))
                .collect(),
            lag: tr
                .correction
                .iter()
                .zip(tr.position)
                .map(|(c, x)| c - x)
                .collect(),
        }
    }
}

/// The run's figure: force; commanded (the correction sent) and actual position along
/// n on one axis; and their difference, over robot time.
pub fn run_figure<'a>(tr: &RunTraces<'a>, refs: &'a References) -> Figure<'a> {
    let law = tr.control.law;
    let mut force = Panel {
        title: "contact force".into(),
        y_label: "F / N".into(),
        ..Panel::default()
    };
    // With two force traces (true and measured, often equal) the first is drawn wide
    // and pale under the second, so both stay visible.
    let several = tr.force.len() > 1;
    for (i, (label, y)) in tr.force.iter().enumerate() {
        force.lines.push(Line {
            label: (*label).to_string(),
            x: tr.t,
            y,
            color: COLORS.get(i).copied().unwrap_or(COLORS[0]),
            stroke: if several && i == 0 {
                Stroke::Wide
            } else {
                Stroke::Solid
            },
        });
    }
    // Commanded (the correction sent, from the start pose) and actual (RIst) position
    // along n on one axis: where the robot was told to be and where it was.
    let mut position = Panel {
        title: "position along the contact direction n from the start pose: commanded vs actual"
            .into(),
        y_label: "X / mm".into(),
        lines: vec![
            Line {
                label: "commanded ΔX (RKorr sent)".into(),
                x: tr.t,
                y: tr.correction,
                color: COLORS[3],
                stroke: Stroke::Solid,
            },
            Line {
                label: "actual X (RIst)".into(),
                x: tr.t,
                y: tr.position,
                color: COLORS[0],
                stroke: Stroke::Solid,
            },
        ],
        ..Panel::default()
    };
    match law {
        LawKind::ExplicitP | LawKind::ExplicitI => force.lines.push(Line {
            label: "setpoint F_d".into(),
            x: tr.t,
            y: tr.setpoint,
            color: REFERENCE,
            stroke: Stroke::Dashed,
        }),
        LawKind::Damping => {
            force.title = format!(
                "contact force (setpoint Ẋ_d = {})",
                values_text(tr.setpoint, "mm/s")
            );
            force.lines.push(Line {
                label: "target d·Ẋ_d".into(),
                x: tr.t,
                y: &refs.target,
                color: REFERENCE,
                stroke: Stroke::Dashed,
            });
        }
        LawKind::Stiffness | LawKind::Impedance => position.lines.push(Line {
            label: "setpoint X_d".into(),
            x: tr.t,
            y: tr.setpoint,
            color: REFERENCE,
            stroke: Stroke::Dashed,
        }),
        LawKind::None => {}
    }
    let correction = Panel {
        title: "commanded − actual position along n (the robot's lag)".into(),
        y_label: "ΔX − X / mm".into(),
        lines: vec![Line {
            label: "ΔX − X".into(),
            x: tr.t,
            y: &refs.lag,
            color: COLORS[4],
            stroke: Stroke::Solid,
        }],
        ..Panel::default()
    };
    let mut markers = Vec::new();
    if let Some(c) = tr.contact_s {
        markers.push(Marker {
            x: c,
            label: format!("contact at {c:.3} s"),
            color: CONTACT,
        });
    }
    for (t, reason) in &tr.stops {
        markers.push(Marker {
            x: *t,
            label: format!("safety stop: {reason}"),
            color: STOP,
        });
    }
    Figure {
        title: format!("{} — law {}", tr.title, law.name()),
        x_label: "robot time t / s".into(),
        x_range: None,
        panels: vec![force, position, correction],
        markers,
        size: None,
    }
}

/// One variant of a sweep.
#[derive(Debug, Clone)]
pub struct Variant<'a> {
    /// Legend text, e.g. `control.damping.d = 5`.
    pub label: String,
    /// Robot time, s.
    pub t: &'a [f64],
    /// Contact force, N.
    pub force: &'a [f64],
    /// The law's target force, N, if it defines one.
    pub target: Option<&'a [f64]>,
}

/// The step-response overlay of a sweep: one labelled line per value, and
/// the target force dashed (one grey line if the variants share it, else
/// one per variant in its colour).
pub fn sweep_figure<'a>(title: String, variants: &[Variant<'a>]) -> Figure<'a> {
    let mut panel = Panel {
        title: "contact force, one line per value".into(),
        y_label: "F / N".into(),
        ..Panel::default()
    };
    let color = |i: usize| COLORS.get(i % COLORS.len()).copied().unwrap_or(COLORS[0]);
    for (i, v) in variants.iter().enumerate() {
        panel.lines.push(Line {
            label: v.label.clone(),
            x: v.t,
            y: v.force,
            color: color(i),
            stroke: Stroke::Solid,
        });
    }
    let same = |a: &[f64], b: &[f64]| {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
    };
    let first = variants.first().and_then(|v| v.target.map(|t| (v.t, t)));
    let shared = first.filter(|(_, t0)| {
        variants
            .iter()
            .all(|v| v.target.is_some_and(|t| same(t, t0)))
    });
    if let Some((t, y)) = shared {
        panel.lines.push(Line {
            label: "target force".into(),
            x: t,
            y,
            color: REFERENCE,
            stroke: Stroke::Dashed,
        });
    } else {
        let mut labelled = false;
        for (i, v) in variants.iter().enumerate() {
            let Some(y) = v.target else { continue };
            panel.lines.push(Line {
                label: if labelled {
                    String::new()
                } else {
                    "target force (dashed, per value)".into()
                },
                x: v.t,
                y,
                color: color(i),
                stroke: Stroke::Dashed,
            });
            labelled = true;
        }
    }
    Figure {
        title,
        x_label: "robot time t / s".into(),
        x_range: None,
        panels: vec![panel],
        markers: Vec::new(),
        size: Some((960, 520)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commanded_and_actual_position_share_one_panel() {
        let control = ControlConfig {
            law: LawKind::Damping,
            ..ControlConfig::default()
        };
        let t = [0.0, 0.012, 0.024];
        let x = [0.0, 0.1, 0.3];
        let c = [0.1, 0.3, 0.4];
        let f = [0.0, 0.0, 1.0];
        let sp = [10.0; 3];
        let tr = RunTraces {
            title: "t".into(),
            control: &control,
            t: &t,
            force: vec![("true F", &f), ("measured F", &f)],
            setpoint: &sp,
            position: &x,
            correction: &c,
            contact_s: None,
            stops: Vec::new(),
        };
        let refs = References::new(&tr);
        let fig = run_figure(&tr, &refs);
        let labels: Vec<&str> = fig.panels[1]
            .lines
            .iter()
            .map(|l| l.label.as_str())
            .collect();
        assert_eq!(labels, ["commanded ΔX (RKorr sent)", "actual X (RIst)"]);
        let lag = fig.panels[2].lines[0].y;
        assert!(
            (lag[1] - 0.2).abs() < 1e-12 && (lag[2] - 0.1).abs() < 1e-12,
            "{lag:?}"
        );
        // Equal force traces stay both visible: the first wide under the second.
        assert_eq!(fig.panels[0].lines[0].stroke, Stroke::Wide);
        assert_eq!(fig.panels[0].lines[1].stroke, Stroke::Solid);
    }
}
