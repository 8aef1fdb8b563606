//! The paper's closed loops for the 1-D contact case, continuous and discrete.
//!
//! Robot `G_Rob(s) = e^{-sT_d}/(1+T_Rob s)` (eq. 9), spring environment
//! `F = c_E X` in contact (eq. 10 with `X_E = 0`). Each law is written as a
//! unity negative-feedback loop with open loop `L(s)`:
//!
//! | law | `L(s)` | closed loop |
//! |---|---|---|
//! | stiffness (Fig. 4) | `G_Rob c_E/c` | eq. (12) |
//! | stiffness + `G_F1` on `X_d` | same `L`: the filter only shapes the reference | eq. (12)·`G_F1` |
//! | stiffness + `G_F2`/`G_F3` (force / correction path) | `G_F G_Rob c_E/c` | |
//! | damping (Fig. 11) | `G_Rob c_E/(d s)` | eq. (15) |
//! | impedance (Fig. 14) | `G_Rob c_E/(m s² + d s + c)` | eq. (16); `c = 0`: eq. (17)/(19), `L` = eq. (20) |
//! | explicit P, `X_cmd = X + K_p (F_d − F)` | `c_E K_p G_Rob/(1 − G_Rob)` | see [`PositionFeedbackLoop`] |
//! | explicit I, `Ẋ_cmd = K_i (F_d − F)` | `G_Rob c_E K_i/s` | |
//! | explicit PI, `X_cmd = ∫K_i e + K_p e` | `G_Rob c_E (K_p s + K_i)/s` | |
//!
//! Units: `c_E`, `c` in N/mm, `d` in N·s/mm, forces in N, positions in mm, so
//! the virtual mass must enter in N·s²/mm: **1 kg = 1 N·s²/m = 10⁻³ N·s²/mm**.
//! With that conversion Routh–Hurwitz on eq. (19) gives the paper's critical
//! mass (51.3 kg for d = 2 N·s/mm, c_E = 82 N/mm, T_Rob = 0.5 s).
//!
//! Discrete controllers: derived from what `crate::control` computes each cycle, see
//! `analysis::law_model`; `law_model::discrete_controller` is its feedback part.

use nalgebra::Complex;
use serde::Serialize;

use super::AnalysisError;
use super::polynomial::Polynomial;
use super::transfer::{FrequencyResponse, PositionFeedbackLoop, TransferFunction};

/// kg → N·s²/mm (positions in mm, forces in N).
pub const KG_TO_N_S2_PER_MM: f64 = 1e-3;

pub use super::cell::CellModel;

/// Control law and its parameters in config units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "law", rename_all = "snake_case")]
pub enum LawParams {
    /// Stiffness control (eq. 5) with optional first-order filters (Fig. 8):
    /// `tf1` on `X_d`, `tf2` on the measured force, `tf3` on the correction
    /// (time constants in s; `None` = no filter). `x_d`: commanded
    /// penetration beyond the surface, mm, for the steady-state force.
    Stiffness {
        /// Stiffness, N/mm.
        c: f64,
        /// G_F1 time constant, s.
        tf1: Option<f64>,
        /// G_F2 time constant, s.
        tf2: Option<f64>,
        /// G_F3 time constant, s.
        tf3: Option<f64>,
        /// Commanded penetration beyond the surface, mm.
        x_d: f64,
    },
    /// Damping control (eq. 7), `d` in N·s/mm, desired `velocity` in mm/s.
    Damping {
        /// Damping, N·s/mm.
        d: f64,
        /// Desired velocity, mm/s.
        velocity: f64,
    },
    /// Impedance control (eq. 3/16): `m` kg, `d` N·s/mm, `c` N/mm; reference
    /// penetration `x_d` mm and velocity mm/s for the steady state.
    Impedance {
        /// Mass, kg.
        m: f64,
        /// Damping, N·s/mm.
        d: f64,
        /// Stiffness, N/mm.
        c: f64,
        /// Commanded penetration beyond the surface, mm.
        x_d: f64,
        /// Desired velocity, mm/s.
        velocity: f64,
    },
    /// Explicit P with positive position feedback, `kp` in mm/N, desired force N.
    ExplicitP {
        /// Proportional gain, mm/N.
        kp: f64,
        /// Desired force, N.
        force: f64,
    },
    /// Explicit I, `ki` in mm/(N·s), desired force N.
    ExplicitI {
        /// Integral gain, mm/(N·s).
        ki: f64,
        /// Desired force, N.
        force: f64,
    },
    /// Explicit PI (`control.explicit_i` with `kp > 0`): `ki` mm/(N·s), `kp` mm/N, force N.
    ExplicitPi {
        /// Integral gain, mm/(N·s).
        ki: f64,
        /// Proportional gain, mm/N.
        kp: f64,
        /// Desired force, N.
        force: f64,
    },
}

