//! Pre-flight stability report: everything `forcegate analyze` prints before
//! a law is allowed near the robot.
//!
//! Verdicts come from two models that answer different questions:
//! - continuous (eq. 9 with the paper's `L(s)`): Routh–Hurwitz without dead
//!   time, Nyquist with it; margins as a designer reads them;
//! - discrete at the cycle (exact ZOH plant, dead time as `z^{-d}`): what
//!   the lockstep simulation and the real loop do. This one decides
//!   `stable_discrete`, which the gateway should treat as authoritative.

use serde::Serialize;

use super::AnalysisError;
use super::critical::{self, CriticalParam, Side};
use super::discrete::{self, DiscretePlant, Pole};
use super::loops::{self, CellModel, LawParams};
use super::margins::{self, Margins};
use super::polynomial::routh_hurwitz;

/// Below this factor between a parameter and its critical value, warn.
pub const SAFETY_FACTOR: f64 = 1.5;
/// Recommended minimum gain margin, dB.
pub const MIN_GAIN_MARGIN_DB: f64 = 6.0;
/// Recommended minimum phase margin, degrees.
pub const MIN_PHASE_MARGIN_DEG: f64 = 30.0;

/// The pre-flight report of one law on one cell.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Preflight {
    /// The cell analysed.
    pub cell: CellModel,
    /// The law's parameters as analysed (contact gains).
    pub params: LawParams,
    /// Law name (`stiffness`, `damping`, `impedance`, `explicit_p`, `explicit_i`).
    pub law: &'static str,
    /// Continuous model stable (Routh–Hurwitz if `T_d = 0`, else Nyquist).
    pub stable_continuous: bool,
    /// Exact discrete model at the cycle stable (all poles `|z| < 1`).
    pub stable_discrete: bool,
    /// Largest discrete pole magnitude.
    pub spectral_radius: f64,
    /// Discrete closed-loop poles, largest magnitude first (poles at the
    /// origin from the delay line included).
    pub poles: Vec<Pole>,
    /// Continuous gain margin, dB (`None`: never crosses −180°).
    pub gain_margin_db: Option<f64>,
    /// Continuous phase margin, degrees (`None`: `|L| < 1` everywhere).
    pub phase_margin_deg: Option<f64>,
    /// Continuous delay margin, s (`None`: infinite).
    pub delay_margin_s: Option<f64>,
    /// Gain crossover, rad/s.
    pub gain_crossover_rad_s: Option<f64>,
    /// Phase crossover, rad/s.
    pub phase_crossover_rad_s: Option<f64>,
    /// Phase margin of the discrete loop at the cycle, degrees (the adaptive gains'
    /// design quantity; `None`: `|L| < 1` everywhere, or a law it does not cover).
    pub phase_margin_discrete_deg: Option<f64>,
    /// Gain margin of the discrete loop at the cycle, dB.
    pub gain_margin_discrete_db: Option<f64>,
    /// Critical values of the law's parameters.
    pub critical: Vec<CriticalParam>,
    /// Expected contact force in steady state, N (`None` if unbounded/undefined).
    pub steady_state_force: Option<f64>,
    /// Where `steady_state_force` comes from.
    pub steady_state_basis: &'static str,
    /// Human-readable findings, most severe first.
    pub warnings: Vec<String>,
}

