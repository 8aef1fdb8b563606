//! What `forcegate analyze` needs from the analysis: the gateway's `[control]` section
//! mapped to the model, the pre-flight run on it, and the human table.
//!
//! Gain switching: the pre-flight is about the contact loop, the one that can go unstable
//! against the environment spring, so the contact gains (`d_contact`, `kp_contact`,
//! `ki_contact`) are analysed and the critical values are reported under their keys. The
//! free-space gains only set the approach speed. The setpoint is the final one (last
//! schedule entry, else the law's own value), which is what the steady state is about.

use std::fmt::Write as _;

use super::AnalysisError;
use super::cell::CellModel;
use super::critical::Side;
use super::loops::LawParams;
use super::preflight::{Preflight, preflight};
use crate::control::{ControlConfig, LawKind};

/// The setpoint in effect at the end of the schedule.
fn final_setpoint(cfg: &ControlConfig) -> f64 {
    cfg.schedule
        .last()
        .map_or_else(|| cfg.default_setpoint(), |p| p.setpoint)
}

/// Maps the gateway's control section to the model's parameters (contact gains, final
/// setpoint). Checks the section as the controller would.
pub fn law_params(cfg: &ControlConfig) -> Result<LawParams, AnalysisError> {
    cfg.validate()?;
    let r = final_setpoint(cfg);
    Ok(match cfg.law {
        LawKind::None => {
            return Err(AnalysisError::Unsupported {
                what: "control.law = \"none\" sends zero correction: there is no loop to analyse",
            });
        }
        LawKind::Stiffness => {
            let s = &cfg.stiffness;
            LawParams::Stiffness {
                c: s.c,
                tf1: s.filter_f1,
                tf2: s.filter_f2,
                tf3: s.filter_f3,
                x_d: r,
            }
        }
        LawKind::Damping => {
            let d = &cfg.damping;
            let dc = d.d_contact.unwrap_or(d.d);
            // Ẋ_cmd = (d·Ẋ_d − F)/d_c ≡ Ẋ' − F/d_c with Ẋ' = d·Ẋ_d/d_c: same loop, same F = d·Ẋ_d.
            LawParams::Damping {
                d: dc,
                velocity: d.d * r / dc,
            }
        }
        LawKind::Impedance => {
            let i = &cfg.impedance;
            LawParams::Impedance {
                m: i.m,
                d: i.d,
                c: i.c,
                x_d: r,
                velocity: 0.0,
            }
        }
        LawKind::ExplicitP => {
            let p = &cfg.explicit_p;
            LawParams::ExplicitP {
                kp: p.kp_contact.unwrap_or(p.kp),
                force: r,
            }
        }
        LawKind::ExplicitI => {
            let i = &cfg.explicit_i;
            let ki = i.ki_contact.unwrap_or(i.ki);
            if i.kp > 0.0 {
                LawParams::ExplicitPi {
                    ki,
                    kp: i.kp,
                    force: r,
                }
            } else {
                LawParams::ExplicitI { ki, force: r }
            }
        }
    })
}

/// The pre-flight of one force-controlled axis of per-axis mode.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AxisPreflight {
    /// X Y Z A B C.
    pub axis: &'static str,
    /// The law the axis runs (`damping`, …, or `torque`).
    pub law: &'static str,
    /// The discrete loop is stable; `None`: not analysed (see `note`).
    pub stable_discrete: Option<bool>,
    /// Largest pole magnitude of the discrete loop.
    pub spectral_radius: Option<f64>,
    /// Phase margin of the discrete loop, deg.
    pub phase_margin_deg: Option<f64>,
    /// What the numbers are on, or why there are none.
    pub note: String,
}

impl AxisPreflight {
    /// One line for the pre-flight's warnings.
    pub fn summary(&self) -> String {
        let margin = self
            .phase_margin_deg
            .map_or_else(|| "none".into(), |m| format!("{m:.1}°"));
        match (self.stable_discrete, self.spectral_radius) {
            (Some(s), Some(r)) => format!(
                "axis {} ({}): {}, |z| = {r:.6}, phase margin {margin} — {}",
                self.axis,
                self.law,
                if s { "stable" } else { "UNSTABLE" },
                self.note
            ),
            _ => format!(
                "axis {} ({}): not analysed — {}",
                self.axis, self.law, self.note
            ),
        }
    }
}