impl LawParams {
    /// Short name of the law (as in the configs).
    pub fn name(&self) -> &'static str {
        match self {
            LawParams::Stiffness { .. } => "stiffness",
            LawParams::Damping { .. } => "damping",
            LawParams::Impedance { .. } => "impedance",
            LawParams::ExplicitP { .. } => "explicit_p",
            LawParams::ExplicitI { .. } | LawParams::ExplicitPi { .. } => "explicit_i",
        }
    }
}

/// A continuous open loop: rational × dead time, or the position-feedback form.
#[derive(Debug, Clone, PartialEq)]
pub enum OpenLoop {
    /// `N(s)/D(s) e^{-sT_d}`.
    Rational(TransferFunction),
    /// Explicit P's `c_E K_p G/(1 − G)`.
    PositionFeedback(PositionFeedbackLoop),
}

impl OpenLoop {
    /// Characteristic polynomial of the loop with the dead time removed
    /// (for Routh–Hurwitz; exact when `T_d = 0`).
    pub(crate) fn characteristic_without_delay(&self) -> Polynomial {
        match self {
            OpenLoop::Rational(tf) => tf.characteristic(),
            // L = K/(T s) ⇒ T s + K
            OpenLoop::PositionFeedback(p) => Polynomial::new(vec![p.gain, p.time_constant]),
        }
    }

    /// Dead time in the loop, s.
    pub fn dead_time(&self) -> f64 {
        match self {
            OpenLoop::Rational(tf) => tf.dead_time,
            OpenLoop::PositionFeedback(p) => p.dead_time,
        }
    }
}

impl FrequencyResponse for OpenLoop {
    fn response(&self, omega: f64) -> Complex<f64> {
        match self {
            OpenLoop::Rational(tf) => tf.response(omega),
            OpenLoop::PositionFeedback(p) => p.response(omega),
        }
    }

    fn integrators(&self) -> usize {
        match self {
            OpenLoop::Rational(tf) => tf.integrators(),
            OpenLoop::PositionFeedback(p) => p.integrators(),
        }
    }
}

fn check(name: &'static str, v: f64, ok: bool, why: &'static str) -> Result<(), AnalysisError> {
    if v.is_finite() && ok {
        Ok(())
    } else {
        Err(AnalysisError::Invalid {
            name,
            value: v,
            why,
        })
    }
}

/// Validates the cell parameters.
pub(crate) fn check_cell(cell: &CellModel) -> Result<(), AnalysisError> {
    check("cell.stiffness", cell.c_e, cell.c_e > 0.0, "must be > 0")?;
    check(
        "cell.time_constant",
        cell.t_rob,
        cell.t_rob >= 0.0,
        "must be ≥ 0",
    )?;
    check("cell.dead_time", cell.t_d, cell.t_d >= 0.0, "must be ≥ 0")?;
    check("cell.cycle", cell.cycle, cell.cycle > 0.0, "must be > 0")
}

