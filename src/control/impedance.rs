//! Position-based impedance control (paper eq. 3, Fig. 14): `F = m·s²ΔX_d + d·sΔX_d + c·ΔX_d`,
//! command `X_cmd = X_d − ΔX_d`. Steady state on a spring (c > 0) is eq. (6), as for
//! stiffness control; c = 0 is the mass–damper of eq. (17) (hand guidance), m = 0 reduces to
//! the first-order `d·ΔẊ + c·ΔX = F` or, with d = 0 too, to the pure gain `F/c`.
//!
//! Units: `m` is configured in kg but forces are in N and positions in mm, so
//! `m·s²ΔX` needs N·s²/mm; 1 N·s²/mm = 1000 kg, hence `m_internal = m_kg / 1000`
//! ([`KG_TO_NS2_PER_MM`]). With this the paper's critical mass comes out right:
//! Routh–Hurwitz on eq. (19) gives `m_crit = T_Rob·d²/(T_Rob·c_E − d)` = 0.5·4/(41 − 2)
//! = 0.05128 N·s²/mm = 51.3 kg ("approximately 51.5 kg").
//!
//! Discretisation: exact zero-order hold on F. With `x = [ΔX, ΔẊ]`, `ẋ = A·x + B·F`,
//! `A = [[0, 1], [−c/m, −d/m]]`, `B = [0, 1/m]`, one cycle is `x⁺ = Φ·x + Γ·F` where
//! `[[Φ, Γ], [0, 1]] = exp([[A, B], [0, 0]]·dt)`. This is stable for every m > 0 (the
//! discrete poles are `e^{λ·dt}`, inside the unit circle whenever λ is in the left half
//! plane). Explicit Euler (`x⁺ = x + dt·(A·x + B·F)`) is NOT: its poles `1 + λ·dt` leave
//! the unit circle once `dt·d/m > 2`, i.e. for m < dt·d/2 = 12 kg at d = 2 N·s/mm and 12 ms
//! (the test `explicit_euler_diverges_for_small_mass` shows it).

use super::axis::AxisInput;
use nalgebra::{Matrix2, Matrix3, Vector2};

/// kg → N·s²/mm (forces in N, positions in mm).
pub const KG_TO_NS2_PER_MM: f64 = 1.0e-3;

/// Discrete model of `ΔX(s)/F(s) = 1/(m·s² + d·s + c)` for one `dt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Discrete {
    /// m = d = 0: `ΔX = F/c`.
    Gain(f64),
    /// `x⁺ = Φ·x + Γ·F`.
    Linear {
        /// State transition over dt.
        phi: Matrix2<f64>,
        /// Input matrix over dt.
        gamma: Vector2<f64>,
    },
}

/// Exact ZOH discretisation; `m` in N·s²/mm, `d` N·s/mm, `c` N/mm.
pub(crate) fn discretise(m: f64, d: f64, c: f64, dt: f64) -> Discrete {
    if m > 0.0 {
        let aug = Matrix3::new(0.0, 1.0, 0.0, -c / m, -d / m, 1.0 / m, 0.0, 0.0, 0.0) * dt;
        let e = aug.exp();
        Discrete::Linear {
            phi: Matrix2::new(e[(0, 0)], e[(0, 1)], e[(1, 0)], e[(1, 1)]),
            gamma: Vector2::new(e[(0, 2)], e[(1, 2)]),
        }
    } else if d > 0.0 {
        // First order d·ẋ + c·x = F; velocity state unused.
        let (a, b) = if c > 0.0 {
            let a = (-c * dt / d).exp();
            (a, (1.0 - a) / c)
        } else {
            (1.0, dt / d)
        };
        Discrete::Linear {
            phi: Matrix2::new(a, 0.0, 0.0, 0.0),
            gamma: Vector2::new(b, 0.0),
        }
    } else {
        Discrete::Gain(1.0 / c)
    }
}

/// Impedance law of one axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Impedance {
    m: f64,
    d: f64,
    c: f64,
    dt: f64,
    model: Discrete,
    state: Vector2<f64>,
}

impl Impedance {
    /// `m_kg` in kg (converted), `d` N·s/mm, `c` N/mm, nominal cycle `dt` s.
    pub fn new(m_kg: f64, d: f64, c: f64, dt: f64) -> Self {
        let m = m_kg * KG_TO_NS2_PER_MM;
        Self {
            m,
            d,
            c,
            dt,
            model: discretise(m, d, c, dt),
            state: Vector2::zeros(),
        }
    }

    /// ΔX_d response to the force held over this cycle; re-discretises only if dt changed.
    pub fn deviation(&mut self, force: f64, dt: f64) -> f64 {
        if dt != self.dt {
            self.dt = dt;
            self.model = discretise(self.m, self.d, self.c, dt);
        }
        match self.model {
            Discrete::Gain(g) => {
                self.state[0] = g * force;
            }
            Discrete::Linear { phi, gamma } => {
                self.state = phi * self.state + gamma * force;
            }
        }
        self.state[0]
    }

