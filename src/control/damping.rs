//! Position-based damping control (paper eq. 7, Fig. 11): the velocity correction
//! `ΔẊ_d = F/d` and the desired velocity Ẋ_d are integrated into the position command,
//! `X_cmd = ∫ (Ẋ_d − F/d) dt`, so the steady state is `F = d·Ẋ_d` (eq. 8), independent of
//! the environment stiffness.
//!
//! Gain switching (§V, "the dilemma of the integral controller"): written in force form,
//! `Ẋ_cmd = (d·Ẋ_d − F)/d_active`, the target force `d·Ẋ_d` keeps eq. (8) with the nominal
//! d, while a low `d_free` gives a fast approach (`d·Ẋ_d/d_free`) and `d_contact` a stable
//! press. Without switching this is exactly `Ẋ_d − F/d`. The switch is bumpless by nature:
//! only the integration rate changes, the integrator state (the correction) is kept.
//!
//! Discretisation: the integrator of a held input is exact, `X⁺ = X + dt·u`.

use super::axis::AxisInput;

/// Damping law of one axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Damping {
    d: f64,
    d_free: f64,
    d_contact: f64,
    x: f64,
}

impl Damping {
    /// `d` N·s/mm; `d_free`/`d_contact` default to `d`.
    pub fn new(d: f64, d_free: Option<f64>, d_contact: Option<f64>) -> Self {
        Self {
            d,
            d_free: d_free.unwrap_or(d),
            d_contact: d_contact.unwrap_or(d),
            x: 0.0,
        }
    }

    /// One cycle: `setpoint` is Ẋ_d (mm/s); returns X_cmd (mm).
    pub fn step(&mut self, i: &AxisInput) -> f64 {
        let d_active = if i.in_contact {
            self.d_contact
        } else {
            self.d_free
        };
        self.x += i.dt * (self.d * i.setpoint - i.force) / d_active;
        self.x
    }

    /// Anti-windup: adopt the command actually sent after the limits.
    pub fn track(&mut self, applied: f64) {
        self.x = applied;
    }

    /// The damping used in contact, N·s/mm.
    pub(crate) fn contact_gain(&self) -> f64 {
        self.d_contact
    }

    /// A new contact damping (adaptive gains): only the integration rate changes, the
    /// state is kept, so the change is bumpless and eq. (8) still holds with `d`.
    pub(crate) fn set_contact_gain(&mut self, d_contact: f64) {
        if d_contact.is_finite() && d_contact > 0.0 {
            self.d_contact = d_contact;
        }
    }

    /// Back to zero correction.
    pub fn reset(&mut self) {
        self.x = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrator_ramp_matches_continuous() {
        // Open loop, constant F: X(t) = (Ẋ_d − F/d)·t.
        let mut l = Damping::new(5.0, None, None);
        let i = AxisInput {
            force: 20.0,
            position: 0.0,
            setpoint: 10.0,
            in_contact: false,
            dt: 0.012,
        };
        for k in 1..=500 {
            let x = l.step(&i);
            let e = (10.0 - 20.0 / 5.0) * k as f64 * 0.012;
            assert!((x - e).abs() <= 0.01 * e.abs());
        }
    }
}
