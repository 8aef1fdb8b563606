//! First-order low pass `G_F(s) = 1/(1 + T_F·s)` (paper eq. 14), exact for a held input.
//!
//! Why exact (ZOH) rather than Euler: the step response must equal `1 − e^{−t/T}` at every
//! sample whatever `dt` is, so a changed cycle time does not change the filter.
//! Convention: the k-th call returns `y(k·dt)` for the input held over the last `dt`.

/// One first-order lag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstOrder {
    time_constant: f64,
    state: f64,
    primed: bool,
}

impl FirstOrder {
    /// Lag with time constant `T_F` (s, > 0), state 0.
    pub fn new(time_constant: f64) -> Self {
        Self {
            time_constant,
            state: 0.0,
            primed: false,
        }
    }

    /// Advances by `dt` with input `u` held, returns the new output.
    pub fn step(&mut self, u: f64, dt: f64) -> f64 {
        let a = (-dt / self.time_constant).exp();
        self.state = a * self.state + (1.0 - a) * u;
        self.primed = true;
        self.state
    }

    /// Like [`step`](Self::step), but the first call starts the state at `u` (no transient
    /// from zero); used on measured signals that may already be non-zero at start.
    pub fn step_primed(&mut self, u: f64, dt: f64) -> f64 {
        if !self.primed {
            self.state = u;
        }
        self.step(u, dt)
    }

    /// Current output.
    pub fn output(&self) -> f64 {
        self.state
    }

    /// Back to state 0, unprimed.
    pub fn reset(&mut self) {
        self.state = 0.0;
        self.primed = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_response_is_one_minus_exp() {
        let mut f = FirstOrder::new(0.2);
        let dt = 0.012;
        for k in 1..=200 {
            let y = f.step(1.0, dt);
            let expected = 1.0 - (-(k as f64) * dt / 0.2).exp();
            assert!((y - expected).abs() <= 0.01 * expected, "k={k}");
            assert!((y - expected).abs() < 1e-12);
        }
    }
}
