//! Each law as `crate::control` computes it, written as a discrete transfer function.
//!
//! Derived from the control code, not from the paper's continuous forms. Loop timing (the
//! lockstep simulation and `sim::mock_krc`): telegram `k` reports `X[k]`, the force is
//! `F[k] = c_E·X[k]` (contact, surface at 0), the reply computed from it is applied by the
//! plant from tick `k+1` on, so `X[k+1] = a·X[k] + b₁·u[k−d−1] + b₀·u[k−d]`: that one
//! cycle of transport is the `z^{-1}` of [`DiscretePlant`]'s `1/(z^{d+1}(z − a))` and nothing
//! else is delayed. Every law is `u = R(z)·r − Q(z)·F + S·X` with the law's setpoint `r`:
//!
//! | law (control file) | code | `Q(z)` (F → −u) | `R(z)` (r → u) |
//! |---|---|---|---|
//! | stiffness (`stiffness.rs`, `filter.rs`) | `u = G₃(G₁X_d − G₂F/c)`, `G = FirstOrder::step`: `y⁺ = αy + (1−α)x`, output `y⁺` | `G₂G₃/c` | `G₁G₃` |
//! | damping (`damping.rs`) | `x += h(dẊ_d − F)/d_c`, output the new `x` | `h z/(d_c (z−1))` | `(d/d_c)·h z/(z−1)` |
//! | impedance (`impedance.rs`) | exact ZOH `s⁺ = Φs + ΓF`, output `X_d − s⁺₀` | `z·C(zI−Φ)⁻¹Γ` | `1` |
//! | explicit P (`explicit_p.rs`) | `u = X + K_p(F_d − F)` | `K_p` (and `S = 1`) | `K_p` |
//! | explicit I/PI (`explicit_i.rs`) | `I += hK_i e`, `u = I + K_p e` | `K_i h z/(z−1) + K_p` | same |
//!
//! with `G(z) = (1−α)z/(z−α)`, `α = e^{−h/T_F}`. Every output uses this cycle's force
//! (no computational delay beyond the transport). Not modelled (all leave the contact loop
//! linear and unchanged): the trajectory generator and `G_F1` (reference only; `G_F1` does
//! enter the step response), `G_F2`'s priming (initial state only), explicit P's re-basing
//! offset (only after a gain switch), limits and anti-windup (only when they clip).

use super::AnalysisError;
use super::discrete::{DiscreteController, DiscretePlant, response};
use super::loops::{self, CellModel, LawParams};
use super::polynomial::Polynomial;
use crate::control::impedance::{Discrete, KG_TO_NS2_PER_MM, discretise};

/// A law as `u = R(z)·r − Q(z)·F + S·X`, over the common denominator of `Q`.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteLaw {
    /// `Q(z)`: measured force to minus command.
    pub force_path: DiscreteController,
    /// `S`: positive feedback of the measured position (explicit P: 1, else 0).
    pub position_feedback: f64,
    /// `R(z) = reference_num / (force_path.den · reference_den)`.
    pub reference_num: Polynomial,
    /// Extra denominator of the reference path (`G_F1`), 1 otherwise.
    pub reference_den: Polynomial,
}

/// `(1−α) z/(z − α)`: `FirstOrder::step` (the new state is the output).
fn filter(t: f64, h: f64) -> (Polynomial, Polynomial) {
    let alpha = (-h / t).exp();
    (
        Polynomial::new(vec![0.0, 1.0 - alpha]),
        Polynomial::new(vec![-alpha, 1.0]),
    )
}

fn optional_filter(t: Option<f64>, h: f64) -> (Polynomial, Polynomial) {
    t.map_or_else(
        || (Polynomial::constant(1.0), Polynomial::constant(1.0)),
        |t| filter(t, h),
    )
}

/// `ΔX(z)/F(z)` of `Impedance::deviation`: the state is advanced with this cycle's force
/// and the new state's position is the output, hence `z·C(zI − Φ)⁻¹Γ`.
fn impedance_deviation(m_kg: f64, d: f64, c: f64, h: f64) -> (Polynomial, Polynomial) {
    match discretise(m_kg * KG_TO_NS2_PER_MM, d, c, h) {
        Discrete::Gain(g) => (Polynomial::constant(g), Polynomial::constant(1.0)),
        Discrete::Linear { phi, gamma } if m_kg > 0.0 => {
            // C adj(zI − Φ) Γ = Γ₀ z + (Φ₀₁Γ₁ − Φ₁₁Γ₀); det(zI − Φ) = z² − tr Φ z + det Φ.
            let num = Polynomial::new(vec![
                0.0,
                phi[(0, 1)] * gamma[1] - phi[(1, 1)] * gamma[0],
                gamma[0],
            ]);
            let den = Polynomial::new(vec![phi.determinant(), -phi.trace(), 1.0]);
            (num, den)
        }
        // First order (m = 0): only the position state is used, s⁺ = Φ₀₀ s + Γ₀ F.
        Discrete::Linear { phi, gamma } => (
            Polynomial::new(vec![0.0, gamma[0]]),
            Polynomial::new(vec![-phi[(0, 0)], 1.0]),
        ),
    }
}