/// Every force-controlled axis of per-axis mode (`control.axes`), each as its
/// own 1-D loop on the cell: X Y Z with their own law parameters
/// (`control.per_axis`) on `[cell]`; A B C with the torque law, which is the
/// explicit (P)I law with `k_i = 1/d_rot`, `k_p = lead/d_rot` (the same
/// discrete steps, `control::torque`), on a contact of rotational stiffness
/// `control.per_axis.<axis>.torque.stiffness` with the cell's robot lag and
/// dead time. Empty outside per-axis mode.
pub fn analyze_axes(
    cfg: &ControlConfig,
    expected: &CellModel,
    cell: &CellModel,
) -> Result<Vec<AxisPreflight>, AnalysisError> {
    use crate::control::config::AXIS_NAMES;
    let Some(sel) = cfg.axes else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for (k, axis) in AXIS_NAMES.iter().enumerate() {
        if !sel[k] {
            continue;
        }
        if k < 3 {
            let (mut c, _) = cfg.for_axis(k);
            c.axes = None;
            c.frame = crate::control::TaskFrame::Base;
            c.turn_about = crate::control::TurnAbout::Tcp;
            c.per_axis.clear();
            c.limits.per_axis.clear();
            c.selection_source = None;
            c.target_sources.clear();
            let p = analyze_on(&c, expected, cell)?;
            out.push(AxisPreflight {
                axis,
                law: c.law.name(),
                stable_discrete: Some(p.stable_discrete),
                spectral_radius: Some(p.spectral_radius),
                phase_margin_deg: p.phase_margin_discrete_deg,
                note: format!("on c_E = {} N/mm", crate::units::number(cell.c_e)),
            });
            continue;
        }
        let Some(t) = cfg.per_axis.get(*axis).and_then(|o| o.torque.as_ref()) else {
            continue;
        };
        let Some(stiffness) = t.stiffness else {
            out.push(AxisPreflight {
                axis,
                law: "torque",
                stable_discrete: None,
                spectral_radius: None,
                phase_margin_deg: None,
                note: format!(
                    "set control.per_axis.{axis}.torque.stiffness (N·m/deg; a flat face of radius r on c_E: c_E·r²/4)"
                ),
            });
            continue;
        };
        let ki = 1.0 / t.d;
        let law = if t.lead > 0.0 {
            LawParams::ExplicitPi {
                ki,
                kp: t.lead / t.d,
                force: t.torque,
            }
        } else {
            LawParams::ExplicitI {
                ki,
                force: t.torque,
            }
        };
        let rot = CellModel {
            c_e: stiffness,
            ..*cell
        };
        let p = super::preflight(&rot, &law)?;
        out.push(AxisPreflight {
            axis,
            law: "torque",
            stable_discrete: Some(p.stable_discrete),
            spectral_radius: Some(p.spectral_radius),
            phase_margin_deg: p.phase_margin_discrete_deg,
            note: format!(
                "on K = {} N·m/deg, T_Rob = {} s, T_d = {} ms",
                crate::units::number(stiffness),
                crate::units::number(cell.t_rob),
                crate::units::number(cell.t_d * 1e3)
            ),
        });
    }
    Ok(out)
}

