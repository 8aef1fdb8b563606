//! Safety limits on what is sent: magnitude and rate of the absolute correction.
//!
//! Why in the control core: a force law can run away (stale sensor, lost contact, wrong
//! sign); none of the ROS controllers surveyed clamp their output (reference notes §6).
//! Saturating (not stopping) keeps the robot under RSI; the flag lets the gateway report it.

/// Limits for one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisLimit {
    /// Max |correction| (mm or deg).
    pub max_abs: f64,
    /// Max |change| per second (mm/s or deg/s).
    pub max_rate: f64,
}

impl AxisLimit {
    /// Clamps `desired` to the rate limit from `previous` over `dt`, then to ±`max_abs`.
    /// Returns the value to send and whether anything was clipped. A NaN
    /// `desired` (a law that overflowed) holds `previous` (clipped), so what is
    /// sent, and the next cycle's `previous`, stays a number.
    pub fn apply(&self, desired: f64, previous: f64, dt: f64) -> (f64, bool) {
        if desired.is_nan() {
            return (previous, true);
        }
        let step = self.max_rate * dt;
        let rated = desired.clamp(previous - step, previous + step);
        let out = rated.clamp(-self.max_abs, self.max_abs);
        (out, out != desired)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_then_magnitude() {
        let l = AxisLimit {
            max_abs: 1.0,
            max_rate: 10.0,
        };
        assert_eq!(l.apply(0.05, 0.0, 0.012), (0.05, false));
        let (v, s) = l.apply(5.0, 0.0, 0.012);
        assert!((v - 0.12).abs() < 1e-12 && s);
        assert_eq!(l.apply(5.0, 0.95, 0.012), (1.0, true));
        // An overflowed law: inf saturates at the rate, NaN holds (it once
        // became the next cycle's previous and clamp panicked on NaN bounds).
        let (v, s) = l.apply(f64::INFINITY, 0.0, 0.012);
        assert!((v - 0.12).abs() < 1e-12 && s);
        assert_eq!(l.apply(f64::NAN, 0.5, 0.012), (0.5, true));
        assert_eq!(l.apply(f64::NAN, 0.5, 0.012).0.to_bits(), 0.5f64.to_bits());
        assert_eq!(l.apply(-0.5, -0.45, 0.012), (-0.5, false));
    }
}