/// Runs the whole pre-flight analysis.
pub fn preflight(cell: &CellModel, law: &LawParams) -> Result<Preflight, AnalysisError> {
    loops::check_cell(cell)?;
    loops::check_law(law)?;
    let mut warnings = Vec::new();
    let plant = DiscretePlant::new(cell.t_rob, cell.t_d, cell.cycle)?;
    let ctrl = super::law_model::discrete_controller(cell, law)?;
    let poles = discrete::closed_loop_poles(&plant, &ctrl)?;
    let spectral_radius = poles.first().map_or(0.0, |p| p.magnitude);
    let stable_discrete = spectral_radius < 1.0 - 1e-9;

    let (stable_continuous, m) = match loops::open_loop(cell, law) {
        Ok(l) => {
            let m = margins::analyze(&l);
            let stable = if l.dead_time() == 0.0 {
                routh_hurwitz(&l.characteristic_without_delay())?.is_stable()
            } else {
                m.stable
            };
            if m.no_roll_off {
                warnings.push(
                    "open loop does not roll off below 10^4 rad/s: continuous verdict incomplete"
                        .into(),
                );
            }
            (stable, Some(m))
        }
        Err(AnalysisError::Unsupported { what }) => {
            warnings.push(format!("continuous analysis skipped: {what}"));
            (false, None)
        }
        Err(e) => return Err(e),
    };
    let m: Option<Margins> = m;

    if !stable_discrete {
        warnings.push(format!(
            "UNSTABLE at the {:.0} ms cycle: largest closed-loop pole |z| = {spectral_radius:.4}",
            cell.cycle * 1e3
        ));
    }
    if stable_discrete != stable_continuous && m.is_some() {
        warnings.push(format!(
            "continuous model says {}, discrete model at the cycle says {}: trust the discrete one",
            verdict(stable_continuous),
            verdict(stable_discrete)
        ));
    }
    if let Some(m) = &m {
        if stable_continuous {
            if let Some(gm) = m.gain_margin_db.filter(|g| *g < MIN_GAIN_MARGIN_DB) {
                warnings.push(format!(
                    "gain margin {gm:.1} dB is below {MIN_GAIN_MARGIN_DB} dB"
                ));
            }
            if let Some(pm) = m.phase_margin_deg.filter(|p| *p < MIN_PHASE_MARGIN_DEG) {
                warnings.push(format!(
                    "phase margin {pm:.1}° is below {MIN_PHASE_MARGIN_DEG}°"
                ));
            }
        }
    }

    let critical = critical::critical_params(cell, law)?;
    for c in &critical {
        if let Some(v) = c.value {
            let close = match c.direction {
                Side::StableAbove => c.current < v * SAFETY_FACTOR,
                Side::StableBelow => c.current * SAFETY_FACTOR > v,
            };
            if close {
                let dir = if c.direction == Side::StableAbove {
                    "above"
                } else {
                    "below"
                };
                warnings.push(format!(
                    "{} = {} {} is within a factor {SAFETY_FACTOR} of its critical value {:.4} {} (stable {dir})",
                    c.name, c.current, c.unit, v, c.unit
                ));
            }
        }
    }
    law_notes(law, &mut warnings);

    let (steady_state_force, steady_state_basis) = loops::steady_state_force(cell, law);
    let dm = super::adaptive::discrete_margins(cell, law);
    Ok(Preflight {
        cell: *cell,
        params: *law,
        law: law.name(),
        stable_continuous,
        stable_discrete,
        spectral_radius,
        poles,
        gain_margin_db: m.as_ref().and_then(|m| m.gain_margin_db),
        phase_margin_deg: m.as_ref().and_then(|m| m.phase_margin_deg),
        delay_margin_s: m.as_ref().and_then(|m| m.delay_margin_s),
        gain_crossover_rad_s: m.as_ref().and_then(|m| m.gain_crossover_rad_s),
        phase_crossover_rad_s: m.as_ref().and_then(|m| m.phase_crossover_rad_s),
        phase_margin_discrete_deg: dm.and_then(|m| m.phase_margin_deg),
        gain_margin_discrete_db: dm.and_then(|m| m.gain_margin_db),
        critical,
        steady_state_force,
        steady_state_basis,
        warnings,
    })
}

fn verdict(stable: bool) -> &'static str {
    if stable { "stable" } else { "unstable" }
}

/// The paper's qualitative findings that no linear margin shows.
fn law_notes(law: &LawParams, warnings: &mut Vec<String>) {
    match *law {
        LawParams::Stiffness { tf1: None, .. } => warnings.push(
            "stiffness control without G_F1: steps of X_d reach the robot unfiltered (paper Fig. 10: strong \
             force oscillation); consider tf1 = 0.2 s"
                .into(),
        ),
        LawParams::Impedance { m, .. } if m > 0.0 => warnings.push(
            "impedance control with virtual mass in contact: the mass destabilises the loop (paper §VI)".into(),
        ),
        _ => {}
    }
    if matches!(law, LawParams::Stiffness { .. }) {
        warnings
            .push("stiffness control cannot establish contact from free space (paper §IV)".into());
    }
}

/// Plot data of the continuous open loop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlotData {
    /// `(Re L, Im L)` for ω > 0.
    pub nyquist: Vec<(f64, f64)>,
    /// `(phase °, gain dB)` as in the paper's Fig. 16.
    pub nichols: Vec<(f64, f64)>,
}

/// Nyquist and Nichols points of the law's continuous open loop.
pub fn plot_data(cell: &CellModel, law: &LawParams) -> Result<PlotData, AnalysisError> {
    let l = loops::open_loop(cell, law)?;
    Ok(PlotData {
        nyquist: margins::nyquist_points(&l),
        nichols: margins::nichols_points(&l),
    })
}
