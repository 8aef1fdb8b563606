//! Position-based stiffness control (paper eq. 5, Figs. 4, 8, 9):
//! `ΔX_d = F/c`, command `X_cmd = X_d − ΔX_d`.
//!
//! Sign (Fig. 4): the correction backs the robot off by F/c, so with the environment at
//! X = 0 and `F = c_E·X` the steady state is `X = X_d − c_E·X/c`, i.e.
//! `F = c_E·c/(c_E + c)·X_d` (eq. 6).
//!
//! Filters (Fig. 8): G_F1 smooths X_d only and leaves the loop untouched (recommended,
//! T_F = 0.2 s); G_F2 filters the measured force before 1/c, G_F3 the command in front of
//! the robot — both sit inside the force loop and add lag to it ("the signal of the contact
//! force will be additionally filtered, which leads to a time delay in the closed loop").
//! Optional trajectory generation (Fig. 9) turns a target X_t into X_d before G_F1.

use super::axis::AxisInput;
use super::trajectory::Trajectory;
use crate::signal::filter::FirstOrder;

/// Stiffness law of one axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Stiffness {
    c: f64,
    /// Re-basing offset after a landing or a change of `c`, decays with `blend`.
    offset: f64,
    blend: f64,
    last_raw: f64,
    f1: Option<FirstOrder>,
    f2: Option<FirstOrder>,
    f3: Option<FirstOrder>,
    trajectory: Option<Trajectory>,
}

impl Stiffness {
    /// `c` in N/mm; filter time constants in s; trajectory as (v_max mm/s, a_max mm/s²).
    pub fn new(
        c: f64,
        f1: Option<f64>,
        f2: Option<f64>,
        f3: Option<f64>,
        trajectory: Option<(f64, f64)>,
    ) -> Self {
        Self {
            c,
            offset: 0.0,
            blend: 0.2,
            last_raw: 0.0,
            // G_F1 and G_F3 start from rest at 0 (as the paper's step responses do);
            // G_F2 smooths the measured force, which may already be non-zero.
            f1: f1.map(|t| FirstOrder::at_rest(t, 0.0)),
            f2: f2.map(FirstOrder::new),
            f3: f3.map(|t| FirstOrder::at_rest(t, 0.0)),
            trajectory: trajectory.map(|(v, a)| Trajectory::new(v, a)),
        }
    }

    /// One cycle: `setpoint` is X_d (or X_t with a trajectory); returns X_cmd (mm).
    pub fn step(&mut self, i: &AxisInput) -> f64 {
        let mut xd = i.setpoint;
        if let Some(t) = &mut self.trajectory {
            xd = t.step(xd, i.dt);
        }
        if let Some(f) = &mut self.f1 {
            xd = f.step(xd, i.dt);
        }
        let force = match &mut self.f2 {
            Some(f) => f.step(i.force, i.dt),
            None => i.force,
        };
        let cmd = xd - force / self.c;
        let raw = match &mut self.f3 {
            Some(f) => f.step(cmd, i.dt),
            None => cmd,
        };
        self.last_raw = raw;
        if self.offset != 0.0 {
            self.offset *= (-i.dt / self.blend).exp();
        }
        raw + self.offset
    }

    /// Time constant with which a re-basing offset decays, s (> 0).
    pub(crate) fn with_blend(mut self, blend: f64) -> Self {
        if blend.is_finite() && blend > 0.0 {
            self.blend = blend;
        }
        self
    }

    /// Landing (the approach): this cycle's command becomes `applied`; the offset
    /// decays with `blend`, so the steady state is eq. (6) again.
    pub fn rebase(&mut self, applied: f64) {
        let offset = applied - self.last_raw;
        if offset.is_finite() {
            self.offset = offset;
        }
    }

    /// The controller stiffness c, N/mm.
    pub(crate) fn contact_gain(&self) -> f64 {
        self.c
    }

    /// A new c (adaptive gains, eq. 13). Bumpless: the offset takes up the change
    /// of F/c at the force `force` and decays with `blend`.
    pub(crate) fn set_contact_gain(&mut self, c: f64, force: f64) {
        if c.is_finite() && c > 0.0 && c != self.c {
            let jump = force / self.c - force / c;
            if jump.is_finite() {
                self.offset -= jump;
            }
            self.c = c;
        }
    }

    /// Back to the state at start.
    pub fn reset(&mut self) {
        self.offset = 0.0;
        self.last_raw = 0.0;
        for f in [&mut self.f1, &mut self.f2, &mut self.f3]
            .into_iter()
            .flatten()
        {
            f.reset();
        }
        if let Some(t) = &mut self.trajectory {
            t.reset();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(force: f64, setpoint: f64) -> AxisInput {
        AxisInput {
            force,
            position: 0.0,
            setpoint,
            in_contact: false,
            dt: 0.012,
        }
    }

    #[test]
    fn eq5_backs_off_by_force_over_c() {
        let mut s = Stiffness::new(128.0, None, None, None, None);
        assert!((s.step(&input(64.0, 1.0)) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn gf1_step_response_is_first_order() {
        let mut s = Stiffness::new(128.0, Some(0.2), None, None, None);
        for k in 1..=100 {
            let y = s.step(&input(0.0, 1.0));
            let e = 1.0 - (-(k as f64) * 0.012 / 0.2).exp();
            assert!((y - e).abs() <= 0.01 * e);
        }
    }
}