/// Config key of the gain the model's parameter stands for.
fn config_key(cfg: &ControlConfig, name: &'static str) -> &'static str {
    match name {
        "control.damping.d" if cfg.damping.d_contact.is_some() => "control.damping.d_contact",
        "control.explicit_p.kp" if cfg.explicit_p.kp_contact.is_some() => {
            "control.explicit_p.kp_contact"
        }
        "control.explicit_i.ki" if cfg.explicit_i.ki_contact.is_some() => {
            "control.explicit_i.ki_contact"
        }
        other => other,
    }
}

/// The pre-flight of the configured law on `cell`, with critical values named by the
/// config keys that set them and notes on what the linear model leaves out.
pub fn analyze(cfg: &ControlConfig, cell: &CellModel) -> Result<Preflight, AnalysisError> {
    analyze_on(cfg, cell, cell)
}

/// With `control.adaptive`, the contact gain the adaptive law designs for `cell`
/// (`expected` is the configured `[cell]`: the stiffness law's target system
/// stiffness, eq. 11, comes from it); otherwise the configured gain. Returns the law
/// as analysed and, when adapted, the design.
pub fn contact_law(
    cfg: &ControlConfig,
    expected: &CellModel,
    cell: &CellModel,
) -> Result<(LawParams, Option<super::adaptive::GainDesign>), AnalysisError> {
    let law = law_params(cfg)?;
    if !cfg.adaptive {
        return Ok((law, None));
    }
    let Some(adapter) = super::adaptive::Adapter::new(
        law,
        cfg.adaptation.phase_margin,
        cfg.adaptation.threshold,
        cfg.adaptation.time_constant,
        cfg.adaptation.max_ratio,
        stiffness_target(&law, expected),
    ) else {
        return Err(AnalysisError::Unsupported {
            what: "control.adaptive for this law (damping, explicit I and stiffness only)",
        });
    };
    let mut adapter = adapter;
    adapter.update(cell, 0.0);
    let design = adapter.design();
    Ok(match design {
        Some(d) => (super::adaptive::with_gain(&law, d.gain), Some(d)),
        None => (law, None),
    })
}

/// Stiffness law: the system stiffness `c_C = c_E·c/(c_E + c)` (eq. 11) the
/// configured `c` gives on the expected cell, which eq. (13) keeps on others.
pub(crate) fn stiffness_target(law: &LawParams, expected: &CellModel) -> Option<f64> {
    match *law {
        LawParams::Stiffness { c, .. } => Some(expected.c_e * c / (expected.c_e + c)),
        _ => None,
    }
}

/// [`analyze`] on `cell` (e.g. an identified one, `analyze --identified`), with the
/// configured `[cell]` as `expected` (see [`contact_law`]).
pub fn analyze_on(
    cfg: &ControlConfig,
    expected: &CellModel,
    cell: &CellModel,
) -> Result<Preflight, AnalysisError> {
    let (law, design) = contact_law(cfg, expected, cell)?;
    let mut p = preflight(cell, &law)?;
    if let (Some(d), Some(g)) = (design, super::adaptive_gain_key(cfg.law)) {
        p.warnings.push(format!(
            "adaptive: {g} = {:.5} designed for a {}° phase margin at the cycle on this cell{}",
            d.gain,
            cfg.adaptation.phase_margin,
            if d.limited {
                " (limited: control.adaptation.max_ratio, or for stiffness c_E ≤ c_C so eq. 13 has no solution)"
            } else {
                ""
            }
        ));
    }
    for c in &mut p.critical {
        let key = config_key(cfg, c.name);
        if key != c.name {
            for w in &mut p.warnings {
                *w = w.replace(&format!("{} =", c.name), &format!("{key} ="));
            }
            c.name = key;
        }
    }
    let switching = match cfg.law {
        LawKind::Damping => cfg.damping.d_free.is_some() || cfg.damping.d_contact.is_some(),
        LawKind::ExplicitP => {
            cfg.explicit_p.kp_free.is_some() || cfg.explicit_p.kp_contact.is_some()
        }
        LawKind::ExplicitI => {
            cfg.explicit_i.ki_free.is_some() || cfg.explicit_i.ki_contact.is_some()
        }
        _ => false,
    };
    if switching {
        p.warnings.push(
            "gain switching: the contact gain is analysed; the free-space gain only sets the approach"
                .into(),
        );
    }
    if cfg.axes.is_some() {
        for a in analyze_axes(cfg, expected, cell)? {
            p.warnings.push(a.summary());
            if a.stable_discrete == Some(false) {
                p.stable_discrete = false;
            }
        }
    }
    if !cfg.schedule.is_empty() {
        p.warnings.push(format!(
            "setpoint: the final schedule value {} is used for the steady state",
            final_setpoint(cfg)
        ));
    }
    Ok(p)
}

fn opt(v: Option<f64>, digits: usize, unit: &str) -> String {
    v.map_or_else(|| "none".to_string(), |x| format!("{x:.digits$} {unit}"))
}

fn yes_no(b: bool) -> &'static str {
    if b { "stable" } else { "UNSTABLE" }
}