/// Validates the law parameters (positive gains: the Nyquist analysis
/// assumes no unstable open-loop poles, which holds exactly then).
pub(crate) fn check_law(law: &LawParams) -> Result<(), AnalysisError> {
    let filt = |name, t: Option<f64>| match t {
        Some(t) => check(
            name,
            t,
            t > 0.0,
            "filter time constant must be > 0 (omit it to disable)",
        ),
        None => Ok(()),
    };
    match *law {
        LawParams::Stiffness {
            c,
            tf1,
            tf2,
            tf3,
            x_d,
        } => {
            check("control.stiffness.c", c, c > 0.0, "must be > 0")?;
            filt("control.stiffness.tf1", tf1)?;
            filt("control.stiffness.tf2", tf2)?;
            filt("control.stiffness.tf3", tf3)?;
            check("control.stiffness.x_d", x_d, true, "must be finite")
        }
        LawParams::Damping { d, velocity } => {
            check("control.damping.d", d, d > 0.0, "must be > 0")?;
            check("control.damping.velocity", velocity, true, "must be finite")
        }
        LawParams::Impedance {
            m,
            d,
            c,
            x_d,
            velocity,
        } => {
            check("control.impedance.m", m, m >= 0.0, "must be ≥ 0")?;
            check("control.impedance.d", d, d >= 0.0, "must be ≥ 0")?;
            check("control.impedance.c", c, c >= 0.0, "must be ≥ 0")?;
            check("control.impedance.x_d", x_d, true, "must be finite")?;
            check(
                "control.impedance.velocity",
                velocity,
                true,
                "must be finite",
            )?;
            if d == 0.0 && (m > 0.0 || c == 0.0) {
                return Err(AnalysisError::Invalid {
                    name: "control.impedance.d",
                    value: d,
                    why: "must be > 0 unless m = 0 and c > 0 (undamped target impedance)",
                });
            }
            Ok(())
        }
        LawParams::ExplicitP { kp, force } => {
            check("control.explicit_p.kp", kp, kp > 0.0, "must be > 0")?;
            check("control.explicit_p.force", force, true, "must be finite")
        }
        LawParams::ExplicitI { ki, force } => {
            check("control.explicit_i.ki", ki, ki > 0.0, "must be > 0")?;
            check("control.explicit_i.force", force, true, "must be finite")
        }
        LawParams::ExplicitPi { ki, kp, force } => {
            check("control.explicit_i.ki", ki, ki > 0.0, "must be > 0")?;
            check("control.explicit_i.kp", kp, kp >= 0.0, "must be ≥ 0")?;
            check("control.explicit_i.force", force, true, "must be finite")
        }
    }
}

fn lag(t: f64) -> Polynomial {
    Polynomial::new(vec![1.0, t])
}

/// Continuous open loop `L(s)` of a law on a cell.
pub fn open_loop(cell: &CellModel, law: &LawParams) -> Result<OpenLoop, AnalysisError> {
    check_cell(cell)?;
    check_law(law)?;
    let robot = lag(cell.t_rob);
    let rational = |num: f64, den: Polynomial| {
        OpenLoop::Rational(
            TransferFunction::rational(Polynomial::constant(num), robot.mul(&den))
                .with_dead_time(cell.t_d),
        )
    };
    Ok(match *law {
        LawParams::Stiffness { c, tf2, tf3, .. } => {
            let mut den = Polynomial::constant(c);
            for t in [tf2, tf3].into_iter().flatten() {
                den = den.mul(&lag(t));
            }
            rational(cell.c_e, den)
        }
        LawParams::Damping { d, .. } => rational(cell.c_e, Polynomial::new(vec![0.0, d])),
        LawParams::Impedance { m, d, c, .. } => {
            rational(cell.c_e, Polynomial::new(vec![c, d, m * KG_TO_N_S2_PER_MM]))
        }
        LawParams::ExplicitI { ki, .. } => rational(cell.c_e * ki, Polynomial::new(vec![0.0, 1.0])),
        LawParams::ExplicitPi { ki, kp, .. } => OpenLoop::Rational(
            TransferFunction::rational(
                Polynomial::new(vec![cell.c_e * ki, cell.c_e * kp]),
                robot.mul(&Polynomial::new(vec![0.0, 1.0])),
            )
            .with_dead_time(cell.t_d),
        ),
        LawParams::ExplicitP { kp, .. } => {
            if cell.t_rob == 0.0 {
                return Err(AnalysisError::Unsupported {
                    what: "explicit P with T_Rob = 0: G/(1 − G) has poles on the imaginary axis",
                });
            }
            OpenLoop::PositionFeedback(PositionFeedbackLoop {
                gain: cell.c_e * kp,
                time_constant: cell.t_rob,
                dead_time: cell.t_d,
            })
        }
    })
}

