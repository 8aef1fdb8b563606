//! Explicit I / PI force control (the paper's reference \[6\]): `Ẋ_cmd = K_i·(F_d − F)`,
//! the command integrates; with `kp > 0` it is a PI, `X_cmd = X_I + K_p·(F_d − F)`.
//! Steady state `F = F_d`; in free space the approach speed is `K_i·F_d`.
//!
//! Anti-windup, two layers:
//! 1. clamp — the integrator state X_I is kept within ±`integral_limit` (mm);
//! 2. back-calculation with infinite tracking gain — when the safety limits clip the
//!    command, the controller calls [`ExplicitI::track`] and the integrator is re-based to
//!    `applied − K_p·e`, so the state never runs ahead of what the robot was sent and
//!    recovers at once when the error reverses.
//!
//! Gain switching (ki_free / ki_contact) is bumpless: only the integration rate changes.
//! Discretisation: exact integrator of the held error, `X_I⁺ = X_I + dt·K_i·e`.

use super::axis::AxisInput;

/// Explicit I/PI law of one axis.
#[derive(Debug, Clone, PartialEq)]
pub struct ExplicitI {
    ki_free: f64,
    ki_contact: f64,
    kp: f64,
    limit: f64,
    integral: f64,
    last_error: f64,
}

impl ExplicitI {
    /// `ki` mm/(N·s), switched gains default to it; `kp` mm/N; `integral_limit` mm.
    pub fn new(
        ki: f64,
        ki_free: Option<f64>,
        ki_contact: Option<f64>,
        kp: f64,
        integral_limit: Option<f64>,
    ) -> Self {
        Self {
            ki_free: ki_free.unwrap_or(ki),
            ki_contact: ki_contact.unwrap_or(ki),
            kp,
            limit: integral_limit.unwrap_or(f64::INFINITY),
            integral: 0.0,
            last_error: 0.0,
        }
    }

    /// One cycle: `setpoint` is F_d (N); returns X_cmd (mm).
    pub fn step(&mut self, i: &AxisInput) -> f64 {
        let ki = if i.in_contact {
            self.ki_contact
        } else {
            self.ki_free
        };
        let e = i.setpoint - i.force;
        self.integral = (self.integral + i.dt * ki * e).clamp(-self.limit, self.limit);
        self.last_error = e;
        self.integral + self.kp * e
    }

    /// Back-calculation: adopt the command actually sent.
    pub fn track(&mut self, applied: f64) {
        self.integral = (applied - self.kp * self.last_error).clamp(-self.limit, self.limit);
    }

    /// The integral gain used in contact, mm/(N·s).
    pub(crate) fn contact_gain(&self) -> f64 {
        self.ki_contact
    }

    /// A new contact gain (adaptive gains): bumpless, the integrator keeps its state.
    pub(crate) fn set_contact_gain(&mut self, ki_contact: f64) {
        if ki_contact.is_finite() && ki_contact > 0.0 {
            self.ki_contact = ki_contact;
        }
    }

    /// Integrator state X_I, mm.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// Back to zero.
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.last_error = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrates_error_and_clamps() {
        let mut l = ExplicitI::new(0.1, None, None, 0.0, Some(1.0));
        let i = AxisInput {
            force: 0.0,
            position: 0.0,
            setpoint: 50.0,
            in_contact: false,
            dt: 0.012,
        };
        // Free space: Ẋ = K_i·F_d = 5 mm/s.
        for k in 1..=10 {
            assert!((l.step(&i) - 5.0 * 0.012 * k as f64).abs() < 1e-12);
        }
        for _ in 0..1000 {
            l.step(&i);
        }
        assert_eq!(l.integral(), 1.0);
        // Error reverses: comes off the clamp at once (no wound-up state).
        let back = AxisInput { force: 100.0, ..i };
        assert!(l.step(&back) < 1.0);
    }
}
