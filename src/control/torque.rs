//! The torque law of a rotational axis (A, B, C in per-axis mode): damping
//! control (paper eq. 7) written for a torque, `φ̇_cmd = (τ_d − τ)/d_rot`, so the
//! steady state is `τ = τ_d` whatever the rotational stiffness of the contact.
//!
//! Sign convention: `τ` is the torque the tool exerts on the part about the
//! axis (the pressing force's convention, `τ = −reaction`), `φ` the rotation
//! about that axis, right-handed, deg. A flat tool face pressed on a plate it is
//! not aligned with presses harder on one edge: `τ` points so that a rotation
//! with `τ_d = 0` turns the face onto the plate (the reaction's direction) —
//! the law aligns the tool.
//!
//! Lead (`…torque.lead`, `T_L`, s, default 0): `φ_cmd = ∫u dt + T_L·u` with
//! `u = (τ_d − τ)/d_rot`. The robot follows the command with its lag
//! `1/(1 + T_Rob·s)` (eq. 9), so the torque loop on a contact of rotational
//! stiffness `K` is `K(1 + T_L·s)/(d_rot·s·(1 + T_Rob·s))`; with `T_L = T_Rob`
//! the zero cancels the robot's pole whatever `K` is, and the loop is the
//! integrator `K/(d_rot·s)` (plus the dead time): no overshoot from the lag,
//! time constant `d_rot/K`. `T_L = 0` is the plain damping form.
//!
//! Units: `d_rot` in N·m·s/deg (so `1/d_rot` is deg/s per N·m), `τ` in N·m,
//! `φ` in deg. Discretisation: the integrator of a held input is exact,
//! `φ⁺ = φ + dt·u`, as in [`super::damping`].

use super::axis::AxisInput;

/// Torque law of one rotational axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Torque {
    d: f64,
    lead: f64,
    /// The integral part, deg.
    phi: f64,
    /// The last rate `u`, deg/s.
    u: f64,
}

impl Torque {
    /// `d` N·m·s/deg, `lead` s.
    pub fn new(d: f64, lead: f64) -> Self {
        Self {
            d,
            lead,
            phi: 0.0,
            u: 0.0,
        }
    }

    /// One cycle: `force` is the pressing torque τ (N·m), `setpoint` τ_d (N·m);
    /// returns the rotation command φ (deg).
    pub fn step(&mut self, i: &AxisInput) -> f64 {
        self.u = (i.setpoint - i.force) / self.d;
        self.phi += i.dt * self.u;
        self.phi + self.lead * self.u
    }

    /// Anti-windup: adopt the command actually sent after the limits (the
    /// integral part is what makes the command `applied` with this rate).
    pub fn track(&mut self, applied: f64) {
        self.phi = applied - self.lead * self.u;
    }

    /// Back to zero rotation.
    pub fn reset(&mut self) {
        self.phi = 0.0;
        self.u = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rotational_spring_settles_to_the_torque_target_with_time_constant_d_over_k() {
        // τ = K·(φ − φ_E): the loop φ̇ = (τ_d − K(φ − φ_E))/d is first order,
        // φ(t) = φ_∞ + (φ_0 − φ_∞)·e^{−tK/d}, φ_∞ = φ_E + τ_d/K (plant without lag).
        let (k, d, phi_e, tau_d, dt) = (0.14, 0.07, -10.0, 0.0, 0.001);
        let mut l = Torque::new(d, 0.0);
        let mut phi = 0.0;
        for step in 1..=2000 {
            let i = AxisInput {
                force: k * (phi - phi_e),
                position: phi,
                setpoint: tau_d,
                in_contact: true,
                dt,
            };
            phi = l.step(&i);
            let t = step as f64 * dt;
            let exact = phi_e + (0.0 - phi_e) * (-t * k / d).exp();
            assert!(
                (phi - exact).abs() < 2e-3 * phi_e.abs(),
                "{t}: {phi} vs {exact}"
            );
        }
        assert!((phi - phi_e).abs() < 0.2);
    }

    #[test]
    fn with_the_lead_equal_to_the_robot_lag_the_loop_is_first_order() {
        // Robot: φ_act' = (φ_cmd − φ_act)/T (eq. 9 without dead time), contact
        // τ = K·(φ_act − φ_E). With T_L = T the closed loop is
        // φ_act(t) = φ_E·(1 − e^{−tK/d}): no overshoot.
        let (k, d, t_rob, phi_e, dt) = (0.2, 0.1, 0.5, -10.0, 0.0005);
        let mut l = Torque::new(d, t_rob);
        let (mut act, mut cmd) = (0.0, 0.0);
        for step in 1..=8000 {
            let i = AxisInput {
                force: k * (act - phi_e),
                position: act,
                setpoint: 0.0,
                in_contact: true,
                dt,
            };
            // The command's step at t = 0 (the lead's P part) is what the
            // exact solution starts from: φ_cmd(0⁺) = T_L·u(0).
            cmd = l.step(&i);
            act += dt * (cmd - act) / t_rob;
            let t = step as f64 * dt;
            let exact = phi_e * (1.0 - (-t * k / d).exp());
            assert!((act - exact).abs() < 0.02, "{t}: {act} vs {exact}");
            assert!(act >= phi_e - 1e-9, "overshoot at {t}: {act}");
        }
        assert!((cmd - phi_e).abs() < 0.01);
    }
}
