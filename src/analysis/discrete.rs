//! The loop at the interpolation cycle, exactly as the lockstep simulation runs it.
//!
//! Plant: the exact zero-order-hold discretisation of eq. (9) that
//! `sim::plant` implements. With `a = e^{−h/T}`, `T_d = d·h + τ`:
//! `y[k+1] = a·y[k] + b₁·u[k−d−1] + b₀·u[k−d]`, `b₁ = e^{−(h−τ)/T} − a`,
//! `b₀ = 1 − e^{−(h−τ)/T}`, i.e.
//! `P(z) = (b₀ z + b₁) / (z^{d+1} (z − a))`.
//!
//! Timing convention (the lockstep cycle): in cycle `k` the controller sees
//! the force of the pose `X[k]` reported by the robot, computes the command
//! `u[k]`, and the plant advances to `X[k+1]`. All transport and sensor
//! delays are lumped into `T_d`, as in the paper.
//!
//! Controller: any linear law written as `u = −K(z)·X + reference`, with
//! `F = c_E X` in contact folded into `K`. The closed loop's characteristic
//! polynomial is `A_P·K_d + B_P·K_n`; it is stable iff all its roots lie
//! strictly inside the unit circle.

use nalgebra::Complex;
use serde::Serialize;

use super::AnalysisError;
use super::polynomial::Polynomial;
use crate::signal::zoh::Zoh;

/// `P(z) = num/den` of the robot at the cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscretePlant {
    /// `b₀ z + b₁`.
    pub num: Polynomial,
    /// `z^{d+1}(z − a)`.
    pub den: Polynomial,
    /// Whole cycles of dead time `d`.
    pub delay_cycles: usize,
}

/// Longest dead time accepted, in cycles (the same bound as the plant's delay line).
pub const MAX_DELAY_CYCLES: usize = 250;

impl DiscretePlant {
    /// ZOH discretisation of `e^{-sT_d}/(1 + T s)` at cycle `h`.
    pub fn new(time_constant: f64, dead_time: f64, cycle: f64) -> Result<Self, AnalysisError> {
        positive("cell.cycle", cycle)?;
        non_negative("cell.time_constant", time_constant)?;
        non_negative("cell.dead_time", dead_time)?;
        let Zoh {
            delay: d,
            a,
            b1,
            b0,
        } = Zoh::new(time_constant, dead_time, cycle);
        if d > MAX_DELAY_CYCLES {
            return Err(AnalysisError::Invalid {
                name: "cell.dead_time",
                value: dead_time,
                why: "longer than 250 cycles",
            });
        }
        let den = Polynomial::monomial(d + 1).mul(&Polynomial::new(vec![-a, 1.0]));
        Ok(Self {
            num: Polynomial::new(vec![b1, b0]),
            den,
            delay_cycles: d,
        })
    }
}

/// `K(z) = num/den` from position to (minus) command, in powers of `z`.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteController {
    /// `K_n(z)`.
    pub num: Polynomial,
    /// `K_d(z)`.
    pub den: Polynomial,
}

impl DiscreteController {
    /// A static gain `k`.
    pub fn gain(k: f64) -> Self {
        Self {
            num: Polynomial::constant(k),
            den: Polynomial::constant(1.0),
        }
    }

    /// Series connection.
    pub fn series(&self, other: &DiscreteController) -> Self {
        Self {
            num: self.num.mul(&other.num),
            den: self.den.mul(&other.den),
        }
    }
}

/// One closed-loop pole in the z-plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pole {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
    /// `|z|`; the loop is stable iff every pole has `|z| < 1`.
    pub magnitude: f64,
}

/// Characteristic polynomial `A_P K_d + B_P K_n` of the closed loop.
pub fn characteristic(plant: &DiscretePlant, ctrl: &DiscreteController) -> Polynomial {
    plant.den.mul(&ctrl.den).add(&plant.num.mul(&ctrl.num))
}

/// Closed-loop poles, largest magnitude first.
pub(crate) fn closed_loop_poles(
    plant: &DiscretePlant,
    ctrl: &DiscreteController,
) -> Result<Vec<Pole>, AnalysisError> {
    let roots: Vec<Complex<f64>> = characteristic(plant, ctrl).roots()?;
    let mut poles: Vec<Pole> = roots
        .iter()
        .map(|r| Pole {
            re: r.re,
            im: r.im,
            magnitude: r.norm(),
        })
        .collect();
    poles.sort_by(|a, b| b.magnitude.total_cmp(&a.magnitude));
    Ok(poles)
}

/// Largest pole magnitude (spectral radius); `< 1` means stable.
pub fn spectral_radius(
    plant: &DiscretePlant,
    ctrl: &DiscreteController,
) -> Result<f64, AnalysisError> {
    Ok(closed_loop_poles(plant, ctrl)?
        .first()
        .map_or(0.0, |p| p.magnitude))
}

