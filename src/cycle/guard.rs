//! The last line of defence between the cycle and the wire: whatever the law,
//! a script or a bug decided, two consecutive replies of one session never
//! differ by more than `max_rate · DT_CAP_CYCLES` cycles per axis (translation:
//! `control.limits.max_rate`, rotation: `max_rotation_rate`), and no absolute
//! correction exceeds `max_correction` / `max_rotation`.
//!
//! The law's own limiter already bounds each step by `max_rate · dt`; this
//! guard bounds what reaches the robot independently of how `dt` came about
//! (an IPOC gap, a forged telegram, a session that should not have started).
//!
//! Axis corrections (`AK`) pass both: the Cartesian correction is bounded here
//! before the kinematics maps it to axis angles, and the axis correction is then
//! bounded by [`JointGuard`]: no AK reply moves an axis by more than
//! `robot.max_joint_rate · DT_CAP_CYCLES` cycles — a step near a singularity,
//! where a small Cartesian step needs large axis steps, cannot get through.

use crate::control::LimitsConfig;
use crate::cycle::DT_CAP_CYCLES;

/// Per-axis bound on the change between consecutive replies of a session.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplyGuard {
    max_step: [f64; 6],
    max_abs: [f64; 6],
}

impl ReplyGuard {
    /// The guard for `limits` at a controller cycle of `cycle_s` seconds.
    pub fn new(limits: &LimitsConfig, cycle_s: f64) -> Self {
        let window = DT_CAP_CYCLES as f64 * cycle_s;
        let step = |rate: f64| (rate * window).max(0.0);
        let (t, r) = (step(limits.max_rate), step(limits.max_rotation_rate));
        let (ct, cr) = (limits.max_correction.max(0.0), limits.max_rotation.max(0.0));
        Self {
            max_step: [t, t, t, r, r, r],
            max_abs: [ct, ct, ct, cr, cr, cr],
        }
    }

    /// The largest change per reply, per axis X Y Z A B C.
    pub fn max_step(&self) -> [f64; 6] {
        self.max_step
    }

    /// Whether `correction` is finite and within `max_correction` /
    /// `max_rotation` per axis: what this guard could have let through.
    pub fn admits(&self, correction: &[f64; 6]) -> bool {
        correction
            .iter()
            .zip(self.max_abs.iter())
            .all(|(c, m)| c.is_finite() && c.abs() <= *m + 1e-9)
    }

    /// Bounds `desired` (absolute, mm / deg) against `previous`, the
    /// correction in force (`Cycle::in_force`: the last reply of the session,
    /// zero at its start); returns what may be sent and whether anything was
    /// clipped. A non-finite value keeps the previous one.
    pub fn bound(&self, previous: [f64; 6], desired: [f64; 6]) -> ([f64; 6], bool) {
        let mut clipped = false;
        let out = std::array::from_fn(|i| {
            let prev = previous[i];
            let want = if desired[i].is_finite() {
                desired[i]
            } else {
                prev
            };
            let v = want
                .clamp(prev - self.max_step[i], prev + self.max_step[i])
                .clamp(-self.max_abs[i], self.max_abs[i]);
            clipped |= v != desired[i];
            v
        });
        (out, clipped)
    }
}

/// Per-axis bound on the change between consecutive AK replies of a session.
#[derive(Debug, Clone, PartialEq)]
pub struct JointGuard {
    max_step: [f64; 6],
    last: [f64; 6],
}

impl JointGuard {
    /// The guard for `max_joint_rate` (deg/s per axis) at a cycle of `cycle_s` seconds.
    pub fn new(max_joint_rate: [f64; 6], cycle_s: f64) -> Self {
        let window = DT_CAP_CYCLES as f64 * cycle_s;
        Self {
            max_step: max_joint_rate.map(|r| (r * window).max(0.0)),
            last: [0.0; 6],
        }
    }

    /// The largest change per reply, per axis A1..A6 (deg).
    pub fn max_step(&self) -> [f64; 6] {
        self.max_step
    }

    /// A new session starts from zero (the start pose's axis angles).
    pub(crate) fn new_session(&mut self) {
        self.last = [0.0; 6];
    }

    /// The last axis correction (absolute, deg) that passed.
    pub fn last(&self) -> [f64; 6] {
        self.last
    }

