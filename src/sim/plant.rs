//! The position-controlled robot as the paper models it (eq. 9):
//! `G_Rob(s) = e^{-s·T_d} / (1 + T_Rob·s)` per Cartesian degree of freedom,
//! discretised exactly for a zero-order-hold input at the interpolation cycle.
//!
//! Why exact: the mock controller and the lockstep experiments must reproduce
//! the analytic step response of the model (to well under 1 %), so the
//! discretisation may not add its own error. For a hold of length `h`, the
//! first-order lag advances as `y⁺ = a·y + (1 − a)·u` with `a = e^{−h/T}`.
//! A dead time `T_d = d·h + τ` (`0 ≤ τ < h`) delays the held input by `d`
//! whole cycles and splits the current cycle at `τ` (modified z-transform):
//! `y⁺ = a·y + (e^{−(h−τ)/T} − a)·u[k−d−1] + (1 − e^{−(h−τ)/T})·u[k−d]`.
//!
//! Sans-IO: no clock; the caller steps it once per cycle.

use thiserror::Error;

use crate::analysis::CellModel;
use crate::signal::zoh::Zoh;

/// Largest dead time the plant accepts, in cycles; bounds the delay line.
pub const MAX_DELAY_CYCLES: usize = 250;

/// Why a plant could not be built.
#[derive(Debug, Error, PartialEq)]
pub enum PlantError {
    /// A parameter was not finite or out of range.
    #[error("robot model: {name} = {} is invalid ({why})", crate::units::value(name, *value))]
    Invalid {
        /// Parameter name as in the scenario / config file.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// What range is allowed.
        why: &'static str,
    },
}

/// Parameters of one degree of freedom of the robot model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantParams {
    /// `T_Rob`, s (paper: 0.5 s). Zero means an ideal (pure delay) axis.
    pub time_constant: f64,
    /// `T_d`, s (paper: 36 ms = 3 cycles).
    pub dead_time: f64,
    /// Interpolation cycle `h`, s (KR C2: 12 ms).
    pub cycle: f64,
    /// Position resolution of the actual pose (mm or deg); 0 disables.
    pub quantum: f64,
}

impl PlantParams {
    /// The robot of `cell`, exact positions.
    pub(crate) fn of_cell(cell: &CellModel) -> Self {
        Self {
            time_constant: cell.t_rob,
            dead_time: cell.t_d,
            cycle: cell.cycle,
            quantum: 0.0,
        }
    }
}

impl Default for PlantParams {
    /// The paper's robot ([`CellModel::PAPER`]).
    fn default() -> Self {
        Self::of_cell(&CellModel::PAPER)
    }
}

/// One degree of freedom: first-order lag plus dead time, exact ZOH discretisation.
#[derive(Debug, Clone)]
pub struct Plant {
    a: f64,
    b_prev: f64,
    b_now: f64,
    delay: usize,
    /// Ring of past inputs; `history[(head + i) % len]` is `u[k − i]`.
    history: [f64; MAX_DELAY_CYCLES + 2],
    head: usize,
    state: f64,
    quantum: f64,
}

impl Plant {
    /// Builds the model at rest at `initial` (input history filled with it too).
    pub fn new(p: PlantParams, initial: f64) -> Result<Self, PlantError> {
        check("robot.cycle", p.cycle, p.cycle > 0.0, "must be > 0")?;
        check(
            "robot.time_constant",
            p.time_constant,
            p.time_constant >= 0.0,
            "must be ≥ 0",
        )?;
        check(
            "robot.dead_time",
            p.dead_time,
            p.dead_time >= 0.0,
            "must be ≥ 0",
        )?;
        check("robot.quantum", p.quantum, p.quantum >= 0.0, "must be ≥ 0")?;
        check("initial position", initial, true, "must be finite")?;
        let Zoh {
            delay,
            a,
            b1: b_prev,
            b0: b_now,
        } = Zoh::new(p.time_constant, p.dead_time, p.cycle);
        if delay > MAX_DELAY_CYCLES {
            return Err(PlantError::Invalid {
                name: "robot.dead_time",
                value: p.dead_time,
                why: "longer than 250 cycles",
            });
        }
        Ok(Self {
            a,
            b_prev,
            b_now,
            delay,
            history: [initial; MAX_DELAY_CYCLES + 2],
            head: 0,
            state: initial,
            quantum: p.quantum,
        })
    }