/// Stability of the discrete closed loop (poles strictly inside the unit circle,
/// with a 1e-9 guard so an integrator left on the circle counts as not stable).
pub(crate) fn is_stable(
    plant: &DiscretePlant,
    ctrl: &DiscreteController,
) -> Result<bool, AnalysisError> {
    Ok(spectral_radius(plant, ctrl)? < 1.0 - 1e-9)
}

/// Output of `num(z)/den(z)` (causal: `deg num ≤ deg den`) driven by `input`, from rest.
///
/// The difference equation `Σ den_i y[k−n+i] = Σ num_i u[k−n+i]` run forward; this is how the
/// closed-loop step response is computed sample by sample.
pub fn response(
    num: &Polynomial,
    den: &Polynomial,
    input: &[f64],
) -> Result<Vec<f64>, AnalysisError> {
    let n = den.degree();
    let a = den.coeffs();
    let b = num.coeffs();
    let lead = a.last().copied().unwrap_or(0.0);
    if lead == 0.0 || !lead.is_finite() {
        return Err(AnalysisError::ZeroPolynomial);
    }
    if num.degree() > n && !num.is_zero() {
        return Err(AnalysisError::Unsupported {
            what: "non-causal transfer function (numerator degree above the denominator's)",
        });
    }
    let mut y = vec![0.0; input.len()];
    for k in 0..input.len() {
        let mut acc = 0.0;
        for i in 0..=n {
            // term of power i acts on sample k − n + i
            let Some(j) = (k + i).checked_sub(n) else {
                continue;
            };
            if let (Some(bi), Some(u)) = (b.get(i), input.get(j)) {
                acc += bi * u;
            }
            if i < n
                && let (Some(ai), Some(yj)) = (a.get(i), y.get(j))
            {
                acc -= ai * yj;
            }
        }
        let v = acc / lead;
        if !v.is_finite() {
            return Err(AnalysisError::NonFinite {
                what: "closed-loop response",
            });
        }
        if let Some(slot) = y.get_mut(k) {
            *slot = v;
        }
    }
    Ok(y)
}

fn positive(name: &'static str, v: f64) -> Result<(), AnalysisError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(AnalysisError::Invalid {
            name,
            value: v,
            why: "must be > 0",
        })
    }
}

fn non_negative(name: &'static str, v: f64) -> Result<(), AnalysisError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(AnalysisError::Invalid {
            name,
            value: v,
            why: "must be ≥ 0",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plant_polynomials_match_hand_derivation() {
        // T = 0.5, h = 12 ms, T_d = 36 ms: P = (1 − a)/(z³(z − a)), a = e^{−0.024}.
        let p = DiscretePlant::new(0.5, 0.036, 0.012).unwrap();
        let a = (-0.024f64).exp();
        assert_eq!(p.delay_cycles, 3);
        assert!((p.num.eval(1.0) - (1.0 - a)).abs() < 1e-15);
        assert_eq!(p.den.degree(), 5);
        assert!((p.den.coeffs()[4] + a).abs() < 1e-15);
        // DC gain 1: B(1)/A(1) = (1 − a)/(1 − a)
        assert!((p.num.eval(1.0) / p.den.eval(1.0) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn response_of_a_first_order_lag_is_its_recursion() {
        // y[k] = 0.5 y[k−1] + u[k−1]: 1/(z − 0.5), unit step → 2(1 − 0.5^k)
        let y = response(
            &Polynomial::constant(1.0),
            &Polynomial::new(vec![-0.5, 1.0]),
            &[1.0; 20],
        )
        .unwrap();
        for (k, v) in y.iter().enumerate() {
            assert!((v - 2.0 * (1.0 - 0.5f64.powi(k as i32))).abs() < 1e-15);
        }
    }

    #[test]
    fn proportional_loop_without_delay() {
        // T_d = 0: char z − a + k(1 − a); pole at a − k(1 − a); unstable for k > (1+a)/(1−a).
        let p = DiscretePlant::new(0.5, 0.0, 0.012).unwrap();
        let a = (-0.024f64).exp();
        let k = 3.0;
        let poles = closed_loop_poles(&p, &DiscreteController::gain(k)).unwrap();
        let nonzero: Vec<&Pole> = poles.iter().filter(|q| q.magnitude > 1e-12).collect();
        assert_eq!(nonzero.len(), 1);
        assert!((nonzero[0].re - (a - k * (1.0 - a))).abs() < 1e-12);
        let k_crit = (1.0 + a) / (1.0 - a);
        assert!(is_stable(&p, &DiscreteController::gain(0.99 * k_crit)).unwrap());
        assert!(!is_stable(&p, &DiscreteController::gain(1.01 * k_crit)).unwrap());
    }
}
