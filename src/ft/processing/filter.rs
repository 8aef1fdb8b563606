//! Signal conditioning on the base-frame wrench: a first-order low-pass with
//! explicit `dt`, and a continuous (radial) deadband.

use nalgebra::Vector3;

use crate::ft::Wrench;

/// First-order low-pass `T·ẏ + y = x` per component, discretised exactly for an
/// input held over each step: `y ← y + α·(x − y)` with `α = 1 − e^{−dt/T}`.
///
/// Exact (rather than `α = dt/(T+dt)` or `dt/T`) so a step reads `1 − e^{−t/T}`
/// at every sample time whatever the cycle time and even when `dt` jitters —
/// the response does not depend on how the 12 ms (or 4 ms) cycle is sampled.
/// The first sample after construction or [`LowPass::reset`] initialises the
/// state (no start-up ramp from zero, which would look like a force transient).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass {
    /// s; 0 = pass-through.
    time_constant_s: f64,
    state: Option<Wrench>,
}

impl LowPass {
    /// A filter with time constant `T` in s (`T ≤ 0` or non-finite: pass-through).
    pub fn new(time_constant_s: f64) -> Self {
        let t = if time_constant_s.is_finite() && time_constant_s > 0.0 {
            time_constant_s
        } else {
            0.0
        };
        LowPass {
            time_constant_s: t,
            state: None,
        }
    }

    /// Time constant in s (0 = off).
    pub fn time_constant_s(&self) -> f64 {
        self.time_constant_s
    }

    /// Forget the history; the next sample initialises the state.
    pub fn reset(&mut self) {
        self.state = None;
    }

    /// The output for input `x` held over the last `dt` s (`dt ≥ 0`), without
    /// changing the state — so a caller can reject a non-finite result and keep
    /// the filter intact. Commit with [`LowPass::accept`].
    pub fn peek(&self, x: Wrench, dt: f64) -> Wrench {
        match self.state {
            Some(y) if self.time_constant_s > 0.0 => {
                // −expm1(−dt/T) = 1 − e^{−dt/T} without cancellation for small dt.
                let alpha = -(-dt / self.time_constant_s).exp_m1();
                y + (x - y) * alpha
            }
            _ => x,
        }
    }

    /// Store `y` (from [`LowPass::peek`]) as the new state.
    pub fn accept(&mut self, y: Wrench) {
        self.state = Some(y);
    }

    /// `peek` then `accept`.
    pub fn step(&mut self, x: Wrench, dt: f64) -> Wrench {
        let y = self.peek(x, dt);
        self.accept(y);
        y
    }
}

/// Radial deadband on a vector: `|v| ≤ band` gives zero, otherwise `v` is
/// shortened by `band` along its own direction, `v·(|v| − band)/|v|`.
///
/// Shrinking instead of only zeroing keeps the output continuous at the edge
/// (just outside the band the output is just above zero, not a jump to `band`),
/// which a force controller needs: a jump would kick the correction every time
/// noise crosses the threshold. Radial rather than per axis so the result does
/// not depend on the frame it is applied in (the deadband commutes with
/// rotations, so base and tool outputs stay the same physical wrench) and an
/// oblique contact direction is not distorted.
pub fn radial_deadband(v: Vector3<f64>, band: f64) -> Vector3<f64> {
    if band <= 0.0 {
        return v;
    }
    let norm = v.norm();
    if norm <= band {
        Vector3::zeros()
    } else {
        v * ((norm - band) / norm)
    }
}

/// [`radial_deadband`] on the force (band in N) and on the torque (band in N·m).
pub fn deadband_wrench(w: Wrench, force_band: f64, torque_band: f64) -> Wrench {
    Wrench {
        force: radial_deadband(w.force, force_band),
        torque: radial_deadband(w.torque, torque_band),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_step(k: usize) -> Wrench {
        if k == 0 {
            Wrench::ZERO
        } else {
            Wrench::from([1.0; 6])
        }
    }

    #[test]
    fn step_response_is_exact_at_sample_times() {
        let (tau, dt) = (0.05, 0.012);
        let mut lp = LowPass::new(tau);
        for k in 0..200 {
            let y = lp.step(unit_step(k), dt);
            let t = k as f64 * dt;
            let want = 1.0 - (-t / tau).exp();
            for v in y.to_array() {
                assert!((v - want).abs() < 1e-9, "k={k}: {v} vs {want}");
            }
        }
    }

    #[test]
    fn step_response_is_exact_with_jittering_dt() {
        let tau = 0.02;
        let dts = [0.012, 0.004, 0.0125, 0.0115, 0.008, 0.016];
        let mut lp = LowPass::new(tau);
        lp.step(Wrench::ZERO, 0.012);
        let mut t = 0.0;
        for (i, dt) in dts.iter().cycle().take(60).enumerate() {
            t += dt;
            let y = lp.step(Wrench::from([0.0, 0.0, 30.0, 0.0, 0.0, 0.0]), *dt);
            let want = 30.0 * (1.0 - (-t / tau).exp());
            assert!((y.force.z - want).abs() < 1e-9, "i={i}");
        }
    }

    #[test]
    fn off_and_zero_dt() {
        let mut lp = LowPass::new(0.0);
        assert_eq!(lp.step(Wrench::from([5.0; 6]), 0.012).to_array(), [5.0; 6]);
        let mut lp = LowPass::new(0.1);
        lp.step(Wrench::ZERO, 0.012);
        // No time passed: nothing moves.
        assert_eq!(lp.step(Wrench::from([5.0; 6]), 0.0), Wrench::ZERO);
        lp.reset();
        assert_eq!(lp.step(Wrench::from([5.0; 6]), 0.012).to_array(), [5.0; 6]);
    }

    #[test]
    fn deadband_zeroes_inside_and_shifts_outside() {
        // |(3, 4, 0)| = 5, band 1 → length 4 in the same direction: (2.4, 3.2, 0).
        let v = radial_deadband(Vector3::new(3.0, 4.0, 0.0), 1.0);
        assert!((v - Vector3::new(2.4, 3.2, 0.0)).norm() < 1e-12);
        assert_eq!(
            radial_deadband(Vector3::new(0.6, 0.0, -0.8), 1.0),
            Vector3::zeros()
        );
        assert_eq!(
            radial_deadband(Vector3::new(0.0, 0.0, 0.5), 1.0),
            Vector3::zeros()
        );
        assert_eq!(radial_deadband(Vector3::new(0.0, 0.0, -3.0), 0.0).z, -3.0);
        let w = deadband_wrench(Wrench::from([0.0, 0.0, 2.5, 0.0, 0.3, 0.0]), 0.5, 0.1);
        assert!((w.force.z - 2.0).abs() < 1e-12 && (w.torque.y - 0.2).abs() < 1e-12);
    }

    #[test]
    fn deadband_is_continuous_across_the_edge() {
        // Lipschitz with constant 1: a step h in the input never moves the
        // output by more than h, in particular not at |x| = band.
        let band = 0.5;
        let h = 1e-4;
        let mut x = -1.0;
        let mut prev = radial_deadband(Vector3::new(0.0, 0.0, x), band).z;
        while x < 1.0 {
            x += h;
            let y = radial_deadband(Vector3::new(0.0, 0.0, x), band).z;
            assert!((y - prev).abs() <= h * (1.0 + 1e-9), "jump at {x}");
            prev = y;
        }
        // Just outside the edge the output is just above zero.
        let y = radial_deadband(Vector3::new(0.5 + 1e-6, 0.0, 0.0), band).x;
        assert!(y > 0.0 && y < 2e-6);
    }
}