    /// Applies the commanded position `u[k]` for one cycle and returns the
    /// actual position at the end of it (quantised if configured).
    pub fn step(&mut self, command: f64) -> f64 {
        let len = self.history.len();
        self.head = (self.head + len - 1) % len;
        self.history[self.head] = command;
        let u_now = self.history[(self.head + self.delay) % len];
        let u_prev = self.history[(self.head + self.delay + 1) % len];
        self.state = self.a * self.state + self.b_prev * u_prev + self.b_now * u_now;
        self.output()
    }

    /// Actual position now, quantised to the robot's resolution.
    pub fn output(&self) -> f64 {
        if self.quantum > 0.0 {
            (self.state / self.quantum).round() * self.quantum
        } else {
            self.state
        }
    }

    /// Unquantised internal state (for analysis and tests).
    pub fn exact(&self) -> f64 {
        self.state
    }
}

fn check(name: &'static str, value: f64, ok: bool, why: &'static str) -> Result<(), PlantError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(PlantError::Invalid { name, value, why })
    }
}

/// Analytic unit-step response of `e^{-sT_d}/(1+Ts)` at time `t` (step at t = 0).
pub fn step_response(p: &PlantParams, t: f64) -> f64 {
    let s = t - p.dead_time;
    if s < 0.0 {
        0.0
    } else if p.time_constant == 0.0 {
        1.0
    } else {
        1.0 - (-s / p.time_constant).exp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> PlantParams {
        PlantParams::default()
    }

    #[test]
    fn step_matches_analytic_response_at_every_sample() {
        let p = params();
        let mut plant = Plant::new(p, 0.0).unwrap();
        // The command applied during cycle k is held on [k·h, (k+1)·h).
        for k in 1..=400 {
            let y = plant.step(1.0);
            let expected = step_response(&p, k as f64 * p.cycle);
            assert!((y - expected).abs() < 1e-12, "k={k}: {y} vs {expected}");
        }
    }

    #[test]
    fn fractional_dead_time_matches_analytic_response() {
        let p = PlantParams {
            dead_time: 0.030,
            ..params()
        };
        let mut plant = Plant::new(p, 0.0).unwrap();
        for k in 1..=200 {
            let y = plant.step(2.5);
            let expected = 2.5 * step_response(&p, k as f64 * p.cycle);
            assert!((y - expected).abs() < 1e-12, "k={k}: {y} vs {expected}");
        }
    }

    #[test]
    fn dead_time_holds_output_for_whole_cycles() {
        let mut plant = Plant::new(params(), 10.0).unwrap();
        assert_eq!(plant.step(11.0), 10.0);
        assert_eq!(plant.step(11.0), 10.0);
        assert_eq!(plant.step(11.0), 10.0);
        assert!(plant.step(11.0) > 10.0);
    }

    #[test]
    fn quantisation_rounds_output_only() {
        let p = PlantParams {
            quantum: 0.01,
            dead_time: 0.0,
            ..params()
        };
        let mut plant = Plant::new(p, 0.0).unwrap();
        let y = plant.step(1.0);
        assert!((y - (y / 0.01).round() * 0.01).abs() < 1e-12);
        assert!((plant.exact() - (1.0 - (-0.012f64 / 0.5).exp())).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_parameters() {
        assert!(
            Plant::new(
                PlantParams {
                    cycle: 0.0,
                    ..params()
                },
                0.0
            )
            .is_err()
        );
        assert!(
            Plant::new(
                PlantParams {
                    time_constant: f64::NAN,
                    ..params()
                },
                0.0
            )
            .is_err()
        );
        assert!(
            Plant::new(
                PlantParams {
                    dead_time: 10.0,
                    ..params()
                },
                0.0
            )
            .is_err()
        );
    }
}
