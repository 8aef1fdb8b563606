//! Critical controller parameters: where the closed loop loses stability.
//!
//! Each is found by bisection (geometric, to a relative 1e-9) on a stability
//! verdict, once on the exact discrete model at the cycle and once on the
//! continuous model (Routh–Hurwitz if `T_d = 0`, Nyquist otherwise). The
//! search assumes stability is monotone in the parameter (one crossing),
//! true for the single-parameter loops of the paper; it brackets by doubling
//! or halving up to 2^±80 from the current value and reports `None` when no
//! change of verdict is found there (stable or unstable for all values).

use serde::Serialize;

use super::AnalysisError;
use super::discrete::{self, DiscretePlant};
use super::loops::{self, CellModel, LawParams};
use super::margins;
use super::polynomial::routh_hurwitz;

/// On which side of the critical value the loop is stable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Side {
    /// Stable for values above the critical one (`c`, `d`).
    #[serde(rename = "stable above")]
    StableAbove,
    /// Stable for values below the critical one (`m`, `K_p`, `K_i`).
    #[serde(rename = "stable below")]
    StableBelow,
}

/// One critical parameter of the pre-flight report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CriticalParam {
    /// Dotted config key, e.g. `control.damping.d`.
    pub name: &'static str,
    /// Unit of the values.
    pub unit: &'static str,
    /// The configured value.
    pub current: f64,
    /// Critical value on the exact discrete model (what the lockstep
    /// simulation and the real 12 ms loop show); `None` if not found.
    pub value: Option<f64>,
    /// Critical value on the continuous model (with dead time: Nyquist).
    pub continuous: Option<f64>,
    /// `"stable above"` or `"stable below"`.
    pub direction: Side,
}

/// Finds the boundary of `stable` starting from `start > 0`.
pub(crate) fn find_critical(
    start: f64,
    side: Side,
    mut stable: impl FnMut(f64) -> Result<bool, AnalysisError>,
) -> Result<Option<f64>, AnalysisError> {
    if !(start.is_finite() && start > 0.0) {
        return Err(AnalysisError::Invalid {
            name: "critical search start",
            value: start,
            why: "must be > 0",
        });
    }
    let s0 = stable(start)?;
    // Step towards the other verdict: from a stable point towards the unstable side.
    let towards_larger = matches!(
        (s0, side),
        (true, Side::StableBelow) | (false, Side::StableAbove)
    );
    let (mut a, mut b) = (start, start);
    let mut found = false;
    for _ in 0..80 {
        b = if towards_larger { a * 2.0 } else { a * 0.5 };
        if stable(b)? != s0 {
            found = true;
            break;
        }
        a = b;
    }
    if !found {
        return Ok(None);
    }
    // a has verdict s0, b the other; bisect geometrically.
    for _ in 0..100 {
        if (b / a - 1.0).abs() < 1e-9 {
            break;
        }
        let m = (a * b).sqrt();
        if stable(m)? == s0 {
            a = m;
        } else {
            b = m;
        }
    }
    Ok(Some((a * b).sqrt()))
}

/// Exact discrete-time stability of a law on a cell.
pub fn discrete_stable(cell: &CellModel, law: &LawParams) -> Result<bool, AnalysisError> {
    let plant = DiscretePlant::new(cell.t_rob, cell.t_d, cell.cycle)?;
    discrete::is_stable(&plant, &super::law_model::discrete_controller(cell, law)?)
}

/// Continuous stability: Routh–Hurwitz without dead time, Nyquist with it.
pub(crate) fn continuous_stable(cell: &CellModel, law: &LawParams) -> Result<bool, AnalysisError> {
    let l = loops::open_loop(cell, law)?;
    if l.dead_time() == 0.0 {
        Ok(routh_hurwitz(&l.characteristic_without_delay())?.is_stable())
    } else {
        Ok(margins::analyze(&l).stable)
    }
}

/// The parameters of a law that have a stability limit, with their side.
fn tunables(law: &LawParams) -> Vec<(&'static str, &'static str, f64, Side)> {
    match *law {
        LawParams::Stiffness { c, .. } => {
            vec![("control.stiffness.c", "N/mm", c, Side::StableAbove)]
        }
        LawParams::Damping { d, .. } => vec![("control.damping.d", "N·s/mm", d, Side::StableAbove)],
        LawParams::Impedance { m, d, .. } => vec![
            ("control.impedance.m", "kg", m, Side::StableBelow),
            ("control.impedance.d", "N·s/mm", d, Side::StableAbove),
        ],
        LawParams::ExplicitP { kp, .. } => {
            vec![("control.explicit_p.kp", "mm/N", kp, Side::StableBelow)]
        }
        LawParams::ExplicitI { ki, .. } => {
            vec![("control.explicit_i.ki", "mm/(N·s)", ki, Side::StableBelow)]
        }
        LawParams::ExplicitPi { ki, kp, .. } => {
            let mut v = vec![("control.explicit_i.ki", "mm/(N·s)", ki, Side::StableBelow)];
            if kp > 0.0 {
                v.push(("control.explicit_i.kp", "mm/N", kp, Side::StableBelow));
            }
            v
        }
    }
}

/// The law with one named parameter replaced.
pub(crate) fn with_param(law: &LawParams, name: &str, value: f64) -> LawParams {
    let mut out = *law;
    match (&mut out, name) {
        (LawParams::Stiffness { c, .. }, "control.stiffness.c") => *c = value,
        (LawParams::Damping { d, .. }, "control.damping.d") => *d = value,
        (LawParams::Impedance { m, .. }, "control.impedance.m") => *m = value,
        (LawParams::Impedance { d, .. }, "control.impedance.d") => *d = value,
        (LawParams::ExplicitP { kp, .. }, "control.explicit_p.kp") => *kp = value,
        (LawParams::ExplicitI { ki, .. }, "control.explicit_i.ki") => *ki = value,
        (LawParams::ExplicitPi { ki, .. }, "control.explicit_i.ki") => *ki = value,
        (LawParams::ExplicitPi { kp, .. }, "control.explicit_i.kp") => *kp = value,
        _ => {}
    }
    out
}

/// Critical values of every tunable parameter of `law` on `cell`, one at a
/// time with the others as configured.
pub fn critical_params(
    cell: &CellModel,
    law: &LawParams,
) -> Result<Vec<CriticalParam>, AnalysisError> {
    let mut out = Vec::new();
    for (name, unit, current, side) in tunables(law) {
        // A zero mass is legal (no inertia); search from 1 kg then.
        let start = if current > 0.0 { current } else { 1.0 };
        let value = find_critical(start, side, |v| {
            discrete_stable(cell, &with_param(law, name, v))
        })?;
        let continuous = find_critical(start, side, |v| {
            continuous_stable(cell, &with_param(law, name, v))
        })?;
        out.push(CriticalParam {
            name,
            unit,
            current,
            value,
            continuous,
            direction: side,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bisection_finds_a_known_threshold() {
        let v = find_critical(1.0, Side::StableBelow, |x| Ok(x < 3.7))
            .unwrap()
            .unwrap();
        assert!((v - 3.7).abs() < 1e-8);
        let v = find_critical(10.0, Side::StableAbove, |x| Ok(x > 0.25))
            .unwrap()
            .unwrap();
        assert!((v - 0.25).abs() < 1e-9);
        assert_eq!(
            find_critical(1.0, Side::StableAbove, |_| Ok(true)).unwrap(),
            None
        );
    }
}
