//! Continuous transfer functions: rational part times an optional dead time.
//!
//! The robot of eq. (9) is `e^{-sT_d}/(1+T_Rob s)`, so every open loop of the
//! paper is `N(s)/D(s)·e^{-sT_d}` — except explicit P with positive position
//! feedback, whose loop `G_Rob/(1 − G_Rob)` has the dead time in the
//! denominator too ([`PositionFeedbackLoop`]). Both answer
//! [`FrequencyResponse`], which is all the Nyquist analysis needs.

use nalgebra::Complex;

use super::polynomial::Polynomial;

/// Anything with a frequency response `L(jω)`.
pub trait FrequencyResponse {
    /// `L(jω)` at angular frequency `omega` (rad/s).
    fn response(&self, omega: f64) -> Complex<f64>;
    /// Number of open-loop poles at `s = 0` (integrators), which decides how
    /// the Nyquist contour is indented.
    fn integrators(&self) -> usize;
}

/// `N(s)/D(s)·e^{-s·dead_time}`.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferFunction {
    /// Numerator `N(s)`.
    pub num: Polynomial,
    /// Denominator `D(s)`.
    pub den: Polynomial,
    /// Dead time, s.
    pub dead_time: f64,
}

impl TransferFunction {
    /// A rational transfer function without dead time.
    pub fn rational(num: Polynomial, den: Polynomial) -> Self {
        Self {
            num,
            den,
            dead_time: 0.0,
        }
    }

    /// A first-order lag `k/(1 + T s)`.
    #[cfg(test)]
    pub(crate) fn first_order(k: f64, t: f64) -> Self {
        Self::rational(Polynomial::constant(k), Polynomial::new(vec![1.0, t]))
    }

    /// Series connection (product); dead times add.
    pub fn series(&self, other: &TransferFunction) -> Self {
        Self {
            num: self.num.mul(&other.num),
            den: self.den.mul(&other.den),
            dead_time: self.dead_time + other.dead_time,
        }
    }

    /// The same with the dead time replaced.
    pub(crate) fn with_dead_time(mut self, dead_time: f64) -> Self {
        self.dead_time = dead_time;
        self
    }

    /// Characteristic polynomial `D + N` of the unity negative-feedback loop,
    /// meaningful (and exact) only without dead time.
    pub fn characteristic(&self) -> Polynomial {
        self.den.add(&self.num)
    }

    /// Value at complex `s` including the dead time.
    pub(crate) fn eval(&self, s: Complex<f64>) -> Complex<f64> {
        let delay = (-s * self.dead_time).exp();
        self.num.eval_complex(s) / self.den.eval_complex(s) * delay
    }
}

impl FrequencyResponse for TransferFunction {
    fn response(&self, omega: f64) -> Complex<f64> {
        self.eval(Complex::new(0.0, omega))
    }

    fn integrators(&self) -> usize {
        self.den.coeffs().iter().take_while(|&&c| c == 0.0).count()
    }
}

/// Loop of explicit P force control with positive position feedback,
/// `X_cmd = X + K_p (F_d − F)` on `X = G_Rob X_cmd`, `F = c_E X`.
///
/// Derivation: `X = G (X + K_p e)` ⇒ `X (1 − G) = G K_p e` ⇒
/// `X = K_p · G/(1 − G) · e`, so the open loop from force error to force is
/// `L = c_E K_p · G/(1 − G) = c_E K_p e^{-sT_d} / (1 + T_Rob s − e^{-sT_d})`.
/// Without dead time `L = c_E K_p/(T_Rob s)`: the positive feedback of the
/// lag turns the P controller into an integrator with gain `K_p/T_Rob`
/// (≈ explicit I with `K_i = K_p/(T_Rob + T_d)` at low frequency). The
/// denominator has no zeros with `Re s > 0` (there `|1 + T s| > 1 > |e^{-sT_d}|`),
/// only the one at `s = 0`, so the Nyquist criterion applies with no
/// unstable open-loop poles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionFeedbackLoop {
    /// `c_E·K_p` (1/mm · mm = dimensionless per N/N), here N/mm · mm/N.
    pub gain: f64,
    /// `T_Rob`, s.
    pub time_constant: f64,
    /// `T_d`, s.
    pub dead_time: f64,
}

impl FrequencyResponse for PositionFeedbackLoop {
    fn response(&self, omega: f64) -> Complex<f64> {
        let s = Complex::new(0.0, omega);
        let delay = (-s * self.dead_time).exp();
        let den = Complex::new(1.0, 0.0) + s * self.time_constant - delay;
        delay * self.gain / den
    }

    fn integrators(&self) -> usize {
        1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_order_lag_at_corner_frequency() {
        // 1/(1 + Ts) at ω = 1/T: magnitude 1/√2, phase −45°
        let g = TransferFunction::first_order(1.0, 0.5);
        let r = g.response(2.0);
        assert!((r.norm() - 0.5f64.sqrt()).abs() < 1e-12);
        assert!((r.arg().to_degrees() + 45.0).abs() < 1e-10);
    }

    #[test]
    fn dead_time_only_rotates_phase() {
        let g = TransferFunction::first_order(1.0, 0.0).with_dead_time(0.036);
        let r = g.response(10.0);
        assert!((r.norm() - 1.0).abs() < 1e-12);
        assert!((r.arg() + 0.36).abs() < 1e-12);
    }

    #[test]
    fn position_feedback_is_integrator_without_dead_time() {
        // L = K/(T s): |L(jω)| = K/(Tω), phase −90°
        let l = PositionFeedbackLoop {
            gain: 2.0,
            time_constant: 0.5,
            dead_time: 0.0,
        };
        let r = l.response(4.0);
        assert!((r.norm() - 1.0).abs() < 1e-12);
        assert!((r.arg().to_degrees() + 90.0).abs() < 1e-10);
    }
}
