//! The one first-order low pass of the crate, `G_F(s) = 1/(1 + T_F·s)` (paper eq. 14),
//! for scalars (the stiffness law's G_F1..G_F3) and for whole wrenches (the sensor
//! path's low pass, `ft::processing`).
//!
//! Discretised exactly for an input held over each step: `y ← y + α·(x − y)` with
//! `α = 1 − e^{−dt/T}`. Exact (rather than `α = dt/(T+dt)` or `dt/T`) so a step reads
//! `1 − e^{−t/T}` at every sample whatever the cycle time and even when `dt` jitters —
//! a changed or jittering cycle does not change the filter. Convention: the k-th call
//! returns `y(k·dt)` for the input held over the last `dt`.

use core::ops::{Add, Mul, Sub};

/// What the filter can smooth: anything with `+`, `−` and scaling by `f64`.
pub trait Signal: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<f64, Output = Self> {}

impl<T: Copy + Add<Output = T> + Sub<Output = T> + Mul<f64, Output = T>> Signal for T {}

/// One first-order lag. `T ≤ 0` or non-finite: pass-through.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstOrder<T = f64> {
    /// s; 0 = pass-through.
    time_constant: f64,
    /// State after [`reset`](Self::reset): `None` lets the first input initialise it.
    rest: Option<T>,
    state: Option<T>,
}

impl<T: Signal> FirstOrder<T> {
    /// A lag whose first input initialises the state (no start-up transient), for
    /// measured signals that may already be non-zero at start.
    pub fn new(time_constant: f64) -> Self {
        Self {
            time_constant: if time_constant.is_finite() && time_constant > 0.0 {
                time_constant
            } else {
                0.0
            },
            rest: None,
            state: None,
        }
    }

    /// A lag at rest at `at` (its step response starts from there).
    pub(crate) fn at_rest(time_constant: f64, at: T) -> Self {
        Self {
            rest: Some(at),
            state: Some(at),
            ..Self::new(time_constant)
        }
    }

    /// Time constant in s (0 = pass-through).
    pub fn time_constant(&self) -> f64 {
        self.time_constant
    }

    /// The output for input `x` held over the last `dt` s (`dt ≥ 0`), without changing
    /// the state — so a caller can reject a non-finite result and keep the filter
    /// intact. Commit with [`accept`](Self::accept).
    pub fn peek(&self, x: T, dt: f64) -> T {
        match self.state {
            Some(y) if self.time_constant > 0.0 => {
                // −expm1(−dt/T) = 1 − e^{−dt/T} without cancellation for small dt.
                let alpha = -(-dt / self.time_constant).exp_m1();
                y + (x - y) * alpha
            }
            _ => x,
        }
    }

    /// Stores `y` (from [`peek`](Self::peek)) as the new state.
    pub fn accept(&mut self, y: T) {
        self.state = Some(y);
    }

    /// Advances by `dt` with input `x` held; returns the new output.
    pub fn step(&mut self, x: T, dt: f64) -> T {
        let y = self.peek(x, dt);
        self.accept(y);
        y
    }

    /// Current output (`None` before the first input of a [`new`](Self::new) filter).
    pub fn output(&self) -> Option<T> {
        self.state
    }

    /// Back to the state it was built with.
    pub fn reset(&mut self) {
        self.state = self.rest;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_response_is_one_minus_exp() {
        let mut f = FirstOrder::at_rest(0.2, 0.0);
        let dt = 0.012;
        for k in 1..=200 {
            let y = f.step(1.0, dt);
            let expected = 1.0 - (-(k as f64) * dt / 0.2).exp();
            assert!((y - expected).abs() < 1e-12, "k={k}");
        }
    }

    #[test]
    fn step_response_is_exact_with_jittering_dt() {
        let tau = 0.02;
        let mut f = FirstOrder::new(tau);
        f.step(0.0, 0.012);
        let mut t = 0.0;
        for (i, dt) in [0.012, 0.004, 0.0125, 0.0115, 0.008, 0.016]
            .iter()
            .cycle()
            .take(60)
            .enumerate()
        {
            t += dt;
            let y = f.step(30.0, *dt);
            let want = 30.0 * (1.0 - (-t / tau).exp());
            assert!((y - want).abs() < 1e-9, "i={i}");
        }
    }

    #[test]
    fn first_input_initialises_a_new_filter_and_reset_restores_rest() {
        let mut f = FirstOrder::new(0.1);
        assert_eq!(f.output(), None);
        assert_eq!(f.step(5.0, 0.012), 5.0);
        // No time passed: nothing moves.
        assert_eq!(f.step(9.0, 0.0), 5.0);
        f.reset();
        assert_eq!(f.step(7.0, 0.012), 7.0);
        let mut g = FirstOrder::at_rest(0.1, 0.0);
        g.step(1.0, 0.012);
        g.reset();
        assert_eq!(g.output(), Some(0.0));
    }

    #[test]
    fn zero_time_constant_passes_through() {
        let mut f = FirstOrder::new(0.0);
        assert_eq!(f.step(5.0, 0.012), 5.0);
        assert_eq!(f.step(-3.0, 0.012), -3.0);
        assert_eq!(FirstOrder::<f64>::new(f64::NAN).time_constant(), 0.0);
    }
}