    /// One cycle: `setpoint` is X_d (mm); returns X_cmd = X_d − ΔX_d (mm).
    pub fn step(&mut self, i: &AxisInput) -> f64 {
        i.setpoint - self.deviation(i.force, i.dt)
    }

    /// Anti-windup: re-base ΔX_d so that X_d − ΔX_d equals the command actually sent.
    pub fn track(&mut self, setpoint: f64, applied: f64) {
        self.state[0] = setpoint - applied;
    }

    /// The target stiffness c, N/mm.
    pub fn stiffness(&self) -> f64 {
        self.c
    }

    /// Landing (the approach): the command sent becomes `X_d − ΔX_d` at rest
    /// (`ΔẊ_d = 0`); the impedance dynamics take it on from there.
    pub fn rebase(&mut self, setpoint: f64, applied: f64) {
        self.state = Vector2::new(setpoint - applied, 0.0);
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.state = Vector2::zeros();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Analytic unit-force step response of 1/(m s² + d s + c), c > 0.
    fn analytic(m: f64, d: f64, c: f64, t: f64) -> f64 {
        let wn = (c / m).sqrt();
        let z = d / (2.0 * (m * c).sqrt());
        let g = 1.0 / c;
        if z < 1.0 {
            let wd = wn * (1.0 - z * z).sqrt();
            g * (1.0 - (-z * wn * t).exp() * ((wd * t).cos() + z * wn / wd * (wd * t).sin()))
        } else {
            let r = (z * z - 1.0).sqrt();
            let (p1, p2) = (-wn * (z - r), -wn * (z + r));
            g * (1.0 - (p2 * (p1 * t).exp() - p1 * (p2 * t).exp()) / (p2 - p1))
        }
    }

    fn check(m_kg: f64, d: f64, c: f64) {
        let dt = 0.012;
        let mut l = Impedance::new(m_kg, d, c, dt);
        let m = m_kg * KG_TO_NS2_PER_MM;
        for k in 1..=500 {
            let y = l.deviation(1.0, dt);
            let e = analytic(m, d, c, k as f64 * dt);
            assert!((y - e).abs() <= 0.01 / c, "k={k} {y} vs {e}");
        }
    }

    #[test]
    fn underdamped_step_matches_transfer_function() {
        check(100.0, 0.5, 128.0); // ζ ≈ 0.07
        check(10.0, 0.5, 128.0); // ζ ≈ 0.22
    }

    #[test]
    fn overdamped_step_matches_transfer_function() {
        check(10.0, 5.0, 128.0); // ζ ≈ 2.2
        check(1.0, 2.0, 128.0); // ζ ≈ 2.8, m below the Euler bound
    }

    #[test]
    fn mass_damper_ramps_and_first_order_and_gain() {
        let dt = 0.012;
        // c = 0: ΔX(t) = t/d − m/d²·(1 − e^{−d t/m}) for a unit force step.
        let (m, d) = (10.0 * KG_TO_NS2_PER_MM, 2.0);
        let mut l = Impedance::new(10.0, d, 0.0, dt);
        for k in 1..=300 {
            let t = k as f64 * dt;
            let e = t / d - m / (d * d) * (1.0 - (-d * t / m).exp());
            assert!((l.deviation(1.0, dt) - e).abs() <= 0.01 * e);
        }
        // m = 0: (1 − e^{−c t/d})/c.
        let mut l = Impedance::new(0.0, 5.0, 128.0, dt);
        for k in 1..=100 {
            let e = (1.0 - (-128.0 * k as f64 * dt / 5.0).exp()) / 128.0;
            assert!((l.deviation(1.0, dt) - e).abs() <= 0.01 * e);
        }
        let mut l = Impedance::new(0.0, 0.0, 128.0, dt);
        assert!((l.deviation(64.0, dt) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn explicit_euler_diverges_for_small_mass() {
        // m = 1 kg, d = 2 N·s/mm, c = 128 N/mm at 12 ms: dt·d/m = 24 > 2.
        let (m, d, c, dt) = (1.0 * KG_TO_NS2_PER_MM, 2.0, 128.0, 0.012);
        let (mut x, mut v) = (0.0f64, 0.0f64);
        for _ in 0..50 {
            let a = (1.0 - d * v - c * x) / m;
            x += dt * v;
            v += dt * a;
        }
        assert!(
            !x.is_finite() || x.abs() > 1e6,
            "Euler should blow up, x = {x}"
        );
        let mut l = Impedance::new(1.0, d, c, dt);
        let mut y = 0.0;
        for _ in 0..50 {
            y = l.deviation(1.0, dt);
        }
        assert!(
            (y - 1.0 / c).abs() < 1e-6,
            "exact ZOH settles at 1/c, got {y}"
        );
    }
}