/// The human-readable pre-flight table.
pub fn render_text(p: &Preflight) -> String {
    let mut s = String::new();
    let c = &p.cell;
    let _ = writeln!(s, "law              {}", p.law);
    let _ = writeln!(
        s,
        "cell             c_E = {} N/mm, T_Rob = {} s, T_d = {} ms, cycle {} ms",
        crate::units::number(c.c_e),
        crate::units::number(c.t_rob),
        crate::units::number(c.t_d * 1e3),
        crate::units::number(c.cycle * 1e3)
    );
    let _ = writeln!(
        s,
        "stability        discrete ({} ms cycle): {}   continuous: {}",
        c.cycle * 1e3,
        yes_no(p.stable_discrete),
        yes_no(p.stable_continuous)
    );
    let _ = writeln!(
        s,
        "largest pole     |z| = {:.6} (stable below 1)",
        p.spectral_radius
    );
    let _ = writeln!(
        s,
        "margins (cont.)  gain {} at {}, phase {} at {}, delay {}",
        opt(p.gain_margin_db, 1, "dB"),
        opt(p.phase_crossover_rad_s, 2, "rad/s"),
        opt(p.phase_margin_deg, 1, "°"),
        opt(p.gain_crossover_rad_s, 2, "rad/s"),
        opt(p.delay_margin_s.map(|d| d * 1e3), 1, "ms"),
    );
    let _ = writeln!(
        s,
        "margins (disc.)  gain {}, phase {}",
        opt(p.gain_margin_discrete_db, 1, "dB"),
        opt(p.phase_margin_discrete_deg, 1, "°"),
    );
    if !p.critical.is_empty() {
        let _ = writeln!(s, "critical parameters");
        let _ = writeln!(
            s,
            "  {:<32} {:>12} {:>16} {:>16}  {:<12} unit",
            "parameter", "current", "bound (discrete)", "(continuous)", "side"
        );
        for k in &p.critical {
            let side = match k.direction {
                Side::StableAbove => "stable above",
                Side::StableBelow => "stable below",
            };
            let b = |v: Option<f64>| v.map_or_else(|| "none".to_string(), |x| format!("{x:.5}"));
            let _ = writeln!(
                s,
                "  {:<32} {:>12} {:>16} {:>16}  {:<12} {}",
                k.name,
                k.current,
                b(k.value),
                b(k.continuous),
                side,
                k.unit
            );
        }
    }
    let _ = writeln!(
        s,
        "steady state     {} ({})",
        opt(p.steady_state_force, 2, "N"),
        p.steady_state_basis
    );
    if p.warnings.is_empty() {
        let _ = writeln!(s, "warnings         none");
    } else {
        let _ = writeln!(s, "warnings");
        for w in &p.warnings {
            let _ = writeln!(s, "  - {w}");
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::SchedulePoint;

    #[test]
    fn maps_contact_gains_and_final_setpoint() {
        let mut cfg = ControlConfig {
            law: LawKind::Damping,
            ..Default::default()
        };
        cfg.damping.d_contact = Some(10.0);
        cfg.damping.d_free = Some(1.0);
        let LawParams::Damping { d, velocity } = law_params(&cfg).unwrap() else {
            panic!("not damping")
        };
        assert_eq!(d, 10.0);
        assert!(
            (d * velocity - 50.0).abs() < 1e-12,
            "F = d·Ẋ_d = 5·10 N kept"
        );
        let p = analyze(&cfg, &CellModel::default()).unwrap();
        assert_eq!(p.critical[0].name, "control.damping.d_contact");
        assert_eq!(p.steady_state_force, Some(50.0));

        let mut cfg = ControlConfig {
            law: LawKind::ExplicitI,
            ..Default::default()
        };
        cfg.explicit_i.kp = 0.01;
        cfg.schedule = vec![SchedulePoint {
            at: 1.0,
            setpoint: 30.0,
            ramp: true,
        }];
        assert_eq!(
            law_params(&cfg).unwrap(),
            LawParams::ExplicitPi {
                ki: 0.1,
                kp: 0.01,
                force: 30.0
            }
        );
    }

    #[test]
    fn rejects_none_and_invalid_sections() {
        assert!(law_params(&ControlConfig::default()).is_err());
        let mut cfg = ControlConfig {
            law: LawKind::Damping,
            ..Default::default()
        };
        cfg.damping.d = -1.0;
        let e = law_params(&cfg).unwrap_err();
        assert!(e.to_string().contains("control.damping.d"), "{e}");
    }

    #[test]
    fn text_names_verdicts_bounds_and_force() {
        let cfg = ControlConfig {
            law: LawKind::Damping,
            ..Default::default()
        };
        let t = render_text(&analyze(&cfg, &CellModel::default()).unwrap());
        assert!(t.contains("discrete (12 ms cycle): stable"), "{t}");
        assert!(t.contains("control.damping.d"), "{t}");
        assert!(t.contains("50.00 N"), "{t}");
    }
}