/// The law on the cell's cycle, exactly as the control module steps it.
pub fn discrete_law(cell: &CellModel, law: &LawParams) -> Result<DiscreteLaw, AnalysisError> {
    loops::check_cell(cell)?;
    loops::check_law(law)?;
    let h = cell.cycle;
    let one = || Polynomial::constant(1.0);
    let integrator_den = || Polynomial::new(vec![-1.0, 1.0]);
    let (q_num, q_den, s, r_num, r_den) = match *law {
        LawParams::Stiffness {
            c, tf1, tf2, tf3, ..
        } => {
            let (n1, d1) = optional_filter(tf1, h);
            let (n2, d2) = optional_filter(tf2, h);
            let (n3, d3) = optional_filter(tf3, h);
            let q_num = n2.mul(&n3).scale(1.0 / c);
            let q_den = d2.mul(&d3);
            let r_num = n3.mul(&n1).mul(&d2);
            (q_num, q_den, 0.0, r_num, d1)
        }
        LawParams::Damping { d, .. } => (
            Polynomial::new(vec![0.0, h / d]),
            integrator_den(),
            0.0,
            Polynomial::new(vec![0.0, h]),
            one(),
        ),
        LawParams::Impedance { m, d, c, .. } => {
            let (num, den) = impedance_deviation(m, d, c, h);
            (num, den.clone(), 0.0, den, one())
        }
        LawParams::ExplicitP { kp, .. } => (
            Polynomial::constant(kp),
            one(),
            1.0,
            Polynomial::constant(kp),
            one(),
        ),
        LawParams::ExplicitI { ki, .. } => {
            let q = Polynomial::new(vec![0.0, ki * h]);
            (q.clone(), integrator_den(), 0.0, q, one())
        }
        LawParams::ExplicitPi { ki, kp, .. } => {
            let q = Polynomial::new(vec![-kp, ki * h + kp]);
            (q.clone(), integrator_den(), 0.0, q, one())
        }
    };
    Ok(DiscreteLaw {
        force_path: DiscreteController {
            num: q_num,
            den: q_den,
        },
        position_feedback: s,
        reference_num: r_num,
        reference_den: r_den,
    })
}

impl DiscreteLaw {
    /// `K(z) = c_E·Q(z) − S`: position to minus command, the environment folded in.
    pub fn feedback(&self, cell: &CellModel) -> DiscreteController {
        let q = &self.force_path;
        DiscreteController {
            num: q
                .num
                .scale(cell.c_e)
                .add(&q.den.scale(-self.position_feedback)),
            den: q.den.clone(),
        }
    }

    /// Closed loop from the setpoint `r` to the force `F`:
    /// `c_E·B·R_n / (R_e·(A·Q_d + B·K_n))`, as `(num, den)` in powers of `z`.
    pub(crate) fn force_response(
        &self,
        cell: &CellModel,
        plant: &DiscretePlant,
    ) -> (Polynomial, Polynomial) {
        let k = self.feedback(cell);
        let num = plant.num.mul(&self.reference_num).scale(cell.c_e);
        let den = self
            .reference_den
            .mul(&plant.den.mul(&k.den).add(&plant.num.mul(&k.num)));
        (num, den)
    }
}

/// The law's setpoint as the step response drives it, sample `k` (t = k·h after the first
/// telegram): `X_d`, `Ẋ_d`, `F_d` held; impedance `X_d + Ẋ·k·h` (its ramp).
fn setpoint(law: &LawParams, k: usize, h: f64) -> f64 {
    match *law {
        LawParams::Stiffness { x_d, .. } => x_d,
        LawParams::Damping { velocity, .. } => velocity,
        LawParams::Impedance { x_d, velocity, .. } => x_d + velocity * h * k as f64,
        LawParams::ExplicitP { force, .. }
        | LawParams::ExplicitI { force, .. }
        | LawParams::ExplicitPi { force, .. } => force,
    }
}

/// Discrete closed-loop force response `(t s, F N)` to the law's configured setpoint applied
/// from the first telegram on, with the robot at rest on the surface (`X = X_E = 0`) and the
/// spring linear: sample `k` is the force in telegram `k + 1`, `t = k·h`.
pub fn force_step_response(
    cell: &CellModel,
    law: &LawParams,
    steps: usize,
) -> Result<Vec<(f64, f64)>, AnalysisError> {
    let dl = discrete_law(cell, law)?;
    let plant = DiscretePlant::new(cell.t_rob, cell.t_d, cell.cycle)?;
    let (num, den) = dl.force_response(cell, &plant);
    let input: Vec<f64> = (0..steps).map(|k| setpoint(law, k, cell.cycle)).collect();
    let out = response(&num, &den, &input)?;
    Ok(out
        .into_iter()
        .enumerate()
        .map(|(k, f)| (k as f64 * cell.cycle, f))
        .collect())
}

/// Discrete controller `K(z)` (position → minus command) of a law, as
/// `crate::control` computes it (see [`discrete_law`]).
pub fn discrete_controller(
    cell: &CellModel,
    law: &LawParams,
) -> Result<DiscreteController, AnalysisError> {
    Ok(discrete_law(cell, law)?.feedback(cell))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn impedance_deviation_matches_the_control_code_step_by_step() {
        // Impulse-free check: feed an arbitrary force sequence to both.
        let (m, d, c, h) = (30.0, 2.0, 50.0, 0.012);
        let (num, den) = impedance_deviation(m, d, c, h);
        let forces: Vec<f64> = (0..50).map(|k| ((k * 7 % 11) as f64) - 3.0).collect();
        let model = response(&num, &den, &forces).unwrap();
        let mut law = crate::control::impedance::Impedance::new(m, d, c, h);
        for (k, f) in forces.iter().enumerate() {
            let y = law.deviation(*f, h);
            assert!((y - model[k]).abs() < 1e-12 * (1.0 + y.abs()), "k={k}");
        }
    }

    #[test]
    fn damping_force_response_ends_at_eq_8() {
        let cell = CellModel::default();
        let law = LawParams::Damping {
            d: 5.0,
            velocity: 10.0,
        };
        let r = force_step_response(&cell, &law, 3000).unwrap();
        assert_eq!(r[0].1, 0.0);
        assert!((r[2999].1 - 50.0).abs() < 1e-3, "{:?}", &r[2990..]);
    }
}