/// Steady-state contact force and the relation it comes from.
pub fn steady_state_force(cell: &CellModel, law: &LawParams) -> (Option<f64>, &'static str) {
    let series = |c: f64| cell.c_e * c / (cell.c_e + c);
    match *law {
        LawParams::Stiffness { c, x_d, .. } => {
            (Some(series(c) * x_d), "eq. (6): c_E c/(c_E + c)·X_d")
        }
        LawParams::Damping { d, velocity } => (Some(d * velocity), "eq. (8): d·Ẋ_d"),
        LawParams::Impedance {
            d,
            c,
            x_d,
            velocity,
            ..
        } => {
            if c > 0.0 && velocity != 0.0 {
                (
                    None,
                    "eq. (16): c > 0 with a velocity ramp: the force grows without bound",
                )
            } else if c > 0.0 {
                (
                    Some(series(c) * x_d),
                    "eq. (16) at s = 0: c_E c/(c_E + c)·X_d",
                )
            } else {
                (Some(d * velocity), "eq. (17) with a ramp X_d: d·Ẋ_d")
            }
        }
        LawParams::ExplicitP { force, .. }
        | LawParams::ExplicitI { force, .. }
        | LawParams::ExplicitPi { force, .. } => (
            Some(force),
            "F_d (integral action, zero steady-state error)",
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::law_model::discrete_controller;
    use crate::analysis::polynomial::routh_hurwitz;

    fn no_delay() -> CellModel {
        CellModel {
            t_d: 0.0,
            ..CellModel::default()
        }
    }

    #[test]
    fn mass_damper_characteristic_is_eq_19_denominator() {
        // c_E·(1 + (d/c_E)s + ((T d + m)/c_E)s² + (T m/c_E)s³), m in N·s²/mm
        let m_kg = 30.0;
        let law = LawParams::Impedance {
            m: m_kg,
            d: 2.0,
            c: 0.0,
            x_d: 0.0,
            velocity: 0.0,
        };
        let ch = open_loop(&no_delay(), &law)
            .unwrap()
            .characteristic_without_delay();
        let m = m_kg * 1e-3;
        let want = [82.0, 2.0, 0.5 * 2.0 + m, 0.5 * m];
        for (g, w) in ch.coeffs().iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{g} vs {w}");
        }
        assert!(routh_hurwitz(&ch).unwrap().is_stable());
    }

    #[test]
    fn stiffness_loop_dc_gain_gives_eq_6() {
        // Closed loop eq. (12) at s = 0: c_E/(1 + c_E/c) = c_E c/(c_E + c) = 50 N/mm for c = 128.
        let law = LawParams::Stiffness {
            c: 128.0,
            tf1: None,
            tf2: None,
            tf3: None,
            x_d: 1.0,
        };
        let l = open_loop(&CellModel::default(), &law).unwrap();
        let dc = l.response(0.0);
        let gc = 82.0 / (1.0 + dc.re);
        assert!((gc - 82.0 * 128.0 / 210.0).abs() < 1e-9);
        let (f, _) = steady_state_force(&CellModel::default(), &law);
        assert!((f.unwrap() - 49.98).abs() < 0.01);
    }

    #[test]
    fn damping_steady_state_is_eq_8() {
        let (f, _) = steady_state_force(
            &CellModel::default(),
            &LawParams::Damping {
                d: 5.0,
                velocity: 10.0,
            },
        );
        assert_eq!(f, Some(50.0));
    }

    #[test]
    fn impedance_with_zero_mass_matches_damping_discretisation() {
        let cell = CellModel::default();
        let imp = discrete_controller(
            &cell,
            &LawParams::Impedance {
                m: 0.0,
                d: 5.0,
                c: 0.0,
                x_d: 0.0,
                velocity: 0.0,
            },
        )
        .unwrap();
        let damp = discrete_controller(
            &cell,
            &LawParams::Damping {
                d: 5.0,
                velocity: 0.0,
            },
        )
        .unwrap();
        // K = c_E h z/(d (z − 1)) both ways (impedance form carries an extra z/z)
        for z in [0.3, 2.0, -1.5] {
            let a = imp.num.eval(z) / imp.den.eval(z);
            let b = damp.num.eval(z) / damp.den.eval(z);
            assert!((a - b).abs() < 1e-12 * b.abs().max(1.0));
        }
    }

    #[test]
    fn rejects_bad_parameters() {
        assert!(
            open_loop(
                &CellModel::default(),
                &LawParams::Damping {
                    d: 0.0,
                    velocity: 1.0
                }
            )
            .is_err()
        );
        let cell = CellModel {
            c_e: f64::NAN,
            ..CellModel::default()
        };
        assert!(
            open_loop(
                &cell,
                &LawParams::ExplicitI {
                    ki: 0.1,
                    force: 10.0
                }
            )
            .is_err()
        );
    }
}