    /// Bounds `desired` (absolute axis correction, deg) against the previous reply.
    /// A step over the bound on any axis is scaled down as a whole (the axes keep
    /// their ratio, so the TCP keeps its direction to first order); a non-finite
    /// value holds the previous reply. Returns what may be sent and whether it was cut.
    pub fn bound(&mut self, desired: [f64; 6]) -> ([f64; 6], bool) {
        if !desired.iter().all(|v| v.is_finite()) {
            return (self.last, true);
        }
        let step: [f64; 6] = std::array::from_fn(|i| desired[i] - self.last[i]);
        let over = step
            .iter()
            .zip(self.max_step.iter())
            .map(|(s, m)| if *m > 0.0 { s.abs() / m } else { f64::INFINITY })
            .fold(0.0f64, f64::max);
        if over <= 1.0 {
            self.last = desired;
            return (desired, false);
        }
        let scale = if over.is_finite() { 1.0 / over } else { 0.0 };
        let out = std::array::from_fn(|i| {
            // Clamp as well: the scaled step is within the bound up to rounding.
            let m = self.max_step[i];
            self.last[i] + (step[i] * scale).clamp(-m, m)
        });
        self.last = out;
        (out, true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_steps_are_scaled_into_the_bound_and_nan_holds() {
        // 30 deg/s × 3 cycles × 12 ms = 1.08° per reply.
        let mut g = JointGuard::new([30.0; 6], 0.012);
        assert!((g.max_step()[0] - 1.08).abs() < 1e-12);
        let (v, clipped) = g.bound([0.5, -0.2, 0.0, 0.0, 0.0, 0.0]);
        assert!(!clipped);
        assert_eq!(v, [0.5, -0.2, 0.0, 0.0, 0.0, 0.0]);
        // A 10.5° step on A1 with 2.1° on A2: scaled by 1.08 / 10.5 as a whole.
        let (v, clipped) = g.bound([11.0, 1.9, 0.0, 0.0, 0.0, 0.0]);
        assert!(clipped);
        assert!((v[0] - 1.58).abs() < 1e-12, "{v:?}");
        assert!((v[1] - (-0.2 + 2.1 * 1.08 / 10.5)).abs() < 1e-12, "{v:?}");
        let (v, clipped) = g.bound([f64::NAN; 6]);
        assert!(clipped);
        assert!((v[0] - 1.58).abs() < 1e-12);
        g.new_session();
        assert_eq!(g.last(), [0.0; 6]);
    }

    fn guard() -> ReplyGuard {
        let limits = LimitsConfig {
            max_correction: 50.0,
            max_rate: 50.0,
            max_rotation: 5.0,
            max_rotation_rate: 10.0,
            max_force: 0.0,
            ..LimitsConfig::default()
        };
        ReplyGuard::new(&limits, 0.012)
    }

    #[test]
    fn a_jump_is_cut_to_three_cycles_of_max_rate() {
        let g = guard();
        let (v, clipped) = g.bound([0.0; 6], [0.0, 0.0, -11.88, 0.0, 0.0, 0.0]);
        assert!(clipped);
        assert!((v[2] + 1.8).abs() < 1e-12, "{v:?}");
        // From there, the next reply may go another 1.8 mm at most.
        let (v, _) = g.bound(v, [0.0, 0.0, -11.88, 0.0, 0.0, 0.0]);
        assert!((v[2] + 3.6).abs() < 1e-12, "{v:?}");
    }

    #[test]
    fn small_steps_pass_untouched_and_nan_holds() {
        let g = guard();
        let (first, clipped) = g.bound([0.0; 6], [0.1, 0.0, -0.12, 0.01, 0.0, 0.0]);
        assert!(!clipped);
        let (v, clipped) = g.bound(first, [f64::NAN, 0.0, -0.24, 0.01, 0.0, 0.0]);
        assert!(clipped);
        assert_eq!(v[0], 0.1);
    }

    #[test]
    fn magnitude_is_capped() {
        let g = guard();
        let mut last = [0.0; 6];
        for _ in 0..100 {
            last = g.bound(last, [0.0, 0.0, -80.0, 0.0, 0.0, 9.0]).0;
        }
        assert_eq!(last[2], -50.0);
        assert_eq!(last[5], 5.0);
    }
}
