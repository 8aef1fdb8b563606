//! Trajectory generator of Fig. 9: from a target X_t to a desired position X_d with limited
//! velocity and acceleration (trapezoidal profile, triangular when the move is short).
//!
//! Why sampling a continuous plan: each cycle plans the time-optimal bang–coast–bang profile
//! from the current (x, v) to (X_t, 0) and evaluates it `dt` later. The rest of an optimal
//! profile is itself optimal, so re-planning every cycle reproduces the continuous trapezoid
//! exactly (to rounding), the limits hold exactly, and a target change mid-move is simply a
//! new plan. When the remaining plan is shorter than `dt` the state lands on (X_t, 0) exactly.

/// Trapezoidal generator state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trajectory {
    v_max: f64,
    a_max: f64,
    x: f64,
    v: f64,
}

/// Position and velocity after `t` on a phase with constant acceleration `a`.
fn advance(x: f64, v: f64, a: f64, t: f64) -> (f64, f64) {
    (x + v * t + 0.5 * a * t * t, v + a * t)
}

impl Trajectory {
    /// Generator at rest at 0 (the pose at RSI start).
    pub fn new(v_max: f64, a_max: f64) -> Self {
        Self {
            v_max,
            a_max,
            x: 0.0,
            v: 0.0,
        }
    }

    /// Advances by `dt` towards `target`, returns X_d.
    pub fn step(&mut self, target: f64, dt: f64) -> f64 {
        let a = self.a_max;
        let dist = target - self.x;
        let stop = self.v * self.v.abs() / (2.0 * a);
        // Direction of the first acceleration; near-zero residue means "just brake".
        let tol = 1e-9 * (1.0 + dist.abs());
        let excess = dist - stop;
        let s = if excess.abs() <= tol {
            if self.v != 0.0 { self.v.signum() } else { 1.0 }
        } else {
            excess.signum()
        };
        let d = s * dist;
        let v0 = s * self.v;
        // Peak speed: triangle if it stays below v_max, else the trapezoid's cruise.
        let (vp, t_cruise) = if excess.abs() <= tol {
            (v0.max(0.0), 0.0)
        } else {
            let tri = (a * d + 0.5 * v0 * v0).max(0.0).sqrt();
            if tri <= self.v_max && v0 <= self.v_max {
                (tri, 0.0)
            } else {
                let vp = self.v_max;
                // Signed distance of the first phase (v0 → vp at ±a).
                let d1 = if v0 > vp {
                    (v0 * v0 - vp * vp) / (2.0 * a)
                } else {
                    (vp * vp - v0 * v0) / (2.0 * a)
                };
                let d3 = vp * vp / (2.0 * a);
                (vp, ((d - d1 - d3) / vp).max(0.0))
            }
        };
        let a1 = if vp >= v0 { a } else { -a };
        let t1 = (vp - v0).abs() / a;
        let t3 = vp / a;
        // Walk the phases in the normalised frame.
        let (mut xn, mut vn) = (0.0, v0);
        let mut left = dt;
        for (acc, dur) in [(a1, t1), (0.0, t_cruise), (-a, t3)] {
            let t = dur.min(left);
            (xn, vn) = advance(xn, vn, acc, t);
            left -= t;
            if left <= 0.0 {
                break;
            }
        }
        if left > 0.0 {
            self.x = target;
            self.v = 0.0;
        } else {
            self.x += s * xn;
            self.v = s * vn;
        }
        self.x
    }

    /// Current velocity, mm/s.
    pub fn velocity(&self) -> f64 {
        self.v
    }

    /// Back to rest at 0.
    pub fn reset(&mut self) {
        self.x = 0.0;
        self.v = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Continuous trapezoid from rest (0, 0) to (X, 0), evaluated at t.
    fn analytic(x_t: f64, v: f64, a: f64, t: f64) -> f64 {
        let ta = v / a;
        let da = 0.5 * a * ta * ta;
        if 2.0 * da >= x_t {
            let tp = (x_t / a).sqrt();
            if t < tp {
                0.5 * a * t * t
            } else if t < 2.0 * tp {
                let r = 2.0 * tp - t;
                x_t - 0.5 * a * r * r
            } else {
                x_t
            }
        } else {
            let tc = (x_t - 2.0 * da) / v;
            if t < ta {
                0.5 * a * t * t
            } else if t < ta + tc {
                da + v * (t - ta)
            } else if t < 2.0 * ta + tc {
                let r = 2.0 * ta + tc - t;
                x_t - 0.5 * a * r * r
            } else {
                x_t
            }
        }
    }

    fn check(x_t: f64, v: f64, a: f64) {
        let dt = 0.012;
        let mut g = Trajectory::new(v, a);
        let mut prev_v = 0.0;
        let mut peak: f64 = 0.0;
        for k in 1..=2000 {
            let x = g.step(x_t, dt);
            let t = k as f64 * dt;
            assert!(
                (x - analytic(x_t, v, a, t)).abs() < 1e-9,
                "k={k} {x} {}",
                analytic(x_t, v, a, t)
            );
            assert!(g.velocity().abs() <= v * (1.0 + 1e-12));
            assert!((g.velocity() - prev_v).abs() <= a * dt * (1.0 + 1e-9));
            prev_v = g.velocity();
            peak = peak.max(g.velocity().abs());
        }
        assert_eq!(g.step(x_t, dt), x_t, "reaches the target exactly");
        assert_eq!(g.velocity(), 0.0);
        let expect_peak = v.min((a * x_t.abs()).sqrt());
        assert!(
            (peak - expect_peak).abs() < a * dt,
            "peak {peak} vs {expect_peak}"
        );
    }

    #[test]
    fn trapezoid_matches_continuous_profile() {
        check(10.0, 5.0, 20.0); // cruise phase
        check(0.5, 5.0, 20.0); // triangle
        check(1.0, 3.0, 9.0); // boundary case
    }

    #[test]
    fn target_reversal_mid_move_brakes_and_returns() {
        let dt = 0.012;
        let mut g = Trajectory::new(5.0, 20.0);
        for _ in 0..50 {
            g.step(10.0, dt);
        }
        let mut prev = g.velocity();
        for _ in 0..2000 {
            g.step(-2.0, dt);
            assert!((g.velocity() - prev).abs() <= 20.0 * dt * (1.0 + 1e-9));
            assert!(g.velocity().abs() <= 5.0 + 1e-9);
            prev = g.velocity();
        }
        assert_eq!(g.step(-2.0, dt), -2.0);
    }
}
