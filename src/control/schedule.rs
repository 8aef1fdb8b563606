//! Setpoint over time: a list of `(at, value)` entries, each a step or a ramp.
//!
//! Lookup is a linear scan of the (short) list: allocation free, and correct for any `t`
//! (time going back included).

use super::config::SchedulePoint;

/// A validated schedule (times non-decreasing).
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    points: Vec<SchedulePoint>,
    initial: f64,
}

impl Schedule {
    /// `initial` holds before the first entry (the law's configured setpoint).
    pub fn new(points: Vec<SchedulePoint>, initial: f64) -> Self {
        Self { points, initial }
    }

    /// Setpoint at `t` seconds since start.
    pub(crate) fn value_at(&self, t: f64) -> f64 {
        let mut prev_t = 0.0;
        let mut prev_v = self.initial;
        for p in &self.points {
            if t < p.at {
                if p.ramp && p.at > prev_t {
                    let s = ((t - prev_t) / (p.at - prev_t)).clamp(0.0, 1.0);
                    return prev_v + s * (p.setpoint - prev_v);
                }
                return prev_v;
            }
            prev_t = p.at;
            prev_v = p.setpoint;
        }
        prev_v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(at: f64, setpoint: f64, ramp: bool) -> SchedulePoint {
        SchedulePoint { at, setpoint, ramp }
    }

    #[test]
    fn steps_and_ramps() {
        let s = Schedule::new(
            vec![
                pt(1.0, 10.0, false),
                pt(3.0, 30.0, true),
                pt(4.0, 0.0, false),
            ],
            5.0,
        );
        assert_eq!(s.value_at(0.0), 5.0);
        assert_eq!(s.value_at(0.999), 5.0);
        assert_eq!(s.value_at(1.0), 10.0);
        assert!((s.value_at(2.0) - 20.0).abs() < 1e-12);
        assert_eq!(s.value_at(3.5), 30.0);
        assert_eq!(s.value_at(10.0), 0.0);
    }
}
